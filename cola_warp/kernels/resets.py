"""Randomized initial state of the worlds being reset: joint noise, per-world object (mass, length and
its geometry in the batched model fields), support-body gains and controller state, pushes cleared."""

import warp as wp

from cola_warp.kernels.commands import uniform
from cola_warp.kernels.common import write_yaw_quat
from cola_warp.kernels.support import SupportState

wp.set_module_options({"enable_backward": False})


@wp.kernel
def randomize_robot(
    mask: wp.array[wp.int32],
    rng: wp.array[wp.uint32],
    joint_noise: float,
    joint_scale: wp.vec2,
    lift: float,
    num_joints: int,
    root: wp.vec3,
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    fresh: wp.array[wp.int32],
):
    """Each keyframe joint times a factor in joint_scale ((1, 1): none; joints at zero stay there), the root
    raised by `lift` (m, so that no scaled leg starts in the ground), plus joint noise; root = (± x/y offset m,
    ± yaw rad, ± linear and angular velocity per component) about the keyframe (which is level and heads +x)."""
    w = wp.tid()
    fresh[w] = mask[w]
    if mask[w] == 0:
        return
    scaled = joint_scale[0] != 1.0 or joint_scale[1] != 1.0
    qpos[w, 2] = qpos[w, 2] + lift
    for j in range(num_joints):
        if scaled:
            qpos[w, 7 + j] = qpos[w, 7 + j] * uniform(rng, w, joint_scale[0], joint_scale[1])
        qpos[w, 7 + j] = qpos[w, 7 + j] + uniform(rng, w, -joint_noise, joint_noise)
    if root[0] > 0.0 or root[1] > 0.0 or root[2] > 0.0:
        qpos[w, 0] = qpos[w, 0] + uniform(rng, w, -root[0], root[0])
        qpos[w, 1] = qpos[w, 1] + uniform(rng, w, -root[0], root[0])
        yaw = uniform(rng, w, -root[1], root[1])
        write_yaw_quat(qpos, w, 3, yaw)
        for i in range(6):
            qvel[w, i] = uniform(rng, w, -root[2], root[2])


@wp.kernel
def randomize_object(
    mask: wp.array[wp.int32],
    rng: wp.array[wp.uint32],
    boxes: wp.array3d[float],
    mass_props: wp.array2d[float],
    ranges: wp.array2d[float],
    object_of_world: wp.array[int],
    obj_body: int,
    first_geom: int,
    first_joint: int,
    support_qpos: int,
    robot_end: wp.vec3,
    base_gains: wp.array[float],
    gain_range: wp.vec2,
    qpos: wp.array2d[float],
    body_mass: wp.array2d[float],
    body_inertia: wp.array2d[wp.vec3],
    body_ipos: wp.array2d[wp.vec3],
    body_pos: wp.array2d[wp.vec3],
    geom_size: wp.array2d[wp.vec3],
    geom_pos: wp.array2d[wp.vec3],
    geom_rbound: wp.array2d[float],
    geom_aabb: wp.array3d[wp.vec3],
    jnt_pos: wp.array2d[wp.vec3],
    obj_length: wp.array[float],
    obj_mass: wp.array[float],
    load_share: wp.array[float],
    gains: wp.array2d[float],
    support: SupportState,
    force_sum: wp.array[wp.vec3],
):
    """ranges[o] = (mass lo, mass hi, length lo, length hi) multipliers ((1, 1): nominal); boxes[o, b] = half-size,
    centre, stretch; mass_props[o] = (mass, CoM xyz, inertia xyz, length). The human's static load share is the
    CoM's fraction of the way from the robot end to the human end."""
    w = wp.tid()
    if mask[w] == 0:
        return
    o = object_of_world[w]
    sm = uniform(rng, w, ranges[o, 0], ranges[o, 1])
    sl = uniform(rng, w, ranges[o, 2], ranges[o, 3])
    length = mass_props[o, 7] * sl
    mass = mass_props[o, 0] * sm
    obj_length[w] = length
    obj_mass[w] = mass
    load_share[w] = wp.clamp(mass_props[o, 1] / mass_props[o, 7], 0.0, 1.0)
    body_mass[w, obj_body] = mass
    body_ipos[w, obj_body] = wp.vec3(mass_props[o, 1] * sl, mass_props[o, 2], mass_props[o, 3])
    body_inertia[w, obj_body] = wp.vec3(mass_props[o, 4] * sm, mass_props[o, 5] * sm * sl * sl,
                                        mass_props[o, 6] * sm * sl * sl)  # fmt: skip
    body_pos[w, obj_body] = wp.vec3(-length, 0.0, 0.0)
    for b in range(boxes.shape[1]):
        stretch = boxes[o, b, 6] != 0.0
        hx = boxes[o, b, 0]
        if stretch:
            hx = hx * sl
        size = wp.vec3(hx, boxes[o, b, 1], boxes[o, b, 2])
        g = first_geom + b
        geom_size[w, g] = size
        geom_pos[w, g] = wp.vec3(boxes[o, b, 3] * sl, boxes[o, b, 4], boxes[o, b, 5])
        geom_rbound[w, g] = wp.length(size)
        geom_aabb[w, g, 0] = wp.vec3(0.0)
        geom_aabb[w, g, 1] = size
    for j in range(6):
        jnt_pos[w, first_joint + j] = wp.vec3(length, 0.0, 0.0)
    qpos[w, support_qpos] = robot_end[0] + length
    for k in range(gains.shape[1]):
        gains[w, k] = base_gains[k] * uniform(rng, w, gain_range[0], gain_range[1])
    support.vel_ref[w] = wp.vec2(0.0)
    support.integ[w] = wp.vec2(0.0)
    support.prev_vel[w] = wp.vec2(0.0)
    support.acc[w] = wp.vec2(0.0)
    support.height_ref[w] = robot_end[2]
    support.yaw_ref[w] = 0.0
    support.effort[w] = 0.0
    force_sum[w] = wp.vec3(0.0)


@wp.kernel
def push_hands(
    rng: wp.array[wp.uint32],
    probability: float,
    max_force: float,
    bodies: wp.vec2i,
    xfrc: wp.array2d[wp.spatial_vector],
):
    """Redraws each hand's push with the given probability per policy step; pushes persist otherwise."""
    w = wp.tid()
    for h in range(2):
        if uniform(rng, w, 0.0, 1.0) < probability:
            f = wp.vec3(uniform(rng, w, -1.0, 1.0), uniform(rng, w, -1.0, 1.0), uniform(rng, w, -1.0, 1.0))
            xfrc[w, bodies[h]] = wp.spatial_vector(f * max_force, wp.vec3(0.0))
