"""tools/distil_clamped.py: the teacher's reconstructed view is the env's observation when its raw actions drive.
tools/yaw_rhythm.py: its band reading on known sines, and its native yaw rates against `eval carry`'s metric."""

import importlib.util
from pathlib import Path

import numpy as np
import torch
from conftest import make_env

spec = importlib.util.spec_from_file_location("distil_clamped", Path(__file__).parents[1] / "tools/distil_clamped.py")
distil = importlib.util.module_from_spec(spec)
spec.loader.exec_module(distil)


def test_raw_history_rebuilds_the_envs_observations(scenes):
    """Driven by raw actions (past the action clip, some worlds reset on the way), the env's policy observations
    equal the ones rebuilt from the pushed raw history; replaced last actions change nothing else."""
    env = make_env("box", scene=scenes("box"), seed=2)
    obs = env.reset()["policy"]
    raw = torch.zeros(env.num_envs, env.cfg.history, 29)
    g = torch.Generator().manual_seed(1)
    resets = 0
    for k in range(14):
        a = 15.0 * torch.randn(env.num_envs, 29, generator=g)
        if k == 7:
            env.world.qpos[1, 10] = float("nan")
        td, _, done, _ = env.step(a)
        obs = td["policy"]
        raw = distil.push_raw(raw, a, done.bool(), env.cfg.action_clip)
        resets += int(done.sum())
        assert torch.equal(distil.with_raw_history(obs, raw, env.cfg.history), obs)
    assert resets >= 1
    other = distil.with_raw_history(obs, raw + 1.0, env.cfg.history)
    changed = (other != obs).any(dim=0).nonzero().flatten()
    frame = torch.arange(obs.shape[1]) % distil.K_obs.POLICY_FRAME
    assert len(changed) == env.cfg.history * 29 and (frame[changed] >= 2 * 29 + 6).all()


rhythm_spec = importlib.util.spec_from_file_location("yaw_rhythm", Path(__file__).parents[1] / "tools/yaw_rhythm.py")
rhythm = importlib.util.module_from_spec(rhythm_spec)
rhythm_spec.loader.exec_module(rhythm)


def test_band_rms_reads_a_known_mix_of_sines():
    """5 Hz of amplitude 0.3 over 0.5 Hz of amplitude 0.4, whole periods at 50 Hz: the band holds 0.3/sqrt(2) rms and
    0.09 / (0.09 + 0.16) of the variance."""
    dt = 0.02
    t = np.arange(900)[:, None] * dt
    x = 0.3 * np.sin(2 * np.pi * 5.0 * t) + 0.4 * np.sin(2 * np.pi * 0.5 * t) + 1.0
    rms, share = rhythm.band_rms(x, dt)
    np.testing.assert_allclose(rms, [0.3 / np.sqrt(2)], rtol=1e-9)
    np.testing.assert_allclose(share, [0.09 / 0.25], rtol=1e-9)


def test_share_above_reads_a_known_mix_of_sines():
    """10 Hz of amplitude 0.2, 5 Hz of 0.3 and 0.5 Hz of 0.4, whole periods at 50 Hz: above 6.5 Hz lies 0.04 / (0.04 +
    0.09 + 0.16) of the variance, above 20 Hz none; a column of pure 10 Hz has all of it above 6.5 Hz."""
    dt = 0.02
    t = np.arange(900)[:, None] * dt
    mix = 0.2 * np.sin(2 * np.pi * 10.0 * t) + 0.3 * np.sin(2 * np.pi * 5.0 * t) + 0.4 * np.sin(2 * np.pi * 0.5 * t)
    x = np.hstack([mix, np.sin(2 * np.pi * 10.0 * t) - 2.0])
    np.testing.assert_allclose(rhythm.share_above(x, dt, 6.5), [0.04 / 0.29, 1.0], rtol=1e-9)
    np.testing.assert_allclose(rhythm.share_above(x, dt, 20.0), [0.0, 0.0], atol=1e-12)


def test_native_yaw_rates_give_eval_carrys_ang_vel():
    """The tool's yaw rates come from MuJoCo's own `mj_objectVelocity` on the world's state; their mean |difference|
    over a short rollout of the shipped COLA-L student is what `eval carry`'s metric kernel reads, both rates about
    world z (to float32's accumulation: the kernel once read the human's body-frame rate, 1.6e-4 off here)."""
    from cola_warp.eval.carry import Scenario, carry_env, rollout_metrics
    from cola_warp.viz.policy import checkpoint_layout, load_policy

    policy = Path(__file__).parents[1] / "cola_warp/policies/student_leader.onnx"
    robot, human, _, _ = rhythm.record(policy, "box", worlds=2, seconds=1.0)
    history = checkpoint_layout(policy)["history"]
    env = carry_env(Scenario("box", "leader", "flat", "nominal"), "student", 2, "cpu", 1, history)
    act, _ = load_policy(policy, env, "student")
    measured = rollout_metrics(env, act, 1.0)["ang_vel_err"]
    np.testing.assert_allclose(np.abs(robot - human).mean(), measured, rtol=1e-5)
