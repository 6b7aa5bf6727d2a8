"""Episode ends: fall (pelvis height or tilt, or a non-foot body on the ground), object dropped or tilted,
diverged physics; time-outs apart."""

import warp as wp

from cola_warp.kernels.common import Ground, height_above_ground
from cola_warp.kernels.state import CarryState, RobotState

wp.set_module_options({"enable_backward": False})


@wp.kernel
def flag_grounded_bodies(
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
    geoms: wp.array[int],
    radius: wp.array[float],
    half_length: wp.array[float],
    ground: Ground,
    flags: wp.array[wp.int32],
):
    """flags[w] = 1 where one of `geoms` (the robot's, but the feet; spheres with half_length 0, capsules along
    their z axis) reaches the ground: the sphere at either end or the middle of a capsule meets the plane of the
    ground under its centre (exact on a plane and on a ramp or heightfield triangle it lies on). The heightfield does
    not collide with these geoms, so this is how a fall on it is seen; the same rule serves every terrain. One thread
    per (world, geom): threads of one world only ever write 1 to its flag."""
    w, i = wp.tid()
    g = geoms[i]
    m = geom_xmat[w, g]
    axis = wp.vec3(m[0, 2], m[1, 2], m[2, 2]) * half_length[i]
    for k in range(3):
        if height_above_ground(ground, geom_xpos[w, g] + axis * float(k - 1)) <= radius[i]:
            flags[w] = 1


@wp.kernel
def check_terminations(
    robot: RobotState,
    carry: CarryState,
    bad: wp.array[wp.int32],
    body_contact: wp.array[wp.int32],
    step_count: wp.array[int],
    max_steps: int,
    min_height: float,
    min_up: float,
    min_obj_up: float,
    max_drop: float,
    has_object: int,
    terminated: wp.array[wp.int32],
    truncated: wp.array[wp.int32],
    done: wp.array[wp.int32],
    failures: wp.array2d[wp.int32],
):
    """failures[w] = (fell, object lost, diverged, overflowed) flags; min_up = cos(max tilt) of the pelvis;
    bad[w] = the world's health bits (1: non-finite or too fast, 2: a contact or constraint buffer overflowed)."""
    w = wp.tid()
    steps = step_count[w] + 1
    step_count[w] = steps
    fell = robot.height[w] < min_height or -robot.gravity_b[w][2] < min_up or body_contact[w] != 0
    body_contact[w] = 0  # consumed: the fall check sets it again next step
    lost = False
    if has_object != 0:
        up = wp.quat_rotate(carry.quat[w], wp.vec3(0.0, 0.0, 1.0))
        drop = carry.human_end[w][2] - carry.robot_end[w][2]
        lost = up[2] < min_obj_up or wp.abs(drop) > max_drop
    diverged = (bad[w] & 1) != 0
    overflowed = (bad[w] & 2) != 0
    failures[w, 0] = wp.where(fell, 1, 0)
    failures[w, 1] = wp.where(lost, 1, 0)
    failures[w, 2] = wp.where(diverged, 1, 0)
    failures[w, 3] = wp.where(overflowed, 1, 0)
    term = fell or lost or diverged or overflowed
    trunc = (not term) and steps >= max_steps
    terminated[w] = wp.where(term, 1, 0)
    truncated[w] = wp.where(trunc, 1, 0)
    done[w] = wp.where(term or trunc, 1, 0)
