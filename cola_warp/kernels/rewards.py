"""Reward terms (WBC and carry tables), their weighted sum and per-term episode sums.

Every term has a slot named after its `RewardWeights` field (`TERM[name]`, and a warp constant per slot
for the kernel); each term value is multiplied by its weight and the policy dt.
"""

import warp as wp

from cola_warp.kernels.common import GAIT_STANCE, gait_phase, heading_of, phi
from cola_warp.kernels.state import SWING_HEIGHT, SWING_TOLERANCE, CarryState, RobotState
from cola_warp.tasks.config import RewardWeights

wp.set_module_options({"enable_backward": False})

TERM = {name: i for i, name in enumerate(RewardWeights.names())}
"""Slot of every reward term, in `RewardWeights` order."""
NUM_TERMS = len(TERM)
HEIGHT_DEADBAND = 0.02
HEIGHT_SCALE = 0.0625  # (0.25)^2, the release's std of its height and EE terms
TRACK_SCALE = 0.25  # (0.5)^2, the release's std of its velocity tracking
TRACK_FINE_SCALE = 0.04  # (0.2)^2: the narrow kernel of track_lin_vel_fine, robot_lin_vel_fine and robot_yaw_vel_fine
AIR_TIME_CAP = 0.4
LANDING_AIR_TIME = 0.4  # short_swing's swing length, s: a swing this long or longer costs nothing at touchdown
MOVING_COMMAND = 0.1  # |v_xy| + |w_z| of a command above this asks for steps (m/s and rad/s, as the release adds them)
FEET_NEAR, FEET_FAR, KNEES_NEAR, KNEES_FAR = 0.2, 0.42, 0.18, 0.4  # the release's phase-1 distances, m
FOOT_YAW_TOLERANCE = 0.2  # |y| of a foot's forward axis (pelvis frame) allowed before feet_yaw counts
VELOCITY_SOFT_RATIO = 0.9  # joint speeds beyond this share of the motor's limit are penalized
# joint groups of the deviation terms (`deviation_group` per joint)
DEV_NONE, DEV_HIP, DEV_ARMS, DEV_WAIST_YAW = 0, 1, 2, 3

_S = {name: wp.constant(i) for name, i in TERM.items()}
TRACK_LIN_VEL, TRACK_ANG_VEL, HEIGHT_ERROR, HEIGHT_TRACKING = (_S["track_lin_vel"], _S["track_ang_vel"],
                                                               _S["height_error"], _S["height_tracking"])  # fmt: skip
EE_POSITION, EE_ORIENTATION, LIN_VEL_Z, ANG_VEL_XY = (_S["ee_position"], _S["ee_orientation"], _S["lin_vel_z"],
                                                      _S["ang_vel_xy"])  # fmt: skip
ORIENTATION, ACTION_RATE, JOINT_ACC, ENERGY = _S["orientation"], _S["action_rate"], _S["joint_acc"], _S["energy"]
JOINT_LIMITS, DEVIATION_HIP, DEVIATION_ARMS = _S["joint_limits"], _S["deviation_hip"], _S["deviation_arms"]
DEVIATION_WAIST_YAW, FEET_SLIP, FEET_AIR_TIME = _S["deviation_waist_yaw"], _S["feet_slip"], _S["feet_air_time"]
SHORT_SWING, GAIT_CONTACT = _S["short_swing"], _S["gait_contact"]
STAND_STILL, TERMINATION, TRACK_LIN_VEL_FINE = _S["stand_still"], _S["termination"], _S["track_lin_vel_fine"]
FEET_HEIGHT, FLY, FEET_TOO_NEAR, FEET_TOO_FAR = _S["feet_height"], _S["fly"], _S["feet_too_near"], _S["feet_too_far"]
KNEES_TOO_NEAR, KNEES_TOO_FAR = _S["knees_too_near"], _S["knees_too_far"]
TORSO_ORIENTATION, FEET_YAW, ANKLE_ACTION_RATE = _S["torso_orientation"], _S["feet_yaw"], _S["ankle_action_rate"]
ANKLE_LIMITS, JOINT_VEL_LIMITS = _S["ankle_limits"], _S["joint_vel_limits"]
ROBOT_LIN_VEL, ROBOT_LIN_VEL_FINE, ROBOT_YAW_VEL = _S["robot_lin_vel"], _S["robot_lin_vel_fine"], _S["robot_yaw_vel"]
ROBOT_YAW_VEL_FINE = _S["robot_yaw_vel_fine"]
OBJ_LIN_VEL, OBJ_YAW_VEL, OBJ_Z_VEL = _S["obj_lin_vel"], _S["obj_yaw_vel"], _S["obj_z_vel"]
END_HEIGHT, SUPPORT_FORCE = _S["end_height"], _S["support_force"]
TermVector = wp.types.vector(length=NUM_TERMS, dtype=float)


