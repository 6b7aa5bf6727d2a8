"""Distil a stage-1 policy trained under clamped servo targets into one whose actions stay in the joint ranges.

Until 2026-12-16 every servo's target was clamped to its joint's range, so a raw action a gave the target
clip(default + s a) = default + s clip_j(a). Under the unclamped servos the actions clip_j(a) reproduce it exactly,
except that the env's last-action observations then hold clip_j(a) where the policy had seen its raw a (clipped to
the env's action_clip), and such a policy reads them: clipping its output alone makes it fall. So the teacher is fed
its own raw action history in place of the env's last actions, and a student (initialized from the teacher) learns
clip_j(teacher) from the env's observations. DAgger: the teacher drives the first round, the student the later
ones, every label is the teacher's; the states are the stage-1 training env's (tiles at the checkpoint's terrain
levels, training randomization), CPU. Critic, normalizer, iteration and terrain levels are kept; the saved actor's
stds are capped (a range-bound action needs far less than the clamped policy's ankle stds of 4).

    python tools/distil_clamped.py checkpoints/wbc/latest.pt --out /tmp/distilled.pt
"""

import argparse
import copy
import time

import numpy as np
import torch
import warp as wp

from cola_warp.kernels import observations as K_obs
from cola_warp.tasks.config import stage_config
from cola_warp.tasks.env import NUM_JOINTS, ColaEnv
from cola_warp.train.checkpoints import read
from cola_warp.viz.policy import load_actor


def mean_action(model: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    return model.mlp(model.obs_normalizer(x))


def range_bounds(env: ColaEnv) -> tuple[torch.Tensor, torch.Tensor]:
    """The actions whose targets lie at each joint's range limits."""
    rng = env.scene.model.jnt_range[1 : 1 + NUM_JOINTS]
    lo = (rng[:, 0] - env.default_pose) / env.action_scale
    hi = (rng[:, 1] - env.default_pose) / env.action_scale
    return torch.tensor(lo, dtype=torch.float32), torch.tensor(hi, dtype=torch.float32)


def with_raw_history(obs: torch.Tensor, raw: torch.Tensor, history: int) -> torch.Tensor:
    """The policy observations with every history frame's last action replaced by `raw` (worlds, frames, joints)."""
    seen = obs.clone()
    frames = seen[:, : history * K_obs.POLICY_FRAME].view(len(obs), history, K_obs.POLICY_FRAME)
    frames[:, :, K_obs.LAST_ACTION :] = raw
    return seen


def push_raw(raw: torch.Tensor, action: torch.Tensor, ended: torch.Tensor, clip: float) -> torch.Tensor:
    """The raw history after a step: the newest frame's last action appended, zeros for worlds that were reset."""
    raw = torch.cat([raw[:, 1:], action.clamp(-clip, clip)[:, None]], dim=1)
    raw[ended] = 0.0
    return raw


def collect(env, teacher, student, drive_with_student: bool, steps: int, noise: torch.Tensor):
    """(student inputs, teacher labels) along one rollout, and the falls in it."""
    lo, hi = range_bounds(env)
    obs = env.reset()["policy"]
    # the teacher's own last actions, oldest frame first, zero after a reset (as the env's)
    raw = torch.zeros(env.num_envs, env.cfg.history, NUM_JOINTS)
    xs, ys, falls = [], [], 0
    for _ in range(steps):
        with torch.no_grad():
            a_raw = mean_action(teacher, with_raw_history(obs, raw, env.cfg.history))
            label = torch.max(torch.min(a_raw, hi), lo)
            drive = torch.max(torch.min(mean_action(student, obs), hi), lo) if drive_with_student else label
            drive = drive + noise * torch.randn_like(drive)
        xs.append(obs.clone())
        ys.append(label)
        td, _, done, _ = env.step(drive)
        obs = td["policy"]
        ended = done.bool()
        raw = push_raw(raw, a_raw, ended, env.cfg.action_clip)
        falls += int((ended & ~env.t_truncated.bool()).sum())
    return torch.cat(xs), torch.cat(ys), falls


def fit(student, x: torch.Tensor, y: torch.Tensor, epochs: int, lr: float) -> float:
    """Mean-squared regression of the student's mean action; the last epoch's loss."""
    opt = torch.optim.Adam(student.mlp.parameters(), lr=lr)
    total = 0.0
    for _ in range(epochs):
        perm, total = torch.randperm(len(x)), 0.0
        for i in range(0, len(x), 2048):
            b = perm[i : i + 2048]
            loss = torch.nn.functional.mse_loss(mean_action(student, x[b]), y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
    return total / len(x)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", help="a stage-1 training checkpoint trained under clamped targets")
    p.add_argument("--out", required=True, help="where the distilled training checkpoint goes")
    p.add_argument("--num-envs", type=int, default=64, help="CPU worlds collecting states")
    p.add_argument("--steps", type=int, default=500, help="policy steps per round")
    p.add_argument("--rounds", type=int, default=8, help="DAgger rounds (the first driven by the teacher)")
    p.add_argument(
        "--epochs", type=int, default=10, help="regression epochs per round (the last round: three times as many)"
    )
    p.add_argument("--max-std", type=float, default=0.5, help="the saved actor's stds are capped at this")
    args = p.parse_args()
    wp.config.quiet = True
    torch.manual_seed(0)
    ckpt = read(args.checkpoint)
    env = ColaEnv(stage_config("wbc", terrain="tiles", num_envs=args.num_envs, device="cpu", seed=11))
    levels = np.asarray(ckpt["infos"]["terrain_levels"])
    env.set_terrain_levels(levels[:: max(len(levels) // args.num_envs, 1)][: args.num_envs])
    teacher = load_actor(args.checkpoint, env, "wbc")
    student = copy.deepcopy(teacher)
    noise = 0.3 * ckpt[ckpt["infos"]["actor_key"]]["distribution.std_param"].clamp(max=0.5)
    xs, ys = [], []
    for r in range(args.rounds):
        t0, last = time.time(), r == args.rounds - 1
        x, y, falls = collect(env, teacher, student, r > 0, args.steps, noise)
        xs.append(x)
        ys.append(y)
        mse = fit(student, torch.cat(xs), torch.cat(ys), args.epochs * (3 if last else 1), 1e-4 if last else 3e-4)
        print(f"round {r}: {sum(len(x) for x in xs)} samples, falls while collecting {falls}, mse {mse:.4f}, "
              f"{time.time() - t0:.0f} s", flush=True)  # fmt: skip
    out = copy.deepcopy(ckpt)
    state = student.state_dict()
    state["distribution.std_param"] = state["distribution.std_param"].clamp(max=args.max_std)
    out[ckpt["infos"]["actor_key"]] = state
    torch.save(out, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
