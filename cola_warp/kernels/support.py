"""The simulated human: the support body's wrench at physics rate, as the public COLA release's bar
controller computes it.

- Horizontal: PID on velocity toward the applied velocity (world frame; the reference slews at a bounded
  acceleration), D on a low-pass-filtered acceleration, the integral's force capped and frozen outward
  while saturated, the total capped.
- Vertical: PD toward a slew-limited height reference plus gravity compensation of the support body and
  of the human's share of the object's weight; the total vertical force is capped.
- Yaw: PD toward the integrated yaw-rate target, capped.
- Roll and pitch: the hands are kept level by a capped PD (a human's wrists).
Every cap bounds what the human can put on the object; the effort is accumulated for the metrics.
"""

import warp as wp

from cola_warp.kernels.common import Ground, ground_height, qpos_quat, yaw_of

wp.set_module_options({"enable_backward": False})

# gains[w, :] layout
VEL_KP, VEL_KI, VEL_KD, H_KP, H_KD, YAW_KP, YAW_KD, LVL_KP, LVL_KD = range(9)
NUM_GAINS = 9


@wp.struct
class SupportLimits:
    """Caps and rates of the support controller (the same in every world)."""

    force_cap: float
    integral_cap: float
    vel_slew: float
    vel_deadband: float
    acc_alpha: float
    lift_cap: float
    height_slew: float
    yaw_cap: float
    level_cap: float


@wp.struct
class SupportState:
    """Per-world controller state, cleared at reset."""

    vel_ref: wp.array[wp.vec2]
    """Slewed horizontal velocity reference, m/s."""
    integ: wp.array[wp.vec2]
    """Integral of the velocity error, m."""
    prev_vel: wp.array[wp.vec2]
    """Horizontal velocity at the previous physics step."""
    acc: wp.array[wp.vec2]
    """Low-pass-filtered horizontal acceleration."""
    height_ref: wp.array[float]
    """Slewed height reference, m."""
    yaw_ref: wp.array[float]
    """Integrated yaw target, rad."""
    effort: wp.array[float]
    """Sum over physics steps of |F_xy| + |F_z - feed-forward|, N."""


@wp.func
def clamp_norm(v: wp.vec2, cap: float) -> wp.vec2:
    n = wp.length(v)
    if n > cap:
        return v * (cap / n)
    return v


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
    limits: SupportLimits,
    support_mass: float,
    obj_mass: wp.array[float],
    load_share: wp.array[float],
    target_vel: wp.array[wp.vec2],
    target_height: wp.array[float],
    target_yaw_rate: wp.array[float],
    ground: Ground,
    state: SupportState,
    xfrc: wp.array2d[wp.spatial_vector],
):
    """The feed-forward weight is that of the support body plus `load_share` of the object's (the share a pin
    at the human end carries statically: the centre of mass's fraction of the way to the robot). The height
    target is above the ground under the support body: a human on a slope or a raised tile holds their hands
    at their own height."""
    w = wp.tid()
    g = gains[w]
    q = qpos_quat(qpos, w, qpos_adr + 3)
    z = qpos[w, qpos_adr + 2]
    v = wp.vec3(qvel[w, qvel_adr], qvel[w, qvel_adr + 1], qvel[w, qvel_adr + 2])
    omega = wp.quat_rotate(q, wp.vec3(qvel[w, qvel_adr + 3], qvel[w, qvel_adr + 4], qvel[w, qvel_adr + 5]))
    vxy = wp.vec2(v[0], v[1])

    # horizontal velocity PID (world frame)
    ref = state.vel_ref[w]
    ref = ref + clamp_norm(target_vel[w] - ref, limits.vel_slew * dt)
    state.vel_ref[w] = ref
    a = limits.acc_alpha * state.acc[w] + (1.0 - limits.acc_alpha) * (vxy - state.prev_vel[w]) / dt
    state.acc[w] = a
    state.prev_vel[w] = vxy
    err = ref - vxy
    if wp.length(err) < limits.vel_deadband:
        err = wp.vec2(0.0)
    f_i = clamp_norm(g[VEL_KI] * state.integ[w], limits.integral_cap)
    f_raw = g[VEL_KP] * err + f_i - g[VEL_KD] * a
    f = clamp_norm(f_raw, limits.force_cap)
    grow = err * dt
    if wp.length(f_raw) > limits.force_cap and wp.dot(grow, f_raw) > 0.0:
        # anti-windup: while saturated, drop the part of the error that would push further outward
        dirn = wp.normalize(f_raw)
        grow = grow - wp.dot(grow, dirn) * dirn
    integ = state.integ[w] + grow
    if g[VEL_KI] > 0.0 and wp.length(g[VEL_KI] * integ) > limits.integral_cap:
        integ = integ * (limits.integral_cap / wp.length(g[VEL_KI] * integ))
    state.integ[w] = integ

    # height PD toward the slewed reference, plus feed-forward weight, total capped
    ff = (support_mass + load_share[w] * obj_mass[w]) * gravity
    h_ref = state.height_ref[w]
    target = target_height[w] + ground_height(ground, qpos[w, qpos_adr], qpos[w, qpos_adr + 1])
    step = wp.clamp(target - h_ref, -limits.height_slew * dt, limits.height_slew * dt)
    h_ref = h_ref + step
    state.height_ref[w] = h_ref
    fz = wp.clamp(g[H_KP] * (h_ref - z) + g[H_KD] * (step / dt - v[2]) + ff, -limits.lift_cap, limits.lift_cap)

    # yaw PD toward the integrated yaw-rate target
    yaw_ref = state.yaw_ref[w] + target_yaw_rate[w] * dt
    state.yaw_ref[w] = yaw_ref
    yaw = yaw_of(q)
    yaw_err = wp.atan2(wp.sin(yaw_ref - yaw), wp.cos(yaw_ref - yaw))
    tz = wp.clamp(g[YAW_KP] * yaw_err + g[YAW_KD] * (target_yaw_rate[w] - omega[2]), -limits.yaw_cap, limits.yaw_cap)

    # roll/pitch: the hands kept level, capped
    up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    tilt = wp.cross(up, wp.vec3(0.0, 0.0, 1.0))
    lvl = g[LVL_KP] * wp.vec2(tilt[0], tilt[1]) - g[LVL_KD] * wp.vec2(omega[0], omega[1])
    lvl = clamp_norm(lvl, limits.level_cap)

    xfrc[w, body] = wp.spatial_vector(f[0], f[1], fz, lvl[0], lvl[1], tz)
    state.effort[w] = state.effort[w] + wp.length(f) + wp.abs(fz - ff)
