"""The pouring suite as Gymnasium environments (extra ``tddp-pouring[gymnasium]``).

Importing ``tddp_pouring`` registers the ids below when Gymnasium is installed, so
``gymnasium.make("tddp_pouring/St5-v0")`` works after ``import tddp_pouring`` (Gymnasium
1.x loads no plugins by itself; ``gymnasium.make("tddp_pouring:tddp_pouring/St5-v0")``
imports the package for you). Each environment is ``tddp.gymnasium_env.TaskEnv`` on a
task of the bundled suite: one step per action stage (St5: ``x0`` grasp height, then
``x1`` pouring position), Dict observations of the stage states, the paper's rewards.
St5Skills adds the skill selection at ``x2`` (a ``Discrete(2)`` step: 0 tip, 1 shake),
then the chosen skill's parameters. ``env.metadata["observation_dimensions"]`` names each
Box entry with the unit the task files declare (x1: ``rcv_x``, ``rcv_y``, ``h_g`` in m).
"""

from __future__ import annotations

#: Gymnasium name -> the bundled suite's variant (``tddp suite list``).
VARIANTS = {
    "St5": "st5",
    "St4": "st4",
    "St3": "st3",
    "St5LessBouncy": "st5-less-bouncy",
    "St5Wide": "st5-wide",
    "St5Narrow": "st5-narrow",
    "St5Skills": "st5-skills",
}
NAMESPACE = "tddp_pouring"


def make(variant: str = "st5", failure_reward: float = 0.0, **environment):
    """A ``tddp.gymnasium_env.TaskEnv`` on the suite's ``variant``.

    ``environment`` overrides options of the task's ``pouring`` environment block (e.g.
    ``receiver_x_range=(0.6, 0.7)``).
    """
    import tddp
    from tddp.gymnasium_env import TaskEnv

    from tddp_pouring.suite import pouring_suite

    variants = pouring_suite()
    if variant not in variants:
        raise tddp.TddpError(
            f"pouring: no suite variant {variant!r}; the variants are {', '.join(variants)}"
        )
    task = tddp.load_task(variants[variant])
    block = {**task.spec.environment, **environment} if environment else None
    return TaskEnv(task, failure_reward=failure_reward, environment=block)


def register() -> list[str]:
    """Register every variant with Gymnasium (idempotent); returns the ids."""
    import gymnasium

    ids = []
    for name, variant in VARIANTS.items():
        env_id = f"{NAMESPACE}/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="tddp_pouring.gymnasium_envs:make",
                kwargs={"variant": variant},
                disable_env_checker=False,
            )
        ids.append(env_id)
    return ids
