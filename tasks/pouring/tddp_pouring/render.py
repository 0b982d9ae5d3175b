"""``tddp-pouring-render``: pictures of one pouring episode.

The episode is given by its seed and actions, or taken from an episode database
(``--db``: its best episode, or ``--episode N``) and re-simulated with the material and
receiver of the task that wrote the database (the bundled variant whose task hash the
database holds, or ``--task FILE``).

Always writes ``paths.png`` (`tddp_pouring.pictures.paths_figure`). Where an off-screen
GL works (``MUJOCO_GL=egl`` or ``osmesa``), also writes PNG frames from the side camera
and ``episode.gif``. When ``MUJOCO_GL`` is not set, EGL and then OSMesa are tried in a
subprocess.
"""

from __future__ import annotations

import enum
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import tddp
import typer

import tddp_pouring
from tddp_pouring import scene
from tddp_pouring.environment import PouringEnvironment
from tddp_pouring.pictures import paths_figure, plot_paths, receiver_positions, write_frames
from tddp_pouring.state_machine import PouringEpisode, simulate_pour

#: The environment options that decide what a seed and actions do.
SCENE_KEYS = ("material", "receiver", "source", "receiver_x_range", "receiver_y_range")

__all__ = ["Recorded", "app", "from_database", "main", "paths_figure", "plot_paths"]

Material = enum.Enum("Material", {name: name for name in sorted(scene.MATERIALS)}, type=str)
Receiver = enum.Enum("Receiver", {name: name for name in sorted(scene.RECEIVERS)}, type=str)


@dataclass(frozen=True)
class Recorded:
    """An episode of a database: its seed and actions, and the task's scene."""

    seed: int
    h_g: float
    pour_x: float
    pour_z: float
    which: str  # "the best episode, 12 (total reward 0.41)"
    scene: dict  # material, receiver and the receiver's start ranges; {} when not known
    task: str  # where the scene came from


def scene_of_task(task) -> dict:
    """The scene of a pouring task's environment: material, receiver, source, receiver ranges."""
    block = dict(task.spec.environment or {})
    if block.pop("plugin", None) != "pouring":
        raise tddp.TddpError(
            f"task {task.name!r} has no pouring environment; pass the task file of a "
            "pouring task (--task)"
        )
    config = PouringEnvironment.Config(**block)
    return {key: getattr(config, key) for key in SCENE_KEYS}


def _bundled_task(name: str | None, digest: str | None):
    """The bundled pouring variant with this task hash (or, without a hash, this name)."""
    from tddp_pouring.suite import pouring_suite

    for source in pouring_suite().values():
        task = tddp.load_task(source)
        if (digest is not None and task.hash == digest) or (digest is None and task.name == name):
            return task
    return None


def from_database(path: Path, episode: int | None, task_file: Path | None = None) -> Recorded:
    """Episode number ``episode`` (1-based) of ``path`` or, by default, the finished one
    with the highest total reward; with the scene of ``task_file`` or of the bundled
    variant that wrote the database."""
    if not path.exists():
        raise tddp.TddpError(f"{path}: no such database")
    with tddp.Database(path, readonly=True) as database:
        name, digest = database.created_task_name, database.created_task_hash
        rows = database.episodes("done")
        if episode is None:
            scored = [r for r in rows if r.total_reward is not None]
            if not scored:
                raise tddp.TddpError(f"{path}: no finished episode to render")
            row = max(scored, key=lambda r: r.total_reward)
            which = f"the best episode, {row.index + 1} (total reward {row.total_reward:.4g})"
        else:
            found = [r for r in rows if r.index == episode - 1]
            if not found:
                raise tddp.TddpError(
                    f"{path}: no finished episode {episode} (it holds {len(rows)} finished)"
                )
            row = found[0]
            which = f"episode {episode} (total reward {row.total_reward:.4g})"
        observed = database.observations(row.id)
    skills = sorted({"tip", "shake"} & set(observed))
    if skills:  # re-simulating would replace the episode's skill by the plain pour
        raise tddp.TddpError(
            f"{path}: episode {row.index + 1} is a skill-graph episode ({skills[0]}); "
            "rendering re-simulates the plain pour only"
        )
    try:
        h_g = float(observed["x0"].action[0])
        pour_x, pour_z = (float(v) for v in observed["x1"].action[:2])
    except (KeyError, TypeError, IndexError):
        raise tddp.TddpError(
            f"{path}: episode {row.index + 1} has no pouring actions at x0 (h_g) and x1 "
            "(pour_x, pour_z); is it a pouring database?"
        ) from None
    if task_file is not None:
        found = scene_of_task(tddp.load_task(task_file))
        source = f"task file {task_file}"
    else:
        task = _bundled_task(name, digest) if (name or digest) else None
        found = scene_of_task(task) if task is not None else {}
        source = f"the bundled task {task.name!r}" if task is not None else (
            f"unknown: the database was written by task {name!r}, not a bundled variant"
            if name else "unknown: the database names no task"
        )  # fmt: skip
    return Recorded(row.seed, h_g, pour_x, pour_z, which, found, source)


app = tddp.command_app(help="Pictures of one pouring episode.")

_EXAMPLES = """Examples:

tddp-pouring-render --seed 0 --pour-x 0.72 --out runs/frames

tddp-pouring-render --db runs/pouring-st5.sqlite --out runs/best (its best episode)

tddp-pouring-render --db runs/st5-wide.sqlite --episode 12 --task wide.yaml --out runs/ep12
"""


