"""The env: task kernels wired around the MJWarp worlds into one captured step graph.

Step order (all on device, one graph launch; two captured graphs alternate so that each step writes the
other of two observation buffer sets): actions → [support wrench → physics] × decimation →
derived state → rewards → terminations → metrics → close finished episodes → masked reset →
commands → observation frames → history rings. Every array is allocated once here; torch tensors are
views of the warp arrays (or the other way round), so rsl-rl reads the env's memory directly.
"""

import itertools
from collections.abc import Callable

import mujoco
import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

from cola_warp.assets.scene import (
    ANKLE_JOINTS,
    DEFAULT_VELOCITY_LIMIT,
    FOOT_BODIES,
    GRASP_SITES,
    OBJECT_JOINTS,
    PALM_BODIES,
    VELOCITY_LIMITS,
    Scene,
    build_scene,
    collider_spheres,
)
from cola_warp.kernels import actions as K_act
from cola_warp.kernels import commands as K_cmd
from cola_warp.kernels import common as K_common
from cola_warp.kernels import curriculum as K_cur
from cola_warp.kernels import history as K_hist
from cola_warp.kernels import metrics as K_met
from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import randomize as K_rand
from cola_warp.kernels import resets as K_reset
from cola_warp.kernels import rewards as K_rew
from cola_warp.kernels import state as K_state
from cola_warp.kernels import support as K_sup
from cola_warp.kernels import terminations as K_term
from cola_warp.tasks.config import CARRY_ONLY, WBC_ONLY, CommandConfig, RewardWeights, TaskConfig
from cola_warp.world import RANDOMIZED_FIELDS, World, WorldConfig

NUM_JOINTS = 29
DEVIATION_GROUPS = {K_rew.DEV_HIP: ("hip_yaw", "hip_roll", "shoulder_pitch", "elbow"),
                    K_rew.DEV_ARMS: ("waist_roll", "waist_pitch", "shoulder_yaw", "wrist"),
                    K_rew.DEV_WAIST_YAW: ("waist_yaw",)}  # fmt: skip
"""Joint-name fragments of each joint-deviation term (the release's); hip pitch, knee, ankle and shoulder roll
are in none, so the WBC may squat and swing its arms' roll freely."""
METRIC_NAMES = ("lin_vel_err", "ang_vel_err", "height_err", "interaction_force")
FAILURE_NAMES = ("fell", "object_lost", "diverged", "overflow")
WBC_HEIGHT_RANGE = CommandConfig().height
"""The WBC's height command range: the carry env's height commands are clamped into it."""


def _site(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)


