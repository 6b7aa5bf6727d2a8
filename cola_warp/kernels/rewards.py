"""Reward terms (WBC and carry tables), their weighted sum and per-term episode sums.

Term order is `RewardWeights.names()`. Each term value is multiplied by its weight and the policy dt.
"""

import warp as wp

from cola_warp.kernels.common import phi, qpos_quat, terrain_height, yaw_of, yaw_quat

wp.set_module_options({"enable_backward": False})

NUM_TERMS = 18
POSE_SIGMA_SQ = 0.09  # (0.3 rad)^2: the default-pose kernel's width
AIR_TIME_TARGET = 0.4
CONTACT_HEIGHT = 0.04


@wp.kernel
def compute_rewards(
    qpos: wp.array2d[float],
    qacc: wp.array2d[float],
    actuator_force: wp.array2d[float],
    base: wp.array2d[float],
    foot_pos: wp.array2d[wp.vec3],
    foot_vel: wp.array2d[wp.vec3],
    palm_rel: wp.array2d[wp.vec3],
    palm_default: wp.array[wp.vec3],
    obj_pose: wp.array2d[wp.vec3],
    obj_vel: wp.array2d[wp.vec3],
    goal: wp.array2d[float],
    applied: wp.array2d[float],
    ee_goal: wp.array2d[wp.transform],
    last_action: wp.array2d[float],
    prev_action: wp.array2d[float],
    default_pose: wp.array[float],
    soft_lo: wp.array[float],
    soft_hi: wp.array[float],
    weights: wp.array[float],
    dt: float,
    slope: wp.vec2,
    has_object: int,
    air_time: wp.array2d[float],
    terms: wp.array2d[float],
    reward: wp.array[float],
    episode_sums: wp.array2d[float],
):
    w = wp.tid()
    q = qpos_quat(qpos, w, 3)
    heading = yaw_quat(yaw_of(q))
    v_world = wp.vec3(base[w, 0], base[w, 1], 0.0)
    v_head = wp.quat_rotate_inv(heading, v_world)
    yaw_rate = base[w, 5]
    val = wp.vector(dtype=float, length=NUM_TERMS)

    # velocity tracking against the goal (WBC)
    val[0] = wp.exp(-((v_head[0] - goal[w, 0]) ** 2.0 + (v_head[1] - goal[w, 1]) ** 2.0) / 0.25)
    val[1] = wp.exp(-((yaw_rate - goal[w, 2]) ** 2.0) / 0.25)
    val[2] = wp.exp(-((qpos[w, 2] - goal[w, 3]) ** 2.0) / 0.01)
    ee = float(0.0)
    for h in range(2):
        target = palm_default[h] + wp.transform_get_translation(ee_goal[w, h])
        d = palm_rel[w, h] - target
        ee += wp.exp(-wp.dot(d, d) / 0.01)
    val[3] = ee

    rate = float(0.0)
    acc = float(0.0)
    tau = float(0.0)
    lim = float(0.0)
    pose = float(0.0)
    for j in range(last_action.shape[1]):
        da = last_action[w, j] - prev_action[w, j]
        rate += da * da
        acc += qacc[w, 6 + j] * qacc[w, 6 + j]
        tau += actuator_force[w, j] * actuator_force[w, j]
        x = qpos[w, 7 + j]
        lim += wp.max(soft_lo[j] - x, 0.0) + wp.max(x - soft_hi[j], 0.0)
        pose += (x - default_pose[j]) * (x - default_pose[j])
    val[4] = rate
    val[5] = acc
    val[6] = tau
    val[7] = lim
    val[17] = wp.exp(-pose / (float(last_action.shape[1]) * POSE_SIGMA_SQ))
    val[8] = base[w, 6] * base[w, 6] + base[w, 7] * base[w, 7]

    slip = float(0.0)
    air = float(0.0)
    moving = wp.abs(goal[w, 0]) + wp.abs(goal[w, 1]) + wp.abs(goal[w, 2]) > 0.1
    if has_object != 0:
        moving = wp.abs(applied[w, 0]) + wp.abs(applied[w, 1]) + wp.abs(applied[w, 2]) > 0.1
    for f in range(2):
        p = foot_pos[w, f]
        ground = terrain_height(p[0], slope[0], slope[1])
        contact = p[2] - ground < CONTACT_HEIGHT
        fv = foot_vel[w, f]
        if contact:
            slip += fv[0] * fv[0] + fv[1] * fv[1]
            if air_time[w, f] > 0.0 and moving:
                air += air_time[w, f] - AIR_TIME_TARGET
            air_time[w, f] = 0.0
        else:
            air_time[w, f] = air_time[w, f] + dt
    val[9] = slip
    val[10] = air
    val[11] = 1.0

    if has_object != 0:
        # applied velocity is in the support body's heading frame (level support: its yaw ≈ object's)
        sup_v = wp.vec3(applied[w, 0], applied[w, 1], 0.0)
        robot_end = obj_pose[w, 0]
        human_end = obj_pose[w, 1]
        axis = human_end - robot_end
        obj_heading = yaw_quat(wp.atan2(axis[1], axis[0]))
        target = wp.quat_rotate(obj_heading, sup_v)
        val[12] = phi(wp.length(wp.vec2(v_world[0] - target[0], v_world[1] - target[1])))
        val[13] = phi(yaw_rate - applied[w, 2])
        val[14] = wp.abs(obj_vel[w, 0][2])
        val[15] = wp.abs(human_end[2] - robot_end[2])
        val[16] = wp.length(wp.vec2(base[w, 11], base[w, 12]))

    total = float(0.0)
    for k in range(NUM_TERMS):
        r = val[k] * weights[k] * dt
        if not wp.isfinite(r):
            r = 0.0  # a diverged world (reset this step) must not poison returns or episode sums
        terms[w, k] = r
        episode_sums[w, k] = episode_sums[w, k] + r
        total += r
    reward[w] = total
