"""Per-world quantities derived once per policy step and shared by rewards, terminations, metrics and
observations, as named arrays: the robot's base, feet and grasp points, and (carry) the object, the
human's support body and the force between them. Velocities of feet and object are finite differences
over the policy step; the interaction force is the mean over the step's physics sub-steps."""

import warp as wp

from cola_warp.kernels.common import Ground, ground_height, height_above_ground, qpos_quat

wp.set_module_options({"enable_backward": False})

CONTACT_CLEARANCE = 0.005
"""A foot whose lowest collider point is less than this above the terrain is in contact, m (Isaac Lab's contact
sensor counts a touch; the margin covers soft-contact give, about 1 mm, and the terrain's creases)."""
SWING_HEIGHT = 0.093
"""Height above the terrain a swinging foot site should reach, m: the release's 0.13 m for the ankle-roll link
origin, less the site's 0.037 m below that origin."""
SWING_TOLERANCE = 0.02
"""A swinging foot within this of SWING_HEIGHT has reached it, m (the release's threshold)."""


@wp.struct
class RobotState:
    """The robot's derived state (world frame unless named otherwise)."""

    lin_vel: wp.array[wp.vec3]
    """Pelvis linear velocity, world."""
    ang_vel: wp.array[wp.vec3]
    """Pelvis angular velocity, world."""
    ang_vel_b: wp.array[wp.vec3]
    """Pelvis angular velocity, pelvis frame."""
    gravity_b: wp.array[wp.vec3]
    """Unit gravity in the pelvis frame (projected gravity)."""
    torso_gravity_b: wp.array[wp.vec3]
    """Unit gravity in the torso frame."""
    height: wp.array[float]
    """Pelvis height above the terrain below it, m."""
    foot_pos: wp.array2d[wp.vec3]
    """Foot sites (left, right), world."""
    foot_vel: wp.array2d[wp.vec3]
    """Foot site velocities over the policy step, world."""
    foot_contact: wp.array2d[wp.int32]
    """1 where a foot's clearance is under CONTACT_CLEARANCE (rewards and critic read the same flag)."""
    foot_clearance: wp.array2d[float]
    """Lowest point of each foot's colliders above the plane of the ground under it, m."""
    foot_height: wp.array2d[float]
    """Foot site height above the terrain below it, m."""
    air_time: wp.array2d[float]
    """Time since each foot left contact (0 while in contact), s."""
    contact_time: wp.array2d[float]
    """Time since each foot touched down (0 while in the air), s."""
    landing_air_time: wp.array2d[float]
    """Air time of the swing a foot ended by touching down this policy step (0 on other steps), s."""
    swing_reached: wp.array2d[wp.int32]
    """1 once a foot has come within SWING_TOLERANCE of SWING_HEIGHT in its current swing (0 in contact)."""
    knee_pos: wp.array2d[wp.vec3]
    """Knee link origins (left, right), world."""
    foot_forward_b: wp.array2d[wp.vec3]
    """Each foot body's x axis (toes forward) in the pelvis frame."""
    grasp_pos: wp.array2d[wp.vec3]
    """Grasp points (left, right) relative to the pelvis, pelvis frame."""
    grasp_quat: wp.array2d[wp.quat]
    """Hand orientations relative to the pelvis."""


@wp.struct
class CarryState:
    """The carried object, the support body (the human's hands) and the force between them."""

    robot_end: wp.array[wp.vec3]
    """The object's robot end (midway between the grasp points), world."""
    human_end: wp.array[wp.vec3]
    """The object's human end, world."""
    com: wp.array[wp.vec3]
    """The object's centre of mass, world."""
    quat: wp.array[wp.quat]
    """The object's orientation."""
    com_vel: wp.array[wp.vec3]
    """Velocity of the object's centre of mass over the policy step, world."""
    ang_vel: wp.array[wp.vec3]
    """The object's angular velocity over the policy step, world."""
    support_vel: wp.array[wp.vec3]
    """The support body's linear velocity, world."""
    support_yaw_rate: wp.array[float]
    """The support body's yaw rate, rad/s: world z of its angular velocity (free joints keep it in the body frame),
    as the robot's `ang_vel`."""
    force: wp.array[wp.vec3]
    """Force of the support body on the object, mean over the policy step's physics steps, world, N."""
    force_sum: wp.array[wp.vec3]
    """Running sum of that force over the current policy step's physics steps."""