def _body(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def _sphere_or_capsule_sizes(model: mujoco.MjModel, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(radius, half-length) of each geom, half-length 0 for a sphere; the fall check knows no other shape."""
    kinds = model.geom_type[geoms]
    allowed = (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE)
    if not np.isin(kinds, allowed).all():
        bad = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) for g in geoms[~np.isin(kinds, allowed)]]
        raise ValueError(f"the fall check handles sphere and capsule robot geoms only; {bad} are neither")
    capsule = kinds == mujoco.mjtGeom.mjGEOM_CAPSULE
    return model.geom_size[geoms, 0].copy(), np.where(capsule, model.geom_size[geoms, 1], 0.0)


def _sole_points(model: mujoco.MjModel, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Each foot's colliders as spheres in its body's frame: (2, K, 3) centres and (2, K) radii."""
    feet = [collider_spheres(model, b) for b in bodies]
    if len({len(r) for _, r in feet}) != 1 or not len(feet[0][1]):
        raise ValueError(f"the feet have {[len(r) for _, r in feet]} collider points; both need the same, at least one")
    return np.stack([p for p, _ in feet]), np.stack([r for _, r in feet])


def _by_name_fragment(names: list[str], values: dict[str, float], default: float) -> np.ndarray:
    """Per joint name, the value of the first fragment of `values` found in it, else `default`."""
    return np.array([next((v for f, v in values.items() if f in n), default) for n in names], dtype=np.float64)


def _lowest_sole_point(
    model: mujoco.MjModel,
    d: mujoco.MjData,
    qpos: np.ndarray,
    bodies: list[int],
    points: np.ndarray,
    radii: np.ndarray,
) -> float:
    """z of the lowest point of the feet's collider spheres at `qpos` (native MuJoCo kinematics in `d`)."""
    d.qpos[:] = qpos
    mujoco.mj_kinematics(model, d)
    return min(float(((d.xpos[b] + points[f] @ d.xmat[b].reshape(3, 3).T)[:, 2] - radii[f]).min())
               for f, b in enumerate(bodies))  # fmt: skip


def scaled_reset_lift(
    model: mujoco.MjModel, scale: tuple[float, float], bodies: list[int], points: np.ndarray, radii: np.ndarray
) -> float:
    """How far a reset that scales the keyframe's joints must raise the root so that no foot starts inside the
    ground, m: the deepest sole point over every combination of the scale's two ends on the leg joints the keyframe
    bends (both legs alike), against the keyframe's own lowest point."""
    key = model.key_qpos[0]
    bent = {side: [model.jnt_qposadr[j] for j in range(model.njnt) if model.joint(j).name.startswith(side)
                   and any(f in model.joint(j).name for f in ("hip", "knee", "ankle"))
                   and key[model.jnt_qposadr[j]] != 0.0] for side in ("left_", "right_")}  # fmt: skip
    d = mujoco.MjData(model)
    ground = _lowest_sole_point(model, d, key, bodies, points, radii)
    lowest = ground
    for ends in itertools.product(scale, repeat=len(bent["left_"])):
        q = key.copy()
        for adr in bent.values():
            q[adr] = key[adr] * np.asarray(ends)
        lowest = min(lowest, _lowest_sole_point(model, d, q, bodies, points, radii))
    return ground - lowest


class ColaEnv:
    """Batched env over `cfg.num_envs` worlds. `step(actions)` → (obs TensorDict, reward, done, extras)."""

    def __init__(self, cfg: TaskConfig, scene: Scene | None = None):
        if scene is not None and scene.config != cfg.scene:
            raise ValueError(f"the scene was built from {scene.config}, the task asks for {cfg.scene}")
        self.cfg = cfg
        self.scene = scene or build_scene(cfg.scene)
        batched = RANDOMIZED_FIELDS if cfg.randomization.physics else ()
        self.world = World(self.scene, WorldConfig(num_worlds=cfg.num_envs, device=cfg.device,
                           decimation=cfg.decimation, nconmax=cfg.nconmax, njmax=cfg.njmax,
                           capture=cfg.capture, batched_fields=batched))  # fmt: skip
        self.num_envs, self.device = cfg.num_envs, self.world.device
        self.torch_device = torch.device("cuda" if self.device == "cuda" else self.device)
        m = self.scene.model
        self.dt = m.opt.timestep * cfg.decimation
        self.max_episode_length = int(round(cfg.terminations.episode_seconds / self.dt))
        self.has_object = int(self.scene.has_object)
        self._layout(m)
        self._allocate()
        self._graphs: list = [None, None]
        self._extras = self._make_extras()
        self._base_given = False
        self.world.pre_physics.append(self._launch_support)
        self.world.post_physics.append(self._launch_interaction_force)
        self.world.randomize.append(self._launch_randomize)
        with wp.ScopedDevice(self.device):
            wp.launch(K_cmd.init_rng, self.num_envs, inputs=[cfg.seed], outputs=[self.rng])
        self.reset()

    # -- set-up ----------------------------------------------------------------------------------------
    def _layout(self, m: mujoco.MjModel) -> None:
        cfg = self.cfg
        self.joint_names = [m.joint(m.actuator_trnid[i, 0]).name for i in range(m.nu)]
        default = m.key_qpos[0, 7 : 7 + NUM_JOINTS].copy()
        kp = m.actuator_gainprm[:, 0]
        effort = m.actuator_forcerange[:, 1]
        self.default_pose = default
        self.action_scale = cfg.action_scale * effort / kp
        rng = m.jnt_range[1 : 1 + NUM_JOINTS]
        mid, half = rng.mean(1), (rng[:, 1] - rng[:, 0]) / 2
        self.soft_lo, self.soft_hi = mid - 0.9 * half, mid + 0.9 * half
        names = self.joint_names
        group_of = {f: group for group, fragments in DEVIATION_GROUPS.items() for f in fragments}
        self.deviation_group = _by_name_fragment(names, group_of, 0).astype(np.int32)
        self.ankle_joint = _by_name_fragment(names, dict.fromkeys(ANKLE_JOINTS, 1), 0).astype(np.int32)
        self.velocity_limit = _by_name_fragment(names, VELOCITY_LIMITS, DEFAULT_VELOCITY_LIMIT)
        self._physics_layout(m)
        self.sites = wp.vec4i(*(_site(m, s) for s in ("left_foot", "right_foot", *GRASP_SITES)))
        self.hand_bodies = wp.vec2i(*(_body(m, b) for b in PALM_BODIES))
        self.knee_bodies = wp.vec2i(_body(m, "left_knee_link"), _body(m, "right_knee_link"))
        self.foot_bodies = [_body(m, b) for b in FOOT_BODIES]
        self.sole_points, self.sole_radius = _sole_points(m, self.foot_bodies)
        scale = cfg.resets.joint_scale
        self.reset_lift = 0.0 if scale is None else scaled_reset_lift(m, scale, self.foot_bodies, self.sole_points,
                                                                      self.sole_radius)  # fmt: skip
        robot = m.body_rootid[m.geom_bodyid] == _body(m, "pelvis")
        feet = np.isin(m.geom_bodyid, self.foot_bodies)
        self.body_geoms = np.flatnonzero(robot & ~feet & (m.geom_contype != 0)).astype(np.int32)
        self.body_geom_radius, self.body_geom_half_length = _sphere_or_capsule_sizes(m, self.body_geoms)
        self.ground = self._ground()
        self.tiles = self._tiles()
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_kinematics(m, d)
        # the pelvis is level and heads +x at the keyframe: world offsets are pelvis-frame offsets
        self.grasp_default = np.array([d.site_xpos[_site(m, s)] - d.qpos[:3] for s in GRASP_SITES])
        self.grasp_quat_default = np.array([np.r_[d.xquat[_body(m, b)][1:], d.xquat[_body(m, b)][0]]
                                            for b in PALM_BODIES])  # fmt: skip
        self.nominal_height = float(d.qpos[2])
        self.reset_end = wp.vec3(*(self.scene.robot_end - d.qpos[:3]))  # the object's origin about the root
        self.height_offset = float(-self.grasp_default[:, 2].mean())  # pelvis height minus grasp height
        if self.has_object:
            self.obj_body, self.support_body = _body(m, "object"), _body(m, "support")
            j0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINTS[0])
            self.obj_first_joint = j0
            sj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "support_free")
            self.support_qpos, self.support_qvel = int(m.jnt_qposadr[sj]), int(m.jnt_dofadr[sj])
            self.obj_first_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object_box0")
        else:
            self.obj_body = self.support_body = -1
            self.obj_first_joint = self.support_qpos = self.support_qvel = 0
            self.obj_first_geom = 0

    def _ground(self) -> K_common.Ground:
        """The ground as the kernels read it (the soles' planes' own where they have one: one copy of the heights)."""
        if self.world.sole_planes is not None:
            return self.world.sole_planes.ground
        sc = self.cfg.scene
        slope_tan = float(np.tan(np.deg2rad(sc.slope_deg))) if sc.terrain == "slope" else 0.0
        return K_common.make_ground(self.scene.grid, sc.slope_start, slope_tan, self.world.device)

    def _tiles(self) -> "K_cur.Tiles | None":
        grid = self.scene.grid
        if grid is None:
            return None
        t = K_cur.Tiles()
        t.origin, t.size, t.levels, t.columns = wp.vec2(*grid.origin), grid.tile_size, grid.levels, len(grid.types)
        return t

    def _physics_layout(self, m: mujoco.MjModel) -> None:
        """What domain randomization draws from: the robot's bodies and geoms, the ground, nominal values."""
        pelvis = _body(m, "pelvis")
        self.robot_bodies = np.flatnonzero(m.body_rootid == pelvis).astype(np.int32)
        robot_geoms = np.flatnonzero((m.body_rootid[m.geom_bodyid] == pelvis) & (m.geom_contype != 0))
        names = ("floor", "slope", "terrain")
        ground = [g for g in (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names) if g >= 0]
        self.friction_geoms = np.r_[robot_geoms, ground, self.scene.sole_planes[:, 1]].astype(np.int32)
        self.torso_body = _body(m, "torso_link")
        self.nominal_kp = m.actuator_gainprm[:, 0].copy()
        self.nominal_kd = -m.actuator_biasprm[:, 2].copy()

    def _allocate(self) -> None:
        cfg, n, dev = self.cfg, self.num_envs, self.torch_device
        L = cfg.history

        def z(*shape, dtype=torch.float32):
            return torch.zeros(*shape, dtype=dtype, device=dev)

        f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=dev)  # noqa: E731
        self.t_actions, self.t_last, self.t_prev, self.t_base_action = z(n, 29), z(n, 29), z(n, 29), z(n, 29)
        self.t_default, self.t_scale = f32(self.default_pose), f32(self.action_scale)
        self.t_deviation_group = torch.as_tensor(self.deviation_group, device=dev)
        self.t_soft_lo, self.t_soft_hi = f32(self.soft_lo), f32(self.soft_hi)
        self.t_ankle_joint = torch.as_tensor(self.ankle_joint, device=dev)
        self.t_velocity_limit = f32(self.velocity_limit)
        self.reward_names = RewardWeights.names()
        self.t_weights = f32(self._weights())
        self.rng = wp.zeros(n, dtype=wp.uint32, device=self.device)
        self.t_goal, self.t_applied = z(n, 4), z(n, 4)
        self.t_ee_target, self.t_ee_goal = z(n, 2, 7), z(n, 2, 7)
        self.t_step = z(n, dtype=torch.int32)
        # the step counter's value when the current episode began: 0, but a trainer may start episodes at random steps
        self.t_start_step = z(n, dtype=torch.int32)
        self.t_grasp_default, self.t_grasp_quat_default = f32(self.grasp_default), f32(self.grasp_quat_default)
        self.t_fresh = torch.ones(n, dtype=torch.int32, device=dev)
        self.t_terms, self.t_reward = z(n, K_rew.NUM_TERMS), z(n)
        self.t_ep_sums, self.t_ep_done_sums = z(n, K_rew.NUM_TERMS), z(n, K_rew.NUM_TERMS)
        self.t_metric_sums, self.t_metrics_done = z(n, K_met.NUM_METRICS), z(n, K_met.NUM_METRICS)
        self.t_terminated, self.t_truncated = z(n, dtype=torch.int32), z(n, dtype=torch.int32)
        self.t_failures = z(n, len(FAILURE_NAMES), dtype=torch.int32)
        num_stats = K_rew.NUM_TERMS + K_met.NUM_METRICS + len(FAILURE_NAMES) + 1
        self.t_step_sums, self.t_stats = z(num_stats), z(num_stats)
        self.t_body_contact = z(n, dtype=torch.int32)
        # domain randomization
        rz, mdl = cfg.randomization, self.scene.model
        self.t_delay, self.t_push_timer = z(n, dtype=torch.int32), z(n, dtype=torch.int32)
        self.t_set_yaw = z(n)
        self.t_level, self.t_level_mean = z(n, dtype=torch.int32), z(1)
        self.t_action_ring = z(n, rz.action_delay + 1, NUM_JOINTS)
        self.delay_head = wp.zeros(1, dtype=int, device=self.device)
        noise = K_obs.policy_noise_scales(NUM_JOINTS) if rz.obs_noise else [0.0] * K_obs.POLICY_FRAME
        self.t_obs_noise = f32(noise)
        self.t_friction_geoms = torch.as_tensor(self.friction_geoms, device=dev)
        self.t_robot_bodies = torch.as_tensor(self.robot_bodies, device=dev)
        self.t_nominal_friction = f32(mdl.geom_friction)
        self.t_nominal_mass, self.t_nominal_inertia = f32(mdl.body_mass), f32(mdl.body_inertia)
        self.t_nominal_ipos = f32(mdl.body_ipos)
        self.t_nominal_kp, self.t_nominal_kd = f32(self.nominal_kp), f32(self.nominal_kd)
        self.physics_ranges = self._physics_ranges()
        self.t_body_geoms = torch.as_tensor(self.body_geoms, device=dev)
        self.t_sole_points, self.t_sole_radius = f32(self.sole_points), f32(self.sole_radius)
        self.t_body_geom_radius = f32(self.body_geom_radius)
        self.t_body_geom_half_length = f32(self.body_geom_half_length)
        # derived state, by name (torch tensors `robot_<field>` / `carry_<field>`, warp structs over them)
        self.robot_state = self._struct(K_state.RobotState, "robot", {
            "lin_vel": (3,), "ang_vel": (3,), "ang_vel_b": (3,), "gravity_b": (3,), "torso_gravity_b": (3,),
            "height": (), "foot_pos": (2, 3), "foot_vel": (2, 3), "foot_contact": (2,), "foot_clearance": (2,),
            "foot_height": (2,), "air_time": (2,), "contact_time": (2,), "landing_air_time": (2,),
            "swing_reached": (2,), "knee_pos": (2, 3), "foot_forward_b": (2, 3), "grasp_pos": (2, 3),
            "grasp_quat": (2, 4)})  # fmt: skip
        self.carry_state = self._struct(K_state.CarryState, "carry", {
            "robot_end": (3,), "human_end": (3,), "com": (3,), "quat": (4,), "com_vel": (3,), "ang_vel": (3,),
            "support_vel": (3,), "support_yaw_rate": (), "force": (3,), "force_sum": (3,)})  # fmt: skip
        self.t_carry_quat[:, 3] = 1.0
        # support body (simulated human)
        s = cfg.support
        self.t_base_gains = f32([s.vel_kp, s.vel_ki, s.vel_kd, s.height_kp, s.height_kd, s.yaw_kp, s.yaw_kd,
                                 s.level_kp, s.level_kd])  # fmt: skip
        self.t_gains = self.t_base_gains.repeat(n, 1)
        self.support_state = self._struct(K_sup.SupportState, "support", {
            "vel_ref": (2,), "integ": (2,), "prev_vel": (2,), "acc": (2,), "height_ref": (), "yaw_ref": (),
            "effort": ()})  # fmt: skip
        self.support_limits = K_sup.SupportLimits()
        for name in ("force_cap", "integral_cap", "vel_slew", "vel_deadband", "lift_cap", "height_slew", "yaw_cap",
                     "level_cap"):  # fmt: skip
            setattr(self.support_limits, name, float(getattr(s, name)))
        self.support_limits.acc_alpha = float(np.exp(-2 * np.pi * s.acc_cutoff * self.scene.model.opt.timestep))
        self.t_obj_length, self.t_obj_mass, self.t_load_share = z(n), z(n), z(n)
        sc = self.scene
        if self.has_object:
            lengths = np.array([[o.length] for o in sc.objects])
            self.t_mass_props = f32(np.hstack([sc.mass_props, lengths]))
            self.t_boxes = f32(sc.boxes)
            rs, fixed = cfg.resets, (1.0, 1.0)
            mass = [rs.object_mass_range or (o.mass_range if rs.randomize_object else fixed) for o in sc.objects]
            size = [o.size_range if rs.randomize_object else fixed for o in sc.objects]
            self.t_obj_ranges = f32([[*m_, *s_] for m_, s_ in zip(mass, size, strict=True)])
            self.t_object_of_world = torch.arange(n, device=dev, dtype=torch.int32) % len(sc.objects)
        # observations
        self.policy_dim = L * K_obs.POLICY_FRAME + K_obs.COMMAND_DIM
        self.priv_dim = L * K_obs.PRIV_FRAME + K_obs.PRIV_TAIL
        self.t_policy_frame, self.t_priv_frame = z(n, K_obs.POLICY_FRAME), z(n, K_obs.PRIV_FRAME)
        self.t_policy_ring, self.t_priv_ring = z(n, L, K_obs.POLICY_FRAME), z(n, L, K_obs.PRIV_FRAME)
        self.head = wp.zeros(1, dtype=int, device=self.device)
        self.command_view = self._command_view()
        # warp views, made once
        self.wv = {k[2:]: wp.from_torch(v) for k, v in vars(self).items()
                   if k.startswith("t_") and isinstance(v, torch.Tensor)}  # fmt: skip
        for k in ("ee_target", "ee_goal"):
            self.wv[k] = wp.from_torch(getattr(self, "t_" + k), dtype=wp.transform)
        self.wv["grasp_default"] = wp.from_torch(self.t_grasp_default, dtype=wp.vec3)
        for k in ("nominal_friction", "nominal_inertia", "nominal_ipos", "sole_points"):
            self.wv[k] = wp.from_torch(getattr(self, "t_" + k), dtype=wp.vec3)
        self.wv["grasp_quat_default"] = wp.from_torch(self.t_grasp_quat_default, dtype=wp.quat)
        self.wv["applied_vel"] = wp.array(ptr=self.t_applied.data_ptr(), dtype=wp.vec2, shape=(n,),
                                          strides=(16,), device=self.device)  # fmt: skip
        self.wv["applied_height"] = wp.array(ptr=self.t_applied.data_ptr() + 12, dtype=float, shape=(n,),
                                             strides=(16,), device=self.device)  # fmt: skip
        self.wv["applied_wz"] = wp.array(ptr=self.t_applied.data_ptr() + 8, dtype=float, shape=(n,),
                                         strides=(16,), device=self.device)  # fmt: skip
        # Two observation buffers, written by alternate steps (each its own captured graph): rsl-rl keeps a
        # reference to the observations an action was computed from and copies them into its storage only
        # after the next env.step, so the step must not overwrite them in place.
        self._obs_sets = [self._obs_buffers() for _ in range(2)]
        self._obs_views = [{k: wp.from_torch(t) for k, t in td.items()} for td in self._obs_sets]
        self._cur = 0
        self.teacher_history: int | None = None
        self.teacher_command_view: K_obs.CommandView | None = None

    def _physics_ranges(self) -> K_rand.PhysicsRanges:
        rz, out = self.cfg.randomization, K_rand.PhysicsRanges()
        for name, flag in (("friction", "use_friction"), ("mass_scale", "use_mass"), ("torso_mass", "use_torso_mass"),
                           ("gain_scale", "use_gains")):  # fmt: skip
            r = getattr(rz, name)
            setattr(out, name, wp.vec2(*(r or (1.0, 1.0))))
            setattr(out, flag, int(r is not None))
        out.torso_com = float(rz.torso_com)
        return out

    def _struct(self, cls, prefix: str, shapes: dict[str, tuple[int, ...]]):
        """A warp struct of per-world arrays, each a view of a torch tensor `t_<prefix>_<field>` (vector fields
        as warp vectors or quaternions, int32 where the struct says so)."""
        n, dev, out = self.num_envs, self.torch_device, cls()
        for name, shape in shapes.items():
            dtype = cls.vars[name].type.dtype
            is_int = dtype == wp.int32
            t = torch.zeros(n, *shape, dtype=torch.int32 if is_int else torch.float32, device=dev)
            setattr(self, f"t_{prefix}_{name}", t)
            setattr(out, name, wp.from_torch(t, dtype=dtype))
        return out

    def _command_view(self, height_command: str | None = None) -> K_obs.CommandView:
        """What the policy's command tail shows, by task and mode (see `K_obs.CommandView`); `height_command`
        overrides the config's (the teacher's view during distillation)."""
        cfg, view = self.cfg, K_obs.CommandView()
        height_command = height_command or cfg.height_command
        carry = bool(self.has_object)
        view.show_velocity = int(not carry or cfg.mode == "leader")
        view.show_ee = int(not carry)
        view.world_frame = int(carry)
        if not carry:
            view.height_source = K_obs.HEIGHT_FROM_GOAL
        elif cfg.mode == "leader":
            view.height_source = K_obs.HEIGHT_FROM_CARRY_GOAL
        else:
            view.height_source = K_obs.HEIGHT_FROM_OBJECT if height_command == "object" else K_obs.HEIGHT_NOMINAL
        view.height_offset, view.nominal_height = self.height_offset, self.nominal_height
        view.height_range = wp.vec2(*WBC_HEIGHT_RANGE)
        return view

    def _obs_buffers(self) -> TensorDict:
        n, dev = self.num_envs, self.torch_device
        groups = {"policy": self.policy_dim, "critic": K_obs.CRITIC_DIM}
        if self.has_object:
            groups["privileged"] = self.priv_dim
        if self.cfg.gait_period > 0:
            groups["gait"] = K_obs.GAIT_DIM
        return TensorDict({k: torch.zeros(n, d, device=dev) for k, d in groups.items()}, batch_size=[n], device=dev)

    def _weights(self) -> list[float]:
        rw = self.cfg.rewards
        off = WBC_ONLY if self.has_object else CARRY_ONLY
        return [0.0 if name in off else v for name, v in zip(rw.names(), rw.values(), strict=True)]

    # -- launches ----------------------------------------------------------------------------------------
    def _launch_support(self) -> None:
        if not self.has_object:
            return
        sc, v, d = self.cfg.scene, self.wv, self.world.data
        g = float(-self.scene.model.opt.gravity[2])
        wp.launch(K_sup.support_wrench, self.num_envs, inputs=[
            d.qpos, d.qvel, self.support_qpos, self.support_qvel, self.support_body,
            float(self.scene.model.opt.timestep), g, v["gains"], self.support_limits, float(sc.support_mass),
            v["obj_mass"], v["load_share"], v["applied_vel"], v["applied_height"], v["applied_wz"], self.ground,
            self.support_state], outputs=[d.xfrc_applied])  # fmt: skip

    def _launch_interaction_force(self) -> None:
        if not self.has_object:
            return
        d = self.world.data
        wp.launch(K_state.accumulate_interaction_force, self.num_envs, inputs=[
            d.xfrc_applied, d.qacc, self.support_body, self.support_qvel, float(self.cfg.scene.support_mass),
            float(-self.scene.model.opt.gravity[2]), self.carry_state])  # fmt: skip

    def _launch_randomize(self, mask: wp.array) -> None:
        cfg, v, d, m = self.cfg, self.wv, self.world.data, self.world.model
        rz = cfg.randomization
        root = wp.vec3(rz.root_position, rz.root_yaw, rz.root_velocity) if not self.has_object else wp.vec3(0.0)
        scale = wp.vec2(*(cfg.resets.joint_scale or (1.0, 1.0)))
        wp.launch(K_reset.randomize_robot, self.num_envs, inputs=[mask, self.rng, cfg.resets.joint_noise, scale,
                  self.reset_lift, NUM_JOINTS, root, d.qpos, d.qvel, v["fresh"]])  # fmt: skip
        wp.launch(K_rand.draw_delays, self.num_envs, inputs=[mask, self.rng, rz.action_delay, v["delay"]])
        if rz.physics:
            wp.launch(K_rand.randomize_physics, self.num_envs, inputs=[
                mask, self.rng, self.physics_ranges, v["friction_geoms"], v["robot_bodies"], self.torso_body,
                v["nominal_friction"], v["nominal_mass"], v["nominal_inertia"], v["nominal_ipos"], v["nominal_kp"],
                v["nominal_kd"], m.geom_friction, m.body_mass, m.body_inertia, m.body_ipos, m.actuator_gainprm,
                m.actuator_biasprm])  # fmt: skip
        if self.has_object:
            sp = cfg.support
            wp.launch(K_reset.randomize_object, self.num_envs, inputs=[
                mask, self.rng, v["boxes"], v["mass_props"], v["obj_ranges"],
                v["object_of_world"], self.obj_body, self.obj_first_geom, self.obj_first_joint, self.support_qpos,
                wp.vec3(*self.scene.robot_end), v["base_gains"],
                wp.vec2(*sp.gain_range), d.qpos, m.body_mass, m.body_inertia, m.body_ipos, m.body_pos, m.geom_size,
                m.geom_pos, m.geom_rbound, m.geom_aabb, m.jnt_pos, v["obj_length"], v["obj_mass"], v["load_share"],
                v["gains"], self.support_state, self.carry_state.force_sum])  # fmt: skip
            if rz.root_yaw > 0:
                wp.launch(K_rand.yaw_carry_set, self.num_envs, inputs=[mask, self.rng, rz.root_yaw,
                          self.support_qpos, d.qpos, v["set_yaw"], self.support_state.yaw_ref])  # fmt: skip
        if self.tiles is not None:  # last: the set is drawn (and turned) about the origin, then moved onto its tile
            support = self.support_qpos if self.has_object else -1
            wp.launch(K_cur.place_on_tiles, self.num_envs, inputs=[mask, self.tiles, self.ground, v["level"], support,
                      d.qpos, self.support_state.height_ref])  # fmt: skip

    def _post_physics(self) -> None:
        cfg, v, d = self.cfg, self.wv, self.world.data
        n, tc = self.num_envs, cfg.terminations
        wp.launch(K_state.derive_state, n, inputs=[
            d.qpos, d.qvel, d.xpos, d.xquat, d.xipos, d.site_xpos, self.sites, self.hand_bodies, self.knee_bodies,
            wp.vec2i(*self.foot_bodies), self.torso_body, v["sole_points"], v["sole_radius"], self.obj_body,
            self.support_qpos, self.support_qvel, cfg.decimation, self.dt, self.ground, v["obj_length"], v["fresh"],
            self.robot_state, self.carry_state])  # fmt: skip
        if tc.body_contact:
            wp.launch(K_term.flag_grounded_bodies, (n, len(self.body_geoms)), inputs=[
                d.geom_xpos, d.geom_xmat, v["body_geoms"], v["body_geom_radius"], v["body_geom_half_length"],
                self.ground], outputs=[v["body_contact"]])  # fmt: skip
        wp.launch(K_term.check_terminations, n, inputs=[
            self.robot_state, self.carry_state, self.world.bad, v["body_contact"], v["step"], self.max_episode_length,
            tc.min_base_height, float(np.cos(tc.max_tilt)), float(np.cos(tc.max_object_tilt)), tc.max_end_drop,
            self.has_object], outputs=[v["terminated"], v["truncated"], self.world.reset_mask,
            v["failures"]])  # fmt: skip
        wp.launch(K_rew.compute_rewards, n, inputs=[
            d.qpos, d.qvel, d.qacc, d.actuator_force, self.robot_state, self.carry_state, v["grasp_default"],
            v["grasp_quat_default"], v["goal"], v["applied"], v["ee_goal"], v["last"], v["prev"], v["default"],
            v["deviation_group"], v["ankle_joint"], v["soft_lo"], v["soft_hi"], v["velocity_limit"], v["terminated"],
            v["weights"], self.dt, self.has_object, v["step"], float(self.cfg.gait_period)],
            outputs=[v["terms"], v["reward"], v["ep_sums"]])  # fmt: skip
        wp.launch(K_met.accumulate_metrics, n, inputs=[d.qpos, self.robot_state, self.carry_state, v["goal"],
                  self.has_object], outputs=[v["metric_sums"]])  # fmt: skip
        self._close_episodes()

    def _close_episodes(self) -> None:
        v, mask = self.wv, self.world.reset_mask
        if self.tiles is not None:
            wp.launch(K_cur.update_levels, self.num_envs, inputs=[mask, self.rng, self.tiles, self.world.data.qpos,
                      v["goal"], v["step"], v["start_step"], self.dt], outputs=[v["level"]])  # fmt: skip
            wp.launch(K_met.zero_stats, 1, outputs=[v["level_mean"]])
            wp.launch(K_cur.mean_level, self.num_envs, inputs=[v["level"]], outputs=[v["level_mean"]])
        lived = [mask, v["step"], v["start_step"]]
        wp.launch(K_met.close_episodes, (self.num_envs, K_rew.NUM_TERMS),
                  inputs=[*lived, self.dt, v["ep_sums"]], outputs=[v["ep_done_sums"]])  # fmt: skip
        wp.launch(K_met.close_episodes, (self.num_envs, K_met.NUM_METRICS),
                  inputs=[*lived, 1.0, v["metric_sums"]], outputs=[v["metrics_done"]])  # fmt: skip
        wp.launch(K_met.start_next_episodes_at_zero, self.num_envs, inputs=[mask], outputs=[v["start_step"]])
        wp.launch(K_met.zero_stats, self.t_step_sums.shape[0], outputs=[v["step_sums"]])
        wp.launch(K_met.accumulate_stats, self.num_envs, inputs=[mask, v["ep_done_sums"], v["metrics_done"],
                  v["failures"]], outputs=[v["step_sums"]])  # fmt: skip
        wp.launch(K_met.finalize_stats, self.t_step_sums.shape[0], inputs=[v["step_sums"]], outputs=[v["stats"]])

    def _begin_episodes(self, out: dict[str, wp.array]) -> None:
        """After the masked reset: actions cleared, commands (resampled for reset worlds), pushes, then
        observations."""
        cfg, v, d, c = self.cfg, self.wv, self.world.data, self.cfg.commands
        n, mask = self.num_envs, self.world.reset_mask
        wp.launch(K_act.clear_actions, (n, NUM_JOINTS), inputs=[mask], outputs=[v["last"], v["prev"]])
        wp.launch(K_cmd.sample_commands, n, inputs=[
            self.rng, mask, max(int(round(c.goal_period / self.dt)), 2), wp.vec2(*c.vx), wp.vec2(*c.vy),
            wp.vec2(*c.wz), wp.vec2(*c.height), c.standing_fraction, c.applied_noise, c.ee_cube, c.ee_cone,
            c.ee_slerp_rate, v["step"], v["set_yaw"]], outputs=[v["goal"], v["applied"], v["ee_target"],
            v["ee_goal"]])  # fmt: skip
        rz = cfg.randomization
        if not self.has_object and rz.push_velocity > 0:
            steps = wp.vec2(*(np.asarray(rz.push_interval) / self.dt))
            wp.launch(K_rand.kick_bases, n, inputs=[self.rng, mask, rz.push_velocity, steps, v["push_timer"],
                      d.qvel])  # fmt: skip
        if not self.has_object and cfg.pushes.max_force > 0:
            wp.launch(K_reset.push_hands, n, inputs=[self.rng, cfg.pushes.probability, cfg.pushes.max_force,
                      self.hand_bodies], outputs=[d.xfrc_applied])  # fmt: skip
        self._observe(mask, out)

    def _observe(self, mask: wp.array, out: dict[str, wp.array]) -> None:
        """Observation frames → history rings → the observation buffers `out` (one of the two sets)."""
        v, d, n, L = self.wv, self.world.data, self.num_envs, self.cfg.history
        wp.launch(K_obs.policy_frame, n, inputs=[d.qpos, d.qvel, v["default"], v["last"], self.rng, v["obs_noise"]],
                  outputs=[v["policy_frame"]])  # fmt: skip
        wp.launch(K_hist.push_and_read, (n, K_obs.POLICY_FRAME), inputs=[v["policy_frame"], mask, self.head],
                  outputs=[v["policy_ring"], out["policy"]])  # fmt: skip
        wp.launch(K_obs.command_tail, n, inputs=[d.qpos, v["goal"], v["ee_goal"], self.carry_state.com,
                  self.command_view, self.ground, L * K_obs.POLICY_FRAME], outputs=[out["policy"]])  # fmt: skip
        if self.has_object:
            wp.launch(K_obs.privileged_frame, n, inputs=[d.qpos, self.carry_state, v["fresh"],
                      self.reset_end, self.world.model.body_ipos, self.obj_body, v["set_yaw"]],
                      outputs=[v["priv_frame"]])  # fmt: skip
            wp.launch(K_hist.push_and_read, (n, K_obs.PRIV_FRAME), inputs=[v["priv_frame"], mask, self.head],
                      outputs=[v["priv_ring"], out["privileged"]])  # fmt: skip
            wp.launch(K_obs.privileged_tail, n, inputs=[d.qpos, v["obj_mass"], v["obj_length"], v["applied"],
                      L * K_obs.PRIV_FRAME], outputs=[out["privileged"]])  # fmt: skip
        if self.teacher_history is not None:
            skip, frames = (L - self.teacher_history) * K_obs.POLICY_FRAME, self.teacher_history * K_obs.POLICY_FRAME
            wp.launch(K_obs.copy_newest_frames, (n, frames), inputs=[out["policy"], skip],
                      outputs=[out["teacher_policy"]])  # fmt: skip
            wp.launch(K_obs.command_tail, n, inputs=[d.qpos, v["goal"], v["ee_goal"], self.carry_state.com,
                      self.teacher_command_view, self.ground, frames], outputs=[out["teacher_policy"]])  # fmt: skip
        wp.launch(K_obs.critic_extras, n, inputs=[d.qpos, d.qvel, self.robot_state, self.carry_state, self.has_object,
                  v["fresh"], self.ground], outputs=[out["critic"]])  # fmt: skip
        if self.cfg.gait_period > 0:
            wp.launch(K_obs.gait_clock, n, inputs=[v["step"], self.dt, float(self.cfg.gait_period)],
                      outputs=[out["gait"]])  # fmt: skip
        wp.launch(K_hist.advance_head, 1, inputs=[self.head, L])

    def _step_body(self, out: dict[str, wp.array]) -> None:
        v, d = self.wv, self.world.data
        wp.launch(K_act.apply_actions, (self.num_envs, NUM_JOINTS), inputs=[
            v["actions"], v["base_action"], self.cfg.action_clip, v["scale"], v["default"], v["action_ring"],
            v["delay"], self.delay_head, v["fresh"]], outputs=[v["last"], v["prev"], d.ctrl])  # fmt: skip
        wp.launch(K_hist.advance_head, 1, inputs=[self.delay_head, self.cfg.randomization.action_delay + 1])
        self.world.physics()
        self._post_physics()
        self.world.reset_masked(refresh=False)
        self._begin_episodes(out)

    def _reset_body(self, out: dict[str, wp.array]) -> None:
        self.wv["step"].zero_()
        self.wv["start_step"].zero_()
        self.world.reset_masked()
        self._begin_episodes(out)

    # -- public API ---------------------------------------------------------------------------------------
    def reset(self) -> TensorDict:
        """Resets every world (episode counters, commands and histories too); returns the observations."""
        self.world.reset_mask.fill_(1)
        nxt = 1 - self._cur
        with wp.ScopedDevice(self.device):
            self._reset_body(self._obs_views[nxt])
        self._cur = nxt
        return self.obs

    def step(self, actions: torch.Tensor, base_actions: torch.Tensor | None = None
             ) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:  # fmt: skip
        """One policy step for every world; finished worlds are reset inside the same graph.

        `base_actions` (a frozen base policy's actions, residual stage) are added before clipping; the
        rsl-rl residual model adds its base itself and passes none.
        """
        shape = (self.num_envs, NUM_JOINTS)
        if actions.shape != shape or (base_actions is not None and base_actions.shape != shape):
            got = tuple(actions.shape) if actions.shape != shape else tuple(base_actions.shape)
            raise ValueError(f"actions must have shape {shape}, got {got}")
        self.t_actions.copy_(actions)
        if base_actions is not None:
            self.t_base_action.copy_(base_actions)
            self._base_given = True
        elif self._base_given:
            self.t_base_action.zero_()
            self._base_given = False
        nxt = 1 - self._cur
        if self._graphs[nxt] is None and self.cfg.capture:
            self._graphs[nxt] = self._capture(nxt)
        views = self._obs_views[nxt]
        self.world.replay(self._graphs[nxt], lambda: self._step_body(views))
        self._cur = nxt
        return self.obs, self.t_reward, self.world.reset_mask_t, self.extras()

    def rollout_steps(self, seconds: float) -> int:
        """`seconds` as a count of control steps; at least one, since a shorter rollout measures nothing (an
        evaluation of it would read zeros)."""
        steps = int(round(seconds / self.dt))
        if steps < 1:
            raise ValueError(f"a rollout of {seconds:g} s is shorter than one control step ({self.dt:g} s)")
        return steps

    @property
    def obs(self) -> TensorDict:
        """The observation groups of the last step (or reset), as device tensors."""
        return self._obs_sets[self._cur]

    @property
    def obs_buffers(self) -> tuple[TensorDict, TensorDict]:
        """Both observation buffer sets; steps write them in turn and `obs` is the latest."""
        return self._obs_sets[0], self._obs_sets[1]

    def set_terrain_levels(self, levels: torch.Tensor | np.ndarray) -> None:
        """Gives every world its terrain level (a resumed curriculum) and resets every world onto its tile there."""
        if self.tiles is None:
            raise ValueError(f"terrain levels need a tiled terrain; this env's is {self.cfg.scene.terrain!r}")
        lv = torch.as_tensor(np.asarray(levels))
        if lv.shape != (self.num_envs,) or lv.is_floating_point():
            raise ValueError(f"terrain levels must be {self.num_envs} integers, got {tuple(lv.shape)} {lv.dtype}")
        low, high = int(lv.min()), int(lv.max())
        if low < 0 or high >= self.tiles.levels:
            raise ValueError(f"terrain levels must lie in 0..{self.tiles.levels - 1}, got {low}..{high}")
        self.t_level.copy_(lv.to(self.torch_device, torch.int32))
        self.t_level_mean.fill_(float(lv.double().mean()))
        self.reset()

    def add_teacher_policy(self, history: int, height_command: str = "object") -> None:
        """Adds the group "teacher_policy" to both buffer sets, written by every step: the newest `history` frames of
        the policy group and the command as the teacher saw it in its own stage (a follower teacher's height
        entry is the object's, where the student's is nominal). Call before the first step; resets the env."""
        if self._graphs != [None, None]:
            raise RuntimeError("add_teacher_policy must come before the first step (the step graphs are captured)")
        if not 1 <= history <= self.cfg.history:
            raise ValueError(f"teacher history {history} must be between 1 and the env's {self.cfg.history}")
        self.teacher_history = history
        self.teacher_command_view = self._command_view(height_command)
        width = history * K_obs.POLICY_FRAME + K_obs.COMMAND_DIM
        for td, views in zip(self._obs_sets, self._obs_views, strict=True):
            td["teacher_policy"] = torch.zeros(self.num_envs, width, device=self.torch_device)
            views["teacher_policy"] = wp.from_torch(td["teacher_policy"])
        self.reset()

    def add_obs_group(self, name: str, view: Callable[[TensorDict], torch.Tensor]) -> None:
        """Adds a group that is a view of the others (e.g. a shorter history), to both buffer sets."""
        for td in self._obs_sets:
            td[name] = view(td)

    def _capture(self, which: int):
        """Compiles every kernel (a step on saved state), restores that state, then captures the step that
        writes observation set `which`."""
        views = self._obs_views[which]
        saved = self.snapshot()
        with wp.ScopedDevice(self.device):
            self._step_body(views)
        self.restore(saved)
        return self.world.capture(lambda: self._step_body(views))

    WORLD_STATE = ("qpos", "qvel", "ctrl", "xfrc_applied", "qacc_warmstart", "xpos", "xquat", "xipos", "site_xpos",
                   "geom_xpos", "geom_xmat", "cvel", "cdof_dot")  # fmt: skip
    """The MJWarp Data fields a snapshot keeps: the state, the solver's warm start, and what is read before
    the next physics step recomputes it (body poses: support wrench, viewer; cvel, cdof_dot: MJWarp's step)."""

    def snapshot(self) -> dict[str, torch.Tensor]:
        """Device copies of every task array, the worlds' state, the RNG and the history head."""
        saved = {k: t.clone() for k, t in vars(self).items() if k.startswith("t_") and isinstance(t, torch.Tensor)}
        for k in self.WORLD_STATE:
            saved["world." + k] = wp.to_torch(getattr(self.world.data, k)).clone()
        for k in self.world.batched:  # per-world model fields drawn at reset
            saved["model." + k] = wp.to_torch(getattr(self.world.model, k)).clone()
        saved["rng"], saved["head"] = wp.to_torch(self.rng).clone(), wp.to_torch(self.head).clone()
        saved["delay_head"] = wp.to_torch(self.delay_head).clone()
        for i, td in enumerate(self._obs_sets):
            saved[f"obs{i}"] = td.clone()
        saved["cur"] = torch.tensor(self._cur)
        return saved

    def restore(self, saved: dict[str, torch.Tensor]) -> None:
        """Puts a `snapshot` back in place (the captured graphs keep reading the same memory)."""
        for k, t in saved.items():
            if k.startswith("t_"):
                getattr(self, k).copy_(t)
            elif k.startswith("world."):
                wp.to_torch(getattr(self.world.data, k[6:])).copy_(t)
            elif k.startswith("model."):
                wp.to_torch(getattr(self.world.model, k[6:])).copy_(t)
            elif k.startswith("obs"):
                self._obs_sets[int(k[3:])].update_(t)
        wp.to_torch(self.rng).copy_(saved["rng"])
        wp.to_torch(self.head).copy_(saved["head"])
        wp.to_torch(self.delay_head).copy_(saved["delay_head"])
        self._cur = int(saved["cur"])

    def extras(self) -> dict:
        """time_outs (int32 per world), `episode` statistics and `num_finished`: views made once, no work per step.

        `episode` holds, over the episodes that ended at the latest step where any ended, the mean rate of
        every reward term (per second), the paper's metrics (means over the episode) and the share of
        episodes that ended by each failure; `num_finished` counts the episodes that ended this step.
        """
        return self._extras

    def _make_extras(self) -> dict:
        stats, names = self.t_stats, []
        names += [f"rew_{n}" if self.t_weights[i] != 0 else None for i, n in enumerate(self.reward_names)]
        names += [f"metric_{n}" if self.has_object or n != "interaction_force" else None for n in METRIC_NAMES]
        names += [f"term_{n}" for n in FAILURE_NAMES]
        episode = {name: stats[i] for i, name in enumerate(names) if name is not None}
        if self.tiles is not None:
            episode["terrain_level"] = self.t_level_mean[0]  # the mean level over all worlds, every step
        return {"time_outs": self.t_truncated, "episode": episode, "num_finished": stats[-1]}

    @property
    def observation_dims(self) -> dict[str, int]:
        """Width of every observation group."""
        return {k: int(v.shape[1]) for k, v in self.obs.items()}
