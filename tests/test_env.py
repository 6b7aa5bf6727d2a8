"""Env behaviour: shapes, modes, determinism, NaN isolation, config errors, time-outs, a limp robot falls."""

import dataclasses

import numpy as np
import pytest
import torch
from conftest import OBJECT_NAMES, make_env

from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import rewards as K_rew
from cola_warp.tasks.config import (
    CommandConfig,
    PushConfig,
    RandomizationConfig,
    ResetConfig,
    RewardWeights,
    TaskConfig,
    TerminationConfig,
    carry_config,
    stage_config,
)
from cola_warp.tasks.env import ColaEnv

N = 2


@pytest.fixture(scope="module")
def leader(scenes):
    return make_env("box", scene=scenes("box"), mode="leader", seed=3)


def _zero():
    return torch.zeros(N, 29)


def test_observation_shapes(leader):
    obs = leader.reset()
    L = leader.cfg.history
    assert obs["policy"].shape == (N, L * K_obs.POLICY_FRAME + K_obs.COMMAND_DIM)
    assert obs["privileged"].shape == (N, L * K_obs.PRIV_FRAME + K_obs.PRIV_TAIL)
    assert obs["critic"].shape == (N, K_obs.CRITIC_DIM)
    obs, rew, done, extras = leader.step(_zero())
    assert rew.shape == (N,) and done.shape == (N,)
    assert extras["time_outs"].shape == (N,)
    for v in obs.values():
        assert torch.isfinite(v).all()
    assert leader.observation_dims["policy"] == obs["policy"].shape[1]
    with pytest.raises(ValueError, match="actions must have shape"):
        leader.step(torch.zeros(N, 3))


def test_leader_and_follower_command(leader, scenes):
    """Leader: the goal's velocities in the robot's heading frame, its height as a pelvis height. Follower:
    zero velocities and a valid height: the object's height plus the keyframe offset (teacher), or the nominal
    pelvis height (student), inside the WBC's command range."""
    leader.reset()
    obs, *_ = leader.step(_zero())
    tail = obs["policy"][:, -K_obs.COMMAND_DIM :]
    torch.testing.assert_close(tail[:, :3], leader.t_goal[:, :3], atol=0.02, rtol=0.05)  # the robot faces +x
    torch.testing.assert_close(tail[:, 3], (leader.t_goal[:, 3] + leader.height_offset).clamp(0.45, 0.9))
    cmd = CommandConfig(vx=(0.2, 0.5), vy=(0.1, 0.2), wz=(0.1, 0.3), height=(0.6, 0.6), standing_fraction=0.0)
    for height_command in ("object", "nominal"):
        follower = make_env("box", scene=scenes("box"), mode="follower", commands=cmd, height_command=height_command)
        for _ in range(3):
            obs, *_ = follower.step(_zero())
        tail = obs["policy"][:, -K_obs.COMMAND_DIM :]
        assert torch.all(tail[:, :3] == 0)
        assert torch.all(follower.t_goal[:, 0] > 0)  # the goal exists, it is only hidden
        want = follower.t_carry_com[:, 2] + follower.height_offset if height_command == "object" else None
        if want is None:
            assert torch.allclose(tail[:, 3], torch.full((N,), follower.nominal_height))
        else:
            torch.testing.assert_close(tail[:, 3], want.clamp(0.45, 0.9))
        assert torch.all((tail[:, 3] >= 0.45) & (tail[:, 3] <= 0.9))
    assert abs(follower.nominal_height - 0.78) < 0.01  # the release's masked height command


def _rollout(env, steps, plant=None):
    env.reset()
    out = []
    g = torch.Generator().manual_seed(0)
    for k in range(steps):
        a = 0.3 * torch.randn(N, 29, generator=g)
        if plant is not None and k == plant:
            env.world.qpos[1, 10] = float("nan")
        obs, rew, done, extras = env.step(a)
        out.append((obs["policy"].clone(), obs["privileged"].clone(), rew.clone(), done.clone()))
    return out


def test_same_seed_same_rollout(scenes):
    a = make_env("box", scene=scenes("box"), seed=11)
    b = make_env("box", scene=scenes("box"), seed=11)
    ra, rb = _rollout(a, 6), _rollout(b, 6)
    for xa, xb in zip(ra, rb, strict=True):
        for ta, tb in zip(xa, xb, strict=True):
            assert torch.equal(ta, tb)