@wp.kernel
def accumulate_interaction_force(
    xfrc: wp.array2d[wp.spatial_vector],
    qacc: wp.array2d[float],
    support_body: int,
    support_dof: int,
    support_mass: float,
    gravity: float,
    carry: CarryState,
):
    """After a physics step: the force the support body put on the object through their joint.

    The support body touches nothing but the object, so Newton's law on it alone gives that force:
    m a = F_controller + m g + F_object→support, hence F_support→object = F_controller + m g - m a
    (a = the step's qacc of its free joint, world frame). This is the force part of MuJoCo's cfrc_int of
    the object body, without a pass over every body."""
    w = wp.tid()
    f = wp.spatial_top(xfrc[w, support_body])
    a = wp.vec3(qacc[w, support_dof], qacc[w, support_dof + 1], qacc[w, support_dof + 2])
    carry.force_sum[w] = carry.force_sum[w] + f + support_mass * (wp.vec3(0.0, 0.0, -gravity) - a)


@wp.func
def _gait_timers(robot: RobotState, w: int, f: int, contact: bool, new: bool, at_swing_height: bool, dt: float):
    """Air and contact time of foot f (as Isaac Lab's contact sensor keeps them), the air time of a swing that ends
    this step and its swing-height flag."""
    if new:
        robot.air_time[w, f] = 0.0
        robot.contact_time[w, f] = 0.0
        robot.swing_reached[w, f] = 0
    robot.landing_air_time[w, f] = 0.0
    if contact:
        robot.landing_air_time[w, f] = robot.air_time[w, f]
        robot.contact_time[w, f] = robot.contact_time[w, f] + dt
        robot.air_time[w, f] = 0.0
        robot.swing_reached[w, f] = 0
    else:
        robot.air_time[w, f] = robot.air_time[w, f] + dt
        robot.contact_time[w, f] = 0.0
        if at_swing_height:
            robot.swing_reached[w, f] = 1


@wp.func
def _xyzw(xquat_mj: wp.quat) -> wp.quat:
    """MuJoCo's (w, x, y, z) body orientation as a warp quaternion, normalized."""
    return wp.normalize(wp.quat(xquat_mj[1], xquat_mj[2], xquat_mj[3], xquat_mj[0]))


@wp.func
def _sole_clearance(xpos: wp.vec3, xquat_mj: wp.quat, points: wp.array2d[wp.vec3], radius: wp.array2d[float],
                    f: int, ground: Ground) -> float:  # fmt: skip
    """Lowest of foot f's collider points (spheres of `radius` at `points`, in the foot body's frame) above the
    ground; xquat_mj is MuJoCo's (w, x, y, z)."""
    rot = _xyzw(xquat_mj)
    lowest = float(1.0e6)
    for k in range(points.shape[1]):
        p = xpos + wp.quat_rotate(rot, points[f, k])
        lowest = wp.min(lowest, height_above_ground(ground, p) - radius[f, k])
    return lowest


