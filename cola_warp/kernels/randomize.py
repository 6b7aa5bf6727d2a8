"""Domain randomization inside the step graph: per-world model fields drawn at reset (friction, link masses,
torso mass and centre of mass, actuator gains), base velocity kicks on a per-world timer, and the action
delay ring. Every draw comes from the world's own RNG stream."""

import warp as wp

from cola_warp.kernels.commands import uniform
from cola_warp.kernels.common import write_yaw_quat

wp.set_module_options({"enable_backward": False})

vec10 = wp.types.vector(length=10, dtype=float)


@wp.struct
class PhysicsRanges:
    """What `randomize_physics` draws; a flag of 0 leaves that field nominal."""

    friction: wp.vec2
    use_friction: int
    mass_scale: wp.vec2
    use_mass: int
    torso_mass: wp.vec2
    use_torso_mass: int
    torso_com: float
    gain_scale: wp.vec2
    use_gains: int


@wp.kernel
def randomize_physics(
    mask: wp.array[wp.int32],
    rng: wp.array[wp.uint32],
    ranges: PhysicsRanges,
    friction_geoms: wp.array[int],
    robot_bodies: wp.array[int],
    torso: int,
    nominal_friction: wp.array[wp.vec3],
    nominal_mass: wp.array[float],
    nominal_inertia: wp.array[wp.vec3],
    nominal_ipos: wp.array[wp.vec3],
    nominal_kp: wp.array[float],
    nominal_kd: wp.array[float],
    geom_friction: wp.array2d[wp.vec3],
    body_mass: wp.array2d[float],
    body_inertia: wp.array2d[wp.vec3],
    body_ipos: wp.array2d[wp.vec3],
    gainprm: wp.array2d[vec10],
    biasprm: wp.array2d[vec10],
):
    """For the masked worlds: one friction for the ground and the robot (MuJoCo takes the larger of a pair's two),
    a mass factor per link (inertia scaled with it), the torso's extra mass and shifted centre of mass, and
    independent kp and kd factors per actuator (a position actuator: gain kp, bias (0, -kp, -kd))."""
    w = wp.tid()
    if mask[w] == 0:
        return
    if ranges.use_friction != 0:
        mu = uniform(rng, w, ranges.friction[0], ranges.friction[1])
        for i in range(friction_geoms.shape[0]):
            g = friction_geoms[i]
            f = nominal_friction[g]
            geom_friction[w, g] = wp.vec3(mu, f[1], f[2])
    for i in range(robot_bodies.shape[0]):
        b = robot_bodies[i]
        s = float(1.0)
        if ranges.use_mass != 0:
            s = uniform(rng, w, ranges.mass_scale[0], ranges.mass_scale[1])
        m = nominal_mass[b] * s
        ipos = nominal_ipos[b]
        if b == torso:
            if ranges.use_torso_mass != 0:
                m = m + uniform(rng, w, ranges.torso_mass[0], ranges.torso_mass[1])
            c = ranges.torso_com
            ipos = ipos + wp.vec3(uniform(rng, w, -c, c), uniform(rng, w, -c, c), uniform(rng, w, -c, c))
        body_mass[w, b] = m
        body_inertia[w, b] = nominal_inertia[b] * (m / nominal_mass[b])
        body_ipos[w, b] = ipos
    for a in range(nominal_kp.shape[0]):
        skp = float(1.0)
        skd = float(1.0)
        if ranges.use_gains != 0:
            skp = uniform(rng, w, ranges.gain_scale[0], ranges.gain_scale[1])
            skd = uniform(rng, w, ranges.gain_scale[0], ranges.gain_scale[1])
        gain = gainprm[w, a]
        bias = biasprm[w, a]
        gain[0] = nominal_kp[a] * skp
        bias[1] = -nominal_kp[a] * skp
        bias[2] = -nominal_kd[a] * skd
        gainprm[w, a] = gain
        biasprm[w, a] = bias


@wp.kernel
def kick_bases(
    rng: wp.array[wp.uint32],
    reset: wp.array[wp.int32],
    max_speed: float,
    interval: wp.vec2,
    timer: wp.array[int],
    qvel: wp.array2d[float],
):
    """Counts each world's steps to its next kick (drawn in `interval`, policy steps); at zero the base's x and y
    velocity get a kick of up to ± max_speed each. A world just reset draws a fresh timer."""
    w = wp.tid()
    if reset[w] != 0 or timer[w] <= 0:
        if reset[w] == 0:
            qvel[w, 0] = qvel[w, 0] + uniform(rng, w, -max_speed, max_speed)
            qvel[w, 1] = qvel[w, 1] + uniform(rng, w, -max_speed, max_speed)
        timer[w] = int(wp.round(uniform(rng, w, interval[0], interval[1])))
    timer[w] = timer[w] - 1


@wp.kernel
def yaw_carry_set(
    mask: wp.array[wp.int32],
    rng: wp.array[wp.uint32],
    max_yaw: float,
    support_qpos: int,
    qpos: wp.array2d[float],
    set_yaw: wp.array[float],
    yaw_ref: wp.array[float],
):
    """Turns the whole robot–object–human set of a reset world by a yaw in ± max_yaw about the robot's root: the
    robot's root and the support body (the object hangs from it) together; the human's yaw target with them."""
    w = wp.tid()
    if mask[w] == 0:
        return
    yaw = uniform(rng, w, -max_yaw, max_yaw)
    set_yaw[w] = yaw
    yaw_ref[w] = yaw
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    dx = qpos[w, support_qpos] - qpos[w, 0]
    dy = qpos[w, support_qpos + 1] - qpos[w, 1]
    qpos[w, support_qpos] = qpos[w, 0] + c * dx - s * dy
    qpos[w, support_qpos + 1] = qpos[w, 1] + s * dx + c * dy
    write_yaw_quat(qpos, w, 3, yaw)  # the robot's root
    write_yaw_quat(qpos, w, support_qpos + 3, yaw)  # the human's hands


@wp.kernel
def draw_delays(mask: wp.array[wp.int32], rng: wp.array[wp.uint32], max_delay: int, delay: wp.array[int]):
    """A delay of 0..max_delay policy steps per reset world."""
    w = wp.tid()
    if mask[w] == 0:
        return
    delay[w] = wp.min(int(uniform(rng, w, 0.0, float(max_delay) + 1.0)), max_delay)
