"""The pouring state machine (a simplified version of the paper's ref. [4]) and the
plain-Python episode runner used by the tddp environment, the tests, the benchmark and
the pictures command.

Phases, one control tick = 0.025 s in the g = 1 m/s^2 world, rates as in the ODE client:

1. ``reset``: the balls settle in the upright source (scene v2: the settled pile of a
   reference episode, `PouringEpisode.settled`); observe x0.
2. ``grasp``: the gripper blocks move to the grasp height h_g; observe x1.
3. ``approach``: interpolate the pouring point to the pre-pour point (a1 + 0.2 m up) while
   tipping to 45 deg; then ``shift`` down at 0.1 m/s, stopping when the source or gripper
   touches the receiver; hold until the pouring point has settled (speed <= 2 mm/s);
   observe x2.
4. ``flow control``: tip at 0.14 rad/s to 90 deg, then at 0.04 rad/s while nothing flows
   (sm1's 0.7 and 0.2 dtheta_max per tick through the ODE velocity servo), hold while it
   flows; the height follows a1 at 0.06 m/s, or backs off towards the pre-pour point on
   contact. Ends as sm1 when the target amount is received, 5 balls are spilled or 40 s
   have passed, or when the source stays empty at the maximum angle; observe x3.
5. ``return``: tip back at dtheta_max per tick while lifting at 0.1 m/s, let the balls
   settle; observe x4.

Phases 4 and 5 (the skills ``tip`` and ``shake``, and the return) are in
`tddp_pouring.flow_control`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from dm_control.rl import control

from tddp_pouring import scene, stages
from tddp_pouring.flow_control import FlowControl
from tddp_pouring.physics import CLASS_NAMES, PouringPhysics
from tddp_pouring.task import PouringTask


class PouringFailure(RuntimeError):
    """The simulation broke (MuJoCo warning, non-finite state); the episode is unusable."""


@dataclass(frozen=True)
class Skill:
    """State-machine constants (ODE client defaults where it had them)."""

    settle_start: float = 1.0  # s, balls settle before x0
    approach_speed: float = 0.4  # m/s, mean speed of the interpolation to the pre-pour point
    approach_min: float = 1.0  # s
    pre_pour_lift: float = 0.2  # m above a1
    theta_init: float = math.pi / 4
    theta_flow: float = math.pi / 2
    theta_max: float = 0.9 * math.pi
    dtheta_max: float = 0.02  # rad per tick
    # sm1's tipping commands target = current angle + k dtheta_max to the ODE servo, whose
    # velocity is servo_gain x (target - current): the source turns at servo_gain k dtheta_max
    # rad/s (k = 0.7 before 90 deg, 0.2 after) and stops while balls flow.
    servo_gain: float = 10.0  # 1/s
    shift_speed: float = 0.1  # m/s
    height_speed: float = 0.06  # m/s
    settle_speed: float = 0.002  # m/s, pouring point's speed below which x2 is observed
    settle_limit: float = 2.0  # s, longest wait for it
    target_amount: float = 0.3
    spill_limit: int = 5  # balls, as sm1
    pour_time_limit: float = 40.0  # s of flow control, as sm1
    empty_patience: float = 2.0  # s at theta_max without flow
    settle_end: float = 1.5  # s after tipping back
    shake_pause: float = 0.1  # s after each shaking cycle, as shake_A
    shake_patience: float = 3.0  # s of shaking without flow before giving up, as shake_A


@dataclass
class PourResult:
    """Everything one episode observed. ``classes`` (T, N) and ``positions`` (T, N, 3) are
    per tick (empty unless recorded), as are ``times`` and ``qpos``; ``phases`` maps each
    phase name to its first tick index."""

    seed: int
    actions: dict[str, np.ndarray]
    observations: dict[str, np.ndarray]
    raw: dict[str, float]
    classes: np.ndarray
    positions: np.ndarray
    times: np.ndarray
    qpos: np.ndarray  # (T, nq), for replaying frames
    phases: dict[str, int]
    counts: dict[str, int]
    end_reason: str
    tunnelled: int
    sim_time: float
    wall_time: float
    physics_time: float
    ended_early: bool = False  # the final settling ended by `FlowControl.at_rest` (v2)
    class_names: dict[int, str] = field(default_factory=lambda: dict(CLASS_NAMES))


SETTLE_RECEIVER = (0.7, 0.0)  # m, the receiver's base (x, y) in the reference settling


def _smoothstep(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


class PouringEpisode(FlowControl):
    """One simulated world; ``reset`` -> ``grasp`` -> ``pour``, repeatable per seed."""

    def __init__(
        self,
        material: str = "bouncy",
        receiver: str = "default",
        receiver_x_range: tuple[float, float] = stages.RECEIVER_X_RANGE,
        receiver_y_range: tuple[float, float] = stages.RECEIVER_Y_RANGE,
        skill: Skill = Skill(),
        record: bool = True,
        source: str = "default",
        version: str = scene.DEFAULT_SCENE,
    ):
        if material not in scene.MATERIALS:
            raise ValueError(
                f"unknown material {material!r}; expected one of {', '.join(scene.MATERIALS)}"
            )
        if receiver not in scene.RECEIVERS:
            raise ValueError(
                f"unknown receiver size {receiver!r}; expected one of {', '.join(scene.RECEIVERS)}"
            )
        if source not in scene.SOURCES:
            raise ValueError(
                f"unknown source shape {source!r}; expected one of {', '.join(scene.SOURCES)}"
            )
        if version not in scene.SCENES:
            raise ValueError(
                f"unknown scene version {version!r}; expected one of {', '.join(scene.SCENES)}"
            )
        self.physics = PouringPhysics.from_scene(material, receiver, source, version)
        self.task = PouringTask(receiver_x_range, receiver_y_range, record=record)
        self.env = control.Environment(
            self.physics,
            self.task,
            time_limit=float("inf"),
            control_timestep=scene.CONTROL_TIMESTEP,
        )
        self.skill = skill
        self.stage = None  # the next expected call: None -> reset, "x0" -> grasp, "x1" -> pour
        self._settled: dict[str, np.ndarray | float] | None = None

    # --- ticks ---------------------------------------------------------------------
    def _tick(self) -> None:
        try:
            self.env.step(self._targets)
        except control.PhysicsError as error:
            self.stage = None
            raise PouringFailure(f"MuJoCo reported an invalid state: {error}") from error

    def _ticks(self, seconds: float) -> int:
        return max(1, int(round(seconds / scene.CONTROL_TIMESTEP)))

    def _mark(self, phase: str) -> None:
        self._phases[phase] = len(self.task.history_time)

    def _finite(self, stage: str, state: np.ndarray) -> np.ndarray:
        if not np.all(np.isfinite(state)):
            self.stage = None
            raise PouringFailure(f"non-finite observation at {stage}: {state}")
        return state

    # --- the three calls -----------------------------------------------------------
    def reset(self, seed: int) -> dict[str, np.ndarray]:
        """Start an episode; returns ``{"x0": (rcv_x, rcv_y)}``."""
        self._wall_start = time.perf_counter()
        self.seed = int(seed)
        self.task.seed(self.seed)
        self.physics.set_grasp_height(scene.SOURCE_HEIGHT / 2)
        self.env.reset()
        self._phases: dict[str, int] = {}
        self._raw: dict[str, float] = {}
        self._actions: dict[str, np.ndarray] = {}
        self._observations: dict[str, np.ndarray] = {}
        self._targets = np.array([scene.PIVOT_START[0], scene.PIVOT_START[1], 0.0])
        self._mark("settle")
        if self.physics.version.settled_start:
            self._start_settled()
        else:
            for _ in range(self._ticks(self.skill.settle_start)):
                self._tick()
        self._rcv0 = self.physics.receiver_position()
        x0 = self._finite("x0", self._rcv0[:2].copy())
        self._observations["x0"] = x0
        self.stage = "x0"
        return {"x0": x0}

    def settled(self) -> dict[str, np.ndarray | float]:
        """The world after ``settle_start`` seconds from the start, simulated once with the
        receiver at ``SETTLE_RECEIVER`` (then cached): the pile in the upright source and
        the receiver at rest. The first second does not depend on the receiver's place
        (the source and its balls never reach it), so every episode can start here."""
        if self._settled is None:
            physics = self.physics
            with physics.reset_context():
                physics.set_grasp_height(scene.SOURCE_HEIGHT / 2)
                physics.set_receiver(*SETTLE_RECEIVER)
                physics.set_targets(scene.PIVOT_START[0], scene.PIVOT_START[1], 0.0)
            substeps = physics.version.substeps
            for _ in range(self._ticks(self.skill.settle_start)):
                physics.step(substeps)
            data = physics.data
            self._settled = {
                "qpos": data.qpos.copy(),
                "qvel": data.qvel.copy(),
                "act": data.act.copy(),
                "qacc_warmstart": data.qacc_warmstart.copy(),
                "time": float(data.time),
            }
        return self._settled

    def _start_settled(self) -> None:
        """Put the world in the settled state, the receiver where the seed placed it
        (moved by as much as the reference receiver moved while settling)."""
        physics = self.physics
        drawn = physics.receiver_position()[:2]
        state = self.settled()
        physics.step_seconds = 0.0
        data, q = physics.data, physics._rcv_qpos
        for name in ("qpos", "qvel", "act", "qacc_warmstart"):
            getattr(data, name)[:] = state[name]
        data.qpos[q : q + 2] += drawn - np.asarray(SETTLE_RECEIVER)
        data.time = state["time"]
        physics.forward()

    def grasp(self, h_g: float) -> dict[str, np.ndarray]:
        """Grasp at ``h_g``; returns ``{"x1": (rcv_x, rcv_y, h_g achieved)}``."""
        self._expect("x0", "grasp")
        self._actions["a0"] = np.array([h_g], float)
        self.physics.set_grasp_height(float(h_g))
        self.physics.forward()
        self._rcv1 = self.physics.receiver_position()
        x1 = self._finite("x1", np.array([*self._rcv1[:2], self.physics.grasp_height()]))
        self._observations["x1"] = x1
        self.stage = "x1"
        return {"x1": x1}

    def pour(self, pour_x: float, pour_z: float) -> dict[str, np.ndarray]:
        """Move the pouring point to ``(pour_x, pour_z)`` (world, m), tip with flow control,
        return; returns ``{"x2", "x3", "x4"}``."""
        self._expect("x1", "pour")
        out = self.move(pour_x, pour_z)
        return out | self.tip()

    def move(self, pour_x: float, pour_z: float) -> dict[str, np.ndarray]:
        """Move the pouring point to ``(pour_x, pour_z)`` (world, m) and let it settle;
        returns ``{"x2"}``. A skill (``tip`` or ``shake``) follows."""
        self._expect("x1", "move")
        self._actions["a1"] = np.array([pour_x, pour_z], float)
        sk, physics, task = self.skill, self.physics, self.task
        target_x = float(pour_x)
        pre_z = pour_z + sk.pre_pour_lift
        task.receiver_peak_speed = 0.0

        # approach: interpolate to the pre-pour point while tipping to theta_init
        self._mark("approach")
        start = self._targets.copy()
        goal = np.array([target_x, pre_z, sk.theta_init])
        distance = float(np.hypot(*(goal[:2] - start[:2])))
        n = self._ticks(max(sk.approach_min, distance / sk.approach_speed))
        for i in range(1, n + 1):
            self._targets = start + _smoothstep(i / n) * (goal - start)
            self._tick()
        # shift down to the pouring point, stopping on contact with the receiver
        self._mark("shift")
        step = sk.shift_speed * scene.CONTROL_TIMESTEP
        while self._targets[1] > pour_z and not physics.holder_touches_receiver():
            self._targets[1] = max(pour_z, self._targets[1] - step)
            self._tick()
        # x2 is the reached pouring point, not the servos' lag behind a moving target
        self._mark("settle_pour")
        for _ in range(self._ticks(sk.settle_limit)):
            if physics.pour_point_speed() <= sk.settle_speed:
                break
            self._tick()
        rcv2 = physics.receiver_position()
        pour2 = physics.pour_point()
        d_rcv = rcv2[:2] - self._rcv1[:2]
        self._raw.update(d_rcv_x=d_rcv[0], d_rcv_y=d_rcv[1], v_rcv=task.receiver_peak_speed)
        x2 = np.array(
            [
                math.atan(d_rcv[0]),
                math.atan(d_rcv[1]),
                math.atan(task.receiver_peak_speed),
                pour2[0] - rcv2[0],
                pour2[1] - rcv2[2],
            ]
        )

        self._observations["x2"] = self._finite("x2", x2)
        self._pour_z, self._pre_z = float(pour_z), float(pre_z)
        self.stage = "x2"
        return {"x2": self._observations["x2"].copy()}

    def _expect(self, stage: str, call: str) -> None:
        if self.stage != stage:
            order = (
                "reset(seed) -> grasp(h_g) -> pour(pour_x, pour_z), or move(pour_x, pour_z) "
                "-> tip(...) or shake(speed, amplitude, angle)"
            )
            raise ValueError(
                f"{call}() called out of order (the episode is at "
                f"{self.stage or 'not reset'}; the order is {order})"
            )

    def result_state(self, stage: str) -> np.ndarray:
        """A copy of the state observed at ``stage`` in the current episode."""
        if stage not in self._observations:
            raise ValueError(f"stage {stage!r} has not been observed in this episode")
        return self._observations[stage].copy()

    def result(self) -> PourResult:
        """The finished episode's observations and diagnostics."""
        if self.stage != "done":
            raise ValueError("result() needs a finished episode (reset, grasp, pour)")
        task = self.task
        n = scene.N_BALLS
        ticks = len(task.history_time)  # 0 unless the episode was recorded
        classes = np.array(task.history_classes, np.int8).reshape(ticks, n)
        positions = np.array(task.history_positions, np.float32).reshape(ticks, n, 3)
        return PourResult(
            seed=self.seed,
            actions=dict(self._actions),
            observations={k: v.copy() for k, v in self._observations.items()},
            raw=dict(self._raw),
            classes=classes,
            positions=positions,
            times=np.array(task.history_time),
            qpos=np.array(task.history_qpos, float).reshape(ticks, self.physics.model.nq),
            phases=dict(self._phases),
            counts=dict(self._counts),
            end_reason=self._end_reason,
            tunnelled=task.tunnelled,
            sim_time=float(self.physics.data.time),
            wall_time=self._wall_time,
            physics_time=self.physics.step_seconds,
            ended_early=self._settled_early,
        )


def simulate_pour(
    seed: int,
    h_g: float,
    pour_x: float,
    pour_z: float,
    episode: PouringEpisode | None = None,
    **options,
) -> PourResult:
    """Run one episode with the given actions (no tddp needed); ``options`` go to
    ``PouringEpisode`` when ``episode`` is not given."""
    episode = episode or PouringEpisode(**options)
    episode.reset(seed)
    episode.grasp(h_g)
    episode.pour(pour_x, pour_z)
    return episode.result()
