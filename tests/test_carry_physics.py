"""Physical facts of the carry task, each worked out independently: by native MuJoCo, by hand, or by a sweep."""

import mujoco
import numpy as np
import pytest
import torch
import warp as wp
from conftest import flat_ground, foot_geoms, hold_commands, lowest_point, make_env

from cola_warp.assets.scene import OBJECT_JOINTS
from cola_warp.kernels import rewards as K_rew
from cola_warp.kernels import state as K_state
from cola_warp.kernels import support as K_sup
from cola_warp.tasks.config import PushConfig, RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import NUM_JOINTS, ColaEnv

N = 2


def _anchored_steps(env: ColaEnv, steps: int, applied_vx: float | None = None, whole_robot: bool = False) -> None:
    """Steps with zero actions, the robot's pelvis held where it was at reset (the arms and legs stay PD-driven;
    `whole_robot`: every robot joint held too)."""
    nq, nv = (7 + NUM_JOINTS, 6 + NUM_JOINTS) if whole_robot else (7, 6)
    anchor = env.world.qpos[:, :nq].clone()
    for _ in range(steps):
        env.world.qpos[:, :nq] = anchor
        env.world.qvel[:, :nv] = 0.0
        if applied_vx is not None:
            env.t_applied[:, 0] = applied_vx
        _, _, done, _ = env.step(torch.zeros(N, 29))
        assert not done.any()


@pytest.mark.parametrize("obj", ["box", "stretcher"])
def test_the_coupling_is_not_rigid(obj, scenes):
    """Robot held still (every joint), the human commanded 0.15 m below the grasp: the human end follows it down
    while the robot's stays, so the object's ends differ by at least 0.10 m."""
    scene = scenes(obj)
    env = make_env(obj, scene=scene, decimation=1, commands=hold_commands(float(scene.robot_end[2]) - 0.15))
    env.reset()
    _anchored_steps(env, int(2.5 / env.dt), whole_robot=True)
    drop = env.t_carry_robot_end[:, 2] - env.t_carry_human_end[:, 2]
    assert torch.all(drop >= 0.10), drop


def test_interaction_force_is_the_joint_force_of_native_mujoco(scenes):
    """Robot anchored, the human pushing forward against its force cap (6 m/s asked: the P term alone exceeds the
    cap at the lowest gain draw): the reading equals MuJoCo's own force of
    the support body on the object (cfrc_int of the object after mj_rnePostConstraint) on the same state."""
    scene = scenes("box")
    env = make_env("box", scene=scene, decimation=1)
    env.reset()
    _anchored_steps(env, int(3.0 / env.dt), applied_vx=6.0)  # the reference slews at 2 m/s²
    anchor = env.world.qpos[:, :7].clone()
    env.world.qpos[:, :7], env.world.qvel[:, :6] = anchor, 0.0
    qpos, qvel = env.world.qpos[0].clone().numpy(), env.world.qvel[0].clone().numpy()
    warm = wp.to_torch(env.world.data.qacc_warmstart)[0].clone().numpy()
    env.t_applied[:, 0] = 6.0
    env.step(torch.zeros(N, 29))
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warm
    d.ctrl[:] = env.world.ctrl[0].numpy()
    d.xfrc_applied[:] = env.world.xfrc_applied[0].numpy()  # the wrench the support kernel applied in that step
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)
    native = d.cfrc_int[scene.body("object")][3:5]
    reading = env.t_carry_force[0, :2].numpy()
    assert np.linalg.norm(d.xfrc_applied[scene.body("support")][:2]) == pytest.approx(100.0, rel=0.01)  # at the cap
    assert np.linalg.norm(reading - native) < 0.05 * np.linalg.norm(native)
    assert np.linalg.norm(native) > 80.0


