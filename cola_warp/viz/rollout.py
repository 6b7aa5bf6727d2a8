"""Rollouts logged to rerun: build the env, step a policy, log every policy step of the chosen worlds."""

import time
from collections.abc import Sequence
from pathlib import Path

import rerun as rr
import torch

from cola_warp.tasks import ColaEnv, TaskConfig
from cola_warp.tasks.config import stage_config
from cola_warp.viz.frames import FrameGatherer
from cola_warp.viz.policy import Policy, zero_policy
from cola_warp.viz.rerun_log import SceneLogger

APPLICATION_ID = "cola_warp"


def make_config(stage: str = "teacher", obj: str = "box", terrain: str = "flat", mode: str = "leader",
                num_worlds: int = 2, device: str = "cpu", seed: int = 0, history: int | None = None,
                gait_period: float = 0.0) -> TaskConfig:  # fmt: skip
    """The task of a stage (the robot alone for "wbc", the carry env otherwise), sized for viewing."""
    return stage_config(stage, obj, terrain, mode, history, num_envs=num_worlds, device=device, seed=seed,
                        gait_period=gait_period)  # fmt: skip


def record_rollout(env: ColaEnv, policy: Policy | None, seconds: float, world_ids: Sequence[int],
                   recording: rr.RecordingStream, reset: bool = True, realtime: bool = False) -> int:  # fmt: skip
    """Steps `policy` in `env` for `seconds` and logs the worlds `world_ids` at every policy step.

    The frame after the reset is logged at t = 0, then one frame per step: `round(seconds / env.dt) + 1`
    frames in all, returned. `reset` restarts every world first (a training env should pass a separate
    env, or accept the reset). `realtime` paces the loop to simulated time (for live viewing).
    """
    world_ids = list(world_ids)
    bad = [w for w in world_ids if not 0 <= w < env.num_envs]
    if bad:
        raise ValueError(f"world ids {bad} out of range for {env.num_envs} worlds")
    policy = policy or zero_policy(env)
    gatherer, logger = FrameGatherer(env, world_ids), SceneLogger(env, world_ids, recording)
    logger.log_static()
    obs = env.reset() if reset else env.obs
    steps = max(int(round(seconds / env.dt)), 0)
    start = time.perf_counter()
    with torch.inference_mode():
        logger.log_frame(gatherer.gather(), 0.0)
        for k in range(1, steps + 1):
            obs, _, _, _ = env.step(policy(obs))
            logger.log_frame(gatherer.gather(), k * env.dt)
            if realtime:
                time.sleep(max(0.0, k * env.dt - (time.perf_counter() - start)))
    return steps + 1


def save_rollout_rrd(env_or_cfg: ColaEnv | TaskConfig, policy: Policy | None, path: str | Path,
                     seconds: float = 5.0, world_ids: Sequence[int] = (0,), reset: bool = True) -> Path:  # fmt: skip
    """Writes one rollout of `world_ids` to the .rrd file `path` (for training: a rollout every N iterations).

    `env_or_cfg` is an env (stepped in place) or a task config (an env is built and dropped);
    `policy` maps the observation TensorDict to actions (None: zero actions).
    """
    env = env_or_cfg if isinstance(env_or_cfg, ColaEnv) else ColaEnv(env_or_cfg)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, make_default=False)
    rec.save(path)
    try:
        record_rollout(env, policy, seconds, world_ids, rec, reset=reset)
    finally:
        rec.flush()
        rec.disconnect()
    return path
