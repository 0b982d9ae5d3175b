"""Pictures of one pouring episode: the sphere paths (matplotlib) and rendered frames.

``paths_figure`` draws a top (x-y) and a side (x-z) view of every sphere's path,
coloured by the sphere's final class, with the source at the start and the receiver at
the start, when the pour began (x2) and where it ended. The views cover the bulk of the
paths (the extents of 90 % of the spheres, per coordinate) and the receiver, so that a
few spheres flying off do not shrink the picture; a receiver pushed out of that view is
marked by an arrow at the edge, with its position.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tddp_pouring import scene, stages
from tddp_pouring.physics import CLASS_NAMES
from tddp_pouring.state_machine import PouringEpisode, PourResult

COLOURS = {1: "tab:blue", 2: "tab:green", 3: "tab:orange", 4: "tab:red", 5: "tab:purple"}
#: What each class means, for the legend.
CLASS_MEANINGS = {
    "src": "still in the source",
    "rcv": "in the receiver",
    "flow": "in flight",
    "spill": "spilled",
    "bounce": "bounced off the receiver",
}
_PAD = 0.1  # m around the bulk of the paths


def _box(ax, x, y, width, depth, **style):
    x0, x1, y0, y1 = x - width / 2, x + width / 2, y - depth / 2, y + depth / 2
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], **style)


def receiver_positions(result: PourResult) -> dict[str, tuple[float, float]]:
    """The receiver base's (x, y) at the start, when the pour began (x2) and at the end.

    The end is read from the episode's last recorded ``qpos`` when it has one (the
    receiver's free joint follows the sliders and the tip hinge), else it is x2's.
    """
    start = tuple(float(v) for v in result.observations["x1"][:2])
    pour = (start[0] + result.raw.get("d_rcv_x", 0.0), start[1] + result.raw.get("d_rcv_y", 0.0))
    end = pour
    if len(result.qpos):
        end = tuple(float(v) for v in result.qpos[-1][_receiver_qpos() : _receiver_qpos() + 2])
    return {"start": start, "pour": pour, "end": end}


def _receiver_qpos() -> int:
    # The scene's joint order does not depend on material or receiver size.
    global _RECEIVER_QPOS
    if _RECEIVER_QPOS is None:
        physics = PouringEpisode(record=False).physics
        _RECEIVER_QPOS = int(physics.named.model.jnt_qposadr["receiver"])
    return _RECEIVER_QPOS


_RECEIVER_QPOS: int | None = None


def paths_figure(result: PourResult, receiver: str = "default", material: str = "bouncy"):
    """The top and side views of the sphere paths, as a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    size = scene.RECEIVERS[receiver]
    where = receiver_positions(result)
    final = result.classes[-1]
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.4), layout="constrained")
    for ball in range(result.positions.shape[1]):
        colour = COLOURS[int(final[ball])]
        p = result.positions[:, ball]
        top.plot(p[:, 0], p[:, 1], color=colour, lw=0.5, alpha=0.6)
        side.plot(p[:, 0], p[:, 2], color=colour, lw=0.5, alpha=0.6)
    x0 = scene.PIVOT_START[0] - scene.WALL - scene.SOURCE_WIDTH / 2
    _box(
        top, x0, 0.0, scene.SOURCE_WIDTH, scene.SOURCE_DEPTH,
        color="gray", lw=1, ls="--", label="source at the start",
    )  # fmt: skip
    styles = {
        "start": dict(color="k", lw=0.8, ls=":", label="receiver at the start"),
        "pour": dict(color="0.4", lw=1.0, ls="--", label="receiver when the pour began (x2)"),
        "end": dict(color="k", lw=1.6, label="receiver at the end (x4)"),
    }
    drawn = ["end"] + [k for k in ("start", "pour") if _apart(where[k], where["end"])]
    if "start" in drawn and "pour" in drawn and not _apart(where["start"], where["pour"]):
        drawn.remove("pour")
    for key in drawn:
        _box(top, *where[key], size.width, size.depth, **styles[key])
    end_x = where["end"][0]
    side.plot(
        [end_x - size.width / 2, end_x - size.width / 2, end_x + size.width / 2,
         end_x + size.width / 2],
        [scene.WALL + size.height, 0, 0, scene.WALL + size.height],
        **{k: v for k, v in styles["end"].items() if k != "label"},
    )  # fmt: skip
    _limit(top, side, result, where, size)
    for code, name in CLASS_NAMES.items():
        count = int(np.sum(final == code))
        top.plot([], [], color=COLOURS[code], label=f"{CLASS_MEANINGS[name]} ({name}): {count}")
    # Below the views, clear of the source and the receiver.
    fig.legend(*top.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8)
    top.set(title="top view", xlabel="x (m)", ylabel="y (m)", aspect="equal")
    side.set(title="side view", xlabel="x (m)", ylabel="z (m)", aspect="equal")
    h_g, (px, pz) = result.actions["a0"][0], result.actions["a1"]
    a_rcv, neg_spill = result.observations["x4"][:2]
    per = stages.AMOUNT_PER_BALL
    fig.suptitle(
        f"seed {result.seed}, {material} material, {receiver} receiver: h_g = {h_g:.2f} m, "
        f"pour_x = {px:.2f} m, pour_z = {pz:.2f} m; end: {result.end_reason}\n"
        f"outcome x4: a_rcv = {a_rcv:.4f} ({a_rcv / per:.0f} balls in the receiver), "
        f"neg_a_spill = {neg_spill:.4f} ({-neg_spill / per:.0f} spilled), {per} per ball; "
        f"x4's reward a_rcv + neg_a_spill = {a_rcv + neg_spill:.4f} of at best {100 * per:.2f}",
        fontsize="medium",
    )
    return fig


