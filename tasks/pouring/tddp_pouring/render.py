"""``tddp-pouring-render``: pictures of one pouring episode.

The episode is given by its seed and actions, or taken from an episode database
(``--db``: its best episode, or ``--episode N``) and re-simulated.

Always writes ``paths.png``, a matplotlib top and side view of every sphere's path
(coloured by its final class). Where an off-screen GL works (``MUJOCO_GL=egl`` or
``osmesa``), also writes PNG frames from the side camera and ``episode.gif``. When
``MUJOCO_GL`` is not set, EGL and then OSMesa are tried in a subprocess.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import tddp

import tddp_pouring
from tddp_pouring import scene
from tddp_pouring.physics import CLASS_NAMES
from tddp_pouring.state_machine import EpisodeResult, PouringEpisode, run_episode

COLOURS = {1: "tab:blue", 2: "tab:green", 3: "tab:orange", 4: "tab:red", 5: "tab:purple"}


def _box(ax, x0, x1, y0, y1, **style):
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], **style)


def plot_paths(result: EpisodeResult, path: Path, receiver: str = "default") -> None:
    """Top (x-y) and side (x-z) views of the sphere paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rcv = scene.RECEIVERS[receiver]
    start_x, start_y = result.observations["x1"][:2]
    # Where the receiver was once the pour began (x2's displacement), which is where the
    # balls landed; its start is drawn dashed.
    rcv_x = start_x + result.raw.get("d_rcv_x", 0.0)
    rcv_y = start_y + result.raw.get("d_rcv_y", 0.0)
    final = result.classes[-1]
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.6), layout="constrained")
    for ball in range(result.positions.shape[1]):
        colour = COLOURS[int(final[ball])]
        p = result.positions[:, ball]
        top.plot(p[:, 0], p[:, 1], color=colour, lw=0.5, alpha=0.6)
        side.plot(p[:, 0], p[:, 2], color=colour, lw=0.5, alpha=0.6)
    moved = abs(rcv_x - start_x) + abs(rcv_y - start_y) > 1e-3
    if moved:
        _box(
            top,
            start_x - rcv.width / 2,
            start_x + rcv.width / 2,
            start_y - rcv.depth / 2,
            start_y + rcv.depth / 2,
            color="k", lw=0.8, ls=":", label="receiver at the start",
        )  # fmt: skip
    style = dict(color="k", lw=1.5, label="receiver during the pour")
    _box(
        top,
        rcv_x - rcv.width / 2,
        rcv_x + rcv.width / 2,
        rcv_y - rcv.depth / 2,
        rcv_y + rcv.depth / 2,
        **style,
    )
    _box(side, rcv_x - rcv.width / 2, rcv_x + rcv.width / 2, 0, scene.WALL + rcv.height, **style)
    # Axes from the bulk of the paths, not stretched by one sphere flying off.
    every = result.positions.reshape(-1, 3)
    every = every[np.all(np.isfinite(every), axis=1)]
    if len(every):
        low, high = np.percentile(every, [1, 99], axis=0)
        pad = 0.1
        top.set_xlim(min(low[0], rcv_x - rcv.width) - pad, max(high[0], rcv_x + rcv.width) + pad)
        top.set_ylim(min(low[1], rcv_y - rcv.depth) - pad, max(high[1], rcv_y + rcv.depth) + pad)
        side.set_xlim(*top.get_xlim())
        side.set_ylim(-0.02, high[2] + pad)
    x0 = scene.PIVOT_START[0] - scene.WALL - scene.SOURCE_WIDTH
    _box(
        top,
        x0,
        scene.PIVOT_START[0] - scene.WALL,
        -scene.SOURCE_DEPTH / 2,
        scene.SOURCE_DEPTH / 2,
        color="gray",
        lw=1,
        ls="--",
        label="source at the start",
    )
    for code, name in CLASS_NAMES.items():
        top.plot([], [], color=COLOURS[code], label=f"{name}: {int(np.sum(final == code))}")
    # Below the views, clear of the source and the receiver.
    fig.legend(*top.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    top.set(
        title="top view",
        xlabel="x (m)",
        ylabel="y (m)",
        aspect="equal",
    )
    side.set(title="side view", xlabel="x (m)", ylabel="z (m)", aspect="equal")
    h_g, (px, pz) = result.actions["a0"][0], result.actions["a1"]
    a_rcv, neg_spill = result.observations["x4"][:2]
    fig.suptitle(
        f"seed {result.seed}: h_g={h_g:.2f} m, pour_x={px:.2f} m, pour_z={pz:.2f} m; "
        f"end: {result.end_reason}\n"
        f"x4: a_rcv={a_rcv:.4f}, -a_spill={neg_spill:.4f} (0.0055 per ball; "
        f"reward {a_rcv + neg_spill:.4f} of at best 0.55)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_frames(
    result: EpisodeResult,
    out: Path,
    every: int,
    size=(480, 640),
    receiver: str = "default",
    material: str = "bouncy",
) -> int:
    """Replay the episode's qpos and render the side camera; PNG frames plus a GIF."""
    from PIL import Image

    episode = PouringEpisode(material=material, receiver=receiver, record=False)
    physics = episode.physics
    physics.set_grasp_height(float(result.actions["a0"][0]))
    frames = []
    for qpos in result.qpos[::every]:
        physics.data.qpos[:] = qpos
        physics.forward()
        frames.append(Image.fromarray(physics.render(*size, camera_id="side")))
    folder = out / "frames"
    folder.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(frames):
        frame.save(folder / f"frame_{i:04d}.png")
    duration = int(1000 * scene.CONTROL_TIMESTEP * every)
    frames[0].save(
        out / "episode.gif", save_all=True, append_images=frames[1:], duration=duration, loop=0
    )
    return len(frames)


EXAMPLES = """\
examples:
  tddp-pouring-render --seed 0 --pour-x 0.72 --out runs/frames
  tddp-pouring-render --db runs/pouring-st5.sqlite --out runs/best      # its best episode
  tddp-pouring-render --db runs/pouring-st5.sqlite --episode 12 --out runs/ep12
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tddp-pouring-render",
        description=__doc__.split("\n\n")[0].replace("``", ""),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="INTEGER",
        help="episode seed: the receiver's start position (default 0)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("pouring-pictures"),
        metavar="PATH",
        help="folder for paths.png, frames/ and episode.gif",
    )
    parser.add_argument(
        "--h-g", type=float, default=0.3, metavar="FLOAT", help="grasp height h_g (m, default 0.3)"
    )
    parser.add_argument(
        "--pour-x",
        type=float,
        default=0.55,
        metavar="FLOAT",
        help="pour_x, world x (m, default 0.55); seed 0's receiver is at 0.72",
    )
    parser.add_argument(
        "--pour-z",
        type=float,
        default=0.35,
        metavar="FLOAT",
        help="pour_z, world z (m, default 0.35)",
    )
    parser.add_argument(
        "--db",
        type=Path,
        default=None,
        metavar="PATH",
        help="take seed and actions from an episode database (tddp learn's)",
    )
    parser.add_argument(
        "--episode",
        type=int,
        default=None,
        metavar="INTEGER",
        help="with --db: the episode number (1-based; default the best one)",
    )
    parser.add_argument(
        "--material",
        default="bouncy",
        choices=sorted(scene.MATERIALS),
        help="sphere material (default bouncy)",
    )
    parser.add_argument(
        "--receiver",
        default="default",
        choices=sorted(scene.RECEIVERS),
        help="receiver size (default default)",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=4,
        metavar="INTEGER",
        help="render every N-th control tick into the frames (default 4)",
    )
    parser.add_argument("--frames-only", action="store_true", help=argparse.SUPPRESS)
    return parser  # fmt: skip


def from_database(path: Path, episode: int | None) -> tuple[int, float, float, float, str]:
    """(seed, h_g, pour_x, pour_z, which) of an episode of ``path``: number ``episode``
    (1-based) or, by default, the finished one with the highest total reward."""
    if not path.exists():
        raise tddp.TddpError(f"{path}: no such database")
    with tddp.Database(path, readonly=True) as database:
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
    return row.seed, h_g, pour_x, pour_z, which


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.db is not None:
        try:
            args.seed, args.h_g, args.pour_x, args.pour_z, which = from_database(
                args.db, args.episode
            )
        except tddp.TddpError as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        if not args.frames_only:
            print(f"{args.db}: {which}; re-simulated with seed {args.seed}")
        # The frame subprocess re-reads the same episode from the database.
    args.out.mkdir(parents=True, exist_ok=True)
    result = run_episode(
        args.seed,
        args.h_g,
        args.pour_x,
        args.pour_z,
        material=args.material,
        receiver=args.receiver,
    )
    gl = os.environ.get("MUJOCO_GL", "disable")
    if args.frames_only:
        n = write_frames(
            result, args.out, args.every, receiver=args.receiver, material=args.material
        )
        print(f"{n} frames ({gl}) in {args.out / 'frames'}, {args.out / 'episode.gif'}")
        return 0
    plot_paths(result, args.out / "paths.png", receiver=args.receiver)
    print(
        f"sphere paths: {args.out / 'paths.png'} (end: {result.end_reason}, counts {result.counts})"
    )
    backends = [gl] if tddp_pouring.USER_GL else ["egl", "osmesa"]
    for backend in backends:
        if backend == "disable":
            break
        command = [
            sys.executable,
            "-m",
            "tddp_pouring.render",
            "--frames-only",
            *(argv if argv is not None else sys.argv[1:]),
        ]
        run = subprocess.run(
            command, env={**os.environ, "MUJOCO_GL": backend}, capture_output=True, text=True
        )
        if run.returncode == 0:
            print(run.stdout.strip())
            return 0
        last = (run.stderr.strip().splitlines() or ["?"])[-1]
        print(f"no frames with MUJOCO_GL={backend}: {last}", file=sys.stderr)
    print(
        "frames skipped: no off-screen GL (see the README for EGL/OSMesa packages)", file=sys.stderr
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
