"""Typed task configurations: command ranges, reward weights, history lengths, termination limits."""

import math
from dataclasses import dataclass, field, fields

from cola_warp.assets.scene import SceneConfig

Range = tuple[float, float]
HEIGHT_COMMANDS = ("object", "nominal")
"""What a follower's policy sees as its height command (see `TaskConfig.height_command`)."""


def _check_range(name: str, r: Range) -> None:
    if not r[0] <= r[1]:
        raise ValueError(f"{name}: range {r} is empty (low must not exceed high)")


@dataclass(frozen=True)
class CommandConfig:
    """Goal command G and the applied velocity of the simulated human (paper tables)."""

    goal_period: float = 4.0
    """Seconds between goal resamples; the applied velocity is resampled twice as often."""
    vx: Range = (-0.8, 1.2)
    """Goal forward velocity, m/s (WBC table; the carry env overrides it)."""
    vy: Range = (-0.5, 0.5)
    """Goal lateral velocity, m/s."""
    wz: Range = (-1.2, 1.2)
    """Goal yaw rate, rad/s."""
    height: Range = (0.45, 0.9)
    """Goal root height (WBC) or support-body height (carry), m."""
    standing_fraction: float = 0.3
    """Fraction of goals with zero velocity (the height goal is kept), as in the release."""
    applied_noise: float = 0.1
    """Bound of the uniform noise added to the applied velocity, m/s (rad/s for yaw)."""
    ee_cube: float = 0.15
    """Edge of the cube around the default grasp position that EE position goals are drawn from, m."""
    ee_cone: float = 0.5235987755982988
    """Half-angle of the cone around the default grasp orientation for EE orientation goals, rad (π/6)."""
    ee_slerp_rate: float = 0.05
    """Fraction of the way the EE goal moves towards its sampled target per policy step (SLERP / lerp)."""

    def __post_init__(self) -> None:
        for name in ("vx", "vy", "wz", "height"):
            _check_range(f"commands.{name}", getattr(self, name))
        if self.goal_period <= 0:
            raise ValueError(f"commands.goal_period must be positive, got {self.goal_period}")
        for name in ("applied_noise", "ee_cube", "ee_cone"):
            if getattr(self, name) < 0:
                raise ValueError(f"commands.{name} must not be negative, got {getattr(self, name)}")
        if not 0 < self.ee_slerp_rate <= 1:
            raise ValueError(f"commands.ee_slerp_rate must be in (0, 1], got {self.ee_slerp_rate}")


CARRY_COMMANDS = CommandConfig(vx=(-0.6, 1.0), vy=(-0.3, 0.3), wz=(-0.8, 0.8), height=(0.5, 0.85))
"""The carry table: support-object linear velocity, angular velocity and height."""