@wp.kernel
def derive_state(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.quat],
    xipos: wp.array2d[wp.vec3],
    site_xpos: wp.array2d[wp.vec3],
    sites: wp.vec4i,
    hand_bodies: wp.vec2i,
    knee_bodies: wp.vec2i,
    foot_bodies: wp.vec2i,
    torso_body: int,
    sole_points: wp.array2d[wp.vec3],
    sole_radius: wp.array2d[float],
    obj_body: int,
    support_qpos: int,
    support_qvel: int,
    substeps: int,
    dt: float,
    ground: Ground,
    obj_length: wp.array[float],
    fresh: wp.array[wp.int32],
    robot: RobotState,
    carry: CarryState,
):
    """sites = (left foot, right foot, left grasp, right grasp) site ids; sole_points / sole_radius (2, K): each
    foot's collision geometry as K spheres in its body's frame (a box's corners with radius 0); obj_body < 0 for no
    object."""
    w = wp.tid()
    q = qpos_quat(qpos, w, 3)
    root = wp.vec3(qpos[w, 0], qpos[w, 1], qpos[w, 2])
    omega_b = wp.vec3(qvel[w, 3], qvel[w, 4], qvel[w, 5])
    robot.lin_vel[w] = wp.vec3(qvel[w, 0], qvel[w, 1], qvel[w, 2])
    robot.ang_vel_b[w] = omega_b
    robot.ang_vel[w] = wp.quat_rotate(q, omega_b)
    robot.gravity_b[w] = wp.quat_rotate_inv(q, wp.vec3(0.0, 0.0, -1.0))
    robot.torso_gravity_b[w] = wp.quat_rotate_inv(_xyzw(xquat[w, torso_body]), wp.vec3(0.0, 0.0, -1.0))
    robot.height[w] = root[2] - ground_height(ground, root[0], root[1])
    new = fresh[w] != 0
    q_inv = wp.quat_inverse(q)
    for f in range(2):
        p = site_xpos[w, sites[f]]
        if new:
            robot.foot_vel[w, f] = wp.vec3(0.0)
        else:
            robot.foot_vel[w, f] = (p - robot.foot_pos[w, f]) / dt
        robot.foot_pos[w, f] = p
        h = p[2] - ground_height(ground, p[0], p[1])
        b = foot_bodies[f]
        clearance = _sole_clearance(xpos[w, b], xquat[w, b], sole_points, sole_radius, f, ground)
        contact = clearance < CONTACT_CLEARANCE
        robot.foot_height[w, f] = h
        robot.foot_clearance[w, f] = clearance
        robot.foot_contact[w, f] = wp.where(contact, 1, 0)
        _gait_timers(robot, w, f, contact, new, wp.abs(h - SWING_HEIGHT) < SWING_TOLERANCE, dt)
        robot.knee_pos[w, f] = xpos[w, knee_bodies[f]]
        robot.foot_forward_b[w, f] = wp.quat_rotate_inv(q, wp.quat_rotate(_xyzw(xquat[w, b]), wp.vec3(1.0, 0.0, 0.0)))
        robot.grasp_pos[w, f] = wp.quat_rotate_inv(q, site_xpos[w, sites[2 + f]] - root)
        robot.grasp_quat[w, f] = q_inv * _xyzw(xquat[w, hand_bodies[f]])
    if obj_body < 0:
        return
    oq = _xyzw(xquat[w, obj_body])
    origin = xpos[w, obj_body]
    com = xipos[w, obj_body]
    if new:
        carry.com_vel[w] = wp.vec3(0.0)
        carry.ang_vel[w] = wp.vec3(0.0)
    else:
        carry.com_vel[w] = (com - carry.com[w]) / dt
        dq = oq * wp.quat_inverse(carry.quat[w])
        if dq[3] < 0.0:
            dq = -dq
        carry.ang_vel[w] = wp.vec3(dq[0], dq[1], dq[2]) * (2.0 / dt)
    carry.robot_end[w] = origin
    carry.human_end[w] = origin + wp.quat_rotate(oq, wp.vec3(obj_length[w], 0.0, 0.0))
    carry.com[w] = com
    carry.quat[w] = oq
    carry.support_vel[w] = wp.vec3(qvel[w, support_qvel], qvel[w, support_qvel + 1], qvel[w, support_qvel + 2])
    omega_h = wp.vec3(qvel[w, support_qvel + 3], qvel[w, support_qvel + 4], qvel[w, support_qvel + 5])
    carry.support_yaw_rate[w] = wp.quat_rotate(qpos_quat(qpos, w, support_qpos + 3), omega_h)[2]
    carry.force[w] = carry.force_sum[w] / float(substeps)
    carry.force_sum[w] = wp.vec3(0.0)
