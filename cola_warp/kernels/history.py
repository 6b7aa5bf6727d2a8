"""Observation histories: a ring buffer per group, cleared (refilled with the first frame) at reset,
read newest-last straight into the group's observation buffer (one copy per step)."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def push_and_read(
    frame: wp.array2d[float],
    reset: wp.array[wp.int32],
    head: wp.array[int],
    ring: wp.array3d[float],
    out: wp.array2d[float],
):
    """Writes frame into slot head[0] (every slot for reset worlds), then out[w, k*D + d] = frame t-L+1+k."""
    w, d = wp.tid()
    length = ring.shape[1]
    dim = ring.shape[2]
    h = head[0]
    v = frame[w, d]
    if reset[w] != 0:
        for i in range(length):
            ring[w, i, d] = v
    else:
        ring[w, h, d] = v
    for k in range(length):
        out[w, k * dim + d] = ring[w, (h + 1 + k) % length, d]


@wp.kernel
def advance_head(head: wp.array[int], length: int):
    """Moves the shared write slot on by one (all worlds write in lockstep)."""
    head[0] = (head[0] + 1) % length