@wp.func
def quat_angle(a: wp.quat, b: wp.quat) -> float:
    """Rotation angle between two orientations, rad."""
    d = wp.quat_inverse(a) * b
    return 2.0 * wp.atan2(wp.length(wp.vec3(d[0], d[1], d[2])), wp.abs(d[3]))


@wp.kernel
def compute_rewards(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    qacc: wp.array2d[float],
    actuator_force: wp.array2d[float],
    robot: RobotState,
    carry: CarryState,
    grasp_default: wp.array[wp.vec3],
    grasp_quat_default: wp.array[wp.quat],
    goal: wp.array2d[float],
    applied: wp.array2d[float],
    ee_goal: wp.array2d[wp.transform],
    last_action: wp.array2d[float],
    prev_action: wp.array2d[float],
    default_pose: wp.array[float],
    deviation_group: wp.array[int],
    ankle_joint: wp.array[wp.int32],
    soft_lo: wp.array[float],
    soft_hi: wp.array[float],
    velocity_limit: wp.array[float],
    terminated: wp.array[wp.int32],
    weights: wp.array[float],
    dt: float,
    has_object: int,
    step: wp.array[int],
    gait_period: float,
    terms: wp.array2d[float],
    reward: wp.array[float],
    episode_sums: wp.array2d[float],
):
    """goal = (vx, vy heading frame, wz, pelvis height) for the WBC; applied = the human's (vx, vy world, wz,
    height) in the carry env; step = the worlds' step counts, which drive the gait clock (gait_period > 0)."""
    w = wp.tid()
    val = TermVector()
    v = robot.lin_vel[w]
    v_head = wp.quat_rotate_inv(heading_of(qpos, w), v)
    yaw_rate = robot.ang_vel[w][2]

    # command tracking (WBC)
    lin_err2 = (v_head[0] - goal[w, 0]) ** 2.0 + (v_head[1] - goal[w, 1]) ** 2.0
    val[TRACK_LIN_VEL] = wp.exp(-lin_err2 / TRACK_SCALE)
    val[TRACK_LIN_VEL_FINE] = wp.exp(-lin_err2 / TRACK_FINE_SCALE)
    val[TRACK_ANG_VEL] = wp.exp(-((yaw_rate - goal[w, 2]) ** 2.0) / TRACK_SCALE)
    loose = wp.max(wp.abs(robot.height[w] - goal[w, 3]) - HEIGHT_DEADBAND, 0.0)
    val[HEIGHT_ERROR] = loose
    val[HEIGHT_TRACKING] = wp.exp(-loose / HEIGHT_SCALE)
    pos_r = float(0.0)
    rot_r = float(0.0)
    for h in range(2):
        tf = ee_goal[w, h]
        d = robot.grasp_pos[w, h] - (grasp_default[h] + wp.transform_get_translation(tf))
        pos_r += wp.exp(-wp.length(d) / HEIGHT_SCALE)
        target = wp.transform_get_rotation(tf) * grasp_quat_default[h]
        rot_r += wp.exp(-quat_angle(robot.grasp_quat[w, h], target) / HEIGHT_SCALE)
    val[EE_POSITION] = pos_r
    val[EE_ORIENTATION] = rot_r

    # base motion
    wb = robot.ang_vel_b[w]
    gb = robot.gravity_b[w]
    val[LIN_VEL_Z] = v[2] * v[2]
    val[ANG_VEL_XY] = wb[0] * wb[0] + wb[1] * wb[1]
    val[ORIENTATION] = gb[0] * gb[0] + gb[1] * gb[1]
    tg = robot.torso_gravity_b[w]
    val[TORSO_ORIENTATION] = tg[0] * tg[0] + tg[1] * tg[1]

    # joints
    rate = float(0.0)
    ankle_rate = float(0.0)
    acc = float(0.0)
    power2 = float(0.0)
    lim = float(0.0)
    ankle_lim = float(0.0)
    too_fast = float(0.0)
    dev = wp.vec4(0.0)
    qd2 = float(0.0)
    nj = last_action.shape[1]
    for j in range(nj):
        da = last_action[w, j] - prev_action[w, j]
        rate += da * da
        acc += qacc[w, 6 + j] * qacc[w, 6 + j]
        qd = qvel[w, 6 + j]
        qd2 += qd * qd
        power = actuator_force[w, j] * qd
        power2 += power * power
        too_fast += wp.clamp(wp.abs(qd) - VELOCITY_SOFT_RATIO * velocity_limit[j], 0.0, 1.0)
        x = qpos[w, 7 + j]
        beyond = wp.max(soft_lo[j] - x, 0.0) + wp.max(x - soft_hi[j], 0.0)
        lim += beyond
        if ankle_joint[j] != 0:
            ankle_rate += da * da
            ankle_lim += beyond
        dev[deviation_group[j]] = dev[deviation_group[j]] + wp.abs(x - default_pose[j])
    val[ACTION_RATE] = rate
    val[JOINT_ACC] = acc
    val[ENERGY] = wp.sqrt(power2)
    val[JOINT_LIMITS] = lim
    val[ANKLE_ACTION_RATE] = ankle_rate
    val[ANKLE_LIMITS] = ankle_lim
    val[JOINT_VEL_LIMITS] = too_fast
    val[DEVIATION_HIP] = dev[DEV_HIP]
    val[DEVIATION_ARMS] = dev[DEV_ARMS]
    val[DEVIATION_WAIST_YAW] = dev[DEV_WAIST_YAW]
    still = wp.abs(goal[w, 0]) + wp.abs(goal[w, 1]) + wp.abs(goal[w, 2]) <= 1e-3
    if still:
        motion = wp.dot(v, v) + wp.dot(wb, wb) + (qd2 + rate) / float(nj)
        val[STAND_STILL] = wp.exp(-motion / TRACK_SCALE)

    # feet (goal for the WBC, the human's applied velocity in the carry env)
    cmd = wp.vec3(goal[w, 0], goal[w, 1], goal[w, 2])
    if has_object != 0:
        cmd = wp.vec3(applied[w, 0], applied[w, 1], applied[w, 2])
    steps_asked = wp.length(wp.vec2(cmd[0], cmd[1])) + wp.abs(cmd[2]) > MOVING_COMMAND
    slip = float(0.0)
    in_contact = int(0)
    mode_time = wp.vec2(0.0)
    swing_gap = wp.vec2(0.0)
    toes_out = float(0.0)
    short = float(0.0)
    for f in range(2):
        toes_out += wp.max(wp.abs(robot.foot_forward_b[w, f][1]) - FOOT_YAW_TOLERANCE, 0.0)
        if robot.foot_contact[w, f] != 0:
            fv = robot.foot_vel[w, f]
            slip += wp.length(wp.vec2(fv[0], fv[1]))
            in_contact += 1
            mode_time[f] = robot.contact_time[w, f]
            if robot.landing_air_time[w, f] > 0.0:
                short += wp.max(LANDING_AIR_TIME - robot.landing_air_time[w, f], 0.0)
        else:
            mode_time[f] = robot.air_time[w, f]
        if robot.swing_reached[w, f] == 0:
            swing_gap[f] = wp.abs(robot.foot_height[w, f] - SWING_HEIGHT)
    val[FEET_SLIP] = slip
    val[FEET_YAW] = toes_out
    if in_contact == 1 and steps_asked:
        val[FEET_AIR_TIME] = wp.min(wp.min(mode_time[0], mode_time[1]), AIR_TIME_CAP)
    if steps_asked and gait_period > 0.0:
        phase = gait_phase(step[w], dt, gait_period)
        on_schedule = float(0.0)
        for f in range(2):
            foot_phase = phase + 0.5 * float(f)
            meant_to_stand = foot_phase - wp.floor(foot_phase) < GAIT_STANCE
            on_schedule += wp.where((robot.foot_contact[w, f] != 0) == meant_to_stand, 1.0, 0.0)
        val[GAIT_CONTACT] = on_schedule
    if steps_asked:
        val[SHORT_SWING] = short
        val[FEET_HEIGHT] = wp.max(wp.min(swing_gap[0], swing_gap[1]) - SWING_TOLERANCE, 0.0)
    val[FLY] = wp.where(in_contact == 0, 1.0, 0.0)
    feet = wp.length(robot.foot_pos[w, 0] - robot.foot_pos[w, 1])
    knees = wp.length(robot.knee_pos[w, 0] - robot.knee_pos[w, 1])
    val[FEET_TOO_NEAR] = wp.max(FEET_NEAR - feet, 0.0)
    val[FEET_TOO_FAR] = wp.max(feet - FEET_FAR, 0.0)
    val[KNEES_TOO_NEAR] = wp.max(KNEES_NEAR - knees, 0.0)
    val[KNEES_TOO_FAR] = wp.max(knees - KNEES_FAR, 0.0)
    val[TERMINATION] = float(terminated[w])

    if has_object != 0:
        dv = wp.vec2(v[0] - applied[w, 0], v[1] - applied[w, 1])
        lag2 = wp.dot(dv, dv)
        val[ROBOT_LIN_VEL] = wp.exp(-lag2 / TRACK_SCALE)
        val[ROBOT_LIN_VEL_FINE] = wp.exp(-lag2 / TRACK_FINE_SCALE)
        yaw_lag2 = (yaw_rate - applied[w, 2]) ** 2.0
        val[ROBOT_YAW_VEL] = wp.exp(-yaw_lag2 / TRACK_SCALE)
        val[ROBOT_YAW_VEL_FINE] = wp.exp(-yaw_lag2 / TRACK_FINE_SCALE)
        cv = carry.com_vel[w]
        val[OBJ_LIN_VEL] = phi(wp.length(wp.vec2(cv[0] - applied[w, 0], cv[1] - applied[w, 1])))
        val[OBJ_YAW_VEL] = phi(carry.ang_vel[w][2] - applied[w, 2])
        val[OBJ_Z_VEL] = wp.abs(cv[2])
        val[END_HEIGHT] = wp.abs(carry.human_end[w][2] - carry.robot_end[w][2])
        fo = carry.force[w]
        val[SUPPORT_FORCE] = wp.length(wp.vec2(fo[0], fo[1]))

    total = float(0.0)
    for k in range(NUM_TERMS):
        r = val[k] * weights[k] * dt
        if not wp.isfinite(r):
            r = 0.0  # a diverged world (reset this step) must not poison returns or episode sums
        terms[w, k] = r
        episode_sums[w, k] = episode_sums[w, k] + r
        total += r
    reward[w] = total
