"""Phases 4 and 5 of the pouring state machine: flow control by a skill, then return.

The skills are ``tip`` (sm1's flow control) and ``shake`` (after the authors' shake_A);
both end as sm1 does (`FlowControl._stop`, or an empty source at the maximum angle), and
``_finish`` observes x3, tips back while lifting, and observes x4. `FlowControl` is a
base of `tddp_pouring.state_machine.PouringEpisode`, whose world, targets and phases it
drives.
"""

from __future__ import annotations

import math
import time

import numpy as np

from tddp_pouring import scene, stages
from tddp_pouring.physics import RCV, SPILL, SRC

# The early end of the final settling (scene v2, `FlowControl.at_rest`).
REST_SPEED = 0.01  # m/s
REST_TICKS = 3  # consecutive ticks; 0.075 s
SOURCE_REACH = 0.6  # m, farther than any point of the source from its hinge


def _bounded(name: str, value: float) -> float:
    """``value`` of the skill parameter ``name`` inside its bounds (a value past one by
    no more than rounding taken as the bound, `stages.within_bounds`), or a clear
    ValueError."""
    for skill, names in stages.SKILL_ACTION_NAMES.items():
        if name in names:
            low, high = stages.SKILL_ACTION_BOUNDS[skill][names.index(name)]
    bounded = stages.within_bounds(value, low, high)
    if bounded is None:
        raise ValueError(
            f"skill parameter {name} = {float(value):g} is outside its bounds [{low:g}, {high:g}]"
        )
    return bounded


class FlowControl:
    """The flow-control skills and the return phase of a `PouringEpisode`."""

    def _stop(self, counts: dict[str, int]) -> str | None:
        """sm1's stop rules: ``"poured"`` at the target amount, ``"spilled"`` at the limit."""
        if counts["rcv"] * stages.AMOUNT_PER_BALL >= self.skill.target_amount:
            return "poured"
        if counts["spill"] >= self.skill.spill_limit:
            return "spilled"
        return None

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

    def at_rest(self) -> bool:
        """Whether nothing can change the outcome any more: the rule that ends the final
        settling early (scene v2) once it holds for ``REST_TICKS`` ticks in a row.

        The outcome x4 counts the balls in the receiver and the spilled ones; a spilled
        ball stays spilled. The rule holds when every ball is spilled, or lies in the
        receiver or the upright source with a speed of at most ``REST_SPEED`` (none in
        flight or on a rim), the receiver and every point of the source move no faster
        than that, and the source does not touch the receiver. Held over three ticks
        (0.075 s), it excludes a ball at the top of a bounce, whose vertical speed changes
        by g x 0.025 s = 0.025 m/s per tick, and a servo still moving (it would accelerate
        from rest). Nothing then moves: no ball can reach a rim, so no class, and so no
        count, can change in the remaining settling time, which is skipped."""
        physics, classes = self.physics, self.task.classes
        kept = classes != SPILL
        if not np.all((classes[kept] == RCV) | (classes[kept] == SRC)):
            return False
        if np.any(physics.ball_speeds()[kept] > REST_SPEED):
            return False
        if physics.receiver_speed() > REST_SPEED or physics.pour_point_speed() > REST_SPEED:
            return False
        if physics.tip_speed() * SOURCE_REACH > REST_SPEED:
            return False
        return not physics.holder_touches_receiver()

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
        rest = 0
        for _ in range(self._ticks(sk.settle_end)):
            self._tick()
            if physics.version.early_end:
                rest = rest + 1 if self.at_rest() else 0
                if rest >= REST_TICKS:
                    break
        self._settled_early = rest >= REST_TICKS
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
