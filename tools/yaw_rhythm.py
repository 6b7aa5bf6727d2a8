"""How much of a carry student's yaw-rate error is the gait's 5 Hz rhythm, and how much its feet step at it.

    python tools/yaw_rhythm.py cola_warp/policies/student_leader.onnx --object box

Rolls out `eval carry`'s leader flat nominal scenario (seed 1, 16 worlds, 20 s) and reads, from `--settle` s on
(default 2), each world's pelvis and human (support body) yaw rates in the world frame (MuJoCo's `mj_objectVelocity`
on a native copy of the state), the mean |difference| (with `--settle 0`, `eval carry`'s Ang. Vel.), the robot's
yaw-rate rms in 3.5-6.5 Hz with that band's share of its variance, the feet's height rms in the same band, and the
shares of the yaw-rate error's variance in the band and above it. The output is quoted in docs/experiments.md.
"""

import argparse
from pathlib import Path

import mujoco
import numpy as np
import torch

from cola_warp.eval.carry import Scenario, carry_env
from cola_warp.viz.policy import checkpoint_layout, load_policy

BAND = (3.5, 6.5)
"""The gait's rhythm, Hz."""


def power(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The power spectrum of each column of (time, ...) `x` (its mean taken out) and its frequencies, Hz."""
    return np.abs(np.fft.rfft(x - x.mean(0), axis=0)) ** 2, np.fft.rfftfreq(x.shape[0], dt)


def band_rms(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per column of (time, ...) `x`: the rms of its part in BAND and that part's share of its variance."""
    spectrum, freq = power(x, dt)
    share = spectrum[(freq >= BAND[0]) & (freq <= BAND[1])].sum(0) / spectrum[1:].sum(0)
    return np.sqrt(share * x.var(0)), share


def share_above(x: np.ndarray, dt: float, frequency: float) -> np.ndarray:
    """Per column of (time, ...) `x`: the share of its variance at frequencies above `frequency`, Hz."""
    spectrum, freq = power(x, dt)
    return spectrum[freq > frequency].sum(0) / spectrum[1:].sum(0)


def record(policy: Path, obj: str, worlds: int, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(time, world) robot and human yaw rates (rad/s), (time, world, 2) foot heights (m), and the policy step."""
    layout = checkpoint_layout(policy)
    if layout is None:
        raise SystemExit(f"{policy} records no layout: pass a cola_warp student checkpoint or ONNX export")
    env = carry_env(Scenario(obj, "leader", "flat", "nominal"), "student", worlds, "cpu", 1, layout["history"])
    act, _ = load_policy(policy, env, "student")
    m = env.scene.model
    d = mujoco.MjData(m)
    pelvis, human = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for name in ("pelvis", "support"))
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}_foot") for side in ("left", "right")]
    steps = env.rollout_steps(seconds)
    robot_yaw, human_yaw, foot_z = np.zeros((steps, worlds)), np.zeros((steps, worlds)), np.zeros((steps, worlds, 2))
    velocity = np.zeros(6)
    obs = env.reset()
    with torch.inference_mode():
        for t in range(steps):
            obs = env.step(act(obs))[0]
            qpos, qvel = env.world.qpos.cpu().numpy(), env.world.qvel.cpu().numpy()
            for i in range(worlds):
                d.qpos[:], d.qvel[:] = qpos[i], qvel[i]
                mujoco.mj_forward(m, d)
                for body, out in ((pelvis, robot_yaw), (human, human_yaw)):
                    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
                    out[t, i] = velocity[2]
                foot_z[t, i] = d.site_xpos[feet, 2]
    return robot_yaw, human_yaw, foot_z, env.dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", type=Path, help="a leader student's checkpoint or ONNX export")
    p.add_argument("--object", default="box", help="rod, box, stretcher or desk")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--settle", type=float, default=2.0, help="seconds left out at the start (the reset's transient)")
    a = p.parse_args()
    robot, human, feet, dt = record(a.policy, a.object, a.num_envs, a.seconds)
    keep = slice(int(a.settle / dt), None)
    robot, human, feet = robot[keep], human[keep], feet[keep]
    rhythm, share = band_rms(robot, dt)
    foot_rhythm, _ = band_rms(feet, dt)
    error = robot - human
    _, error_share = band_rms(error, dt)
    error_fast = share_above(error, dt, BAND[1])
    print(f"{a.policy.name} {a.object}: mean |yaw-rate error| {np.abs(error).mean():.3f} rad/s, robot yaw "
          f"rate in {BAND[0]}-{BAND[1]} Hz {rhythm.mean():.3f} rad/s rms ({share.mean():.2f} of its variance), "
          f"human yaw rate rms {human.std(0).mean():.3f} rad/s, foot height in the band {foot_rhythm.mean() * 1e3:.1f} "
          f"mm rms; the error's variance: {error_share.mean():.2f} in the band, {error_fast.mean():.2f} above "
          "it")  # fmt: skip


if __name__ == "__main__":
    main()
