"""Per-world quantities derived once per policy step and shared by rewards, terminations, metrics and
observations: base motion, feet, palms, and (carry) the object's ends, velocity and interaction force.
Velocities of feet and object are finite differences over the policy step."""

import warp as wp

from cola_warp.kernels.common import qpos_quat, terrain_height

wp.set_module_options({"enable_backward": False})


@wp.kernel
def derive_state(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.quat],
    site_xpos: wp.array2d[wp.vec3],
    qfrc_passive: wp.array2d[float],
    qfrc_constraint: wp.array2d[float],
    sites: wp.vec4i,
    obj_body: int,
    support_qvel: int,
    slide_dof: int,
    dt: float,
    slope: wp.vec2,
    obj_length: wp.array[float],
    fresh: wp.array[wp.int32],
    base: wp.array2d[float],
    foot_pos: wp.array2d[wp.vec3],
    foot_vel: wp.array2d[wp.vec3],
    palm_rel: wp.array2d[wp.vec3],
    obj_pose: wp.array2d[wp.vec3],
    obj_quat: wp.array[wp.quat],
    obj_vel: wp.array2d[wp.vec3],
):
    """sites = (left foot, right foot, left palm, right palm) site ids; obj_body < 0 for no object.

    base[w] = (v_x, v_y, v_z world, w_x, w_y, w_z world, g_x, g_y, g_z projected gravity, height above
    terrain, yaw rate of the support, F_int x, F_int y, support v_x, support v_y).
    obj_pose[w] = (robot end, human end, object origin); obj_vel[w] = (linear, angular) world.
    """
    w = wp.tid()
    q = qpos_quat(qpos, w, 3)
    root = wp.vec3(qpos[w, 0], qpos[w, 1], qpos[w, 2])
    omega = wp.quat_rotate(q, wp.vec3(qvel[w, 3], qvel[w, 4], qvel[w, 5]))
    grav = wp.quat_rotate_inv(q, wp.vec3(0.0, 0.0, -1.0))
    for i in range(3):
        base[w, i] = qvel[w, i]
        base[w, 3 + i] = omega[i]
        base[w, 6 + i] = grav[i]
    base[w, 9] = root[2] - terrain_height(root[0], slope[0], slope[1])
    new = fresh[w] != 0
    for f in range(2):
        p = site_xpos[w, sites[f]]
        if new:
            foot_vel[w, f] = wp.vec3(0.0)
        else:
            foot_vel[w, f] = (p - foot_pos[w, f]) / dt
        foot_pos[w, f] = p
        palm_rel[w, f] = wp.quat_rotate_inv(q, site_xpos[w, sites[2 + f]] - root)
    if obj_body < 0:
        return
    oq_mj = xquat[w, obj_body]
    oq = wp.normalize(wp.quat(oq_mj[1], oq_mj[2], oq_mj[3], oq_mj[0]))
    origin = xpos[w, obj_body]
    human = origin + wp.quat_rotate(oq, wp.vec3(obj_length[w], 0.0, 0.0))
    if new:
        obj_vel[w, 0] = wp.vec3(0.0)
        obj_vel[w, 1] = wp.vec3(0.0)
    else:
        obj_vel[w, 0] = (origin - obj_pose[w, 2]) / dt
        dq = oq * wp.quat_inverse(obj_quat[w])
        if dq[3] < 0.0:
            dq = -dq
        obj_vel[w, 1] = wp.vec3(dq[0], dq[1], dq[2]) * (2.0 / dt)
    obj_pose[w, 0] = origin
    obj_pose[w, 1] = human
    obj_pose[w, 2] = origin
    obj_quat[w] = oq
    base[w, 10] = qvel[w, support_qvel + 5]  # support body angular velocity is local; level body: ≈ world z
    base[w, 11] = qfrc_passive[w, slide_dof] + qfrc_constraint[w, slide_dof]
    base[w, 12] = qfrc_passive[w, slide_dof + 1] + qfrc_constraint[w, slide_dof + 1]
    base[w, 13] = qvel[w, support_qvel]
    base[w, 14] = qvel[w, support_qvel + 1]