@dataclass(frozen=True)
class RewardWeights:
    """Weight of every reward term (0 disables a term); each term is multiplied by the policy dt.

    Stage 1 follows the public COLA release's shape (Phase1RewardCfg): loose height terms, yaw tracking
    above linear, joint deviation without the leg pitch chain, positive air time, a termination penalty, the ankles'
    extra action-rate and limit penalties. Not modelled: the release's foot contact-force terms (feet_force,
    feet_stumble) and undesired_contacts (a body other than the feet touching the ground ends the episode here);
    feet_height is the release's carry-stage term, used in stage 1 too. The carry terms are the paper's table
    plus the release's carry-stage robot velocity tracking (robot_lin_vel, robot_yaw_vel).
    The kernel's slot of every term is generated from this order."""

    track_lin_vel: float = 1.8
    """exp(-|v_xy - v_cmd|^2 / 0.25) in the heading frame (WBC)."""
    track_ang_vel: float = 3.0
    """exp(-(w_z - w_cmd)^2 / 0.25) (WBC)."""
    track_lin_vel_fine: float = 0.0
    """exp(-|v_xy - v_cmd|^2 / 0.04) in the heading frame (WBC; off in the release's shape): a narrow kernel, steepest
    at an error of 0.14 m/s, that pays for the last 0.1-0.3 m/s of a command, where track_lin_vel's is nearly flat."""
    height_error: float = -1.0
    """max(|z - h_cmd| - 0.02, 0), m: the loose linear height penalty (WBC)."""
    height_tracking: float = 1.5
    """exp(-max(|z - h_cmd| - 0.02, 0) / 0.0625): the loose height reward (WBC)."""
    ee_position: float = 1.0
    """Sum over hands of exp(-|p_grasp - p_goal| / 0.0625), pelvis frame (WBC)."""
    ee_orientation: float = 1.0
    """Sum over hands of exp(-angle(q_grasp, q_goal) / 0.0625), pelvis frame (WBC)."""
    lin_vel_z: float = -1.0
    """v_z^2 of the pelvis."""
    ang_vel_xy: float = -0.05
    """|w_xy|^2 of the pelvis (body frame)."""
    orientation: float = -1.0
    """|g_xy|^2 of the projected gravity."""
    action_rate: float = -0.01
    """|a_t - a_{t-1}|^2."""
    joint_acc: float = -2.5e-7
    """|qacc|^2 over the robot joints."""
    energy: float = -1e-3
    """Euclidean norm over joints of the mechanical powers tau * qdot, W (the release's energy term)."""
    joint_limits: float = -1.0
    """Sum of how far joints are beyond 90 % of their range, rad."""
    deviation_hip: float = -0.15
    """L1 deviation from the default pose of hip yaw, hip roll, shoulder pitch and elbow, rad."""
    deviation_arms: float = -0.2
    """L1 deviation of waist roll and pitch, shoulder yaw and the wrists, rad."""
    deviation_waist_yaw: float = -0.1
    """L1 deviation of waist yaw, rad (hip pitch, knee, ankle and shoulder roll are free: squats are allowed)."""
    feet_slip: float = -0.25
    """Sum over feet in contact of |v_foot,xy|, m/s (the release's feet_slide: the speed, not its square)."""
    feet_air_time: float = 0.18
    """In single stance, min over feet of the time in its current mode (air or contact), capped at 0.4 s, while
    commanded to move (|v_xy| + |w_z| > 0.1, turning included): Isaac Lab's feet_air_time_positive_biped, as the
    release uses it."""
    gait_contact: float = 0.0
    """While commanded to move, the feet whose contact matches the gait clock's schedule (0, 1 or 2): a foot is
    meant to stand while its phase, the right foot's half a period after the left's, is below 0.55
    (unitree_rl_gym's G1 contact term). Needs `TaskConfig.gait_period`."""
    short_swing: float = 0.0
    """At each touchdown while commanded to move, how much shorter than 0.4 s the swing it ends was, s: legged_gym's
    first-contact air time as a penalty only (off in the release's shape; a negative weight makes each tap of a
    quick shuffling gait cost, where feet_air_time only pays less for it)."""
    feet_height: float = -0.5
    """While commanded to move: min over feet not yet at swing height this swing of |h_foot - 0.093 m|, less
    0.02 m (the release's penalty_feet_height, for the foot site instead of the ankle link)."""
    fly: float = -1.0
    """1 while neither foot is in contact."""
    feet_too_near: float = -2.0
    """max(0.2 m - |p_left foot - p_right foot|, 0)."""
    feet_too_far: float = -2.0
    """max(|p_left foot - p_right foot| - 0.42 m, 0)."""
    knees_too_near: float = -1.0
    """max(0.18 m - |p_left knee - p_right knee|, 0)."""
    knees_too_far: float = -1.0
    """max(|p_left knee - p_right knee| - 0.4 m, 0)."""
    torso_orientation: float = -2.0
    """|g_xy|^2 of the projected gravity in the torso frame (the release's body_orientation_l2 on the torso)."""
    feet_yaw: float = -0.1
    """Sum over feet of max(|y of the foot's forward axis in the pelvis frame| - 0.2, 0): toes turned in or out
    (the release's feet_orientation)."""
    ankle_action_rate: float = -0.01
    """|a_t - a_{t-1}|^2 over the ankle pitch and roll joints, on top of action_rate (the release's
    ankle_action_rate_l2)."""
    ankle_limits: float = -1.0
    """joint_limits over the ankle pitch and roll joints, on top of joint_limits (the release's ankle_pos_limits)."""
    joint_vel_limits: float = -0.5
    """Sum over joints of min(max(|qdot| - 0.9 qdot_max, 0), 1), rad/s, with each motor's velocity limit (the
    release's dof_vel_limits)."""
    stand_still: float = 0.2
    """exp(-(|v|^2 + |w|^2 + mean(qdot^2) + mean(da^2)) / 0.25) while the velocity command is zero (WBC)."""
    termination: float = -200.0
    """1 on the step an episode ends by failure (not by time-out)."""
    robot_lin_vel: float = 2.0
    """Carry: exp(-|v_pelvis,xy - v_applied|^2 / 0.25), world: the robot's own velocity against the one the human
    means to walk at (the release's carry-stage track_lin_vel_xy_yaw_frame_exp_world, 2.0, std 0.5; the paper adds
    its carry table to the WBC's tracking terms). Without it a leader that stands still lost only the object term's
    1 - e^-|v| and stood while the human pushed."""
    robot_lin_vel_fine: float = 0.0
    """Carry: exp(-|v_pelvis,xy - v_applied|^2 / 0.04), world (off in the release's shape): track_lin_vel_fine's narrow
    kernel on the human's intent, which pays for the last 0.1-0.3 m/s of the human's pace, where robot_lin_vel's is
    nearly flat (at a lag of 0.14 m/s robot_lin_vel still pays 93 %)."""
    robot_yaw_vel: float = 0.5
    """Carry: exp(-(w_z - w_applied)^2 / 0.25): the robot's yaw rate against the human's intended one (the
    release's carry-stage yaw-rate tracking, 0.5, std 0.5)."""
    robot_yaw_vel_fine: float = 0.0
    """Carry: exp(-(w_z - w_applied)^2 / 0.04) (off in the release's shape): the same narrow kernel on the yaw rate,
    steepest at an error of 0.14 rad/s, where robot_yaw_vel still pays 93 % (the gait's 5 Hz yaw rhythm sits there)."""
    obj_lin_vel: float = 1.0
    """Carry: exp(-|v_com,xy - v_applied|): the object's centre of mass against the human's velocity (world)."""
    obj_yaw_vel: float = 1.0
    """Carry: exp(-|w_obj,z - w_applied|): the object's yaw rate against the human's."""
    obj_z_vel: float = -0.05
    """Carry: |v_com,z| of the object."""
    end_height: float = -10.0
    """Carry: |h_human end - h_robot end|."""
    support_force: float = -0.002
    """Carry: |F_support-object,xy|, N."""

    @classmethod
    def names(cls) -> list[str]:
        """Term names in kernel order."""
        return [f.name for f in fields(cls)]

    def values(self) -> list[float]:
        """Weights in kernel order."""
        return [getattr(self, n) for n in self.names()]


