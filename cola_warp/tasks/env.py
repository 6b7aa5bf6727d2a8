"""The env: task kernels wired around the MJWarp worlds into one captured step graph.

Step order (all on device, one graph launch; two captured graphs alternate so that each step writes the
other of two observation buffer sets): actions → [support wrench → physics] × decimation →
derived state → rewards → terminations → metrics → close finished episodes → masked reset →
commands → observation frames → history rings. Every array is allocated once here; torch tensors are
views of the warp arrays (or the other way round), so rsl-rl reads the env's memory directly.
"""

from collections.abc import Callable

import mujoco
import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

from cola_warp.assets.scene import FOOT_BODIES, OBJECT_JOINTS, PALM_BODIES, Scene, build_scene
from cola_warp.kernels import actions as K_act
from cola_warp.kernels import commands as K_cmd
from cola_warp.kernels import history as K_hist
from cola_warp.kernels import metrics as K_met
from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import resets as K_reset
from cola_warp.kernels import rewards as K_rew
from cola_warp.kernels import state as K_state
from cola_warp.kernels import support as K_sup
from cola_warp.kernels import terminations as K_term
from cola_warp.tasks.config import CARRY_ONLY, WBC_ONLY, RewardWeights, TaskConfig
from cola_warp.world import World, WorldConfig

NUM_JOINTS = 29
BASE_DIM = 15
METRIC_NAMES = ("lin_vel_err", "ang_vel_err", "height_err", "interaction_force")
FAILURE_NAMES = ("fell", "object_lost", "diverged")


def _site(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)


