"""Stage 1 from a deterministic rollout: command-tracking errors and survival of a WBC policy.

Every world runs one episode (the env's 20 s) under the policy's mean action with nominal physics and no pushes,
noise or delay; the errors are
averaged over the steps at which a world is alive: linear velocity |v_xy - G_xy| in the heading frame,
yaw rate |w_z - G_wz| and pelvis height |z - G_h|. `reference` gives the same errors for a robot that
stands still at the keyframe height without turning, under the same command distribution.
"""

from dataclasses import dataclass, field

import numpy as np
import torch

from cola_warp.tasks.config import CommandConfig, PushConfig, RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.policy import Policy


@dataclass(frozen=True)
class TrackingResult:
    """Means over alive steps of all worlds, and the share of worlds alive at the end of the episode."""

    lin_vel_err: float
    ang_vel_err: float
    height_err: float
    survival: float
    worlds: int
    seconds: float
    by_command: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per kind of command (standing, forward, backward, lateral, turning; height low < 0.6 m, mid, high >= 0.75 m):
    the three errors and the share of alive steps it covers."""


COMMAND_KINDS = ("standing", "forward", "backward", "lateral", "turning", "height low", "height mid", "height high")


def command_kinds(goal: torch.Tensor) -> torch.Tensor:
    """(n, 8) bool: the kinds of each world's command (a velocity kind by its largest entry, and a height bin)."""
    v = goal[:, :3].abs()
    standing = v.sum(dim=1) <= 1e-3
    largest = v.argmax(dim=1)
    moving = ~standing
    h = goal[:, 3]
    ahead, lateral, turning = moving & (largest == 0), moving & (largest == 1), moving & (largest == 2)
    return torch.stack([standing, ahead & (goal[:, 0] > 0), ahead & (goal[:, 0] <= 0), lateral, turning, h < 0.6,
                        (h >= 0.6) & (h < 0.75), h >= 0.75], dim=1)  # fmt: skip


def wbc_env(num_envs: int, device: str, seed: int, history: int | None = None,
            commands: CommandConfig | None = None, gait_period: float = 0.0) -> ColaEnv:  # fmt: skip
    """The stage-1 env as evaluated: the training command table (or `commands`), nominal physics, no pushes, no
    noise or delay, starts at the keyframe with ± 0.05 rad joint noise (not the training's scaled joints); the
    policy's gait clock, if it reads one."""
    return ColaEnv(stage_config("wbc", history=history, num_envs=num_envs, device=device, seed=seed,
                                gait_period=gait_period,
                                pushes=PushConfig(max_force=0.0), randomization=RandomizationConfig.off(),
                                resets=ResetConfig(), commands=commands or CommandConfig()))  # fmt: skip


PROBE_COMMANDS = {"forward 0.6 m/s": (0.6, 0.0, 0.0), "backward 0.4 m/s": (-0.4, 0.0, 0.0),
                  "lateral 0.4 m/s": (0.0, 0.4, 0.0), "turn 1.0 rad/s": (0.0, 0.0, 1.0),
                  "stand": (0.0, 0.0, 0.0)}  # fmt: skip
"""The gait probe's fixed commands (vx, vy heading frame, wz)."""
PROBE_HEIGHT = 0.75
"""The gait probe's pelvis height command, m."""


@dataclass(frozen=True)
class GaitProbe:
    """One fixed command held for a whole rollout: what the robot does with it, after the first `settle` seconds."""

    vx: float
    """Mean forward velocity (heading frame) of the alive worlds, m/s."""
    vy: float
    """Mean lateral velocity, m/s."""
    wz: float
    """Mean yaw rate, rad/s."""
    single_stance: float
    """Share of alive world-steps with exactly one foot in contact."""
    foot_lift: float
    """Highest any foot's lowest collider point rose above the ground, m."""
    cadence: float
    """Touchdowns (either foot coming into contact) per second of alive world-time: a person walks at about 2;
    a rapid tapping gait reads high, and its rhythm comes back as yaw-rate chatter in the carry."""
    swing: float
    """Mean air time of the swings that ended in one of those touchdowns, s (0 without any)."""
    falls: int
    """Worlds whose episode ended in a failure."""


def probe_commands(command: tuple[float, float, float]) -> CommandConfig:
    """A command table that only ever draws `command` (height PROBE_HEIGHT, EE goals at the default grasp)."""
    vx, vy, wz = command
    standing = 1.0 if command == (0.0, 0.0, 0.0) else 0.0
    return CommandConfig(vx=(vx, vx), vy=(vy, vy), wz=(wz, wz), height=(PROBE_HEIGHT, PROBE_HEIGHT),
                         standing_fraction=standing, ee_cube=0.0, ee_cone=0.0)  # fmt: skip


