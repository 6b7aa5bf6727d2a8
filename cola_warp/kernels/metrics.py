"""The paper's metrics per world and episode: Lin. Vel., Ang. Vel., Height Err., Avg E.F.

Lin. Vel. = |v_robot - v_human| (horizontal), Ang. Vel. = |w_robot - w_human| (yaw), Height Err. =
|h_human end - h_robot end|, Avg E.F. = |F_support-object| (horizontal), each averaged over the episode.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

NUM_METRICS = 4


@wp.kernel
def accumulate_metrics(base: wp.array2d[float], obj_pose: wp.array2d[wp.vec3], sums: wp.array2d[float]):
    w = wp.tid()
    sums[w, 0] = sums[w, 0] + wp.length(wp.vec2(base[w, 0] - base[w, 13], base[w, 1] - base[w, 14]))
    sums[w, 1] = sums[w, 1] + wp.abs(base[w, 5] - base[w, 10])
    sums[w, 2] = sums[w, 2] + wp.abs(obj_pose[w, 1][2] - obj_pose[w, 0][2])
    sums[w, 3] = sums[w, 3] + wp.length(wp.vec2(base[w, 11], base[w, 12]))


@wp.kernel
def close_episodes(
    done: wp.array[wp.int32],
    step_count: wp.array[int],
    unit: float,
    sums: wp.array2d[float],
    finished: wp.array2d[float],
):
    """For done worlds: finished = sums / (steps * unit), then sums = 0 (unit: 1 for means, dt for rates)."""
    w, k = wp.tid()
    if done[w] == 0:
        return
    finished[w, k] = sums[w, k] / (wp.float32(wp.max(step_count[w], 1)) * unit)
    sums[w, k] = 0.0
