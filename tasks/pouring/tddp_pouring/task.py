"""``PouringTask``: the dm_control task; it randomises the receiver and senses every tick.

Per tick (``after_step``) it classifies every ball (src / rcv / flow / spill / bounce, as
the ODE simulator did, but rcv by position only, because MuJoCo's restitution has no
velocity threshold and resting balls chatter), low-passes the flow position and
variance, and counts balls that leave or enter a container other than through its mouth.
"""

from __future__ import annotations

import numpy as np
from dm_control.suite import base

from tddp_pouring import scene
from tddp_pouring.physics import BOUNCE, FLOW, RCV, SPILL, SRC

FLOW_SAMPLES = 50  # sm1: the flow filter keeps at most this many low flow-ball positions
MOUTH_TOLERANCE = 3 * scene.BALL_RADIUS  # a crossing this close to the rim is through the mouth


class PouringTask(base.Task):
    """Receiver pose from the episode seed; the source's servo targets are the action."""

    def __init__(self, receiver_x_range, receiver_y_range, seed: int = 0, record: bool = True):
        super().__init__(random=seed)
        self.receiver_x_range = receiver_x_range
        self.receiver_y_range = receiver_y_range
        self.record = record

    def seed(self, seed: int) -> None:
        """Re-seed: all randomness of an episode comes from this seed."""
        self._random = np.random.RandomState(seed)

    def initialize_episode(self, physics) -> None:
        x = self.random.uniform(*self.receiver_x_range)
        y = self.random.uniform(*self.receiver_y_range)
        physics.set_receiver(x, y)
        physics.set_targets(scene.PIVOT_START[0], scene.PIVOT_START[1], 0.0)
        physics.step_seconds = 0.0
        n = scene.N_BALLS
        self.classes = np.full(n, SRC, dtype=np.int8)
        self.start_flow_filter()
        self.tunnelled = 0
        self.receiver_peak_speed = 0.0
        self._in_source = np.ones(n, bool)
        self._in_receiver = np.zeros(n, bool)
        self.history_classes: list[np.ndarray] = []
        self.history_positions: list[np.ndarray] = []
        self.history_time: list[float] = []
        self.history_qpos: list[np.ndarray] = []

    def before_step(self, action, physics) -> None:
        physics.set_targets(*action)

    def start_flow_filter(self) -> None:
        """Empty the flow filter (sm1's ``term_flow_*``); flow control starts it."""
        self.flow_position: np.ndarray | None = None  # (2,) world x, y once flow is seen
        self.flow_variance = 0.0
        self._flow_samples = np.zeros((0, 2))
        self._flow_observations = 0

    def _filter_flow(self, xy: np.ndarray) -> None:
        """sm1's flow filter over the (K, 2) low flow-ball positions of one tick: a shuffled
        pool of at most 50 positions; its centre starts at the first pool's centre and is
        low-passed with gain 0.5 / (0.1 k + 1) at the k-th observation; the variance is
        the running maximum of the pool's mean squared distance, capped at 1 m^2."""
        pool = np.concatenate([self._flow_samples, xy])
        pool = pool[self.random.permutation(len(pool))[:FLOW_SAMPLES]]
        self._flow_samples = pool
        if not len(pool):
            return
        centre = pool.mean(axis=0)
        variance = float(np.mean(np.sum((pool - centre) ** 2, axis=1)))
        self._flow_observations += 1
        if self.flow_position is None:
            self.flow_position = centre
        else:
            gain = 0.5 / (0.1 * self._flow_observations + 1.0)
            self.flow_position = self.flow_position + gain * (centre - self.flow_position)
        self.flow_variance = min(max(self.flow_variance, variance), 1.0)

    def after_step(self, physics) -> None:
        positions = physics.ball_positions()
        src_local = physics.in_source_frame(positions)
        rcv_local = physics.in_receiver_frame(positions)
        in_src = physics.inside_source(src_local)
        in_rcv = physics.inside_receiver(rcv_local)
        # Walls: a ball may leave or enter a container only near its rim.
        rim = physics.receiver_rim_height()
        near_src_mouth = src_local[:, 2] > -MOUTH_TOLERANCE
        near_rcv_mouth = rcv_local[:, 2] > rim - MOUTH_TOLERANCE
        crossed_src = (self._in_source != in_src) & ~near_src_mouth
        crossed_rcv = (self._in_receiver != in_rcv) & ~near_rcv_mouth
        self.tunnelled += int(np.count_nonzero(crossed_src | crossed_rcv))
        self._in_source, self._in_receiver = in_src, in_rcv

        previous = self.classes
        outside = ~in_src & ~in_rcv
        spill = outside & ((positions[:, 2] < 2 * scene.BALL_RADIUS) | (previous == SPILL))
        flow = outside & ~spill & ((previous == SRC) | (previous == FLOW))
        classes = np.full_like(previous, BOUNCE)
        classes[in_src] = SRC
        classes[in_rcv & ~in_src] = RCV
        classes[flow] = FLOW
        classes[spill] = SPILL
        self.classes = classes

        # Flow centre and variance (sm1's filter): flow balls below the receiver's rim
        # + 0.1 m, where sm1 used z < 0.1 m in world: balls are classed rcv as soon as they
        # are inside the receiver here, so the filter looks at them just before they enter.
        low = flow & (positions[:, 2] < physics.receiver_position()[2] + rim + 0.1)
        if low.any() or len(self._flow_samples):
            self._filter_flow(positions[low, :2])
        self.receiver_peak_speed = max(self.receiver_peak_speed, physics.receiver_speed())
        if self.record:
            self.history_classes.append(classes)
            self.history_positions.append(positions.astype(np.float32))
            self.history_time.append(float(physics.data.time))
            self.history_qpos.append(physics.data.qpos.copy())

    def counts(self) -> dict[str, int]:
        c = self.classes
        return {
            "src": int(np.count_nonzero(c == SRC)),
            "rcv": int(np.count_nonzero(c == RCV)),
            "flow": int(np.count_nonzero(c == FLOW)),
            "spill": int(np.count_nonzero(c == SPILL)),
            "bounce": int(np.count_nonzero(c == BOUNCE)),
        }

    def get_observation(self, physics):
        return {
            "pour_point": physics.pour_point(),
            "tip_angle": np.array([physics.tip_angle()]),
            "receiver_position": physics.receiver_position(),
        }

    def get_reward(self, physics) -> float:
        return 0.0
