"""Episode ends: fall (pelvis height or tilt, or a non-foot body on the ground), object dropped or tilted,
diverged physics; time-outs apart."""

import warp as wp

from cola_warp.kernels.state import CarryState, RobotState

wp.set_module_options({"enable_backward": False})


@wp.kernel
def flag_body_contacts(
    nacon: wp.array[int],
    geom: wp.array[wp.vec2i],
    dist: wp.array[float],
    worldid: wp.array[int],
    illegal: wp.array[wp.int32],
    flags: wp.array[wp.int32],
):
    """flags[w] = 1 where a robot geom other than the feet touches the ground (one thread per contact slot)."""
    i = wp.tid()
    if i >= nacon[0] or dist[i] > 0.0:
        return
    g = geom[i]
    if illegal[g[0]] != 0 or illegal[g[1]] != 0:
        flags[worldid[i]] = 1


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
    body_contact[w] = 0  # consumed: the contact kernel sets it again next step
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
