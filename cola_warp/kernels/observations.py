"""Observation frames: the proprioceptive (O_wbc) and privileged (object) frames that go into the
history rings, and the per-step tails (command, object facts, critic extras) written after them."""

import warp as wp

from cola_warp.kernels.common import Ground, gait_phase, ground_height, heading_of, qpos_quat, yaw_quat
from cola_warp.kernels.state import CarryState, RobotState

wp.set_module_options({"enable_backward": False})

POLICY_FRAME = 93  # joint pos 29, joint vel 29, root ang vel (body) 3, projected gravity 3, last action 29
LAST_ACTION = POLICY_FRAME - 29  # a policy frame's first last-action column
COMMAND_DIM = 18  # vx, vy (heading frame), wz, h, then per hand EE position offset 3 and quaternion (w-first) 4
PRIV_FRAME = 13  # object CoM position 3, quaternion 4, linear velocity 3, angular velocity 3 (robot heading frame)
PRIV_TAIL = 6  # object mass, length, applied vx, vy (heading frame), wz, height
CRITIC_DIM = 10  # base lin vel (local) 3, base height 1, interaction force (heading frame) 2, foot contact 2, air 2
GAIT_DIM = 2  # the gait clock: sin, cos of its phase
FORCE_SCALE = 0.01


@wp.kernel
def policy_frame(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    default_pose: wp.array[float],
    last_action: wp.array2d[float],
    rng: wp.array[wp.uint32],
    noise: wp.array[float],
    frame: wp.array2d[float],
):
    """O_wbc: heading-invariant (orientation enters through projected gravity only, as in the release), plus
    uniform noise of ± noise[i] on column i (0: none)."""
    w = wp.tid()
    n = default_pose.shape[0]
    for j in range(n):
        frame[w, j] = qpos[w, 7 + j] - default_pose[j]
        frame[w, n + j] = qvel[w, 6 + j] * 0.05
        frame[w, 2 * n + 6 + j] = last_action[w, j]
    g = wp.quat_rotate_inv(qpos_quat(qpos, w, 3), wp.vec3(0.0, 0.0, -1.0))
    for i in range(3):
        frame[w, 2 * n + i] = qvel[w, 3 + i] * 0.25
        frame[w, 2 * n + 3 + i] = g[i]
    state = rng[w]
    for i in range(noise.shape[0]):
        if noise[i] > 0.0:
            frame[w, i] = frame[w, i] + noise[i] * (2.0 * wp.randf(state) - 1.0)
    rng[w] = state


def policy_noise_scales(num_joints: int) -> list[float]:
    """The release's noise per policy-frame column, in the frame's units: joint position 0.01 rad, joint velocity
    1.5 rad/s, angular velocity 0.2 rad/s, projected gravity 0.05, last action 0."""
    return [0.01] * num_joints + [1.5 * 0.05] * num_joints + [0.2 * 0.25] * 3 + [0.05] * 3 + [0.0] * num_joints


@wp.struct
class CommandView:
    """How the goal reaches the policy: which entries it sees and what its height entry holds."""

    show_velocity: int
    """1: the goal's velocities (leader, WBC); 0: zeros (follower)."""
    show_ee: int
    """1: the EE goal (WBC); 0: the default grasp (carry)."""
    world_frame: int
    """1: the goal's (vx, vy) are in the world frame (carry) and are rotated into the robot's heading frame."""
    height_source: int
    """0: the goal's height (WBC); 1: goal height + offset (carry leader); 2: object CoM height + offset;
    3: the nominal height."""
    height_offset: float
    """Pelvis height minus grasp height at the carry keyframe, m."""
    nominal_height: float
    """Pelvis height at the carry keyframe, m."""
    height_range: wp.vec2
    """The WBC's height command range: the carry height entries are clamped to it."""


HEIGHT_FROM_GOAL, HEIGHT_FROM_CARRY_GOAL, HEIGHT_FROM_OBJECT, HEIGHT_NOMINAL = 0, 1, 2, 3


@wp.kernel
def command_tail(
    qpos: wp.array2d[float],
    goal: wp.array2d[float],
    ee_goal: wp.array2d[wp.transform],
    obj_com: wp.array[wp.vec3],
    view: CommandView,
    ground: Ground,
    offset: int,
    out: wp.array2d[float],
):
    """Writes the command the policy sees at out[w, offset:offset + 18]. Heights are above the ground under the
    robot (the object's centre of mass is measured from there)."""
    w = wp.tid()
    vel = wp.vec3(goal[w, 0], goal[w, 1], 0.0)
    if view.world_frame != 0:
        vel = wp.quat_rotate_inv(heading_of(qpos, w), vel)
    out[w, offset] = wp.where(view.show_velocity != 0, vel[0], 0.0)
    out[w, offset + 1] = wp.where(view.show_velocity != 0, vel[1], 0.0)
    out[w, offset + 2] = wp.where(view.show_velocity != 0, goal[w, 2], 0.0)
    h = goal[w, 3]
    if view.height_source == HEIGHT_FROM_CARRY_GOAL:
        h = goal[w, 3] + view.height_offset
    elif view.height_source == HEIGHT_FROM_OBJECT:
        h = obj_com[w][2] - ground_height(ground, qpos[w, 0], qpos[w, 1]) + view.height_offset
    elif view.height_source == HEIGHT_NOMINAL:
        h = view.nominal_height
    if view.height_source != HEIGHT_FROM_GOAL:
        h = wp.clamp(h, view.height_range[0], view.height_range[1])
    out[w, offset + 3] = h
    for k in range(2):
        t = ee_goal[w, k]
        p = wp.transform_get_translation(t)
        r = wp.transform_get_rotation(t)
        base = offset + 4 + 7 * k
        for i in range(3):
            out[w, base + i] = wp.where(view.show_ee != 0, p[i], 0.0)
        out[w, base + 3] = wp.where(view.show_ee != 0, r[3], 1.0)
        for i in range(3):
            out[w, base + 4 + i] = wp.where(view.show_ee != 0, r[i], 0.0)