def test_nan_world_is_reset_and_isolated(scenes):
    ref = make_env("box", scene=scenes("box"), seed=5)
    bad = make_env("box", scene=scenes("box"), seed=5)
    r_ref = _rollout(ref, 3)
    before = bad.t_failures.clone()
    assert before.sum() == 0
    bad.reset()
    g = torch.Generator().manual_seed(0)
    for k in range(3):
        a = 0.3 * torch.randn(N, 29, generator=g)
        if k == 2:
            bad.world.qpos[1, 10] = float("nan")
        obs, rew, done, extras = bad.step(a)
        if k < 2:
            continue
        assert done.tolist() == [0, 1]
        assert extras["episode"]["term_diverged"].item() == 1
        assert bad.t_failures[1, 2].item() == 1
        assert not extras["time_outs"].any()
        assert torch.isfinite(bad.world.qpos).all()
        assert all(torch.isfinite(obs[g]).all() for g in obs.keys()) and torch.isfinite(rew).all()
        # world 0 is bit-identical to the reference run without the NaN
        pol, priv, rew_ref, _ = r_ref[k]
        assert torch.equal(obs["policy"][0], pol[0])
        assert torch.equal(obs["privileged"][0], priv[0])
        assert torch.equal(rew[0], rew_ref[0])


def test_a_reset_world_starts_with_zero_last_actions(scenes):
    """The ended episode's action reaches neither the new episode's observations (every history frame's last-action
    columns) nor its first action-rate penalty; the world that goes on keeps its clipped action."""
    env = make_env("box", scene=scenes("box"), seed=5)
    env.reset()
    a = torch.full((N, 29), 20.0)  # clipped to the env's action_clip
    env.step(a)
    env.world.qpos[1, 10] = float("nan")
    obs, _, done, _ = env.step(a)
    assert done.tolist() == [0, 1]
    clip = env.cfg.action_clip
    assert torch.equal(env.t_last[0], torch.full((29,), clip)) and torch.equal(env.t_prev[0], torch.full((29,), clip))
    assert not env.t_last[1].any() and not env.t_prev[1].any()
    frames = obs["policy"][:, : env.cfg.history * K_obs.POLICY_FRAME].reshape(N, env.cfg.history, K_obs.POLICY_FRAME)
    last_cols = frames[:, :, K_obs.LAST_ACTION :]
    assert not last_cols[1].any()
    assert torch.equal(last_cols[0, -1], torch.full((29,), clip))
    b = torch.full((N, 29), 0.5)
    env.step(b)
    assert torch.allclose(env.t_prev[1], torch.zeros(29)) and torch.allclose(env.t_last[1], b[1])
    rate = env.t_terms[:, K_rew.ACTION_RATE] / (env.cfg.rewards.action_rate * env.dt)
    assert rate.tolist() == pytest.approx([29 * (clip - 0.5) ** 2, 29 * 0.5**2], rel=1e-5)


def test_bad_configs():
    with pytest.raises(ValueError, match=r"commands.vx: range \(1, -1\) is empty"):
        CommandConfig(vx=(1, -1))
    with pytest.raises(ValueError, match="commands.height"):
        CommandConfig(height=(0.9, 0.5))
    with pytest.raises(ValueError, match="history must be at least 1"):
        carry_config("box", history=0)
    with pytest.raises(ValueError, match="unknown object 'piano'"):
        carry_config("piano")
    with pytest.raises(ValueError, match="mode must be 'follower' or 'leader', got 'boss'"):
        TaskConfig(mode="boss")
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        TaskConfig(num_envs=0)
    with pytest.raises(ValueError, match="episode_seconds must be positive"):
        TerminationConfig(episode_seconds=0)
    with pytest.raises(ValueError, match="unknown terrain"):
        carry_config("box", terrain="lava")
    for period in (-0.8, float("nan")):
        with pytest.raises(ValueError, match="gait_period must be 0"):
            TaskConfig(gait_period=period)
    with pytest.raises(ValueError, match="gait_contact reward needs a gait clock"):
        TaskConfig(rewards=RewardWeights(gait_contact=1.0))


