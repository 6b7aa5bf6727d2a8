"""tools/distil_clamped.py: the teacher's reconstructed view is the env's observation when its raw actions drive."""

import importlib.util
from pathlib import Path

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