@torch.inference_mode()
def gait_probe(env: ColaEnv, policy: Policy, seconds: float = 5.0, settle: float = 1.0) -> GaitProbe:
    """Rolls every world for `seconds` from a fresh reset under the env's (fixed) command; see `GaitProbe`."""
    steps, first = env.rollout_steps(seconds), int(round(settle / env.dt))
    obs = env.reset()
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=env.torch_device)
    vel = torch.zeros(3, device=env.torch_device)
    live_steps, single, lift, touchdowns, air = 0, 0, 0.0, 0, 0.0
    for i in range(steps):
        obs, _, done, _ = env.step(policy(obs))
        alive &= ~(done.bool() & ~env.t_truncated.bool())
        if i < first:
            continue
        counted = (env.t_robot_landing_air_time > 0) & alive[:, None]  # feet that touched down this step
        touchdowns += int(counted.sum())
        air += float(env.t_robot_landing_air_time[counted].sum())
        head = torch.cat([heading_velocity(env), env.t_robot_ang_vel[:, 2:3]], dim=1)
        vel += head[alive].sum(dim=0)
        live_steps += int(alive.sum())
        single += int(((env.t_robot_foot_contact.sum(dim=1) == 1) & alive).sum())
        if alive.any():
            lift = max(lift, float(env.t_robot_foot_clearance[alive].max()))
    mean = (vel / max(live_steps, 1)).tolist()
    return GaitProbe(*mean, single_stance=single / max(live_steps, 1), foot_lift=lift,
                     cadence=touchdowns / max(live_steps * env.dt, 1e-9), swing=air / max(touchdowns, 1),
                     falls=int((~alive).sum()))  # fmt: skip


@torch.inference_mode()
def evaluate_tracking(env: ColaEnv, policy: Policy, seconds: float | None = None) -> TrackingResult:
    """Rolls every world for `seconds` (default one episode) from a fresh reset; see the module docstring."""
    steps = env.max_episode_length if seconds is None else env.rollout_steps(seconds)
    obs = env.reset()
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=env.torch_device)
    sums = torch.zeros(3, device=env.torch_device)
    count = torch.zeros((), device=env.torch_device)
    kind_sums = torch.zeros(len(COMMAND_KINDS), 3, device=env.torch_device)
    kind_count = torch.zeros(len(COMMAND_KINDS), device=env.torch_device)
    for _ in range(steps):
        goal = env.t_goal.clone()  # the command the policy acted on
        obs, _, done, _ = env.step(policy(obs))
        failed = done.bool() & ~env.t_truncated.bool()
        alive &= ~failed
        v_head = heading_velocity(env)
        errs = torch.stack([(v_head - goal[:, :2]).norm(dim=1), (env.t_robot_ang_vel[:, 2] - goal[:, 2]).abs(),
                            (env.t_robot_height - goal[:, 3]).abs()])  # fmt: skip
        live = alive & ~done.bool()
        sums += (errs * live).sum(dim=1)
        count += live.sum()
        kinds = command_kinds(goal) & live[:, None]
        kind_sums += kinds.T.float() @ errs.T
        kind_count += kinds.sum(dim=0)
    means = (sums / count.clamp(min=1)).tolist()
    per_kind = (kind_sums / kind_count.clamp(min=1)[:, None]).tolist()
    share = (kind_count / count.clamp(min=1)).tolist()
    by_command = {k: {"lin_vel_err": e[0], "ang_vel_err": e[1], "height_err": e[2], "share": f}
                  for k, e, f in zip(COMMAND_KINDS, per_kind, share, strict=True)}  # fmt: skip
    return TrackingResult(*means, survival=float(alive.float().mean()), worlds=env.num_envs, seconds=steps * env.dt,
                          by_command=by_command)  # fmt: skip


def reference(commands: CommandConfig, nominal_height: float) -> TrackingResult:
    """Expected errors of a robot standing still at `nominal_height`, under the command table (closed form
    for the height and yaw; the linear error by quadrature over the uniform ranges)."""
    moving = 1.0 - commands.standing_fraction
    lo, hi = commands.wz
    yaw = moving * (lo * lo + hi * hi) / (2 * (hi - lo)) if hi > lo else moving * abs(lo)
    a, b = commands.height
    c = nominal_height
    height = ((c - a) ** 2 + (b - c) ** 2) / (2 * (b - a)) if b > a else abs(c - a)
    vx = np.linspace(*commands.vx, 201)
    vy = np.linspace(*commands.vy, 201)
    lin = moving * float(np.hypot(*np.meshgrid(vx, vy)).mean())
    return TrackingResult(lin, yaw, height, survival=1.0, worlds=0, seconds=0.0)


def heading_velocity(env: ColaEnv, world_velocity: torch.Tensor | None = None) -> torch.Tensor:
    """(n, 2) a planar world-frame velocity (default: the pelvis's) of every world in its robot's heading frame
    (forward, left), m/s."""
    yaw = _yaw(env.world.qpos[:, 3:7])
    v = env.t_robot_lin_vel if world_velocity is None else world_velocity
    c, s = torch.cos(yaw), torch.sin(yaw)
    return torch.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], dim=1)


def _yaw(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q.unbind(dim=1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
