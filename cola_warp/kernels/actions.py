"""Policy actions → joint position targets: clip, optional base action (residual), delay, scale, default pose."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def apply_actions(
    actions: wp.array2d[float],
    base: wp.array2d[float],
    clip: float,
    scale: wp.array[float],
    default_pose: wp.array[float],
    ring: wp.array3d[float],
    delay: wp.array[int],
    head: wp.array[int],
    fresh: wp.array[wp.int32],
    last: wp.array2d[float],
    prev: wp.array2d[float],
    ctrl: wp.array2d[float],
):
    """a = clip(base + action) (base: zeros unless a base policy's action is given; non-finite actions count as
    zero) is kept as the last action and written into the world's delay ring; ctrl = default + scale * the
    action of `delay[w]` steps ago (a world just reset fills its ring with its first action)."""
    w, j = wp.tid()
    a = actions[w, j]
    if not wp.isfinite(a):
        a = 0.0
    a = a + base[w, j]
    a = wp.clamp(a, -clip, clip)
    prev[w, j] = last[w, j]
    last[w, j] = a
    slots = ring.shape[1]
    h = head[0]
    if fresh[w] != 0:
        for i in range(slots):
            ring[w, i, j] = a
    else:
        ring[w, h, j] = a
    applied = ring[w, (h - wp.min(delay[w], slots - 1) + slots) % slots, j]
    ctrl[w, j] = default_pose[j] + scale[j] * applied


@wp.kernel
def clear_actions(mask: wp.array[wp.int32], last: wp.array2d[float], prev: wp.array2d[float]):
    """A world being reset starts its episode with zero last and previous actions (Isaac Lab's action manager
    does the same), so its first observation and action-rate penalty do not carry the ended episode's action."""
    w, j = wp.tid()
    if mask[w] != 0:
        last[w, j] = 0.0
        prev[w, j] = 0.0