def test_applied_velocity_is_tracked_in_the_world_frame_with_a_yawed_object():
    """Hands and object yawed by 90°: an applied velocity along world +x gives a force along world +x, and an
    object moving along world +x at that velocity earns the full tracking reward."""
    yaw = np.pi / 2
    qpos = np.array([[0.0, 0.0, 0.8, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]], np.float32)
    lim = K_sup.SupportLimits()
    for k, v in dict(force_cap=100.0, integral_cap=15.0, vel_slew=2.0, vel_deadband=0.0, acc_alpha=0.0,
                     lift_cap=300.0, height_slew=0.2, yaw_cap=10.0, level_cap=10.0).items():  # fmt: skip
        setattr(lim, k, v)
    state = K_sup.SupportState()
    for name in ("vel_ref", "integ", "prev_vel", "acc"):
        setattr(state, name, wp.array(np.array([[0.5, 0.0]] if name == "vel_ref" else [[0.0, 0.0]], np.float32),
                                      dtype=wp.vec2, device="cpu"))  # fmt: skip
    for name, v in (("height_ref", 0.8), ("yaw_ref", yaw), ("effort", 0.0)):
        setattr(state, name, wp.array([v], dtype=float, device="cpu"))
    gains = wp.array(np.array([[30, 0, 0, 800, 35, 40, 4, 100, 5]], np.float32), dtype=float, device="cpu")
    xfrc = wp.zeros((1, 1), dtype=wp.spatial_vector, device="cpu")
    one = lambda v: wp.array([v], dtype=float, device="cpu")  # noqa: E731
    wp.launch(K_sup.support_wrench, 1, inputs=[
        wp.array(qpos, dtype=float, device="cpu"), wp.zeros((1, 6), dtype=float, device="cpu"), 0, 0, 0, 0.005, 9.81,
        gains, lim, 3.0, one(8.0), one(0.5), wp.array([[0.5, 0.0]], dtype=wp.vec2, device="cpu"), one(0.8), one(0.0),
        flat_ground(), state], outputs=[xfrc], device="cpu")  # fmt: skip
    f = xfrc.numpy()[0, 0]
    assert f[0] == pytest.approx(30 * 0.5, rel=1e-4) and abs(f[1]) < 1e-4
    # the reward: the object's centre of mass moving at the applied velocity, whatever the object's heading
    n = 1
    robot = K_state.RobotState()
    for name, var in K_state.RobotState.vars.items():
        setattr(robot, name, wp.zeros((n, 2) if var.type.ndim == 2 else n, dtype=var.type.dtype, device="cpu"))
    carry = K_state.CarryState()
    for name in K_state.CarryState.vars:
        dtype = K_state.CarryState.vars[name].type.dtype
        setattr(carry, name, wp.zeros(n, dtype=dtype, device="cpu"))
    carry.com_vel = wp.array([[0.5, 0.0, 0.0]], dtype=wp.vec3, device="cpu")
    carry.quat = wp.array([[0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]], dtype=wp.quat, device="cpu")
    weights = np.zeros(K_rew.NUM_TERMS, np.float32)
    weights[K_rew.TERM["obj_lin_vel"]] = 1.0
    terms = wp.zeros((n, K_rew.NUM_TERMS), dtype=float, device="cpu")
    z = lambda *s: wp.zeros(s, dtype=float, device="cpu")  # noqa: E731
    wp.launch(K_rew.compute_rewards, n, inputs=[
        wp.array(np.c_[qpos, np.zeros((1, 29))], dtype=float, device="cpu"), z(1, 35), z(1, 35), z(1, 29), robot,
        carry, wp.zeros(2, dtype=wp.vec3, device="cpu"), wp.zeros(2, dtype=wp.quat, device="cpu"), z(1, 4),
        wp.array([[0.5, 0.0, 0.0, 0.8]], dtype=float, device="cpu"), wp.zeros((1, 2), dtype=wp.transform, device="cpu"),
        z(1, 29), z(1, 29), z(29), wp.zeros(29, dtype=int, device="cpu"), wp.zeros(29, dtype=wp.int32, device="cpu"),
        z(29), z(29), z(29), wp.zeros(1, dtype=wp.int32, device="cpu"), wp.array(weights, dtype=float, device="cpu"),
        1.0, 1, wp.zeros(1, dtype=int, device="cpu"), 0.0],
        outputs=[terms, z(1), z(1, K_rew.NUM_TERMS)], device="cpu")  # fmt: skip
    assert terms.numpy()[0, K_rew.TERM["obj_lin_vel"]] == pytest.approx(1.0)


def _squat_poses(model: mujoco.MjModel, knees: np.ndarray) -> np.ndarray:
    """Keyframe qpos with the legs folded (knee k, ankle -min(k/2, 0.85), hip pitch keeping the pelvis level) and the
    pelvis lowered until the lowest foot point touches the floor: flat-foot squats from standing down."""
    out = []
    for k in knees:
        q = model.key_qpos[0].copy()
        ankle = -min(k / 2, 0.85)
        for side in ("left", "right"):
            for joint, v in (("hip_pitch", -k - ankle), ("knee", k), ("ankle_pitch", ankle)):
                q[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{joint}_joint")]] = v
        d = mujoco.MjData(model)
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        q[2] -= min(lowest_point(model, d, g) for g in foot_geoms(model))
        out.append(q)
    return np.array(out)


def test_height_reward_peaks_at_the_commanded_height():
    """Over flat-foot squats at rest, the stage-1 reward's maximum sits at the commanded pelvis height, for
    commands across the WBC's range (the default-pose term this replaced put it near standing)."""
    knees = np.linspace(0.0, 2.2, 56)
    env = ColaEnv(stage_config("wbc", num_envs=len(knees), resets=ResetConfig(joint_noise=0.0),
                               pushes=PushConfig(max_force=0.0), randomization=RandomizationConfig.off()))  # fmt: skip
    poses = _squat_poses(env.scene.model, knees)
    heights = poses[:, 2]
    assert heights.min() < 0.44 and heights.max() > 0.77
    for command in (0.45, 0.55, 0.65, 0.75, 0.85, 0.9):
        env.reset()
        env.world.qpos.copy_(torch.as_tensor(poses, dtype=torch.float32))
        env.world.qvel.zero_()
        env.t_goal.copy_(torch.tensor([0.0, 0.0, 0.0, command]).expand_as(env.t_goal))
        env.t_ee_goal.zero_()
        env.t_ee_goal[..., 6] = 1.0
        with wp.ScopedDevice(env.device):
            env.world.refresh_kinematics()
            env._post_physics()
        total = env.t_terms.sum(dim=1).numpy()
        best = heights[int(np.argmax(total))]
        want = min(command, heights.max())
        assert abs(best - want) <= 0.03, (command, best)


def test_interaction_force_reading_replaces_the_weld_rows(scenes):
    """The old reading (passive + constraint forces on the object's slides) counts the palm welds' rows too; the new
    one is the joint force alone. With the human pushing at its cap against an anchored robot they differ."""
    scene = scenes("box")
    env = make_env("box", scene=scene, decimation=1)
    env.reset()
    _anchored_steps(env, int(1.0 / env.dt), applied_vx=4.0)
    m = scene.model
    slide = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINTS[0])]
    old = (wp.to_torch(env.world.data.qfrc_passive)[0, slide] + env.world.qfrc_constraint[0, slide]).item()
    new = env.t_carry_force[0, 0].item()
    assert new > 60.0, new
    assert abs(old - new) > 0.3 * new, (old, new)