def test_gait_clock_observation_and_reward():
    """With a gait period the env has the group "gait" = (sin, cos) of 2π × step × dt / period, reset to phase 0,
    and pays gait_contact (weight × dt per foot on schedule, here the zero-action G1's two feet down: the left one
    is meant to stand for the first 0.55 of a period, the right one from half a period on); without one it has no
    such group and the term is zero."""
    period, w = 0.8, 0.5
    cfg = stage_config("wbc", num_envs=N, device="cpu", seed=2, gait_period=period,
                       commands=CommandConfig(vx=(0.5, 0.5), vy=(0.0, 0.0), wz=(0.0, 0.0), standing_fraction=0.0),
                       rewards=RewardWeights(gait_contact=w))  # fmt: skip
    env = ColaEnv(cfg)
    obs = env.reset()
    np.testing.assert_allclose(obs["gait"].numpy(), [[0.0, 1.0]] * N, atol=1e-6)
    slot = K_rew.TERM["gait_contact"]
    for step in range(1, 9):
        obs, *_ = env.step(_zero())
        angle = 2 * np.pi * step * env.dt / period
        np.testing.assert_allclose(obs["gait"].numpy(), [[np.sin(angle), np.cos(angle)]] * N, atol=1e-5)
        contact = env.t_robot_foot_contact.numpy().astype(bool)
        phase = (step * env.dt / period + np.array([0.0, 0.5])) % 1.0
        on_schedule = (contact == (phase < 0.55)).sum(1)
        np.testing.assert_allclose(env.t_terms[:, slot].numpy(), on_schedule * w * env.dt, rtol=1e-5)
    assert env.observation_dims["gait"] == K_obs.GAIT_DIM
    plain = ColaEnv(stage_config("wbc", num_envs=N, device="cpu", seed=2))
    plain.reset()
    plain.step(_zero())
    assert "gait" not in plain.obs.keys() and (plain.t_terms[:, slot] == 0).all()


def test_time_outs_apart_from_failures(scenes):
    env = make_env("box", scene=scenes("box"), terminations=TerminationConfig(episode_seconds=0.1))
    assert env.max_episode_length == 5
    env.reset()
    for k in range(env.max_episode_length):
        obs, rew, done, extras = env.step(_zero())
        if k < env.max_episode_length - 1:
            assert not done.any()
    assert done.tolist() == [1, 1]
    assert extras["time_outs"].tolist() == [True, True]
    assert env.t_terminated.sum() == 0
    for name in ("fell", "object_lost", "diverged"):
        assert extras["episode"][f"term_{name}"].item() == 0
    assert extras["num_finished"].item() == N
    assert torch.isfinite(extras["episode"]["metric_height_err"])
    # a new episode starts: the step counters restart
    obs, rew, done, extras = env.step(_zero())
    assert not done.any() and not extras["time_outs"].any()


@pytest.mark.parametrize("obj", [None, *OBJECT_NAMES])
def test_a_limp_g1_falls_within_three_seconds(obj, scenes):
    """Zero actions, no policy: the G1 cannot stand on its PD gains (ankle stiffness below m g h), and a human
    of human strength cannot hold it up through the object: it falls alone and in every carry scene. The
    object-dropped ending is off here (it would end the long objects' episodes while the robot goes down)."""
    cfg = stage_config("wbc", num_envs=N, resets=ResetConfig(joint_noise=0.0), pushes=PushConfig(max_force=0.0),
                       randomization=RandomizationConfig.off())  # fmt: skip
    keep_object = TerminationConfig(max_end_drop=10.0, max_object_tilt=3.1)
    env = ColaEnv(cfg) if obj is None else make_env(obj, scene=scenes(obj), terminations=keep_object)
    env.reset()
    fell = torch.zeros(N, dtype=torch.bool)
    for _ in range(int(round(3.0 / env.dt))):
        _, _, done, _ = env.step(_zero())
        fell |= done.bool() & (env.t_failures[:, 0] == 1)
        if fell.all():
            break
    assert fell.all(), f"{obj}: still standing after 3 s"


def test_replace_keeps_validation():
    cfg = carry_config("rod")
    assert dataclasses.replace(cfg, num_envs=3).num_envs == 3
    with pytest.raises(ValueError):
        dataclasses.replace(cfg, history=0)


