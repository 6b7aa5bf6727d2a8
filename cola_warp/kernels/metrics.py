"""The paper's metrics per world and episode: Lin. Vel., Ang. Vel., Height Err., Avg E.F.

Carry: Lin. Vel. = |v_robot - v_human| (horizontal), Ang. Vel. = |w_robot - w_human| (yaw rates about world z),
Height Err. = |h_human end - h_robot end|, Avg E.F. = |F_support-object| (horizontal: the force the support body
puts on the object through their joint), each averaged over the episode.
WBC (no human): the same slots hold the command-tracking errors |v_heading_xy - G_xy|, |w_z - G_wz| and
|z_pelvis - G_height|; the force slot is zero.
"""

import warp as wp

from cola_warp.kernels.common import heading_of
from cola_warp.kernels.state import CarryState, RobotState

wp.set_module_options({"enable_backward": False})

NUM_METRICS = 4


@wp.kernel
def accumulate_metrics(
    qpos: wp.array2d[float],
    robot: RobotState,
    carry: CarryState,
    goal: wp.array2d[float],
    has_object: int,
    sums: wp.array2d[float],
):
    w = wp.tid()
    v = robot.lin_vel[w]
    yaw_rate = robot.ang_vel[w][2]
    if has_object == 0:
        v_head = wp.quat_rotate_inv(heading_of(qpos, w), wp.vec3(v[0], v[1], 0.0))
        sums[w, 0] = sums[w, 0] + wp.length(wp.vec2(v_head[0] - goal[w, 0], v_head[1] - goal[w, 1]))
        sums[w, 1] = sums[w, 1] + wp.abs(yaw_rate - goal[w, 2])
        sums[w, 2] = sums[w, 2] + wp.abs(robot.height[w] - goal[w, 3])
        return
    sv = carry.support_vel[w]
    f = carry.force[w]
    sums[w, 0] = sums[w, 0] + wp.length(wp.vec2(v[0] - sv[0], v[1] - sv[1]))
    sums[w, 1] = sums[w, 1] + wp.abs(yaw_rate - carry.support_yaw_rate[w])
    sums[w, 2] = sums[w, 2] + wp.abs(carry.human_end[w][2] - carry.robot_end[w][2])
    sums[w, 3] = sums[w, 3] + wp.length(wp.vec2(f[0], f[1]))


@wp.kernel
def close_episodes(
    done: wp.array[wp.int32],
    step_count: wp.array[int],
    start_step: wp.array[int],
    unit: float,
    sums: wp.array2d[float],
    finished: wp.array2d[float],
):
    """For done worlds: finished = sums / (steps lived * unit), then sums = 0 (unit: 1 for means, dt for rates);
    an episode lived its counter's steps since `start_step` (nonzero only in an episode begun at a random step)."""
    w, k = wp.tid()
    if done[w] == 0:
        return
    finished[w, k] = sums[w, k] / (wp.float32(wp.max(step_count[w] - start_step[w], 1)) * unit)
    sums[w, k] = 0.0


@wp.kernel
def start_next_episodes_at_zero(done: wp.array[wp.int32], start_step: wp.array[int]):
    """Done worlds begin their next episode at step 0 (after the episode statistics read the old start)."""
    w = wp.tid()
    if done[w] != 0:
        start_step[w] = 0


@wp.kernel
def zero_stats(step_sums: wp.array[float]):
    step_sums[wp.tid()] = 0.0


@wp.kernel
def accumulate_stats(
    done: wp.array[wp.int32],
    rewards_done: wp.array2d[float],
    metrics_done: wp.array2d[float],
    failures: wp.array2d[wp.int32],
    step_sums: wp.array[float],
):
    """Sums over the worlds that finished this step: reward rates, metrics, failure causes, count."""
    w = wp.tid()
    if done[w] == 0:
        return
    nr = rewards_done.shape[1]
    nm = metrics_done.shape[1]
    for k in range(nr):
        wp.atomic_add(step_sums, k, rewards_done[w, k])
    for k in range(nm):
        wp.atomic_add(step_sums, nr + k, metrics_done[w, k])
    for k in range(failures.shape[1]):
        wp.atomic_add(step_sums, nr + nm + k, float(failures[w, k]))
    wp.atomic_add(step_sums, step_sums.shape[0] - 1, 1.0)


@wp.kernel
def finalize_stats(step_sums: wp.array[float], stats: wp.array[float]):
    """stats = means over this step's finished episodes (failure causes as shares); kept when none finished.
    The last entry is the number of episodes that finished this step."""
    i = wp.tid()
    last = step_sums.shape[0] - 1
    count = step_sums[last]
    if i == last:
        stats[i] = count
    elif count > 0.0:
        stats[i] = step_sums[i] / count
