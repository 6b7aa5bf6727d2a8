"""Goal command G on a timer, applied velocity in (0, G) plus noise at twice G's rate, EE pose goals.

Each world owns an RNG state (`wp.rand_init(seed, world)`), so one seed gives one rollout.
goal / applied rows: (vx, vy, wz, height). The WBC's goal velocities are in the robot's heading frame; the carry
env's goal and applied velocities are in the world frame (the frame the human tracks them in, as in the release).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def init_rng(seed: int, rng: wp.array[wp.uint32]):
    """One independent stream per world."""
    w = wp.tid()
    rng[w] = wp.rand_init(seed, w)


@wp.func
def uniform(rng: wp.array[wp.uint32], w: int, lo: float, hi: float) -> float:
    """A draw from U(lo, hi) that advances world w's stream (a wp.func takes a scalar state by value, so the
    state must live in the array: each call then gives a new number)."""
    state = rng[w]
    u = wp.randf(state)
    rng[w] = state
    return lo + (hi - lo) * u


@wp.func
def random_unit(rng: wp.array[wp.uint32], w: int) -> wp.vec3:
    z = uniform(rng, w, -1.0, 1.0)
    t = uniform(rng, w, 0.0, 2.0 * wp.pi)
    r = wp.sqrt(wp.max(0.0, 1.0 - z * z))
    return wp.vec3(r * wp.cos(t), r * wp.sin(t), z)


@wp.kernel
def sample_commands(
    rng: wp.array[wp.uint32],
    reset: wp.array[wp.int32],
    goal_steps: int,
    vx: wp.vec2,
    vy: wp.vec2,
    wz: wp.vec2,
    height: wp.vec2,
    standing_fraction: float,
    noise: float,
    ee_cube: float,
    ee_cone: float,
    ee_rate: float,
    step_count: wp.array[int],
    frame_yaw: wp.array[float],
    goal: wp.array2d[float],
    applied: wp.array2d[float],
    ee_target: wp.array2d[wp.transform],
    ee_goal: wp.array2d[wp.transform],
):
    """Goals resample every goal_steps policy steps (and at reset); the applied velocity every goal_steps/2. The
    goal's (vx, vy) are drawn in a frame turned by frame_yaw[w] (the carry set's yaw at reset; 0 for the WBC, whose
    goal is in the heading frame)."""
    w = wp.tid()
    k = step_count[w]
    half = wp.max(goal_steps // 2, 1)
    if reset[w] != 0 or k % goal_steps == 0:
        moving = uniform(rng, w, 0.0, 1.0) >= standing_fraction
        goal[w, 0] = uniform(rng, w, vx[0], vx[1])
        goal[w, 1] = uniform(rng, w, vy[0], vy[1])
        goal[w, 2] = uniform(rng, w, wz[0], wz[1])
        goal[w, 3] = uniform(rng, w, height[0], height[1])
        if not moving:
            goal[w, 0] = 0.0
            goal[w, 1] = 0.0
            goal[w, 2] = 0.0
        c = wp.cos(frame_yaw[w])
        s = wp.sin(frame_yaw[w])
        gx = goal[w, 0]
        goal[w, 0] = c * gx - s * goal[w, 1]
        goal[w, 1] = s * gx + c * goal[w, 1]
        for h in range(2):
            offset = wp.vec3(uniform(rng, w, -0.5, 0.5), uniform(rng, w, -0.5, 0.5), uniform(rng, w, -0.5, 0.5))
            angle = ee_cone * uniform(rng, w, 0.0, 1.0)
            ee_target[w, h] = wp.transform(offset * ee_cube, wp.quat_from_axis_angle(random_unit(rng, w), angle))
        if reset[w] != 0:
            for h in range(2):
                ee_goal[w, h] = wp.transform_identity()
    if reset[w] != 0 or k % half == 0:
        for i in range(3):
            g = goal[w, i]
            applied[w, i] = g * uniform(rng, w, 0.0, 1.0) + uniform(rng, w, -noise, noise)
        applied[w, 3] = goal[w, 3]
    # the EE goal approaches its target by SLERP (orientation) and lerp (position)
    for h in range(2):
        cur = ee_goal[w, h]
        tgt = ee_target[w, h]
        p = wp.lerp(wp.transform_get_translation(cur), wp.transform_get_translation(tgt), ee_rate)
        r = wp.quat_slerp(wp.transform_get_rotation(cur), wp.transform_get_rotation(tgt), ee_rate)
        ee_goal[w, h] = wp.transform(p, r)
    if reset[w] != 0:
        step_count[w] = 0  # a new episode starts (its time-out counter with it)
