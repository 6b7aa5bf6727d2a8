"""Observation frames: the proprioceptive (O_wbc) and privileged (object) frames that go into the
history rings, and the per-step tails (command, object facts, critic extras) written after them."""

import warp as wp

from cola_warp.kernels.common import qpos_quat, terrain_height, yaw_of, yaw_quat

wp.set_module_options({"enable_backward": False})

POLICY_FRAME = 97  # joint pos 29, joint vel 29, root ang vel 3, root quat 4, gravity 3, last action 29
COMMAND_DIM = 18  # vx, vy, wz, h, then per hand EE position offset 3 and quaternion (w-first) 4
PRIV_FRAME = 13  # object position 3, quaternion 4, linear velocity 3, angular velocity 3 (robot heading frame)
PRIV_TAIL = 6  # object mass, length, applied vx, vy, wz, height
CRITIC_DIM = 10  # base lin vel (local) 3, base height 1, interaction force 2, foot contact 2, air time 2


@wp.kernel
def policy_frame(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    default_pose: wp.array[float],
    last_action: wp.array2d[float],
    frame: wp.array2d[float],
):
    w = wp.tid()
    n = default_pose.shape[0]
    for j in range(n):
        frame[w, j] = qpos[w, 7 + j] - default_pose[j]
        frame[w, n + j] = qvel[w, 6 + j] * 0.05
        frame[w, 2 * n + 10 + j] = last_action[w, j]
    q = qpos_quat(qpos, w, 3)
    g = wp.quat_rotate_inv(q, wp.vec3(0.0, 0.0, -1.0))
    for i in range(3):
        frame[w, 2 * n + i] = qvel[w, 3 + i] * 0.25
        frame[w, 2 * n + 7 + i] = g[i]
    for i in range(4):
        frame[w, 2 * n + 3 + i] = qpos[w, 3 + i]


@wp.kernel
def command_tail(
    goal: wp.array2d[float],
    ee_goal: wp.array2d[wp.transform],
    show_goal: int,
    show_ee: int,
    offset: int,
    out: wp.array2d[float],
):
    """Writes the goal command (zeros where the mode hides it) at out[w, offset:offset + 18]."""
    w = wp.tid()
    for i in range(4):
        out[w, offset + i] = wp.where(show_goal != 0, goal[w, i], 0.0)
    for h in range(2):
        t = ee_goal[w, h]
        p = wp.transform_get_translation(t)
        r = wp.transform_get_rotation(t)
        base = offset + 4 + 7 * h
        for i in range(3):
            out[w, base + i] = wp.where(show_ee != 0, p[i], 0.0)
        out[w, base + 3] = wp.where(show_ee != 0, r[3], 1.0)
        for i in range(3):
            out[w, base + 4 + i] = wp.where(show_ee != 0, r[i], 0.0)


@wp.kernel
def privileged_frame(
    qpos: wp.array2d[float],
    obj_pose: wp.array2d[wp.vec3],
    obj_quat: wp.array[wp.quat],
    obj_vel: wp.array2d[wp.vec3],
    fresh: wp.array[wp.int32],
    reset_end: wp.vec3,
    frame: wp.array2d[float],
):
    """Object state in the robot's heading frame, relative to the pelvis. Just-reset worlds use the
    reset pose (object level at the palms, at rest): their body poses are recomputed by the next step."""
    w = wp.tid()
    q = qpos_quat(qpos, w, 3)
    heading = yaw_quat(yaw_of(q))
    root = wp.vec3(qpos[w, 0], qpos[w, 1], qpos[w, 2])
    origin = obj_pose[w, 2]
    rot = obj_quat[w]
    v = wp.quat_rotate_inv(heading, obj_vel[w, 0])
    om = wp.quat_rotate_inv(heading, obj_vel[w, 1])
    if fresh[w] != 0:
        origin = reset_end
        rot = wp.quat_identity()
        v = wp.vec3(0.0)
        om = wp.vec3(0.0)
    p = wp.quat_rotate_inv(heading, origin - root)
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
    obj_mass: wp.array[float],
    obj_length: wp.array[float],
    applied: wp.array2d[float],
    offset: int,
    out: wp.array2d[float],
):
    w = wp.tid()
    out[w, offset] = obj_mass[w]
    out[w, offset + 1] = obj_length[w]
    for i in range(4):
        out[w, offset + 2 + i] = applied[w, i]


@wp.kernel
def critic_extras(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    base: wp.array2d[float],
    foot_pos: wp.array2d[wp.vec3],
    air_time: wp.array2d[float],
    fresh: wp.array[wp.int32],
    slope: wp.vec2,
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
    out[w, 3] = wp.where(new, qpos[w, 2] - terrain_height(qpos[w, 0], slope[0], slope[1]), base[w, 9])
    out[w, 4] = wp.where(new, 0.0, base[w, 11] * 0.01)
    out[w, 5] = wp.where(new, 0.0, base[w, 12] * 0.01)
    for f in range(2):
        out[w, 6 + f] = wp.where(new or foot_pos[w, f][2] < 0.04, 1.0, 0.0)
        out[w, 8 + f] = air_time[w, f]