def _body(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


class ColaEnv:
    """Batched env over `cfg.num_envs` worlds. `step(actions)` → (obs TensorDict, reward, done, extras)."""

    def __init__(self, cfg: TaskConfig, scene: Scene | None = None):
        if scene is not None and scene.config != cfg.scene:
            raise ValueError(f"the scene was built from {scene.config}, the task asks for {cfg.scene}")
        self.cfg = cfg
        self.scene = scene or build_scene(cfg.scene)
        self.world = World(self.scene, WorldConfig(num_worlds=cfg.num_envs, device=cfg.device,
                           decimation=cfg.decimation, nconmax=cfg.nconmax, njmax=cfg.njmax,
                           capture=cfg.capture))  # fmt: skip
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
        self.sites = wp.vec4i(*(_site(m, s) for s in ("left_foot", "right_foot", "left_palm", "right_palm")))
        self.hand_bodies = wp.vec2i(*(_body(m, b) for b in PALM_BODIES))
        self.foot_bodies = [_body(m, b) for b in FOOT_BODIES]
        robot = m.body_rootid[m.geom_bodyid] == _body(m, "pelvis")
        feet = np.isin(m.geom_bodyid, self.foot_bodies)
        self.illegal_contact_geoms = (robot & ~feet & (m.geom_contype != 0)).astype(np.int32)
        sc = cfg.scene
        slope_tan = np.tan(np.deg2rad(sc.slope_deg)) if sc.terrain == "slope" else 0.0
        self.slope = wp.vec2(1.0, float(slope_tan))
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_kinematics(m, d)
        palms = [d.site_xpos[_site(m, s)] - d.qpos[:3] for s in ("left_palm", "right_palm")]
        self.palm_default = np.array(palms)  # pelvis is level and heading +x at the keyframe
        if self.has_object:
            self.obj_body, self.support_body = _body(m, "object"), _body(m, "support")
            j0 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINTS[0])
            self.obj_first_joint, self.obj_slide_dof = j0, int(m.jnt_dofadr[j0])
            sj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "support_free")
            self.support_qpos, self.support_qvel = int(m.jnt_qposadr[sj]), int(m.jnt_dofadr[sj])
            self.obj_first_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object_box0")
        else:
            self.obj_body = self.support_body = -1
            self.obj_first_joint = self.obj_slide_dof = self.support_qpos = self.support_qvel = 0
            self.obj_first_geom = 0

    def _allocate(self) -> None:
        cfg, n, dev = self.cfg, self.num_envs, self.torch_device
        L = cfg.history

        def z(*shape, dtype=torch.float32):
            return torch.zeros(*shape, dtype=dtype, device=dev)

        def w(t, dtype=None):
            return wp.from_torch(t, dtype=dtype) if dtype else wp.from_torch(t)

        f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=dev)  # noqa: E731
        self.t_actions, self.t_last, self.t_prev, self.t_base_action = z(n, 29), z(n, 29), z(n, 29), z(n, 29)
        self.t_default, self.t_scale = f32(self.default_pose), f32(self.action_scale)
        self.t_soft_lo, self.t_soft_hi = f32(self.soft_lo), f32(self.soft_hi)
        weights = self._weights()
        self.reward_names = RewardWeights.names()
        self.t_weights = f32(weights)
        self.rng = wp.zeros(n, dtype=wp.uint32, device=self.device)
        self.t_goal, self.t_applied = z(n, 4), z(n, 4)
        self.t_ee_target, self.t_ee_goal = z(n, 2, 7), z(n, 2, 7)
        self.t_step = z(n, dtype=torch.int32)
        self.t_base = z(n, BASE_DIM)
        self.t_foot_pos, self.t_foot_vel, self.t_palm_rel = z(n, 2, 3), z(n, 2, 3), z(n, 2, 3)
        self.t_palm_default = f32(self.palm_default)
        self.t_obj_pose, self.t_obj_quat, self.t_obj_vel = z(n, 3, 3), z(n, 4), z(n, 2, 3)
        self.t_obj_quat[:, 3] = 1.0
        self.t_fresh = torch.ones(n, dtype=torch.int32, device=dev)
        self.t_air = z(n, 2)
        self.t_terms, self.t_reward = z(n, K_rew.NUM_TERMS), z(n)
        self.t_ep_sums, self.t_ep_done_sums = z(n, K_rew.NUM_TERMS), z(n, K_rew.NUM_TERMS)
        self.t_metric_sums, self.t_metrics_done = z(n, K_met.NUM_METRICS), z(n, K_met.NUM_METRICS)
        self.t_terminated, self.t_truncated = z(n, dtype=torch.int32), z(n, dtype=torch.int32)
        self.t_failures = z(n, 3, dtype=torch.int32)
        num_stats = K_rew.NUM_TERMS + K_met.NUM_METRICS + len(FAILURE_NAMES) + 1
        self.t_step_sums, self.t_stats = z(num_stats), z(num_stats)
        self.t_body_contact = z(n, dtype=torch.int32)
        self.t_illegal_geoms = torch.as_tensor(self.illegal_contact_geoms, device=dev)
        # support body (simulated human)
        s = cfg.support
        self.t_base_gains = f32([s.vel_kp, s.vel_ki, s.vel_kd, s.height_kp, s.height_kd, s.yaw_kp, s.yaw_kd,
                               s.level_kp, s.level_kd])  # fmt: skip
        self.t_gains = self.t_base_gains.repeat(n, 1)
        self.t_effort, self.t_yaw_ref = z(n), z(n)
        self.t_integ, self.t_prev_vel, self.t_acc = z(n, 2), z(n, 2), z(n, 2)
        self.t_obj_length, self.t_obj_mass = z(n), z(n)
        sc = self.scene
        if self.has_object:
            lengths = np.array([[o.length] for o in sc.objects])
            self.t_mass_props = f32(np.hstack([sc.mass_props, lengths]))
            self.t_boxes = f32(sc.boxes)
            self.t_obj_ranges = f32([[*o.mass_range, *o.size_range] for o in sc.objects])
            self.t_object_of_world = torch.arange(n, device=dev, dtype=torch.int32) % len(sc.objects)
        # observations
        self.policy_dim = L * K_obs.POLICY_FRAME + K_obs.COMMAND_DIM
        self.priv_dim = L * K_obs.PRIV_FRAME + K_obs.PRIV_TAIL
        self.t_policy_frame, self.t_priv_frame = z(n, K_obs.POLICY_FRAME), z(n, K_obs.PRIV_FRAME)
        self.t_policy_ring, self.t_priv_ring = z(n, L, K_obs.POLICY_FRAME), z(n, L, K_obs.PRIV_FRAME)
        self.head = wp.zeros(1, dtype=int, device=self.device)
        # warp views, made once
        self.wv = {k[2:]: w(v) for k, v in vars(self).items() if k.startswith("t_") and isinstance(v, torch.Tensor)}
        for k, dt in (("ee_target", wp.transform), ("ee_goal", wp.transform), ("foot_pos", wp.vec3),
                      ("foot_vel", wp.vec3), ("palm_rel", wp.vec3), ("palm_default", wp.vec3),
                      ("obj_pose", wp.vec3), ("obj_quat", wp.quat), ("obj_vel", wp.vec3), ("integ", wp.vec2),
                      ("prev_vel", wp.vec2), ("acc", wp.vec2)):  # fmt: skip
            self.wv[k] = w(getattr(self, "t_" + k), wp.transform if dt is wp.transform else dt)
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
        self._obs_views = [{k: w(t) for k, t in td.items()} for td in self._obs_sets]
        self._cur = 0

    def _obs_buffers(self) -> TensorDict:
        n, dev = self.num_envs, self.torch_device
        groups = {"policy": self.policy_dim, "critic": K_obs.CRITIC_DIM}
        if self.has_object:
            groups["privileged"] = self.priv_dim
        return TensorDict({k: torch.zeros(n, d, device=dev) for k, d in groups.items()}, batch_size=[n], device=dev)

    def _weights(self) -> list[float]:
        rw = self.cfg.rewards
        off = (WBC_ONLY + ("track_lin_vel", "track_ang_vel")) if self.has_object else CARRY_ONLY
        return [0.0 if name in off else v for name, v in zip(rw.names(), rw.values(), strict=True)]

    # -- launches ----------------------------------------------------------------------------------------
    def _launch_support(self) -> None:
        if not self.has_object:
            return
        s, v, d = self.cfg.support, self.wv, self.world.data
        g = float(-self.scene.model.opt.gravity[2])
        wp.launch(K_sup.support_wrench, self.num_envs, inputs=[
            d.qpos, d.qvel, self.support_qpos, self.support_qvel, self.support_body,
            float(self.scene.model.opt.timestep), g, v["gains"], wp.vec3(s.force_cap, s.lift_cap, s.yaw_cap),
            s.acc_filter, float(self.cfg.scene.support_mass), d.xipos, self.obj_body, v["obj_mass"], s.load_share,
            v["applied_vel"], v["applied_height"], v["applied_wz"], v["integ"], v["prev_vel"], v["acc"],
            v["yaw_ref"], v["effort"], d.xfrc_applied])  # fmt: skip

    def _launch_randomize(self, mask: wp.array) -> None:
        cfg, v, d, m = self.cfg, self.wv, self.world.data, self.world.model
        wp.launch(K_reset.randomize_robot, self.num_envs, inputs=[mask, self.rng, cfg.resets.joint_noise,
                  NUM_JOINTS, d.qpos, v["fresh"], v["air"]])  # fmt: skip
        if self.has_object:
            sp = cfg.support
            wp.launch(K_reset.randomize_object, self.num_envs, inputs=[
                mask, self.rng, int(cfg.resets.randomize_object), v["boxes"], v["mass_props"], v["obj_ranges"],
                v["object_of_world"], self.obj_body, self.obj_first_geom, self.obj_first_joint, self.support_qpos,
                wp.vec3(*self.scene.robot_end), v["base_gains"],
                wp.vec2(*sp.gain_range), d.qpos, m.body_mass, m.body_inertia, m.body_ipos, m.body_pos, m.geom_size,
                m.geom_pos, m.geom_rbound, m.geom_aabb, m.jnt_pos, v["obj_length"], v["obj_mass"],
                v["gains"], v["integ"], v["prev_vel"], v["acc"], v["yaw_ref"], v["effort"]])  # fmt: skip

    def _post_physics(self) -> None:
        cfg, v, d = self.cfg, self.wv, self.world.data
        n, tc = self.num_envs, cfg.terminations
        wp.launch(K_state.derive_state, n, inputs=[
            d.qpos, d.qvel, d.xpos, d.xquat, d.site_xpos, d.qfrc_passive, d.qfrc_constraint, self.sites,
            self.obj_body, self.support_qvel, self.obj_slide_dof, self.dt, self.slope, v["obj_length"], v["fresh"]],
            outputs=[v["base"], v["foot_pos"], v["foot_vel"], v["palm_rel"], v["obj_pose"], v["obj_quat"],
                     v["obj_vel"]])  # fmt: skip
        wp.launch(K_rew.compute_rewards, n, inputs=[
            d.qpos, d.qacc, d.actuator_force, v["base"], v["foot_pos"], v["foot_vel"], v["palm_rel"],
            v["palm_default"], v["obj_pose"], v["obj_vel"], v["goal"], v["applied"], v["ee_goal"], v["last"],
            v["prev"], v["default"], v["soft_lo"], v["soft_hi"], v["weights"], self.dt, self.slope, self.has_object],
            outputs=[v["air"], v["terms"], v["reward"], v["ep_sums"]])  # fmt: skip
        if tc.body_contact:
            con = d.contact
            wp.launch(K_term.flag_body_contacts, d.naconmax, inputs=[d.nacon, con.geom, con.dist, con.worldid,
                      v["illegal_geoms"]], outputs=[v["body_contact"]])  # fmt: skip
        wp.launch(K_term.check_terminations, n, inputs=[
            v["base"], v["obj_pose"], v["obj_quat"], self.world.bad, v["body_contact"], v["step"],
            self.max_episode_length,
            tc.min_base_height, float(np.cos(tc.max_tilt)), float(np.cos(tc.max_object_tilt)), tc.max_end_drop,
            self.has_object], outputs=[v["terminated"], v["truncated"], self.world.reset_mask,
            v["failures"]])  # fmt: skip
        wp.launch(K_met.accumulate_metrics, n, inputs=[d.qpos, v["base"], v["obj_pose"], v["goal"], self.has_object],
                  outputs=[v["metric_sums"]])  # fmt: skip
        self._close_episodes()

    def _close_episodes(self) -> None:
        v, mask = self.wv, self.world.reset_mask
        wp.launch(K_met.close_episodes, (self.num_envs, K_rew.NUM_TERMS),
                  inputs=[mask, v["step"], self.dt, v["ep_sums"]], outputs=[v["ep_done_sums"]])  # fmt: skip
        wp.launch(K_met.close_episodes, (self.num_envs, K_met.NUM_METRICS),
                  inputs=[mask, v["step"], 1.0, v["metric_sums"]], outputs=[v["metrics_done"]])  # fmt: skip
        wp.launch(K_met.zero_stats, self.t_step_sums.shape[0], outputs=[v["step_sums"]])
        wp.launch(K_met.accumulate_stats, self.num_envs, inputs=[mask, v["ep_done_sums"], v["metrics_done"],
                  v["failures"]], outputs=[v["step_sums"]])  # fmt: skip
        wp.launch(K_met.finalize_stats, self.t_step_sums.shape[0], inputs=[v["step_sums"]], outputs=[v["stats"]])

    def _begin_episodes(self, out: dict[str, wp.array]) -> None:
        """After the masked reset: commands (resampled for reset worlds), pushes, then observations."""
        cfg, v, d, c = self.cfg, self.wv, self.world.data, self.cfg.commands
        n, mask = self.num_envs, self.world.reset_mask
        wp.launch(K_cmd.sample_commands, n, inputs=[
            self.rng, mask, max(int(round(c.goal_period / self.dt)), 2), wp.vec2(*c.vx), wp.vec2(*c.vy),
            wp.vec2(*c.wz), wp.vec2(*c.height), c.standing_fraction, c.applied_noise, c.ee_cube, c.ee_cone,
            c.ee_slerp_rate, v["step"]], outputs=[v["goal"], v["applied"], v["ee_target"], v["ee_goal"]])  # fmt: skip
        if not self.has_object and cfg.pushes.max_force > 0:
            wp.launch(K_reset.push_hands, n, inputs=[self.rng, cfg.pushes.probability, cfg.pushes.max_force,
                      self.hand_bodies], outputs=[d.xfrc_applied])  # fmt: skip
        self._observe(mask, out)

    def _observe(self, mask: wp.array, out: dict[str, wp.array]) -> None:
        """Observation frames → history rings → the observation buffers `out` (one of the two sets)."""
        v, d, n, L = self.wv, self.world.data, self.num_envs, self.cfg.history
        show_goal = int(not self.has_object or self.cfg.mode == "leader")
        wp.launch(K_obs.policy_frame, n, inputs=[d.qpos, d.qvel, v["default"], v["last"]],
                  outputs=[v["policy_frame"]])  # fmt: skip
        wp.launch(K_hist.push_and_read, (n, K_obs.POLICY_FRAME), inputs=[v["policy_frame"], mask, self.head],
                  outputs=[v["policy_ring"], out["policy"]])  # fmt: skip
        wp.launch(K_obs.command_tail, n, inputs=[v["goal"], v["ee_goal"], show_goal, int(not self.has_object),
                  L * K_obs.POLICY_FRAME], outputs=[out["policy"]])  # fmt: skip
        if self.has_object:
            wp.launch(K_obs.privileged_frame, n, inputs=[d.qpos, v["obj_pose"], v["obj_quat"], v["obj_vel"],
                      v["fresh"], wp.vec3(*self.scene.robot_end)],
                      outputs=[v["priv_frame"]])  # fmt: skip
            wp.launch(K_hist.push_and_read, (n, K_obs.PRIV_FRAME), inputs=[v["priv_frame"], mask, self.head],
                      outputs=[v["priv_ring"], out["privileged"]])  # fmt: skip
            wp.launch(K_obs.privileged_tail, n, inputs=[v["obj_mass"], v["obj_length"], v["applied"],
                      L * K_obs.PRIV_FRAME], outputs=[out["privileged"]])  # fmt: skip
        wp.launch(K_obs.critic_extras, n, inputs=[d.qpos, d.qvel, v["base"], v["foot_pos"], v["air"], v["fresh"],
                  self.slope], outputs=[out["critic"]])  # fmt: skip
        wp.launch(K_hist.advance_head, 1, inputs=[self.head, L])

    def _step_body(self, out: dict[str, wp.array]) -> None:
        v, d = self.wv, self.world.data
        wp.launch(K_act.apply_actions, (self.num_envs, NUM_JOINTS), inputs=[
            v["actions"], v["base_action"], self.cfg.action_clip, v["scale"], v["default"]],
            outputs=[v["last"], v["prev"], d.ctrl])  # fmt: skip
        self.world.physics()
        self._post_physics()
        self.world.reset_masked(refresh=False)
        self._begin_episodes(out)

    def _reset_body(self, out: dict[str, wp.array]) -> None:
        self.wv["step"].zero_()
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

    @property
    def obs(self) -> TensorDict:
        """The observation groups of the last step (or reset), as device tensors."""
        return self._obs_sets[self._cur]

    @property
    def obs_buffers(self) -> tuple[TensorDict, TensorDict]:
        """Both observation buffer sets; steps write them in turn and `obs` is the latest."""
        return self._obs_sets[0], self._obs_sets[1]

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
        saved["rng"], saved["head"] = wp.to_torch(self.rng).clone(), wp.to_torch(self.head).clone()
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
            elif k.startswith("obs"):
                self._obs_sets[int(k[3:])].update_(t)
        wp.to_torch(self.rng).copy_(saved["rng"])
        wp.to_torch(self.head).copy_(saved["head"])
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
        return {"time_outs": self.t_truncated, "episode": episode, "num_finished": stats[-1]}

    @property
    def observation_dims(self) -> dict[str, int]:
        """Width of every observation group."""
        return {k: int(v.shape[1]) for k, v in self.obs.items()}
