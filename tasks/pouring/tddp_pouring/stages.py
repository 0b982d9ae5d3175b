"""Stage names, dimension names and action bounds of the pouring task (Sec. IV, Fig. 6).

Task files are written against these constants. Units: metres, seconds, radians; amounts
in the ODE simulator's unit (0.0055 per ball, so 100 balls are 0.55).

* ``a0 = (h_g,)``: grasp height of the gripper blocks' centre above the source's inner floor.
* ``a1 = (pour_x, pour_z)``: the pouring point (the hinge at the mouth edge) during flow
  control, in world coordinates as the paper's (p_pourx, p_pourz): the best ``pour_x``
  depends on the receiver's position (Fig. 10). The receiver's base is on the floor, so
  ``pour_z`` is also the height above it.
* ``<...>`` terms of the paper are passed through ``arctan``.
"""

from __future__ import annotations

import numpy as np

AMOUNT_PER_BALL = 0.0055

STAGE_DIMS: dict[str, dict[str, tuple[str, ...]]] = {
    "st5": {
        "x0": ("rcv_x", "rcv_y"),
        "x1": ("rcv_x", "rcv_y", "h_g"),
        "x2": ("d_rcv_x", "d_rcv_y", "v_rcv", "pour_x_rel", "pour_z_rel"),
        "x3": ("flow_x_rel", "flow_y_rel", "flow_var", "pour_z_rel"),
        "x4": ("a_rcv", "neg_a_spill"),
    },
    "st4": {
        "x0": ("rcv_x", "rcv_y"),
        "x1": ("rcv_x", "rcv_y", "h_g"),
        "x2": ("d_rcv_x", "d_rcv_y", "v_rcv", "pour_x_rel", "pour_z_rel"),
        "x3": ("amount",),  # a_rcv4 - a_spill4
    },
    "st3": {
        "x0": ("rcv_x", "rcv_y"),
        "x1": ("rcv_x", "rcv_y", "h_g"),
        "x2": ("total",),  # a_rcv - a_spill - receiver-movement penalty
    },
    # the skill graph: after the move to the receiver (x2), tip or shake, each with its
    # own parameters and its own x3 and x4; a skill's first stage repeats x2
    "skills": {
        "x0": ("rcv_x", "rcv_y"),
        "x1": ("rcv_x", "rcv_y", "h_g"),
        "x2": ("d_rcv_x", "d_rcv_y", "v_rcv", "pour_x_rel", "pour_z_rel"),
        "tip": ("d_rcv_x", "d_rcv_y", "v_rcv", "pour_x_rel", "pour_z_rel"),
        "tip_x3": ("flow_x_rel", "flow_y_rel", "flow_var", "pour_z_rel"),
        "tip_x4": ("a_rcv", "neg_a_spill"),
        "shake": ("d_rcv_x", "d_rcv_y", "v_rcv", "pour_x_rel", "pour_z_rel"),
        "shake_x3": ("flow_x_rel", "flow_y_rel", "flow_var", "pour_z_rel"),
        "shake_x4": ("a_rcv", "neg_a_spill"),
    },
}
STAGES = STAGE_DIMS["st5"]
ACTION_NAMES = {"x0": ("h_g",), "x1": ("pour_x", "pour_z")}
# The action bounds are the task's: each task file declares them, and the environment
# checks every action with tddp's one check (`tddp.Task.check_action`). The bundled files'
# pour_x covers the receiver's whole range and both sides of it (the authors' later script
# used [0.2, 1.2]); below pour_z 0.25 the tipped source meets the receiver's rim.


def within_bounds(value: float, low: float, high: float) -> float | None:
    """``value`` clipped to [``low``, ``high``] when it lies inside or within
    ``tddp.ACTION_TOLERANCE`` of the range past a bound; None when it is further out or NaN.

    The state machine's check of a skill's parameters against `SKILL_ACTION_BOUNDS`,
    with the tolerance of tddp's action check.
    """
    from tddp import ACTION_TOLERANCE  # tddp's one tolerance (imported when first needed)

    slack = ACTION_TOLERANCE * (high - low)
    value = float(value)
    if not (low - slack <= value <= high + slack):  # also rejects NaN
        return None
    return min(max(value, low), high)


# The skills' parameters, ranges of the authors' later script: tipping steps per tick
# (rad; sm1's 0.7 and 0.2 dtheta_max are 0.014 and 0.004) and shake_A's speed (m/s) and
# axis (amplitude m, direction rad from vertical: offset (A sin phi, A cos phi) in x, z).
# These are the skills' own domains, which `PouringEpisode.tip` and `shake` clip to when
# called without a task (plain Python): shake_angle's is exactly ±pi/2, which the task
# files round to ±1.5708, so a plan at a task's bound runs the skill at pi/2. Through tddp,
# the environment first checks every action against the task's own bounds.
SKILL_ACTION_NAMES = {
    "tip": ("dtheta1", "dtheta2"),
    "shake": ("shake_speed", "shake_amp", "shake_angle"),
}
SKILL_ACTION_BOUNDS = {
    "tip": np.array([[0.01, 0.02], [0.002, 0.005]]),
    "shake": np.array([[0.7, 0.9], [0.05, 0.1], [-np.pi / 2, np.pi / 2]]),
}
# Default receiver randomisation: base centre uniform in these ranges (m). 0.4 m in x is
# several widths of the band of pour_x that fills the receiver.
RECEIVER_X_RANGE = (0.5, 0.9)
RECEIVER_Y_RANGE = (-0.1, 0.1)


def receiver_penalty(x2: np.ndarray) -> np.ndarray:
    """Receiver-movement penalty of Sec. IV on x2 (..., 5): -(<dx>^2 + <dy>^2 + <v>^2)."""
    x2 = np.asarray(x2, float)
    return -(x2[..., 0] ** 2 + x2[..., 1] ** 2 + x2[..., 2] ** 2)


def amount_reward(x4: np.ndarray) -> np.ndarray:
    """Reward at x4 (..., 2): a_rcv - a_spill."""
    x4 = np.asarray(x4, float)
    return x4[..., 0] + x4[..., 1]


def decompose(observed: dict[str, np.ndarray], decomposition: str) -> dict[str, np.ndarray]:
    """The St5 stage states mapped to St4 or St3 (Sec. IV-C); the skill graph's stages
    are observed under their own names."""
    if decomposition in ("st5", "skills"):
        return dict(observed)
    out = {k: observed[k] for k in ("x0", "x1") if k in observed}
    if "x2" not in observed:
        return out
    if decomposition == "st4":
        out["x2"] = observed["x2"]
        out["x3"] = np.array([amount_reward(observed["x4"])])
    elif decomposition == "st3":
        total = amount_reward(observed["x4"]) + receiver_penalty(observed["x2"])
        out["x2"] = np.array([total])
    else:
        raise ValueError(
            f"unknown decomposition {decomposition!r}; expected st5, st4, st3 or skills"
        )
    return out
