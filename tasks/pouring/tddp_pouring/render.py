"""``tddp-pouring-render``: pictures of one episode.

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
    rcv_x, rcv_y = result.observations["x1"][:2]
    final = result.classes[-1]
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    for ball in range(result.positions.shape[1]):
        colour = COLOURS[int(final[ball])]
        p = result.positions[:, ball]
        top.plot(p[:, 0], p[:, 1], color=colour, lw=0.5, alpha=0.6)
        side.plot(p[:, 0], p[:, 2], color=colour, lw=0.5, alpha=0.6)
    style = dict(color="k", lw=1.5)
    _box(
        top,
        rcv_x - rcv.width / 2,
        rcv_x + rcv.width / 2,
        rcv_y - rcv.depth / 2,
        rcv_y + rcv.depth / 2,
        **style,
    )
    _box(side, rcv_x - rcv.width / 2, rcv_x + rcv.width / 2, 0, scene.WALL + rcv.height, **style)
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
    )
    for code, name in CLASS_NAMES.items():
        top.plot([], [], color=COLOURS[code], label=f"{name}: {int(np.sum(final == code))}")
    top.legend(loc="upper left", fontsize=8)
    top.set(
        title="top view (receiver at x1; source at the start)",
        xlabel="x (m)",
        ylabel="y (m)",
        aspect="equal",
    )
    side.set(title="side view", xlabel="x (m)", ylabel="z (m)", aspect="equal")
    side.set_ylim(bottom=-0.02)
    h_g, (px, pz) = result.actions["a0"][0], result.actions["a1"]
    fig.suptitle(
        f"seed {result.seed}: h_g={h_g:.2f}, pour_x={px:.2f}, pour_z={pz:.2f}; "
        f"end: {result.end_reason}; x4={np.round(result.observations['x4'], 3)}"
    )
    fig.tight_layout()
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


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tddp-pouring-render", description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("pouring-pictures"))
    parser.add_argument("--h-g", type=float, default=0.3, help="grasp height (m)")
    parser.add_argument(
        "--pour-x", type=float, default=0.55, help="pour_x, world (m); seed 0's receiver is at 0.72"
    )
    parser.add_argument("--pour-z", type=float, default=0.35, help="pour_z (m)")
    parser.add_argument("--material", default="bouncy", choices=sorted(scene.MATERIALS))
    parser.add_argument("--receiver", default="default", choices=sorted(scene.RECEIVERS))
    parser.add_argument("--every", type=int, default=4, help="render every N-th tick")
    parser.add_argument("--frames-only", action="store_true", help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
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