WBC_ONLY = ("track_lin_vel", "track_ang_vel", "track_lin_vel_fine", "height_error", "height_tracking", "ee_position",
            "ee_orientation", "stand_still", "gait_contact")  # fmt: skip
"""Terms that track the WBC's own command: off in the carry env, whose tracking terms track the human's intent."""
CARRY_ONLY = ("robot_lin_vel", "robot_lin_vel_fine", "robot_yaw_vel", "robot_yaw_vel_fine", "obj_lin_vel",
              "obj_yaw_vel", "obj_z_vel", "end_height", "support_force")  # fmt: skip


@dataclass(frozen=True)
class SupportConfig:
    """The simulated human's controller (support-body wrench), with the public COLA release's gains and caps.

    Every force the human puts on the object passes through this wrench and the support body's own inertia
    (`SceneConfig.support_mass`): horizontal at most `force_cap`, vertical at most `lift_cap` in all
    (its own weight and its share of the object's included), yaw at most `yaw_cap`, roll and pitch at most
    `level_cap`. A robot that does not balance itself falls: the human cannot hold it up."""

    vel_kp: float = 30.0
    """Horizontal velocity P gain, N/(m/s)."""
    vel_ki: float = 60.0
    """Horizontal velocity I gain, N/m."""
    vel_kd: float = 0.1
    """Horizontal velocity D gain on the filtered acceleration, N/(m/s^2)."""
    force_cap: float = 100.0
    """Horizontal force cap, N (the integral stops growing outward while saturated)."""
    integral_cap: float = 15.0
    """Cap on the integral term's force, N."""
    vel_slew: float = 2.0
    """Largest rate of change of the horizontal velocity reference, m/s^2."""
    vel_deadband: float = 0.005
    """Velocity errors below this are treated as zero, m/s."""
    acc_cutoff: float = 20.0
    """Cut-off of the low-pass filter on the acceleration used by the D term, Hz."""
    height_kp: float = 800.0
    """Height P gain, N/m."""
    height_kd: float = 35.0
    """Height D gain, N s/m."""
    lift_cap: float = 300.0
    """Cap on the total vertical force (PD plus gravity compensation), N."""
    height_slew: float = 0.2
    """Largest speed of the height reference, m/s."""
    yaw_kp: float = 40.0
    """Yaw P gain toward the integrated yaw-rate target, N m/rad."""
    yaw_kd: float = 4.0
    """Yaw-rate gain, N m s/rad."""
    yaw_cap: float = 10.0
    """Yaw torque cap, N m."""
    level_kp: float = 100.0
    """Roll/pitch hold P gain of the hands (kept level), N m/rad."""
    level_kd: float = 5.0
    """Roll/pitch hold D gain, N m s/rad."""
    level_cap: float = 10.0
    """Cap on the roll/pitch hold torque, N m (a human's wrists)."""
    gain_range: Range = (0.8, 1.2)
    """Multiplicative range of every gain, drawn per world (and per gain) at reset."""

    def __post_init__(self) -> None:
        _check_range("support.gain_range", self.gain_range)
        if self.gain_range[0] < 0:
            raise ValueError(f"support.gain_range must not be negative, got {self.gain_range}")
        for name in ("force_cap", "integral_cap", "lift_cap", "yaw_cap", "level_cap", "vel_slew", "height_slew",
                     "acc_cutoff"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"support.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class TerminationConfig:
    """When an episode ends."""

    episode_seconds: float = 20.0
    """Episode length before a time-out, s."""
    min_base_height: float = 0.3
    """Fall: pelvis below this height above the terrain, m."""
    max_tilt: float = 1.0
    """Fall: pelvis tilt beyond this angle, rad."""
    body_contact: bool = True
    """Fall: any robot geom but the feet touches the ground."""
    max_object_tilt: float = 0.8
    """Object tilted: its roll or pitch beyond this, rad."""
    max_end_drop: float = 0.35
    """Object dropped: the robot end this far below the human end, m."""

    def __post_init__(self) -> None:
        if self.episode_seconds <= 0:
            raise ValueError(f"terminations.episode_seconds must be positive, got {self.episode_seconds}")


@dataclass(frozen=True)
class ResetConfig:
    """Randomization of the initial state."""

    joint_noise: float = 0.05
    """Uniform noise added to every robot joint of the carry keyframe, ± rad."""
    joint_scale: Range | None = None
    """Each keyframe joint times a factor drawn in this range, per joint, before the noise (joints at zero stay
    there); None: off. Stage 1 uses the release's reset_joints_by_scale (0.5, 1.5)."""
    randomize_object: bool = True
    """Draw object mass and length per world within the object's ranges."""
    object_mass_range: Range | None = None
    """Replaces every object's mass range (multiplicative; e.g. (1.5, 1.5) for the evaluation's heavy objects), also
    when `randomize_object` is off (which then keeps only the length nominal)."""

    def __post_init__(self) -> None:
        if self.joint_noise < 0:
            raise ValueError(f"resets.joint_noise must not be negative, got {self.joint_noise}")
        for name in ("joint_scale", "object_mass_range"):
            r = getattr(self, name)
            if r is not None:
                _check_range(f"resets.{name}", r)
                if r[0] < 0:
                    raise ValueError(f"resets.{name} must not be negative, got {r}")


WBC_RESETS = ResetConfig(joint_noise=0.0, joint_scale=(0.5, 1.5))
"""Stage 1 starts as the release's phase 1 does: every keyframe joint scaled by 0.5-1.5, no additive noise."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-world domain randomization, drawn at reset from the world's own RNG (the public release's ranges).
    None (or 0) switches an item off; `off()` switches all off."""

    friction: Range | None = (0.4, 1.0)
    """Sliding friction of the ground and the robot's geoms, one draw per world. MuJoCo has one coefficient per
    geom pair; the release's static 0.6–1.0 / dynamic 0.4–1.0 become the dynamic range."""
    mass_scale: Range | None = (0.9, 1.1)
    """Factor on every robot link's mass (and inertia), one draw per link."""
    torso_mass: Range | None = (-2.0, 2.0)
    """Mass added to the torso link, kg."""
    torso_com: float = 0.02
    """Shift of the torso's centre of mass, ± m per axis."""
    gain_scale: Range | None = (0.8, 1.2)
    """Factors on each actuator's kp and kd (separate draws); the action scale stays the nominal one."""
    action_delay: int = 1
    """Largest delay of the applied action, policy steps (0 to this, per world); the release uses 2 in carry."""
    obs_noise: bool = True
    """Uniform noise on the policy group's terms (the release's scales); never on the critic or privileged groups."""
    push_velocity: float = 1.0
    """Base velocity kicks, ± m/s in x and y (stage 1 only)."""
    push_interval: Range = (10.0, 12.0)
    """Seconds between base kicks, drawn per kick."""
    root_position: float = 0.5
    """Reset: root x and y offset, ± m (stage 1)."""
    root_yaw: float = 3.141592653589793
    """Reset: root yaw, ± rad (stage 1; the carry stages turn the whole set by it)."""
    root_velocity: float = 0.5
    """Reset: root linear and angular velocity, ± per component (stage 1)."""

    def __post_init__(self) -> None:
        for name in ("friction", "mass_scale", "torso_mass", "gain_scale", "push_interval"):
            r = getattr(self, name)
            if r is not None:
                _check_range(f"randomization.{name}", r)
        for name in ("friction", "mass_scale", "gain_scale"):
            r = getattr(self, name)
            if r is not None and r[0] < 0:
                raise ValueError(f"randomization.{name} must not be negative, got {r}")
        for name in ("torso_com", "push_velocity", "root_position", "root_yaw", "root_velocity"):
            if getattr(self, name) < 0:
                raise ValueError(f"randomization.{name} must not be negative, got {getattr(self, name)}")
        if self.action_delay < 0:
            raise ValueError(f"randomization.action_delay must not be negative, got {self.action_delay}")
        if self.push_interval[0] <= 0:
            raise ValueError(f"randomization.push_interval must be positive, got {self.push_interval}")

    @classmethod
    def off(cls) -> "RandomizationConfig":
        """Nominal physics, no delay, no noise, no base kicks, the keyframe root."""
        return cls(friction=None, mass_scale=None, torso_mass=None, torso_com=0.0, gain_scale=None, action_delay=0,
                   obs_noise=False, push_velocity=0.0, root_position=0.0, root_yaw=0.0, root_velocity=0.0)  # fmt: skip

    @property
    def physics(self) -> bool:
        """Whether any model field is drawn per world."""
        return any(x is not None for x in (self.friction, self.mass_scale, self.torso_mass, self.gain_scale)) or (
            self.torso_com > 0
        )


CARRY_RANDOMIZATION = RandomizationConfig(action_delay=2, push_velocity=0.0, root_position=0.0, root_velocity=0.0)
"""The carry stages: two steps of delay, no base kicks; at reset the whole robot–object–human set is turned by a
yaw in ± root_yaw about the robot's root (no offset or velocity: the human holds the object's far end)."""


@dataclass(frozen=True)
class PushConfig:
    """Random pushes on the end-effectors during WBC training."""

    max_force: float = 20.0
    """Largest push force per hand, N."""
    probability: float = 0.02
    """Chance per policy step that a hand's push is redrawn (else it persists)."""


@dataclass(frozen=True)
class TaskConfig:
    """One task: stage-1 WBC (no object) or the closed-loop carry env (stages 2-3)."""

    scene: SceneConfig = field(default_factory=lambda: SceneConfig(object=None))
    """What is simulated."""
    num_envs: int = 4
    """Parallel worlds."""
    device: str = "cpu"
    """"cpu", "cuda" or "cuda:N"."""
    decimation: int = 4
    """Physics steps per policy step (dt 0.005 x 4 = 50 Hz)."""
    mode: str = "leader"
    """"follower" (velocity goal hidden) or "leader" (goal given, in the robot's heading frame)."""
    height_command: str = "object"
    """Carry, follower: the height entry of the policy's command: "object" (the object's centre-of-mass height
    plus the keyframe's pelvis-to-grasp offset: the teacher's privileged view) or "nominal" (the keyframe's
    pelvis height: the student's, which sees no object state)."""
    history: int = 10
    """Frames kept for the policy and privileged groups (10, 25 or 50 in the paper)."""
    gait_period: float = 0.0
    """Period of the gait clock, s: the observation group "gait" holds sin and cos of 2π t / period (t the
    world's step count times the policy dt) and `gait_contact` pays steps on its schedule; 0: no clock."""
    action_scale: float = 0.25
    """Targets = default + action_scale * effort / kp * action."""
    action_clip: float = 10.0
    """Actions are clipped to ± this before scaling."""
    seed: int = 0
    """Seed of every per-world RNG."""
    capture: bool = True
    """Capture the env step as one graph."""
    commands: CommandConfig = field(default_factory=CommandConfig)
    """Goal and applied-velocity sampling."""
    rewards: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights."""
    support: SupportConfig = field(default_factory=SupportConfig)
    """Simulated human controller."""
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    """Episode end conditions."""
    resets: ResetConfig = field(default_factory=ResetConfig)
    """Initial state randomization."""
    pushes: PushConfig = field(default_factory=PushConfig)
    """End-effector pushes (WBC only)."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Domain randomization (physics, delay, observation noise, base kicks, reset root)."""
    nconmax: int | None = None
    """Contacts per world (None: sized from the scene, `world.buffer_sizes`)."""
    njmax: int | None = None
    """Constraint rows per world (None: sized from the scene, `world.buffer_sizes`)."""

    def __post_init__(self) -> None:
        if self.mode not in ("follower", "leader"):
            raise ValueError(f"mode must be 'follower' or 'leader', got {self.mode!r}")
        if self.height_command not in HEIGHT_COMMANDS:
            raise ValueError(f"height_command must be one of {list(HEIGHT_COMMANDS)}, got {self.height_command!r}")
        if self.history < 1:
            raise ValueError(f"history must be at least 1 frame, got {self.history}")
        if self.num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {self.num_envs}")
        if not (math.isfinite(self.gait_period) and self.gait_period >= 0):
            raise ValueError(f"gait_period must be 0 (no clock) or a positive period in s, got {self.gait_period}")
        if self.rewards.gait_contact != 0 and self.gait_period == 0:
            raise ValueError("the gait_contact reward needs a gait clock: set gait_period (e.g. 0.8 s)")
        if self.decimation < 1:
            raise ValueError(f"decimation must be at least 1, got {self.decimation}")
        if self.action_scale <= 0 or self.action_clip <= 0:
            raise ValueError("action_scale and action_clip must be positive")

    @property
    def is_carry(self) -> bool:
        """Whether the scene carries an object."""
        return self.scene.object is not None


def wbc_config(terrain: str = "flat", **overrides) -> TaskConfig:
    """Stage 1: the G1 alone, WBC command table, on flat ground or a tiled terrain."""
    overrides.setdefault("scene", SceneConfig(object=None, terrain=terrain))
    overrides.setdefault("resets", WBC_RESETS)
    return TaskConfig(**overrides)


def carry_config(object: str = "box", terrain: str = "flat", **overrides) -> TaskConfig:
    """Stages 2-3: the closed-loop carry env with the carry command table."""
    overrides.setdefault("commands", CARRY_COMMANDS)
    overrides.setdefault("randomization", CARRY_RANDOMIZATION)
    return TaskConfig(scene=SceneConfig(object=object, terrain=terrain), **overrides)


STAGES = ("wbc", "teacher", "student")
"""Training stages: WBC on the robot alone, teacher and student in the carry env."""


def stage_config(stage: str, object: str = "box", terrain: str = "flat", mode: str = "leader",
                 history: int | None = None, **overrides) -> TaskConfig:  # fmt: skip
    """The task of a stage; `history` defaults to the stage's (25 for the student, else 10)."""
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; choose one of {list(STAGES)}")
    if history is not None and history < 1:
        raise ValueError(f"history must be at least 1 frame, got {history}")
    overrides.update(history=history or (25 if stage == "student" else 10), mode=mode)
    overrides.setdefault("height_command", "nominal" if stage == "student" else "object")
    if stage == "wbc":
        return wbc_config(terrain, **overrides)
    return carry_config(object, terrain, **overrides)
