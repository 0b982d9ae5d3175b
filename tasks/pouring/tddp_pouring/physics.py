"""``PouringPhysics``: the compiled scene with named read-outs (dm_control suite style).

Every read-out is vectorised over balls and contacts; positions come from ``qpos`` (exact
after a step, unlike ``xpos``, which lags one substep).
"""

from __future__ import annotations

import time

import numpy as np
from dm_control import mujoco as dm_mujoco

from tddp_pouring import scene

# Ball classes, numbered as in the ODE simulator.
SRC, RCV, FLOW, SPILL, BOUNCE = 1, 2, 3, 4, 5
CLASS_NAMES = {SRC: "src", RCV: "rcv", FLOW: "flow", SPILL: "spill", BOUNCE: "bounce"}


class PouringPhysics(dm_mujoco.Physics):
    """The pouring scene: source on x/z slides and a tip hinge, free receiver, 100 balls."""

    @classmethod
    def from_scene(
        cls,
        material: str = "bouncy",
        receiver: str = "default",
        source: str = "default",
        version: str = scene.DEFAULT_SCENE,
    ) -> PouringPhysics:
        physics = cls.from_xml_string(scene.scene_xml(material, receiver, source, version))
        physics.legacy_step = False  # one C mj_step(nstep) per tick
        physics.version = scene.SCENES[version]
        physics.receiver_size = scene.RECEIVERS[receiver]
        physics.source_shape = scene.SOURCES[source]
        physics._index()
        return physics

    def _index(self) -> None:
        m = self.model
        named = self.named.model
        self._slide_x = int(named.jnt_qposadr["slide_x"])
        self._slide_z = int(named.jnt_qposadr["slide_z"])
        self._tip = int(named.jnt_qposadr["tip"])
        self._tip_dof = int(named.jnt_dofadr["tip"])
        self._slide_x_dof = int(named.jnt_dofadr["slide_x"])
        self._slide_z_dof = int(named.jnt_dofadr["slide_z"])
        self._rcv_qpos = int(named.jnt_qposadr["receiver"])
        self._rcv_dof = int(named.jnt_dofadr["receiver"])
        self._rcv_body = int(m.name2id("receiver", "body"))
        self._gripper_body = int(m.name2id("gripper", "body"))
        first = int(named.jnt_qposadr["ball0_x"])
        self._balls = slice(first, first + 3 * scene.N_BALLS)
        first_dof = int(named.jnt_dofadr["ball0_x"])
        self._ball_dofs = slice(first_dof, first_dof + 3 * scene.N_BALLS)
        self._ball_start = scene.ball_start_positions()
        names = [m.id2name(i, "geom") or "" for i in range(m.ngeom)]
        self._holder_geoms = np.array([n.startswith(("src_", "gripper_")) for n in names])
        self._receiver_geoms = np.array([n.startswith("rcv_") for n in names])

    step_seconds = 0.0  # wall time spent inside mj_step, for the benchmark

    def step(self, nstep: int = 1) -> None:
        start = time.perf_counter()
        super().step(nstep)
        self.step_seconds += time.perf_counter() - start

    # --- read-outs -------------------------------------------------------------------
    def pour_point(self) -> np.ndarray:
        """(2,) world (x, z) of the pouring point (the hinge at the mouth edge)."""
        q = self.data.qpos
        return np.array(
            [scene.PIVOT_START[0] + q[self._slide_x], scene.PIVOT_START[1] + q[self._slide_z]]
        )

    def pour_point_speed(self) -> float:
        """Speed of the pouring point in the x-z plane (m/s)."""
        v = self.data.qvel
        return float(np.hypot(v[self._slide_x_dof], v[self._slide_z_dof]))

    def tip_speed(self) -> float:
        """Angular speed of the source about its hinge (rad/s)."""
        return float(abs(self.data.qvel[self._tip_dof]))

    def tip_angle(self) -> float:
        """Rotation of the source about +y (rad); positive tips the mouth towards +x."""
        return float(self.data.qpos[self._tip])

    def receiver_position(self) -> np.ndarray:
        """(3,) world position of the receiver's base centre."""
        return self.data.qpos[self._rcv_qpos : self._rcv_qpos + 3].copy()

    def receiver_speed(self) -> float:
        """Planar speed of the receiver (m/s)."""
        v = self.data.qvel[self._rcv_dof : self._rcv_dof + 2]
        return float(np.hypot(v[0], v[1]))

    def ball_positions(self) -> np.ndarray:
        """(N, 3) world positions of the ball centres."""
        return self._ball_start + self.data.qpos[self._balls].reshape(-1, 3)

    def ball_speeds(self) -> np.ndarray:
        """(N,) ball speeds (m/s)."""
        return np.linalg.norm(self.data.qvel[self._ball_dofs].reshape(-1, 3), axis=1)

    def in_source_frame(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points in the source frame: origin at the pouring point, walls' top at z = 0."""
        c, s = np.cos(self.tip_angle()), np.sin(self.tip_angle())
        px, pz = self.pour_point()
        dx, dz = points[:, 0] - px, points[:, 2] - pz
        return np.stack([c * dx - s * dz, points[:, 1], s * dx + c * dz], axis=1)

    def in_receiver_frame(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points in the receiver frame: origin at its base centre."""
        rotation = self.data.xmat[self._rcv_body].reshape(3, 3)
        return (points - self.receiver_position()) @ rotation

    def inside_source(self, local: np.ndarray) -> np.ndarray:
        """(N,) whether source-frame points are inside the source's inner volume."""
        w, d, h, t = scene.SOURCE_WIDTH, scene.SOURCE_DEPTH, scene.SOURCE_HEIGHT, scene.WALL
        return (
            (local[:, 0] >= -t - w)
            & (local[:, 0] <= -t)
            & (np.abs(local[:, 1]) <= d / 2)
            & (local[:, 2] >= -h)
            # up to the lips' top: balls under a lip are inside
            & (local[:, 2] <= self.source_shape.lip)
        )

    def inside_receiver(self, local: np.ndarray) -> np.ndarray:
        """(N,) whether receiver-frame points are inside the receiver's inner volume."""
        size, t = self.receiver_size, scene.WALL
        return (
            (np.abs(local[:, 0]) <= size.width / 2)
            & (np.abs(local[:, 1]) <= size.depth / 2)
            & (local[:, 2] >= t)
            & (local[:, 2] <= t + size.height)
        )

    def receiver_rim_height(self) -> float:
        """Height of the receiver's inner rim above its base (m)."""
        return scene.WALL + self.receiver_size.height

    def holder_touches_receiver(self) -> bool:
        """Whether the source or the gripper blocks touch the receiver (or are within the gap)."""
        n = self.data.ncon
        if n == 0:
            return False
        geom = self.data.contact.geom[:n]
        holder, receiver = self._holder_geoms[geom], self._receiver_geoms[geom]
        return bool(np.any((holder[:, 0] & receiver[:, 1]) | (holder[:, 1] & receiver[:, 0])))

    # --- set-up and actuation ----------------------------------------------------------
    def set_grasp_height(self, height: float) -> None:
        """Move the gripper blocks to ``height`` above the source's inner floor."""
        self.model.body_pos[self._gripper_body] = (0.0, 0.0, height - scene.SOURCE_HEIGHT)

    def grasp_height(self) -> float:
        return float(self.model.body_pos[self._gripper_body][2] + scene.SOURCE_HEIGHT)

    def set_receiver(self, x: float, y: float) -> None:
        q = self._rcv_qpos
        self.data.qpos[q : q + 7] = (x, y, 0.0, 1.0, 0.0, 0.0, 0.0)

    def set_targets(self, x: float, z: float, theta: float) -> None:
        """Position-servo targets: pouring point (x, z) in world and the tip angle."""
        self.data.ctrl[:] = (x - scene.PIVOT_START[0], z - scene.PIVOT_START[1], theta)