def _apart(a, b, tolerance: float = 1e-3) -> bool:
    return abs(a[0] - b[0]) + abs(a[1] - b[1]) > tolerance


def _limit(top, side, result, where, size) -> None:
    """Views over the bulk of the paths and the receiver; an arrow to a receiver outside."""
    low, high = np.zeros(3), np.full(3, 0.5)
    if result.positions.size and np.isfinite(result.positions).any():
        # Each sphere's extent over the episode; the view covers 90 % of the spheres'.
        with np.errstate(all="ignore"):
            lows = np.nanmin(result.positions, axis=0)  # (N, 3)
            highs = np.nanmax(result.positions, axis=0)
        low, high = np.nanpercentile(lows, 5, axis=0), np.nanpercentile(highs, 95, axis=0)
    x_low = min(low[0], scene.PIVOT_START[0] - scene.WALL - scene.SOURCE_WIDTH)
    x_high, y_low, y_high = high[0], min(low[1], -scene.SOURCE_DEPTH / 2), high[1]
    shown = [where["start"], where["pour"]]
    end = where["end"]
    near = x_low - 0.5 <= end[0] <= x_high + 0.5 and y_low - 0.5 <= end[1] <= y_high + 0.5
    if near:
        shown.append(end)
    for x, y in shown:
        x_low, x_high = min(x_low, x - size.width / 2), max(x_high, x + size.width / 2)
        y_low, y_high = min(y_low, y - size.depth / 2), max(y_high, y + size.depth / 2)
    top.set_xlim(x_low - _PAD, x_high + _PAD)
    top.set_ylim(y_low - _PAD, y_high + _PAD)
    side.set_xlim(*top.get_xlim())
    side.set_ylim(-0.02, max(high[2], scene.WALL + size.height) + _PAD)
    if not near:
        (xl, xh), (yl, yh) = top.get_xlim(), top.get_ylim()
        edge = (min(max(end[0], xl + 0.05), xh - 0.05), min(max(end[1], yl + 0.05), yh - 0.05))
        centre = ((xl + xh) / 2, (yl + yh) / 2)
        top.annotate(
            f"receiver ended at ({end[0]:.2f}, {end[1]:.2f}) m",
            xy=edge, xytext=(centre[0] + 0.6 * (edge[0] - centre[0]),
                             centre[1] + 0.6 * (edge[1] - centre[1])),
            arrowprops=dict(arrowstyle="->"), fontsize=8, ha="center",
        )  # fmt: skip


def plot_paths(
    result: PourResult, path: Path, receiver: str = "default", material: str = "bouncy"
) -> None:
    """Write `paths_figure` to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = paths_figure(result, receiver, material)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_frames(
    result: PourResult,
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
