"""Policy actions → joint position targets: clip, optional base action (residual), scale, default pose."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def apply_actions(
    actions: wp.array2d[float],
    base: wp.array2d[float],
    clip: float,
    scale: wp.array[float],
    default_pose: wp.array[float],
    last: wp.array2d[float],
    prev: wp.array2d[float],
    ctrl: wp.array2d[float],
):
    """ctrl = default + scale * clip(base + a) (base: zeros unless a base policy's action is given);
    non-finite actions count as zero. Keeps the last two actions."""
    w, j = wp.tid()
    a = actions[w, j]
    if not wp.isfinite(a):
        a = 0.0
    a = a + base[w, j]
    a = wp.clamp(a, -clip, clip)
    prev[w, j] = last[w, j]
    last[w, j] = a
    ctrl[w, j] = default_pose[j] + scale[j] * a
