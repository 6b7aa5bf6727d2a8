"""N MuJoCo-Warp worlds of one scene: device arrays, zero-copy torch views, one captured step graph."""

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from cola_warp.assets.scene import Scene
from cola_warp.sole_planes import SolePlanes

SERIOUS_OVERFLOW = (mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ | mjw.OverflowType.BROADPHASE
                    | mjw.OverflowType.NARROWPHASE)  # fmt: skip
"""Overflows that flag a world as unhealthy (contacts or constraint rows were dropped)."""

DIVERGED, OVERFLOWED = wp.constant(wp.int32(1)), wp.constant(wp.int32(2))
"""Bits of `World.bad`: the state went non-finite or too fast; a contact or constraint buffer overflowed."""

RandomizeHook = Callable[[wp.array], None]
"""Launches kernels that randomize the worlds flagged in the given (num_worlds,) int32 mask."""

BATCHED_FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos", "geom_rbound",
                  "geom_aabb", "jnt_pos")  # fmt: skip
"""Model fields given one row per world when the scene carries an object (mass and size randomization)."""
RANDOMIZED_FIELDS = ("geom_friction", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm", "actuator_biasprm")
"""Model fields given one row per world when the physics is randomized."""


@dataclass(frozen=True)
class WorldConfig:
    """How many worlds, where, and how much room for contacts and constraints."""

    num_worlds: int = 4
    """Number of parallel worlds."""
    device: str = "cpu"
    """Warp device: "cpu", "cuda" or "cuda:N"."""
    decimation: int = 4
    """Physics steps per `step()` call."""
    nconmax: int | None = None
    """Contacts allocated per world; None sizes it from the scene (`buffer_sizes`)."""
    njmax: int | None = None
    """Constraint rows allocated per world; None sizes it from the scene (`buffer_sizes`)."""
    capture: bool = True
    """Capture `step()` and `reset()` as graphs (False runs kernel by kernel, for debugging)."""
    max_speed: float = 1e3
    """A world whose |qvel| exceeds this (or that is non-finite) is flagged as diverged."""
    batched_fields: tuple[str, ...] = ()
    """Model fields given one row per world besides the object's (domain randomization)."""


PLANE_CONTACTS = {mujoco.mjtGeom.mjGEOM_SPHERE: 1, mujoco.mjtGeom.mjGEOM_CAPSULE: 2,
                  mujoco.mjtGeom.mjGEOM_ELLIPSOID: 1, mujoco.mjtGeom.mjGEOM_CYLINDER: 4, mujoco.mjtGeom.mjGEOM_BOX: 4,
                  mujoco.mjtGeom.mjGEOM_MESH: 4}  # fmt: skip
"""Most contacts MuJoCo's collider makes between a plane and a geom of each type."""


def constraint_rows_without_contacts(mjm: mujoco.MjModel) -> int:
    """Most constraint rows a world can have without contacts: every limited joint at a limit (one row; two for a
    ball), every equality (weld 6, connect 3, joint/tendon 1), every DoF and tendon with friction loss, every
    limited tendon."""
    limited = mjm.jnt_limited.astype(bool)
    ball = mjm.jnt_type == mujoco.mjtJoint.mjJNT_BALL
    eq_rows = {mujoco.mjtEq.mjEQ_WELD: 6, mujoco.mjtEq.mjEQ_CONNECT: 3}
    rows = int(limited.sum() + (limited & ball).sum())
    rows += sum(eq_rows.get(int(t), 1) for t in mjm.eq_type)
    rows += int((mjm.dof_frictionloss > 0).sum() + (mjm.tendon_frictionloss > 0).sum() + mjm.tendon_limited.sum())
    return rows


HFIELD_CONTACTS = 4
"""Most contacts MJWarp's heightfield collider writes for one geom (the deepest prism and three spread from it)."""
BOX_BOX_CONTACTS = 8
"""Most contacts MuJoCo's box-box collider writes (a box on a box ramp)."""


def _ground_contacts(mjm: mujoco.MjModel, g: int, grounds: np.ndarray) -> int:
    """Most contacts geom g makes with all the grounds (static geoms: plane, heightfield, ramp) it meets at once."""
    total = 0
    for ground in grounds:
        type1, type2 = mjm.geom_contype[[g, ground]]
        if not (type1 & mjm.geom_conaffinity[ground] or type2 & mjm.geom_conaffinity[g]):
            continue
        kind, box = int(mjm.geom_type[ground]), mujoco.mjtGeom.mjGEOM_BOX
        if kind == mujoco.mjtGeom.mjGEOM_HFIELD:
            total += HFIELD_CONTACTS
        elif kind == box and mjm.geom_type[g] == box:
            total += BOX_BOX_CONTACTS
        else:
            total += PLANE_CONTACTS.get(int(mjm.geom_type[g]), 4)
    return total


def planes_under_terrain(mjm: mujoco.MjModel, grounds: np.ndarray) -> np.ndarray:
    """The ground planes lying below the lowest point of every heightfield's surface (the floor under the tiles). A
    geom meeting the heightfield cannot reach them, and one that does not meet it reaches them only by falling
    through the terrain, which the env's fall check ends the episode for before."""
    fields = [g for g in grounds if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD]
    if not fields:
        return np.zeros(0, dtype=int)
    lowest = min(_hfield_lowest_point(mjm, int(g)) for g in fields)
    planes = [g for g in grounds if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and mjm.geom_bodyid[g] == 0]
    return np.array([g for g in planes if mjm.geom_pos[g, 2] < lowest and _level(mjm.geom_quat[g])], dtype=int)


def _level(quat: np.ndarray) -> bool:
    """Whether a plane of this orientation faces straight up."""
    return bool(abs(quat[0]) > 1.0 - 1e-6)


def _hfield_lowest_point(mjm: mujoco.MjModel, g: int) -> float:
    """World height of the lowest sample of heightfield geom g's surface (an unrotated heightfield)."""
    h = int(mjm.geom_dataid[g])
    start, count = int(mjm.hfield_adr[h]), int(mjm.hfield_nrow[h] * mjm.hfield_ncol[h])
    return float(mjm.geom_pos[g, 2] + mjm.hfield_data[start : start + count].min() * mjm.hfield_size[h, 2])


def buffer_sizes(mjm: mujoco.MjModel) -> tuple[int, int]:
    """(nconmax, njmax) for one world of a scene: room for every colliding geom lying on every ground it meets at
    once (the most contacts a plane makes with its type; four on a heightfield, eight box on box; a plane under the
    terrain is not counted, see `planes_under_terrain`) plus four contacts per geom of a body tree other than the
    robot's (an object pressed against the robot), and for the constraint rows of all those contacts (pyramidal
    cones: 2 (condim - 1) rows each; elliptic: condim) on top of `constraint_rows_without_contacts`. MJWarp runs
    its solver kernels over njmax rows of every world, so rows no world can fill cost time at every iteration."""
    collides = (mjm.geom_contype != 0) | (mjm.geom_conaffinity != 0)
    body = mjm.geom_bodyid
    static = (mjm.body_weldid[body] == 0) | (mjm.body_mocapid[body] >= 0)  # mocap: the soles' planes
    grounds, solids = np.flatnonzero(collides & static), np.flatnonzero(collides & ~static)
    grounds = np.setdiff1d(grounds, planes_under_terrain(mjm, grounds))
    root_of = mjm.body_rootid[body]
    robot_root = int(mjm.body_rootid[1]) if mjm.nbody > 1 else 0
    object_geoms = int((collides & ~static & (root_of != robot_root)).sum())
    nconmax = sum(_ground_contacts(mjm, int(g), grounds) for g in solids) + 4 * object_geoms
    condim = int(mjm.geom_condim.max()) if mjm.ngeom else 1
    per_contact = condim if mjm.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else max(2 * (condim - 1), 1)
    return nconmax, per_contact * nconmax + constraint_rows_without_contacts(mjm)


def check_device(device: str) -> str:
    """Validates a warp device name; a CUDA request on a machine without a GPU says what to pass instead."""
    if device != "cpu" and not (device == "cuda" or device.startswith("cuda:")):
        raise ValueError(f"unknown device {device!r}; pass 'cpu', 'cuda' or 'cuda:N'")
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise RuntimeError(f"device {device!r} was asked for but this machine has no CUDA GPU; pass --device cpu")
    if device.startswith("cuda:") and int(device.split(":")[1]) >= wp.get_cuda_device_count():
        raise RuntimeError(f"device {device!r} does not exist; this machine has {wp.get_cuda_device_count()} GPU(s)")
    return device


@wp.kernel
def _keyframe_kernel(
    mask: wp.array[wp.int32],
    key_qpos: wp.array2d[float],
    key_ctrl: wp.array2d[float],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    ctrl: wp.array2d[float],
    cvel: wp.array2d[wp.spatial_vector],
    cdof_dot: wp.array2d[wp.spatial_vector],
):
    """The keyframe pose at rest. cvel and cdof_dot are zeroed too (exact at qvel = 0): MJWarp's equality
    constraints read them before the step recomputes them, and mjw.reset_data leaves them as they were."""
    w = wp.tid()
    if mask[w] == 0:
        return
    for i in range(qpos.shape[1]):
        qpos[w, i] = key_qpos[0, i]
    for i in range(qvel.shape[1]):
        qvel[w, i] = 0.0
        cdof_dot[w, i] = wp.spatial_vector()
    for i in range(ctrl.shape[1]):
        ctrl[w, i] = key_ctrl[0, i]
    for i in range(cvel.shape[1]):
        cvel[w, i] = wp.spatial_vector()


@wp.kernel
def _health_kernel(qpos: wp.array2d[float], qvel: wp.array2d[float], overflow: wp.array[int], serious: int,
                   max_speed: float, bad: wp.array[wp.int32]):  # fmt: skip
    """bad[w] = DIVERGED (non-finite or too fast) | OVERFLOWED (contacts or constraint rows were dropped)."""
    w = wp.tid()
    flag = wp.int32(0)
    for i in range(qpos.shape[1]):
        if not wp.isfinite(qpos[w, i]):
            flag = DIVERGED
    for i in range(qvel.shape[1]):
        v = qvel[w, i]
        if not wp.isfinite(v) or wp.abs(v) > max_speed:
            flag = DIVERGED
    if (overflow[w] & serious) != 0:
        flag = flag | OVERFLOWED
    bad[w] = flag


class World:
    """MJWarp Model/Data for `num_worlds` copies of a scene, with torch views made once."""

    def __init__(self, scene: Scene, cfg: WorldConfig | None = None):
        cfg = cfg or WorldConfig()
        if cfg.num_worlds < 1:
            raise ValueError(f"num_worlds must be at least 1, got {cfg.num_worlds}")
        if cfg.decimation < 1:
            raise ValueError(f"decimation must be at least 1, got {cfg.decimation}")
        self.cfg, self.scene, self.mjm = cfg, scene, scene.model
        self.device = check_device(cfg.device)
        self.num_worlds, self.decimation = cfg.num_worlds, cfg.decimation
        n = cfg.num_worlds
        scene_nconmax, scene_njmax = buffer_sizes(self.mjm)
        self.nconmax, self.njmax = cfg.nconmax or scene_nconmax, cfg.njmax or scene_njmax
        mjd = mujoco.MjData(self.mjm)
        mujoco.mj_resetDataKeyframe(self.mjm, mjd, 0)
        # poses without native contacts: those would be copied into MJWarp's buffers, which are sized for MJWarp's
        # collider (four contacts a heightfield pair, where native MuJoCo makes up to 50); reset() recomputes all
        mujoco.mj_kinematics(self.mjm, mjd)
        self.batched = tuple(dict.fromkeys((*(BATCHED_FIELDS if scene.has_object else ()), *cfg.batched_fields)))
        """Model fields with one row per world."""
        batch = dict.fromkeys(self.batched, n)
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(self.mjm, batch_sizes=batch)
            # no device prints (one per world per step would flood the terminal): worlds that lose contacts or
            # constraint rows are flagged in `bad`, reset and counted by the env (`term_overflow`)
            self.model.opt.warn_overflow = 0
            self.data = mjw.put_data(self.mjm, mjd, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
            self.reset_mask = wp.zeros(n, dtype=wp.int32)
            self.bad = wp.zeros(n, dtype=wp.int32)
        self.sole_planes = SolePlanes(scene, self.model, self.data, n, self.device) if len(scene.sole_planes) else None
        """The sole spheres' terrain planes (tiled terrain, sphere feet, sole_contact "planes"), else None."""
        self.pre_physics: list[Callable[[], None]] = []
        self.post_physics: list[Callable[[], None]] = []
        self.randomize: list[RandomizeHook] = []
        self._step_graph = self._reset_graph = None
        d = self.data
        t = wp.to_torch
        self.qpos, self.qvel, self.ctrl, self.qacc = t(d.qpos), t(d.qvel), t(d.ctrl), t(d.qacc)
        self.xfrc_applied = t(d.xfrc_applied)
        self.xpos, self.xquat, self.cvel = t(d.xpos), t(d.xquat), t(d.cvel)
        self.site_xpos = t(d.site_xpos)
        self.actuator_force, self.qfrc_constraint = t(d.actuator_force), t(d.qfrc_constraint)
        self.geom_xpos, self.geom_xmat = t(d.geom_xpos), t(d.geom_xmat)
        self.bad_worlds, self.reset_mask_t = t(self.bad), t(self.reset_mask)

    # -- kernels in order (uncaptured bodies, reused inside every graph) --------------------------------
    def physics(self) -> None:
        """`decimation` physics steps, each between the registered pre- and post-physics launches (e.g. the support
        wrench before, the force it put on the object after), then the body, geom and site poses of the new qpos:
        a MuJoCo step leaves them at the qpos it started from, one physics step behind."""
        for i in range(self.decimation):
            if self.sole_planes is not None:  # geom poses: of this qpos on the first step, one step behind after
                self.sole_planes.place(0.0 if i == 0 else self.sole_planes.timestep)
            for launch in self.pre_physics:
                launch()
            mjw.step(self.model, self.data)
            for launch in self.post_physics:
                launch()
        mjw.kinematics(self.model, self.data)
        wp.launch(_health_kernel, self.num_worlds, inputs=[self.data.qpos, self.data.qvel, self.data.overflow,
                  int(SERIOUS_OVERFLOW), self.cfg.max_speed], outputs=[self.bad], device=self.device)  # fmt: skip

    def reset_masked(self, refresh: bool = True) -> None:
        """Resets the worlds flagged in `reset_mask` to the keyframe and randomizes them.

        With `refresh`, body poses and velocities of every world are recomputed; the env step skips
        that (it costs a kinematics pass over all worlds) since the next physics step recomputes them.
        """
        m, d = self.model, self.data
        mjw.reset_data(m, d, self.reset_mask)
        wp.launch(_keyframe_kernel, self.num_worlds, inputs=[self.reset_mask, m.key_qpos, m.key_ctrl],
                  outputs=[d.qpos, d.qvel, d.ctrl, d.cvel, d.cdof_dot], device=self.device)  # fmt: skip
        for hook in self.randomize:
            hook(self.reset_mask)
        if self.sole_planes is not None:
            self.sole_planes.mark_reset(self.reset_mask)
        if refresh:
            self.refresh_kinematics()

    def refresh_kinematics(self) -> None:
        """Positions, orientations and velocities of every body from qpos/qvel (all worlds)."""
        mjw.kinematics(self.model, self.data)
        mjw.com_pos(self.model, self.data)
        mjw.com_vel(self.model, self.data)
        if self.sole_planes is not None:
            self.sole_planes.clear_reset()

    # -- public API ----------------------------------------------------------------------------------------
    def capture(self, fn: Callable[[], None]):
        """Runs `fn` once to compile its kernels, then captures it as a graph (None when capture is off)."""
        if not self.cfg.capture:
            return None
        with wp.ScopedDevice(self.device):
            wp.load_module(device=self.device)
            with wp.ScopedCapture(device=self.device, force_module_load=False) as cap:
                fn()
        return cap.graph

    def replay(self, graph, fn: Callable[[], None]) -> None:
        """Launches a captured graph, or calls `fn` directly when capture is off."""
        if graph is None:
            with wp.ScopedDevice(self.device):
                fn()
        else:
            wp.capture_launch(graph)

    def warmup(self) -> None:
        """Compiles every kernel the step and the reset use, without changing the state of any world."""
        state = {k: v.clone() for k, v in (("qpos", self.qpos), ("qvel", self.qvel), ("ctrl", self.ctrl))}
        with wp.ScopedDevice(self.device):
            self.physics()
            self.reset_mask.zero_()
            self.reset_masked()
        for k, v in state.items():
            getattr(self, k).copy_(v)
        with wp.ScopedDevice(self.device):
            self.refresh_kinematics()

    def step(self) -> None:
        """Advances every world by `decimation` physics steps (one graph launch when captured)."""
        if self._step_graph is None and self.cfg.capture:
            self.warmup()
            self._step_graph = self.capture(self.physics)
        self.replay(self._step_graph, self.physics)

    def reset(self, mask: torch.Tensor | np.ndarray | None = None) -> None:
        """Resets the masked worlds (all when mask is None) to the keyframe with the randomization hooks."""
        if mask is None:
            self.reset_mask.fill_(1)
        else:
            mask = torch.as_tensor(mask, device=self.reset_mask_t.device)
            if mask.shape != (self.num_worlds,):
                raise ValueError(f"reset mask must have shape ({self.num_worlds},), got {tuple(mask.shape)}")
            self.reset_mask_t.copy_(mask.to(torch.int32))
        if self._reset_graph is None and self.cfg.capture:
            self.warmup()
            self._reset_graph = self.capture(self.reset_masked)
        self.replay(self._reset_graph, self.reset_masked)
