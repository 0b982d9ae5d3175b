"""The pouring state machine (a simplified version of the paper's ref. [4]) and the
plain-Python episode runner used by the tddp environment, the tests, the benchmark and
the pictures command.

Phases, one control tick = 0.025 s in the g = 1 m/s^2 world, rates as in the ODE client:

1. ``reset``: the balls settle in the upright source; observe x0.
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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from dm_control.rl import control

from tddp_pouring import scene, stages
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
class EpisodeResult:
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
    class_names: dict[int, str] = field(default_factory=lambda: dict(CLASS_NAMES))


def _bounded(name: str, value: float) -> float:
    """``value`` of the skill parameter ``name`` inside its bounds, or a clear ValueError."""
    for skill, names in stages.SKILL_ACTION_NAMES.items():
        if name in names:
            low, high = stages.SKILL_ACTION_BOUNDS[skill][names.index(name)]
    value = float(value)
    if not (low <= value <= high):  # also rejects NaN
        raise ValueError(
            f"skill parameter {name} = {value:g} is outside its bounds [{low:g}, {high:g}]"
        )
    return value


def _smoothstep(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


class PouringEpisode:
    """One simulated world; ``reset`` -> ``grasp`` -> ``pour``, repeatable per seed."""

    def __init__(
        self,
        material: str = "bouncy",
        receiver: str = "default",
        receiver_x_range: tuple[float, float] = stages.RECEIVER_X_RANGE,
        receiver_y_range: tuple[float, float] = stages.RECEIVER_Y_RANGE,
        skill: Skill = Skill(),
        record: bool = True,
    ):
        if material not in scene.MATERIALS:
            raise ValueError(
                f"unknown material {material!r}; expected one of {', '.join(scene.MATERIALS)}"
            )
        if receiver not in scene.RECEIVERS:
            raise ValueError(
                f"unknown receiver size {receiver!r}; expected one of {', '.join(scene.RECEIVERS)}"
            )
        self.physics = PouringPhysics.from_scene(material, receiver)
        self.task = PouringTask(receiver_x_range, receiver_y_range, record=record)
        self.env = control.Environment(
            self.physics,
            self.task,
            time_limit=float("inf"),
            control_timestep=scene.CONTROL_TIMESTEP,
        )
        self.skill = skill
        self.stage = None  # the next expected call: None -> reset, "x0" -> grasp, "x1" -> pour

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

    def _stop(self, counts: dict[str, int]) -> str | None:
        """sm1's stop rules: ``"poured"`` at the target amount, ``"spilled"`` at the limit."""
        if counts["rcv"] * stages.AMOUNT_PER_BALL >= self.skill.target_amount:
            return "poured"
        if counts["spill"] >= self.skill.spill_limit:
            return "spilled"
        return None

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
        for _ in range(self._ticks(self.skill.settle_start)):
            self._tick()
        self._rcv0 = self.physics.receiver_position()
        x0 = self._finite("x0", self._rcv0[:2].copy())
        self._observations["x0"] = x0
        self.stage = "x0"
        return {"x0": x0}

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

    def tip(self, dtheta1: float | None = None, dtheta2: float | None = None):
        """The tipping skill (sm1's flow control): tip by ``dtheta1`` rad per tick (through
        the servo, ``servo_gain`` x as fast per second) to the first flow or 90 deg, then by
        ``dtheta2`` while nothing flows, hold while it flows; then return. ``None`` takes
        sm1's 0.7 and 0.2 dtheta_max (0.014, 0.004). Returns ``{"x3", "x4"}``."""
        self._expect("x2", "tip")
        sk, physics, task = self.skill, self.physics, self.task
        fast_step = 0.7 * sk.dtheta_max if dtheta1 is None else _bounded("dtheta1", dtheta1)
        slow_step = 0.2 * sk.dtheta_max if dtheta2 is None else _bounded("dtheta2", dtheta2)
        if dtheta1 is not None or dtheta2 is not None:
            self._actions["tip"] = np.array([fast_step, slow_step])
        pour_z, pre_z = self._pour_z, self._pre_z
        self._mark("flow_control")
        task.start_flow_filter()
        theta, idle, reason, started = self._targets[2], 0.0, "timeout", False
        step_down = sk.height_speed * scene.CONTROL_TIMESTEP
        for _ in range(self._ticks(sk.pour_time_limit)):
            counts = task.counts()
            stop = self._stop(counts)
            if stop is not None:
                reason = stop
                break
            flowing = counts["flow"] > 0
            started = started or flowing
            # while balls flow, hold the target (a position servo under the balls' load
            # would sag if its target were the sensed angle, as sm1 sets its velocity servo's)
            if not flowing:  # fast until the first flow (or 90 deg), then slowly
                fast = not started and theta < sk.theta_flow
                rate = (fast_step if fast else slow_step) * sk.servo_gain  # rad/s
                theta = min(theta + rate * scene.CONTROL_TIMESTEP, sk.theta_max)
            idle = idle + scene.CONTROL_TIMESTEP if (theta >= sk.theta_max and not flowing) else 0.0
            if idle >= sk.empty_patience:
                reason = "empty"
                break
            if physics.holder_touches_receiver():
                self._targets[1] = min(self._targets[1] + step_down, pre_z)
            else:
                self._targets[1] = max(self._targets[1] - step_down, pour_z)
            self._targets[2] = theta
            self._tick()
        return self._finish(reason)

    def shake(self, speed: float, amplitude: float, angle: float) -> dict[str, np.ndarray]:
        """The shaking skill (after the authors' shake_A): tip as ``tip`` does at sm1's
        rates to the first flow or 90 deg; from then on shake the pouring point between its
        place p0 and p0 + ``amplitude`` (sin ``angle``, cos ``angle``) in (x, z) (m, rad
        from vertical) at ``speed`` m/s, pausing ``shake_pause`` s after each stroke pair,
        holding the angle while balls flow and tipping on slowly while none do. (shake_A
        tips to 0.9 pi before shaking; bouncy balls pour out as an avalanche before that
        angle, so the shaking would never act.) Stop rules as tipping, and
        ``shake_patience`` s without flow at ``theta_max``. Returns ``{"x3", "x4"}``."""
        self._expect("x2", "shake")
        speed = _bounded("shake_speed", speed)
        amplitude = _bounded("shake_amp", amplitude)
        angle = _bounded("shake_angle", angle)
        self._actions["shake"] = np.array([speed, amplitude, angle])
        sk, task = self.skill, self.task
        self._mark("flow_control")
        task.start_flow_filter()
        home = self._targets[:2].copy()
        axis = amplitude * np.array([math.sin(angle), math.cos(angle)])
        step = speed * scene.CONTROL_TIMESTEP
        n_stroke = max(1, math.ceil(amplitude / step))
        # one shaking cycle: out along the axis, back, pause (positions relative to home)
        cycle = [axis * min(1.0, i * step / amplitude) for i in range(1, n_stroke + 1)]
        cycle += [axis * max(0.0, 1.0 - i * step / amplitude) for i in range(1, n_stroke + 1)]
        cycle += [np.zeros(2)] * self._ticks(sk.shake_pause)
        theta, reason, started, shaking, idle = self._targets[2], "timeout", False, None, 0.0
        fast = 0.7 * sk.dtheta_max * sk.servo_gain * scene.CONTROL_TIMESTEP  # rad per tick
        slow = 0.2 * sk.dtheta_max * sk.servo_gain * scene.CONTROL_TIMESTEP
        for tick in range(self._ticks(sk.pour_time_limit)):
            counts = task.counts()
            stop = self._stop(counts)
            if stop is not None:
                reason = stop
                break
            flowing = counts["flow"] > 0
            started = started or flowing
            if shaking is None and (started or theta >= sk.theta_flow):
                shaking = tick  # from here on the source is held tipped and shaken
            if not flowing:
                theta = min(theta + (slow if shaking is not None else fast), sk.theta_max)
            idle = idle + scene.CONTROL_TIMESTEP if (theta >= sk.theta_max and not flowing) else 0.0
            if idle >= sk.shake_patience:
                reason = "empty"
                break
            if shaking is not None:
                self._targets[:2] = home + cycle[(tick - shaking) % len(cycle)]
            self._targets[2] = theta
            self._tick()
        return self._finish(reason)

    def _finish(self, reason: str) -> dict[str, np.ndarray]:
        """Observe x3, tip back while lifting, let the balls land, observe x4."""
        sk, physics, task = self.skill, self.physics, self.task
        pre_z = self._pre_z
        rcv3 = physics.receiver_position()
        flow = task.flow_position
        if flow is None:  # nothing flowed low enough to observe: the pouring point
            flow = np.array([physics.pour_point()[0], rcv3[1]])
        flow_rel = flow - rcv3[:2]
        self._raw.update(flow_x_rel=flow_rel[0], flow_y_rel=flow_rel[1])
        x3 = np.array(
            [
                math.atan(flow_rel[0]),
                math.atan(flow_rel[1]),
                task.flow_variance,
                physics.pour_point()[1] - rcv3[2],
            ]
        )

        # return: tip back, let the balls land
        self._mark("return")
        lift = sk.shift_speed * scene.CONTROL_TIMESTEP
        while self._targets[2] > 0.0:  # lift as well, so the upright source clears the floor
            self._targets[2] = max(0.0, self._targets[2] - sk.dtheta_max)
            self._targets[1] = min(self._targets[1] + lift, max(pre_z, scene.PIVOT_START[1]))
            self._tick()
        for _ in range(self._ticks(sk.settle_end)):
            self._tick()
        counts = task.counts()
        x4 = np.array([counts["rcv"], -counts["spill"]], float) * stages.AMOUNT_PER_BALL
        self._end_reason, self._counts = reason, counts
        out = {
            "x3": self._finite("x3", x3),
            "x4": self._finite("x4", x4),
        }
        self._observations.update(out)
        self._wall_time = time.perf_counter() - self._wall_start
        self.stage = "done"
        return out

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

    def result(self) -> EpisodeResult:
        """The finished episode's observations and diagnostics."""
        if self.stage != "done":
            raise ValueError("result() needs a finished episode (reset, grasp, pour)")
        task = self.task
        n = scene.N_BALLS
        ticks = len(task.history_time)  # 0 unless the episode was recorded
        classes = np.array(task.history_classes, np.int8).reshape(ticks, n)
        positions = np.array(task.history_positions, np.float32).reshape(ticks, n, 3)
        return EpisodeResult(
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
        )


def run_episode(
    seed: int,
    h_g: float,
    pour_x: float,
    pour_z: float,
    episode: PouringEpisode | None = None,
    **options,
) -> EpisodeResult:
    """Run one episode with the given actions (no tddp needed); ``options`` go to
    ``PouringEpisode`` when ``episode`` is not given."""
    episode = episode or PouringEpisode(**options)
    episode.reset(seed)
    episode.grasp(h_g)
    episode.pour(pour_x, pour_z)
    return episode.result()
