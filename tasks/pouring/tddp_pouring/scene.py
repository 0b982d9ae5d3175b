"""The MJCF scene: geometry constants, materials, receiver sizes, source shapes, and the XML
it compiles to.

Sizes follow the original ODE simulator: source 0.3 x 0.3 x 0.5 m inside with four mouth
lips of 0.03 m leaning 45 deg inwards (0.06 m for the ``narrow_mouth`` source shape),
receiver 0.3 x 0.4 x 0.2 m, 100 spheres of radius 0.025 m (frictionless, or with sliding
friction for the ``rough`` material). Walls are 2 cm thick and placed outward, so the
interiors keep the ODE sizes; thin walls let balls tunnel (see the README). Surfaces have
the ODE friction 0.001 and the receiver the ODE mass ratio to a ball, so a push sends it
sliding.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

TIMESTEP = 0.005  # s, scene v1; sqrt(k) * dt = 0.5 keeps the direct solref's restitution exact
CONTROL_TIMESTEP = 0.025  # s; one state-machine tick, as in the ODE simulator
WALL = 0.02  # m, wall thickness of both containers
BALL_RADIUS = 0.025
N_BALLS = 100
BALL_MASS = 0.005
GRIPPER_GAP = 0.01  # m; contacts within this distance are detected but exert no force
FRICTION = 0.001  # sliding friction of the containers and the floor, the ODE mu
LIP = 0.03  # m, rise and reach of each of the source's four 45 deg mouth lips (ODE size2h)
LIP_THICKNESS = 0.01  # m; balls at the mouth are slow, so a thinner plate does not tunnel

# The ODE receiver is built of 5 mm plates at density 100, the balls at density 1.
ODE_PLATE = 0.005  # m
ODE_DENSITY_RATIO = 100.0

SOURCE_WIDTH, SOURCE_DEPTH, SOURCE_HEIGHT = 0.3, 0.3, 0.5  # inside, x / y / z
GRIPPER_HALF = (0.0525, 0.175, 0.05)  # half sizes of each gripper block
PIVOT_START = (0.0, SOURCE_HEIGHT + WALL + 0.01)  # pouring point (x, z) at the start

ROUGH_FRICTION = 0.11  # the rough material's sliding friction

# Direct solref "-stiffness -damping": restitution e = exp(-pi z / sqrt(1 - z^2)),
# z = damping / (2 sqrt(stiffness)), independent of mass.
MATERIALS = {
    "bouncy": (-1.0e4, -22.6),  # e = 0.70, the paper's high bounce (ODE bounce 0.7)
    "less_bouncy": (-1.0e4, -71.6),  # e = 0.30
    "rough": (-1.0e4, -71.6),  # e = 0.30 as less_bouncy, with friction (BALL_FRICTION)
}
# Sliding friction of the balls (their contacts with each other and with every surface:
# the balls' priority makes theirs the contact's); frictionless (condim 1) if absent. The
# balls have slide joints only, so rough balls slide like grains that do not roll.
BALL_FRICTION = {"rough": ROUGH_FRICTION}
# Constraint solver per material, if not the template's Newton. The rough balls' condim-3
# contacts triple the constraint rows (about 650 at 215 contacts in a pile); MuJoCo's CG
# solves the same problem to the same tolerance 2.5-3 times faster per step there (measured
# from the same mid-pour states; the README's "Speed of the rough variant"), with at most a
# few steps in a thousand at the iteration cap.
SOLVER = {"rough": "CG"}


@dataclass(frozen=True)
class SceneVersion:
    """How a scene version simulates the same geometry, materials and state machine.

    ``v1`` is the scene as it was up to the revision named in the README (every committed
    result before it was simulated on it); ``v2`` is the faster one, equivalent on the
    distribution of outcomes (bench/pouring_equivalence.py):

    * ``substeps`` physics steps per 0.025 s tick. The balls' direct solref is scaled so
      that sqrt(k) dt and the damping ratio stay those of v1 (k by (substeps / 5)^2, b by
      substeps / 5): the same restitution, a contact that lasts the same number of steps
      (softer contacts over longer steps: at v2's 3 substeps k = 3600, so a ball meeting a
      wall at 1.3 m/s, a fall of 0.85 m in this g = 1 world, sinks 22 mm into it, against
      13 mm in v1, and one tunnels through a 2 cm wall above 2.1 m/s, against 3.5 m/s);
    * ``solver``: MuJoCo's constraint solver for every material (None: ``SOLVER``);
    * ``midphase``: MuJoCo's per-body bounding-volume pruning of geom pairs; off in v2,
      where it cost more than it pruned (the same contacts either way);
    * ``settled_start``: start every episode from the settled pile of a reference episode
      (the first ``settle_start`` seconds do not depend on the receiver, which is placed
      from the seed as before) instead of simulating that second each time;
    * ``early_end``: end the final settling once nothing can change the outcome
      (`tddp_pouring.flow_control.FlowControl.at_rest`).
    """

    substeps: int = 5
    solver: str | None = None
    midphase: bool = True
    settled_start: bool = False
    early_end: bool = False

    @property
    def timestep(self) -> float:
        return CONTROL_TIMESTEP / self.substeps


SCENES = {
    "v1": SceneVersion(),
    "v2": SceneVersion(substeps=3, solver="CG", midphase=False, settled_start=True, early_end=True),
}
DEFAULT_SCENE = "v1"  # of the Python API; the task files choose theirs (scene: v2)


@dataclass(frozen=True)
class ReceiverSize:
    """Inside sizes of the receiver (m); its mass follows from them (``mass``)."""

    width: float  # x
    depth: float  # y
    height: float  # z, floor to rim

    @property
    def mass(self) -> float:
        """kg: the ODE receiver's mass relative to a ball (5 mm plates at 100 times the balls'
        density), scaled to this scene's ball mass; 15.3 kg for the default receiver."""
        w, d, h, t = self.width, self.depth, self.height, ODE_PLATE
        plates = w * d * t + 2 * d * h * t + 2 * w * h * t  # m^3
        ball = 4.0 / 3.0 * np.pi * BALL_RADIUS**3
        return float(BALL_MASS * ODE_DENSITY_RATIO * plates / ball)