def test_base_actions_are_added_before_clipping(leader):
    """step(a, base_actions=b) drives the joints exactly as step(a + b); the base is dropped afterwards."""
    torch.manual_seed(0)
    a, b = torch.randn(N, 29), torch.randn(N, 29)
    leader.reset()
    leader.step(a, base_actions=b)
    with_base = leader.world.ctrl.clone()
    leader.step(a + b)
    torch.testing.assert_close(leader.world.ctrl, with_base)
    assert not leader.t_base_action.any()
    with pytest.raises(ValueError, match="actions must have shape"):
        leader.step(a, base_actions=torch.zeros(N, 3))


def test_step_keeps_the_previous_observations_intact(leader):
    """rsl-rl stores the observations an action came from after the next step: that step must not overwrite them."""
    leader.reset()
    first, *_ = leader.step(_zero())
    snapshot = first.clone()
    second, *_ = leader.step(_zero())
    for key in snapshot.keys():
        assert torch.equal(first[key], snapshot[key])
        assert first[key].data_ptr() != second[key].data_ptr()
    assert not torch.equal(second["policy"], snapshot["policy"])


def test_snapshot_restore_replays_the_same_steps(leader):
    """restore(snapshot()) rewinds every world, command, RNG and history: the same steps follow, bit for bit."""
    leader.reset()
    torch.manual_seed(1)
    actions = [0.3 * torch.randn(N, 29) for _ in range(4)]
    leader.step(actions[0])
    saved = leader.snapshot()

    def run():
        out = []
        for a in actions[1:]:
            obs, reward, done, _ = leader.step(a)
            out.append((obs.clone(), reward.clone(), done.clone(), leader.world.qpos.clone()))
        return out

    first = run()
    leader.restore(saved)
    second = run()
    for (o1, r1, d1, q1), (o2, r2, d2, q2) in zip(first, second, strict=True):
        for key in o1.keys():
            assert torch.equal(o1[key], o2[key]), key
        assert torch.equal(r1, r2) and torch.equal(d1, d2) and torch.equal(q1, q2)


def test_teacher_policy_group_keeps_the_teachers_height_command(scenes):
    """Distilling a follower: the student's policy group shows the nominal height, the teacher's group (its own
    newest frames) the object's height plus the keyframe offset, as the teacher was trained."""
    env = make_env("box", scene=scenes("box"), mode="follower", history=5, height_command="nominal")
    env.add_teacher_policy(3)
    for _ in range(3):
        obs, *_ = env.step(_zero())
    F, C = K_obs.POLICY_FRAME, K_obs.COMMAND_DIM
    student, teacher = obs["policy"], obs["teacher_policy"]
    assert teacher.shape == (N, 3 * F + C)
    torch.testing.assert_close(teacher[:, : 3 * F], student[:, 2 * F : 5 * F])
    assert torch.allclose(student[:, -C + 3], torch.full((N,), env.nominal_height))
    torch.testing.assert_close(teacher[:, -C + 3], (env.t_carry_com[:, 2] + env.height_offset).clamp(0.45, 0.9))
    assert torch.all(teacher[:, -C : -C + 3] == 0)
    with pytest.raises(RuntimeError, match="before the first step"):
        env.add_teacher_policy(3)


def _randomized_wbc(seed=0, **kw):
    cfg = stage_config("wbc", num_envs=8, seed=seed, resets=ResetConfig(joint_noise=0.0),
                       pushes=PushConfig(max_force=0), randomization=RandomizationConfig(**kw))  # fmt: skip
    return ColaEnv(cfg)


