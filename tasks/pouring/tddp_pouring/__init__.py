"""tddp-pouring: the MuJoCo pouring environment of Sec. IV as a tddp plugin.

Importing the package registers the ``pouring`` environment and, where Gymnasium is
installed, the Gymnasium ids ``tddp_pouring/St5-v0`` etc. (``tddp_pouring.gymnasium_envs``).
Without tddp installed, ``simulate_pour`` (plain Python) still works.
"""

import os

# Headless unless the user picked a GL backend (the pictures command probes EGL/OSMesa in
# a subprocess when none was picked).
USER_GL = os.environ.get("MUJOCO_GL")
os.environ.setdefault("MUJOCO_GL", "disable")

from tddp_pouring.stages import (  # noqa: E402
    ACTION_NAMES,
    AMOUNT_PER_BALL,
    STAGE_DIMS,
    STAGES,
)
from tddp_pouring.state_machine import (  # noqa: E402
    PouringEpisode,
    PouringFailure,
    PourResult,
    Skill,
    simulate_pour,
)

try:
    import tddp as _tddp  # noqa: F401
except ImportError:  # plain-Python use
    pass
else:
    import importlib.util as _util

    from tddp_pouring import (
        environment,  # noqa: E402, F401  (registers "pouring")
        suite,  # noqa: E402, F401  (registers the "pouring" suite)
    )

    if _util.find_spec("gymnasium") is not None:  # extra tddp-pouring[gymnasium]
        from tddp_pouring import gymnasium_envs as _gymnasium_envs

        _gymnasium_envs.register()

__all__ = [
    "ACTION_NAMES",
    "AMOUNT_PER_BALL",
    "STAGE_DIMS",
    "STAGES",
    "PourResult",
    "PouringEpisode",
    "PouringFailure",
    "Skill",
    "simulate_pour",
]