RECEIVERS = {
    "default": ReceiverSize(0.3, 0.4, 0.2),
    "wide": ReceiverSize(0.4, 0.5, 0.2),
    "narrow": ReceiverSize(0.2, 0.3, 0.2),
}


@dataclass(frozen=True)
class SourceShape:
    """The source's mouth: four 45 deg lips, each rising ``lip`` and reaching ``lip`` (m)
    into the mouth from a wall's inner top edge, so the opening is 0.3 - 2 ``lip`` wide."""

    lip: float

    @property
    def opening(self) -> float:
        """Width of the mouth between opposite lips (m), in x and in y."""
        return SOURCE_WIDTH - 2 * self.lip


SOURCES = {
    "default": SourceShape(LIP),  # the ODE scene's lips: a 0.24 m opening
    # a funnel neck: lips of 0.06 m leave a 0.18 m opening, 3.6 ball diameters
    "narrow_mouth": SourceShape(0.06),
}

_TEMPLATE = Path(__file__).with_name("pouring.xml")


def restitution(material: str) -> float:
    """The restitution the material's solref predicts (a drop test measures it)."""
    k, b = (-v for v in MATERIALS[material])
    zeta = b / (2.0 * np.sqrt(k))
    return float(np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2)))


def _ball_contact(material: str) -> str:
    """The ball geoms' contact dimensionality and friction for ``material``."""
    if material not in BALL_FRICTION:
        return 'condim="1"'
    return f'condim="3" friction="{_vec(BALL_FRICTION[material], 0.005, 0.0001)}"'


def _solver(material: str, version: SceneVersion = SCENES["v1"]) -> str:
    """The ``<option>`` attribute choosing the material's solver ("" keeps Newton)."""
    solver = version.solver or SOLVER.get(material)
    return f' solver="{solver}"' if solver else ""


def ball_solref(material: str, version: SceneVersion = SCENES["v1"]) -> tuple[float, float]:
    """The balls' direct solref (-k, -b) at the version's timestep: sqrt(k) dt and the
    damping ratio b / (2 sqrt(k)) kept at v1's, so the restitution is the same."""
    k, b = MATERIALS[material]
    scale = version.substeps / SCENES["v1"].substeps  # = v1's timestep / this one's
    return (k * scale**2, b * scale)