@app.command(epilog=_EXAMPLES)
def render(
    db: Path | None = typer.Option(
        None, "--db", help="Episode database (tddp learn's) to take the episode from."
    ),
    episode: int | None = typer.Option(
        None, "--episode", min=1, help="With --db: the episode number (1-based; default the best)."
    ),
    task: Path | None = typer.Option(
        None,
        "--task",
        help="Task file whose environment gives material and receiver (default: with --db, "
        "the bundled variant that wrote the database).",
    ),
    seed: int | None = typer.Option(
        None, "--seed", min=0, help="Episode seed: the receiver's start position (default 0)."
    ),
    h_g: float | None = typer.Option(None, "--h-g", help="Grasp height h_g, m (default 0.3)."),
    pour_x: float | None = typer.Option(
        None, "--pour-x", help="pour_x, world x in m (default 0.55; seed 0's receiver is at 0.72)."
    ),
    pour_z: float | None = typer.Option(
        None, "--pour-z", help="pour_z, world z in m (default 0.35)."
    ),
    material: Material | None = typer.Option(
        None, "--material", help="Ball material (default: the task's, else bouncy)."
    ),
    receiver: Receiver | None = typer.Option(
        None, "--receiver", help="Receiver size (default: the task's, else default)."
    ),
    out: Path = typer.Option(
        Path("pouring-pictures"), "--out", help="Folder for paths.png, frames/ and episode.gif."
    ),
    every: int = typer.Option(
        4, "--every", min=1, help="Render every N-th control tick into the frames."
    ),
    frames_only: bool = typer.Option(False, "--frames-only", hidden=True),
):
    """Re-simulate one pouring episode and draw its sphere paths (and frames, with GL).

    The episode is --seed with --h-g, --pour-x and --pour-z, or one of an episode
    database (--db); its scene (material, receiver and the receiver's start ranges) is
    the task's (--task, or the bundled variant that wrote the database); --material
    and --receiver override it.
    """
    scene_from = "the defaults"
    found: dict = {}
    if db is not None:
        given = [f for f, v in (("--seed", seed), ("--h-g", h_g), ("--pour-x", pour_x),
                                ("--pour-z", pour_z)) if v is not None]  # fmt: skip
        if given:
            _fail(f"{', '.join(given)}: the episode comes from --db; give one or the other")
        try:
            recorded = from_database(db, episode, task)
        except tddp.TddpError as error:
            _fail(str(error))
        seed, h_g, pour_x, pour_z = recorded.seed, recorded.h_g, recorded.pour_x, recorded.pour_z
        found, scene_from = recorded.scene, recorded.task
        if not frames_only:
            print(f"{db}: {recorded.which}; re-simulated with seed {seed}")
    else:
        if episode is not None:
            _fail("--episode needs --db")
        if task is not None:
            try:
                found = scene_of_task(tddp.load_task(task))
            except tddp.TddpError as error:
                _fail(str(error))
            scene_from = f"task file {task}"
        seed = 0 if seed is None else seed
        h_g, pour_x, pour_z = (0.3 if h_g is None else h_g, 0.55 if pour_x is None else pour_x,
                               0.35 if pour_z is None else pour_z)  # fmt: skip
    options = {key: getattr(PouringEnvironment.Config(), key) for key in SCENE_KEYS}
    options.update(found)
    chosen = {"material": material, "receiver": receiver}
    options.update({key: value.value for key, value in chosen.items() if value is not None})
    if not frames_only:
        note = ", ".join(
            f"{key} {options[key]} ({'--' + key if chosen[key] else scene_from})" for key in chosen
        )
        print(f"scene: {note}")
    out.mkdir(parents=True, exist_ok=True)
    result = simulate_pour(seed, h_g, pour_x, pour_z, episode=PouringEpisode(**options))
    kind = {"receiver": options["receiver"], "material": options["material"]}
    if frames_only:
        n = write_frames(result, out, every, **kind)
        gl = os.environ.get("MUJOCO_GL", "disable")
        print(f"{n} frames ({gl}) in {out / 'frames'}, {out / 'episode.gif'}")
        return
    plot_paths(result, out / "paths.png", **kind)
    end = receiver_positions(result)["end"]
    print(
        f"sphere paths: {out / 'paths.png'} (end: {result.end_reason}, counts {result.counts}, "
        f"receiver ended at ({end[0]:.3f}, {end[1]:.3f}) m)"
    )
    _frames()


def _frames() -> None:
    """Frames and a GIF: the same command in a subprocess per GL backend, the first that works."""
    backends = (
        [os.environ.get("MUJOCO_GL", "disable")] if tddp_pouring.USER_GL else ["egl", "osmesa"]
    )
    for backend in backends:
        if backend == "disable":
            break
        command = [sys.executable, "-m", "tddp_pouring.render", "--frames-only", *_ARGS]
        run = subprocess.run(
            command, env={**os.environ, "MUJOCO_GL": backend}, capture_output=True, text=True
        )
        if run.returncode == 0:
            print(run.stdout.strip())
            return
        last = (run.stderr.strip().splitlines() or ["?"])[-1]
        print(f"no frames with MUJOCO_GL={backend}: {last}", file=sys.stderr)
    print(
        "frames skipped: no off-screen GL (see the README for EGL/OSMesa packages)", file=sys.stderr
    )


_ARGS: list[str] = []  # the command's arguments, for the frames' subprocess


def _fail(message: str):
    print(f"error: {message}", file=sys.stderr)
    raise typer.Exit(1)


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    _ARGS[:] = list(argv if argv is not None else sys.argv[1:])
    try:
        app(args=_ARGS, prog_name="tddp-pouring-render")
    except SystemExit as done:  # typer ends every run so, usage errors with status 2
        return done.code if isinstance(done.code, int) else int(done.code is not None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
