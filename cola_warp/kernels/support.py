"""The simulated human: the support body's wrench at physics rate.

Horizontal velocity PID toward the applied velocity (force-capped, integral frozen while saturated),
height PD toward the target plus gravity compensation (the support body and the human's share of
the object's weight, with that share's moment about the support body), yaw PD toward the integrated yaw-rate target,
and a roll/pitch hold (the human keeps their hands level). The wrench goes to `xfrc_applied` of the
support body; the human's effort is accumulated for the metrics.
"""

import warp as wp

from cola_warp.kernels.common import qpos_quat, yaw_of

wp.set_module_options({"enable_backward": False})

# gains[w, :] layout
VEL_KP, VEL_KI, VEL_KD, H_KP, H_KD, YAW_KP, YAW_KD, LVL_KP, LVL_KD = range(9)
NUM_GAINS = 9


@wp.kernel
def support_wrench(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    qpos_adr: int,
    qvel_adr: int,
    body: int,
    dt: float,
    gravity: float,
    gains: wp.array2d[float],
    caps: wp.vec3,
    acc_filter: float,
    support_mass: float,
    xipos: wp.array2d[wp.vec3],
    obj_body: int,
    obj_mass: wp.array[float],
    load_share: float,
    target_vel: wp.array[wp.vec2],
    target_height: wp.array[float],
    target_yaw_rate: wp.array[float],
    integ: wp.array[wp.vec2],
    prev_vel: wp.array[wp.vec2],
    acc: wp.array[wp.vec2],
    yaw_ref: wp.array[float],
    effort: wp.array[float],
    xfrc: wp.array2d[wp.spatial_vector],
):
    """caps = (horizontal force cap, vertical PD cap, yaw torque cap); the feed-forward weight is that of the
    support body plus `load_share` of the object's."""
    w = wp.tid()
    ff_weight = (support_mass + load_share * obj_mass[w]) * gravity
    g = gains[w]
    q = qpos_quat(qpos, w, qpos_adr + 3)
    z = qpos[w, qpos_adr + 2]
    v = wp.vec3(qvel[w, qvel_adr], qvel[w, qvel_adr + 1], qvel[w, qvel_adr + 2])
    omega = wp.quat_rotate(q, wp.vec3(qvel[w, qvel_adr + 3], qvel[w, qvel_adr + 4], qvel[w, qvel_adr + 5]))
    vxy = wp.vec2(v[0], v[1])

    # horizontal velocity PID, D on a low-pass-filtered acceleration
    a = acc[w] + acc_filter * ((vxy - prev_vel[w]) / dt - acc[w])
    acc[w] = a
    prev_vel[w] = vxy
    err = target_vel[w] - vxy
    f = g[VEL_KP] * err + g[VEL_KI] * integ[w] - g[VEL_KD] * a
    norm = wp.length(f)
    if norm > caps[0]:
        f = f * (caps[0] / norm)
    else:
        integ[w] = integ[w] + err * dt  # anti-windup: integrate only while unsaturated

    # height PD plus feed-forward weight
    fz = wp.clamp(g[H_KP] * (target_height[w] - z) - g[H_KD] * v[2], -caps[1], caps[1])
    fz = fz + ff_weight

    # yaw PD toward the integrated yaw-rate target
    yaw_ref[w] = yaw_ref[w] + target_yaw_rate[w] * dt
    yaw_err = wp.atan2(wp.sin(yaw_ref[w] - yaw_of(q)), wp.cos(yaw_ref[w] - yaw_of(q)))
    tz = wp.clamp(g[YAW_KP] * yaw_err + g[YAW_KD] * (target_yaw_rate[w] - omega[2]), -caps[2], caps[2])

    # roll/pitch hold
    up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    tilt = wp.cross(up, wp.vec3(0.0, 0.0, 1.0))
    txy = g[LVL_KP] * tilt - g[LVL_KD] * wp.vec3(omega[0], omega[1], 0.0)

    # feed-forward moment of the human's share of the object's weight, carried at its centre of mass
    arm = xipos[w, obj_body] - wp.vec3(qpos[w, qpos_adr], qpos[w, qpos_adr + 1], z)
    tff = wp.cross(arm, wp.vec3(0.0, 0.0, load_share * obj_mass[w] * gravity))

    xfrc[w, body] = wp.spatial_vector(f[0], f[1], fz, txy[0] + tff[0], txy[1] + tff[1], tz)
    effort[w] = effort[w] + wp.length(f) + wp.abs(fz - ff_weight)
