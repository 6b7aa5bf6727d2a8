"""The paper's compliance sweeps (Fig. 5), commanded to stand:

- force ramp: a horizontal force on the palms (half on each, along the robot's forward axis) rising linearly,
  the base's forward velocity against it, and the force at which the robot starts to follow;
- vertical: constant upward forces on each palm, the pelvis height under each;
- held: forward palm forces switched on at once and held, the forward speed they lead to.

By default the robot carries an object whose far end a passive human holds (`PASSIVE_HUMAN`: it carries its end's
weight at its start height and keeps its hands level, but puts no horizontal force or yaw torque on the object),
so a carry student feels the object's weight as in training and the palm force alone moves the robot and what it
carries; `object="none"` is the robot alone.
Deterministic (the actor's mean), nominal physics, no pushes, no noise or delay.
"""

from dataclasses import dataclass

import numpy as np
import torch

from cola_warp.assets.scene import SceneConfig, build_scene
from cola_warp.eval.carry import Scenario, carry_env, env_stage
from cola_warp.tasks.config import (
    CommandConfig,
    PushConfig,
    RandomizationConfig,
    ResetConfig,
    SupportConfig,
    stage_config,
)
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.policy import Policy

FOLLOW_SPEED = 0.1
"""A robot follows once its forward speed stays above this, m/s ..."""
FOLLOW_SECONDS = 0.5
"""... for this long, s."""
NOMINAL_HEIGHT = 0.7775
"""The robot-alone sweep's height command, m (the keyframe's pelvis height)."""
PASSIVE_HUMAN = SupportConfig(vel_kp=0.0, vel_ki=0.0, vel_kd=0.0, yaw_kp=0.0, yaw_kd=0.0, gain_range=(1.0, 1.0))
"""The carry sweeps' human: height and level hold at nominal gains, no horizontal or yaw control."""


def _standing(height: float) -> CommandConfig:
    return CommandConfig(vx=(0.0, 0.0), vy=(0.0, 0.0), wz=(0.0, 0.0), height=(height, height), standing_fraction=1.0,
                         applied_noise=0.0, ee_cube=0.0, ee_cone=0.0)  # fmt: skip


def sweep_env(num_envs: int, device: str, seed: int, history: int | None, object: str = "none",
              stage: str = "wbc", mode: str = "follower", reads: tuple[str, ...] = ("policy",),
              gait_period: float = 0.0) -> ColaEnv:  # fmt: skip
    """The env a policy of `stage`, trained as `mode` and reading the observation groups `reads`, is swept in: the
    robot alone (`object="none"`), or carrying `object` with the passive human holding its far end at the start
    height, in its own stage's env (a stage-1 policy in the student's). A policy that reads the privileged group (a
    teacher) is refused: it reads the human's intended velocity and height, which say "stand still" here whatever
    the palms feel (the paper sweeps the deployed, proprioceptive policies)."""
    if "privileged" in reads:
        raise ValueError("a teacher reads the human's intended velocity, which a palm-force sweep does not set: "
                         "sweep its student (or a proprioceptive policy)")  # fmt: skip
    if object == "none":
        return ColaEnv(stage_config("wbc", history=history, num_envs=num_envs, device=device, seed=seed,
                                    gait_period=gait_period, commands=_standing(NOMINAL_HEIGHT),
                                    resets=ResetConfig(joint_noise=0.0),
                                    pushes=PushConfig(max_force=0.0),
                                    randomization=RandomizationConfig.off()))  # fmt: skip
    scene = build_scene(SceneConfig(object=object))
    start = float(scene.robot_end[2])  # the human's end starts level with the robot's, and stays there
    case = Scenario(object, "follower" if stage == "wbc" else mode, "flat", "nominal")
    return carry_env(case, env_stage(stage), num_envs, device, seed, history, scene, commands=_standing(start),
                     support=PASSIVE_HUMAN, gait_period=gait_period)  # fmt: skip


@dataclass(frozen=True)
class Trace:
    """One sweep of one policy: time, the palm force, and the robot's response, averaged over worlds."""

    time: np.ndarray
    force: np.ndarray
    forward_speed: np.ndarray
    height: np.ndarray


def _push(env: ColaEnv, force: torch.Tensor) -> None:
    """(num_envs, 3) world force split over both palms (the env leaves their applied force alone without pushes)."""
    for hand in (env.hand_bodies[0], env.hand_bodies[1]):
        env.world.xfrc_applied[:, hand, :3] = force / 2


@torch.inference_mode()
def run(env: ColaEnv, policy: Policy, seconds: float, force_at) -> Trace:
    """Steps for `seconds`, the palm force at time t being `force_at(t)` (a 3-vector, world frame)."""
    obs = env.reset()
    rows = []
    for k in range(env.rollout_steps(seconds)):
        t = k * env.dt
        f = torch.as_tensor(np.asarray(force_at(t), dtype=np.float32), device=env.torch_device)
        _push(env, f.expand(env.num_envs, 3))
        obs, *_ = env.step(policy(obs))
        rows.append((t, float(f.norm()), float(env.t_robot_lin_vel[:, 0].mean()), float(env.t_robot_height.mean())))
    time, force, speed, height = (np.array(c) for c in zip(*rows, strict=True))
    return Trace(time, force, speed, height)