def test_randomized_model_fields_per_world():
    import warp as wp

    env = _randomized_wbc()
    m, nominal = env.world.model, env.scene.model
    mass = wp.to_torch(m.body_mass).cpu().numpy()[:, env.robot_bodies]
    scale = mass / nominal.body_mass[env.robot_bodies]
    torso = list(env.robot_bodies).index(env.torso_body)
    others = np.delete(scale, torso, axis=1)
    assert others.min() >= 0.9 - 1e-6 and others.max() <= 1.1 + 1e-6 and np.ptp(others[:, 0]) > 0
    mu = wp.to_torch(m.geom_friction).cpu().numpy()[:, env.friction_geoms, 0]
    assert mu.min() >= 0.4 and mu.max() <= 1.0 and np.all(mu == mu[:, :1]) and np.ptp(mu[:, 0]) > 0
    kp = wp.to_torch(m.actuator_gainprm).cpu().numpy()[..., 0] / env.nominal_kp
    assert kp.min() >= 0.8 - 1e-6 and kp.max() <= 1.2 + 1e-6
    assert set(np.unique(env.t_delay.numpy())) <= {0, 1} and len(np.unique(env.t_delay.numpy())) == 2
    q = env.world.qpos.numpy()
    assert np.abs(q[:, :2]).max() <= 0.5 + 1e-6 and np.ptp(q[:, 0]) > 0  # reset root spread
    again = _randomized_wbc()
    np.testing.assert_array_equal(wp.to_torch(again.world.model.body_mass).cpu().numpy()[:, env.robot_bodies], mass)
    other = _randomized_wbc(seed=1)
    assert not np.array_equal(wp.to_torch(other.world.model.body_mass).cpu().numpy()[:, env.robot_bodies], mass)
    off = ColaEnv(stage_config("wbc", num_envs=2, randomization=RandomizationConfig.off()))
    assert off.world.batched == () and m.body_mass.shape[0] == 8 and off.world.model.body_mass.shape[0] == 1


def test_observation_noise_reaches_only_the_policy_group():
    only_noise = dataclasses.replace(RandomizationConfig.off(), obs_noise=True)
    env = _randomized_wbc(**dataclasses.asdict(only_noise))
    frames = slice(0, -K_obs.COMMAND_DIM)  # the command tail is drawn per world anyway
    obs = env.reset()
    assert torch.equal(obs["critic"][0], obs["critic"][1])  # identical worlds
    assert not torch.equal(obs["policy"][0, frames], obs["policy"][1, frames])  # seen through different noise
    quiet = _randomized_wbc(**dataclasses.asdict(RandomizationConfig.off()))
    obs = quiet.reset()
    assert torch.equal(obs["policy"][0, frames], obs["policy"][1, frames])


def test_carry_set_is_yawed_as_a_whole(scenes):
    """Carry reset turns robot, object and human together: in the robot's heading frame the object sits where it
    does unturned, and the human stands where the object's far end points."""
    still = dataclasses.replace(RandomizationConfig.off(), root_yaw=np.pi)
    turned = make_env("box", scene=scenes("box"), randomization=still, num_envs=4)
    plain = make_env("box", scene=scenes("box"), num_envs=4)
    a, b = turned.step(_zero4())[0], plain.step(_zero4())[0]
    yaw = turned.t_set_yaw.numpy()
    assert np.ptp(yaw) > 0.5 and np.abs(yaw).max() <= np.pi
    newest = slice(-(K_obs.PRIV_FRAME + K_obs.PRIV_TAIL), -(K_obs.PRIV_FRAME + K_obs.PRIV_TAIL) + 7)  # position, quat
    torch.testing.assert_close(a["privileged"][:, newest], b["privileged"][:, newest], atol=2e-3, rtol=0)
    sup = (turned.world.qpos[:, turned.support_qpos : turned.support_qpos + 2] - turned.world.qpos[:, :2]).numpy()
    np.testing.assert_allclose(np.arctan2(sup[:, 1], sup[:, 0]), yaw, atol=1e-3)


def _zero4():
    return torch.zeros(4, 29)


def test_short_swing_charges_each_touchdown_for_the_swing_time_it_lacked():
    """Ordered to walk: a G1 that lifts its left leg for 8 policy steps and sets it down pays short_swing once, on
    the step the foot is first back in contact: the weight x dt x (0.4 s - the steps counted out of contact x dt);
    the one standing on both feet never pays."""
    from cola_warp.kernels import rewards as K_rew

    rewards = dataclasses.replace(RewardWeights(), short_swing=-1.0)
    env = ColaEnv(stage_config("wbc", num_envs=2, resets=ResetConfig(joint_noise=0.0), pushes=PushConfig(max_force=0),
                               randomization=RandomizationConfig.off(), rewards=rewards))  # fmt: skip
    env.reset()
    lift = torch.zeros(2, 29)
    for joint, delta in (("left_hip_pitch_joint", -0.8), ("left_knee_joint", 1.2)):
        j = env.joint_names.index(joint)
        lift[1, j] = delta / float(env.action_scale[j])
    dt, slot = env.dt, K_rew.TERM["short_swing"]
    paid, steps_up = [], 0
    for step in range(30):
        env.t_goal[:] = torch.tensor([0.5, 0.0, 0.0, 0.75])
        env.step(lift if step < 8 else 0.0 * lift)
        assert env.t_terms[0, slot].item() == 0.0
        if env.t_robot_foot_contact[1, 0] == 0:
            steps_up += 1
        elif steps_up > 0 and not paid:
            paid.append((env.t_terms[1, slot].item(), steps_up))
            continue
        assert env.t_terms[1, slot].item() == 0.0
    assert len(paid) == 1
    cost, up = paid[0]
    assert 3 <= up <= 15 and cost == pytest.approx(-1.0 * dt * (0.4 - up * dt), rel=1e-4)