def _vec(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _lips(lip: float = LIP) -> str:
    """MJCF geoms of the four mouth lips, in the source frame (pouring point at the origin).

    As in the ODE scene, each plate starts at a wall's inner top edge and leans 45 deg
    inwards, rising ``lip`` and reaching ``lip`` into the mouth, so the opening narrows from
    0.3 to 0.3 - 2 ``lip`` m (0.24 m for the ODE lips); the plate's thickness lies on its
    upper, outer side."""
    w, d, t = SOURCE_WIDTH, SOURCE_DEPTH, WALL
    x_mid = -t - w / 2
    c = np.sqrt(0.5)
    along, across = np.sqrt(2.0) * lip / 2, LIP_THICKNESS / 2
    lines = []
    # (name, inner top edge (x, y), outward unit (x, y), half length along the edge)
    for name, (ex, ey), (ox, oy), half in (
        ("px", (-t, 0.0), (1.0, 0.0), d / 2),
        ("nx", (-t - w, 0.0), (-1.0, 0.0), d / 2),
        ("py", (x_mid, d / 2), (0.0, 1.0), w / 2),
        ("ny", (x_mid, -d / 2), (0.0, -1.0), w / 2),
    ):
        # centre: half a length up the inward 45 deg line, half a thickness outward-up
        inward = c * (along - across)
        pos = (ex - ox * inward, ey - oy * inward, c * (along + across))
        if ox:  # plate in the x-z plane, rotated about y; box axes: (along, edge, thickness)
            size, axis = (along, half, across), (0.0, 1.0, 0.0)
            angle = ox * np.pi / 4
        else:  # rotated about x; box axes: (edge, along, thickness)
            size, axis = (half, along, across), (1.0, 0.0, 0.0)
            angle = -oy * np.pi / 4
        lines.append(
            f'        <geom name="src_lip_{name}" class="source" type="box" '
            f'size="{_vec(*size)}" pos="{_vec(*pos)}" axisangle="{_vec(*axis, angle)}"/>'
        )
    return "\n".join(lines)


def ball_start_positions() -> np.ndarray:
    """(N_BALLS, 3) world positions of the balls at the start: a 5 x 5 x 4 grid in the source."""
    spacing = 2.1 * BALL_RADIUS
    x_centre = PIVOT_START[0] - WALL - SOURCE_WIDTH / 2
    z_floor = PIVOT_START[1] - SOURCE_HEIGHT
    offsets = (np.arange(5) - 2) * spacing
    layers = z_floor + BALL_RADIUS + 0.002 + np.arange(4) * spacing
    grid = np.array([(x_centre + dx, dy, z) for z in layers for dy in offsets for dx in offsets])
    return grid[:N_BALLS]


def scene_xml(
    material: str = "bouncy",
    receiver: str = "default",
    source: str = "default",
    scene: str = DEFAULT_SCENE,
) -> str:
    """The MJCF of the scene for one material, receiver size, source shape and version."""
    version = SCENES[scene]
    rcv = RECEIVERS[receiver]
    w, d, h, t = SOURCE_WIDTH, SOURCE_DEPTH, SOURCE_HEIGHT, WALL
    x_mid = -t - w / 2  # inner centre of the source, relative to the pouring point
    rw, rd, rh = rcv.width, rcv.depth, rcv.height
    rcv_com_z = rh / 2
    inertia = [rcv.mass * (b**2 + c**2) / 12 for b, c in ((rd, rh), (rw, rh), (rw, rd))]
    fields = dict(
        timestep=version.timestep,
        solver=_solver(material, version),
        flags="" if version.midphase else '\n    <flag midphase="disable"/>',
        ball_radius=BALL_RADIUS,
        ball_mass=BALL_MASS,
        ball_solref=_vec(*ball_solref(material, version)),
        ball_contact=_ball_contact(material),
        gripper_gap=GRIPPER_GAP,
        friction=FRICTION,
        src_lips=_lips(SOURCES[source].lip),
        pivot_x0=PIVOT_START[0],
        pivot_z0=PIVOT_START[1],
        src_com_x=x_mid,
        src_com_z=-h / 2,
        src_bot_size=_vec(w / 2 + t, d / 2 + t, t / 2),
        src_bot_pos=_vec(x_mid, 0, -h - t / 2),
        src_px_size=_vec(t / 2, d / 2 + t, h / 2),
        src_px_pos=_vec(-t / 2, 0, -h / 2),
        src_nx_pos=_vec(-1.5 * t - w, 0, -h / 2),
        src_py_size=_vec(w / 2, t / 2, h / 2),
        src_py_pos=_vec(x_mid, d / 2 + t / 2, -h / 2),
        src_ny_pos=_vec(x_mid, -d / 2 - t / 2, -h / 2),
        gripper_z0=-h / 2,
        grip_size=_vec(*GRIPPER_HALF),
        grip_px_pos=_vec(GRIPPER_HALF[0], 0, 0),
        grip_nx_pos=_vec(-2 * t - w - GRIPPER_HALF[0], 0, 0),
        rcv_x0=0.6,
        rcv_com_z=rcv_com_z,
        rcv_mass=rcv.mass,
        rcv_inertia=_vec(*inertia),
        rcv_bot_size=_vec(rw / 2 + t, rd / 2 + t, t / 2),
        rcv_bot_pos=_vec(0, 0, -t / 2 + t),
        rcv_px_size=_vec(t / 2, rd / 2 + t, (rh + t) / 2),
        rcv_px_pos=_vec(rw / 2 + t / 2, 0, (rh + t) / 2),
        rcv_nx_pos=_vec(-rw / 2 - t / 2, 0, (rh + t) / 2),
        rcv_py_size=_vec(rw / 2, t / 2, (rh + t) / 2),
        rcv_py_pos=_vec(0, rd / 2 + t / 2, (rh + t) / 2),
        rcv_ny_pos=_vec(0, -rd / 2 - t / 2, (rh + t) / 2),
    )
    balls = "\n".join(
        f'    <body name="ball{i}" pos="{_vec(*p)}" childclass="ball">'
        f'<joint name="ball{i}_x" axis="1 0 0"/><joint name="ball{i}_y" axis="0 1 0"/>'
        f'<joint name="ball{i}_z" axis="0 0 1"/><geom name="ball{i}"/></body>'
        for i, p in enumerate(ball_start_positions())
    )
    return _TEMPLATE.read_text().format(**fields).replace("<!-- balls -->", balls)