@wp.kernel
def gait_clock(step: wp.array[int], dt: float, period: float, out: wp.array2d[float]):
    """The observation group "gait": sin and cos of 2π × the gait clock's phase."""
    w = wp.tid()
    angle = 2.0 * wp.pi * gait_phase(step[w], dt, period)
    out[w, 0] = wp.sin(angle)
    out[w, 1] = wp.cos(angle)


@wp.kernel
def copy_newest_frames(policy: wp.array2d[float], skip: int, out: wp.array2d[float]):
    """out[w, :n] = policy[w, skip:skip + n]: the newest frames of a longer history (n = out's frame columns)."""
    w, i = wp.tid()
    out[w, i] = policy[w, skip + i]


@wp.kernel
def privileged_frame(
    qpos: wp.array2d[float],
    carry: CarryState,
    fresh: wp.array[wp.int32],
    reset_end: wp.vec3,
    body_ipos: wp.array2d[wp.vec3],
    obj_body: int,
    set_yaw: wp.array[float],
    frame: wp.array2d[float],
):
    """Object state in the robot's heading frame, relative to the pelvis. Just-reset worlds use the
    reset pose (object level at the palms, at rest, the set turned by set_yaw about the root): their body poses are
    recomputed by the next step. reset_end = the object's origin at the keyframe relative to the keyframe's root
    (the reset set is drawn, turned and moved onto its tile as a whole)."""
    w = wp.tid()
    heading = heading_of(qpos, w)
    root = wp.vec3(qpos[w, 0], qpos[w, 1], qpos[w, 2])
    com = carry.com[w]
    rot = carry.quat[w]
    v = wp.quat_rotate_inv(heading, carry.com_vel[w])
    om = wp.quat_rotate_inv(heading, carry.ang_vel[w])
    if fresh[w] != 0:
        turn = yaw_quat(set_yaw[w])
        com = root + wp.quat_rotate(turn, reset_end + body_ipos[w, obj_body])
        rot = turn
        v = wp.vec3(0.0)
        om = wp.vec3(0.0)
    p = wp.quat_rotate_inv(heading, com - root)
    r = wp.quat_inverse(heading) * rot
    for i in range(3):
        frame[w, i] = p[i]
        frame[w, 7 + i] = v[i]
        frame[w, 10 + i] = om[i]
    frame[w, 3] = r[3]
    for i in range(3):
        frame[w, 4 + i] = r[i]


@wp.kernel
def privileged_tail(
    qpos: wp.array2d[float],
    obj_mass: wp.array[float],
    obj_length: wp.array[float],
    applied: wp.array2d[float],
    offset: int,
    out: wp.array2d[float],
):
    w = wp.tid()
    vel = wp.quat_rotate_inv(heading_of(qpos, w), wp.vec3(applied[w, 0], applied[w, 1], 0.0))
    out[w, offset] = obj_mass[w]
    out[w, offset + 1] = obj_length[w]
    out[w, offset + 2] = vel[0]
    out[w, offset + 3] = vel[1]
    out[w, offset + 4] = applied[w, 2]
    out[w, offset + 5] = applied[w, 3]


@wp.kernel
def critic_extras(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    robot: RobotState,
    carry: CarryState,
    has_object: int,
    fresh: wp.array[wp.int32],
    ground: Ground,
    out: wp.array2d[float],
):
    """Just-reset worlds use the reset pose (standing, at rest): their derived state still holds the
    ended episode's last step, which is NaN for a diverged world."""
    w = wp.tid()
    q = qpos_quat(qpos, w, 3)
    v = wp.quat_rotate_inv(q, wp.vec3(qvel[w, 0], qvel[w, 1], qvel[w, 2]))
    new = fresh[w] != 0
    for i in range(3):
        out[w, i] = v[i]
    out[w, 3] = wp.where(new, qpos[w, 2] - ground_height(ground, qpos[w, 0], qpos[w, 1]), robot.height[w])
    force = wp.vec3(0.0)
    if has_object != 0 and not new:
        force = wp.quat_rotate_inv(heading_of(qpos, w), carry.force[w]) * FORCE_SCALE
    out[w, 4] = force[0]
    out[w, 5] = force[1]
    for f in range(2):
        out[w, 6 + f] = wp.where(new, 1.0, float(robot.foot_contact[w, f]))
        out[w, 8 + f] = wp.where(new, 0.0, robot.air_time[w, f])