def force_ramp(env: ColaEnv, policy: Policy, seconds: float = 10.0, max_force: float = 40.0) -> Trace:
    """A forward palm force rising linearly from 0 to `max_force` over `seconds`."""
    return run(env, policy, seconds, lambda t: (max_force * t / seconds, 0.0, 0.0))


HELD_FORCES = (10.0, 20.0, 30.0)
"""The held sweep's forward palm forces (over both palms), N."""


def held_force(env: ColaEnv, policy: Policy, forces=HELD_FORCES, seconds: float = 6.0, start: float = 1.0,
               tail: float = 3.0) -> dict[float, float]:  # fmt: skip
    """A forward palm force of each of `forces`, switched on at `start` s and held: the mean forward speed over
    the last `tail` s of each run, keyed by the force. A force that comes at once, where the ramp's comes slowly:
    does the robot walk with a push it cannot lean against?"""
    out = {}
    for f in forces:
        tr = run(env, policy, seconds, lambda t, f=f: (f if t >= start else 0.0, 0.0, 0.0))
        out[f] = float(tr.forward_speed[tr.time >= seconds - tail].mean())
    return out


def onset_force(trace: Trace, speed: float = FOLLOW_SPEED, hold: float = FOLLOW_SECONDS) -> float | None:
    """The force when the forward speed first rises above `speed` and stays there for `hold` s (None: never)."""
    dt = float(trace.time[1] - trace.time[0]) if len(trace.time) > 1 else 1.0
    need = max(int(round(hold / dt)), 1)
    above = trace.forward_speed > speed
    run_len = 0
    for i, a in enumerate(above):
        run_len = run_len + 1 if a else 0
        if run_len == need:
            return float(trace.force[i - need + 1])
    return None


def vertical(env: ColaEnv, policy: Policy, forces=(0.0, 10.0, 20.0), seconds: float = 5.0) -> dict[float, Trace]:
    """A constant upward force of each of `forces` on each palm (the paper's 10 N and 20 N), one run each; the
    traces are keyed by the force on one palm."""
    return {f: run(env, policy, seconds, lambda t, f=f: (0.0, 0.0, 2.0 * f)) for f in forces}


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend (imported only when a plot is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_force_ramp(traces: dict[str, Trace], path: str) -> None:
    """Forward speed against palm force, one line per policy, with each policy's onset marked."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, tr in traces.items():
        (line,) = ax.plot(tr.force, tr.forward_speed, label=name)
        onset = onset_force(tr)
        if onset is not None:
            ax.axvline(onset, color=line.get_color(), linestyle=":", linewidth=1)
    ax.axhline(FOLLOW_SPEED, color="grey", linewidth=0.5)
    ax.set(xlabel="palm force (N)", ylabel="base forward speed (m/s)", title="force ramp: when the robot follows")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_vertical(traces: dict[str, dict[float, Trace]], path: str) -> None:
    """Pelvis height over time under each upward palm force, one panel per policy."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(traces), figsize=(4 * len(traces), 3.5), squeeze=False, sharey=True)
    for ax, (name, runs) in zip(axes[0], traces.items(), strict=True):
        for force, tr in runs.items():
            ax.plot(tr.time, tr.height, label=f"{force:g} N up on each palm")
        ax.set(title=name, xlabel="time (s)")
        ax.legend()
    axes[0][0].set_ylabel("pelvis height (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def save_rrd(ramps: dict[str, Trace], verticals: dict[str, dict[float, Trace]], path: str) -> None:
    """Both sweeps as Rerun time series on the `sweep_time` timeline: `force_ramp/<policy>/{force,forward_speed}`
    and `vertical/<policy>/up_<force>N/pelvis_height` (the policy's name escaped)."""
    import rerun as rr

    rec = rr.RecordingStream("cola_warp_sweeps", make_default=False)
    rec.save(path)
    series = []
    for label, tr in ramps.items():
        name = rr.escape_entity_path_part(label)
        series += [(f"force_ramp/{name}/force", tr.time, tr.force), (f"force_ramp/{name}/forward_speed", tr.time,
                   tr.forward_speed)]  # fmt: skip
    for label, runs in verticals.items():
        name = rr.escape_entity_path_part(label)
        series += [(f"vertical/{name}/up_{force:g}N/pelvis_height", tr.time, tr.height) for force, tr in runs.items()]
    for entity, time, values in series:
        rec.send_columns(entity, indexes=[rr.TimeColumn("sweep_time", duration=np.asarray(time, dtype=np.float64))],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))  # fmt: skip
    rec.flush()
