"""The bundled pouring suite: the paper's decompositions and material/receiver variants.

``tddp suite list`` shows it; ``tddp suite run pouring [VARIANT]`` runs a short learning
run of each variant and prints a summary table.
"""

from __future__ import annotations

import copy
from pathlib import Path

import tddp
import yaml

TASKS = Path(__file__).parent / "tasks"


def task_file(name: str) -> Path:
    """Path of a bundled task file: ``st5``, ``st4``, ``st3``, ``st5-skills``,
    ``st5-skills-rough``."""
    return TASKS / f"{name}.yaml"


def _variant(base: str, name: str, what: str, **environment) -> dict:
    spec = yaml.safe_load(task_file(base).read_text())
    spec = copy.deepcopy(spec)
    spec["name"] = f"pouring-{name}"
    spec["description"] = f"{spec['description']} {what}"
    spec["environment"].update(environment)
    return spec


@tddp.suite("pouring")
def pouring_suite() -> dict[str, object]:
    """St5/St4/St3 (Sec. IV-C) with the paper's bouncy material, plus St5 with a less bouncy
    material and with a wider and a narrower receiver, and the skill graph (tip or shake),
    also on rough balls in a narrow-mouthed source, where the choice of skill matters."""
    return {
        "st5": task_file("st5"),
        "st4": task_file("st4"),
        "st3": task_file("st3"),
        "st5-less-bouncy": _variant(
            "st5", "st5-less-bouncy", "A less bouncy material.", material="less_bouncy"
        ),
        "st5-wide": _variant("st5", "st5-wide", "A wider receiver.", receiver="wide"),
        "st5-narrow": _variant("st5", "st5-narrow", "A narrower receiver.", receiver="narrow"),
        "st5-skills": task_file("st5-skills"),
        "st5-skills-rough": task_file("st5-skills-rough"),
    }