def test_stepping_shaping_on_a_lifted_leg():
    """Ordered to walk: a G1 standing on both feet pays the swing-height penalty for feet on the floor
    (0.5 x dt x (0.093 - 0.02 - h_foot), h_foot ~ 0) and earns no air time; one that lifts its left leg earns
    air time in single stance, rising by 0.18 x dt x dt a step up to the 0.4 s cap, and no penalty once the foot is
    at swing height. The keyframe stance is inside the feet and knee distance bounds."""
    from cola_warp.kernels import rewards as K_rew

    env = ColaEnv(stage_config("wbc", num_envs=2, resets=ResetConfig(joint_noise=0.0), pushes=PushConfig(max_force=0),
                               randomization=RandomizationConfig.off()))  # fmt: skip
    env.reset()
    actions = torch.zeros(2, 29)
    for joint, delta in (("left_hip_pitch_joint", -0.8), ("left_knee_joint", 1.2)):
        j = env.joint_names.index(joint)
        actions[1, j] = delta / float(env.action_scale[j])
    w, dt, term = env.cfg.rewards, env.dt, K_rew.TERM
    air, swing, reached = [], [], False
    for _ in range(25):
        env.t_goal[:] = torch.tensor([0.5, 0.0, 0.0, 0.75])
        env.step(actions)
        h = env.t_robot_foot_height[0]
        assert torch.all(h.abs() < 0.005) and torch.all(env.t_robot_foot_contact[0] == 1)
        expected = w.feet_height * dt * (0.093 - 0.02 - h.max().item())
        assert env.t_terms[0, term["feet_height"]].item() == pytest.approx(expected, rel=0.02)
        assert env.t_terms[0, term["feet_air_time"]].item() == 0.0
        for name in ("feet_too_near", "feet_too_far", "knees_too_near", "knees_too_far", "fly"):
            assert env.t_terms[0, term[name]].item() == 0.0, name
        air.append(env.t_terms[1, term["feet_air_time"]].item())
        swing.append(env.t_terms[1, term["feet_height"]].item())
        reached |= bool(env.t_robot_swing_reached[1, 0])
    steps = np.diff(air)
    rising = steps[steps > 0]
    assert len(rising) >= 10 and rising == pytest.approx(w.feet_air_time * dt * dt, rel=0.05)
    assert max(air) == pytest.approx(w.feet_air_time * dt * 0.4, rel=1e-3)
    assert reached and swing[-1] == 0.0


@pytest.mark.parametrize("collider", ["spheres", "box", "capsules"])
def test_foot_clearance_is_mujocos_distance_to_the_ground(collider):
    """Each foot's clearance (its colliders' lowest point above the ground) equals native MuJoCo's distance from
    the foot's geoms to the floor and the ramp (`mj_geomDistance`), feet on the floor and on a 10 degree ramp, raised
    and tilted; the contact flag is that clearance under CONTACT_CLEARANCE."""
    import mujoco
    import mujoco_warp as mjw

    from cola_warp.assets.scene import SceneConfig
    from cola_warp.kernels.state import CONTACT_CLEARANCE

    n = 6
    scene = SceneConfig(object=None, terrain="slope", slope_deg=10.0, foot_collider=collider)
    env = ColaEnv(stage_config("wbc", num_envs=n, scene=scene, resets=ResetConfig(joint_noise=0.0),
                               randomization=RandomizationConfig.off()))  # fmt: skip
    env.reset()
    qpos = env.world.qpos.clone()
    qpos[:, 0] = torch.tensor([0.0, 0.0, 0.0, 2.0, 2.0, 2.0])  # the ramp starts at scene.slope_start
    ramp = (2.0 - scene.slope_start) * np.tan(np.radians(10.0))
    qpos[:, 2] += torch.tensor([0.0, 0.01, 0.05, ramp, ramp + 0.01, ramp + 0.05])
    pitch = torch.tensor([0.0, 0.15, -0.1, 0.17, 0.0, 0.3])  # rad, about y
    qpos[:, 3], qpos[:, 5] = torch.cos(pitch / 2), torch.sin(pitch / 2)
    env.world.qpos.copy_(qpos)
    env.world.qvel.zero_()
    mjw.kinematics(env.world.model, env.world.data)  # poses of this qpos (after a step they lag it by a substep)
    env._post_physics()
    m = env.scene.model
    d = mujoco.MjData(m)
    grounds = [m.geom(name).id for name in ("floor", "slope")]
    feet = [[g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_contype[g]] for b in env.foot_bodies]
    fromto = np.zeros(6)
    for w in range(n):
        d.qpos[:] = env.world.qpos[w].numpy()
        mujoco.mj_forward(m, d)
        for f in range(2):
            native = min(mujoco.mj_geomDistance(m, d, g, ground, 0.5, fromto) for g in feet[f] for ground in grounds)
            assert env.t_robot_foot_clearance[w, f].item() == pytest.approx(native, abs=2e-4), (w, f)
            assert bool(env.t_robot_foot_contact[w, f]) == (native < CONTACT_CLEARANCE), (w, f)


def test_release_posture_terms_on_a_posed_g1():
    """Toes turned out by the hip yaw, a torso pitched by the waist, ankles moved between two steps: feet_yaw and
    torso_orientation read the posture that native MuJoCo's kinematics gives for the env's qpos, and
    ankle_action_rate the squared change of the four ankle actions alone."""
    import mujoco

    from cola_warp.kernels import rewards as K_rew

    env = ColaEnv(stage_config("wbc", num_envs=2, resets=ResetConfig(joint_noise=0.0), pushes=PushConfig(max_force=0),
                               randomization=RandomizationConfig.off()))  # fmt: skip
    env.reset()
    targets = {"left_hip_yaw_joint": 1.0, "right_hip_yaw_joint": -0.9, "waist_pitch_joint": 0.4}
    first = torch.zeros(2, 29)
    for joint, angle in targets.items():
        j = env.joint_names.index(joint)
        first[:, j] = angle / float(env.action_scale[j])
    ankles = [env.joint_names.index(f"{s}_ankle_{a}_joint") for s in ("left", "right") for a in ("pitch", "roll")]
    assert sorted(np.flatnonzero(env.ankle_joint)) == sorted(ankles)
    for _ in range(10):
        env.step(first)
    second = first.clone()
    second[:, ankles] = torch.tensor([0.3, -0.2, 0.1, 0.4])
    second[:, env.joint_names.index("left_knee_joint")] += 0.5  # not an ankle: no ankle_action_rate
    env.step(second)
    w, dt, term = env.cfg.rewards, env.dt, K_rew.TERM
    m = env.scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = env.world.qpos[0].numpy()
    mujoco.mj_kinematics(m, d)
    pelvis = d.xmat[m.body("pelvis").id].reshape(3, 3)
    toes_y = [(pelvis.T @ d.xmat[m.body(f"{s}_ankle_roll_link").id].reshape(3, 3)[:, 0])[1] for s in ("left", "right")]
    assert toes_y[0] > 0.3 and toes_y[1] < -0.25  # the feet really turned out
    expected = sum(max(abs(y) - 0.2, 0.0) for y in toes_y)
    assert env.t_terms[0, term["feet_yaw"]].item() == pytest.approx(w.feet_yaw * dt * expected, rel=1e-3)
    torso_g = d.xmat[m.body("torso_link").id].reshape(3, 3).T @ np.array([0.0, 0.0, -1.0])
    assert np.hypot(*torso_g[:2]) > 0.3  # the torso really pitched
    got = env.t_terms[0, term["torso_orientation"]].item()
    assert got == pytest.approx(w.torso_orientation * dt * (torso_g[:2] ** 2).sum(), rel=1e-3)
    rate = float(((second - first)[0, ankles] ** 2).sum())
    assert env.t_terms[0, term["ankle_action_rate"]].item() == pytest.approx(w.ankle_action_rate * dt * rate, rel=1e-5)
