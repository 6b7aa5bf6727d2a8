"""Small @wp.func helpers shared by the task kernels (MuJoCo quaternions are w-first)."""

import warp as wp


@wp.func
def qpos_quat(qpos: wp.array2d[float], w: int, adr: int) -> wp.quat:
    """The w-first quaternion at qpos[w, adr:adr+4] as a warp (x, y, z, w) quaternion."""
    return wp.normalize(wp.quat(qpos[w, adr + 1], qpos[w, adr + 2], qpos[w, adr + 3], qpos[w, adr]))


@wp.func
def mj_quat(q: wp.quat) -> wp.quat:
    """A MuJoCo-ordered (w, x, y, z) quaternion read as vec4 into warp's (x, y, z, w) order."""
    return wp.quat(q[1], q[2], q[3], q[0])


@wp.func
def yaw_of(q: wp.quat) -> float:
    """Heading angle of a rotation (about world z)."""
    fwd = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    return wp.atan2(fwd[1], fwd[0])


@wp.func
def yaw_quat(yaw: float) -> wp.quat:
    """Rotation about world z."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)


@wp.func
def terrain_height(x: float, slope_start: float, slope_tan: float) -> float:
    """Ground height at x: flat, then (for a slope) rising from slope_start with gradient slope_tan."""
    return wp.max(0.0, (x - slope_start) * slope_tan)


@wp.func
def phi(x: float) -> float:
    """The paper's kernel φ(x) = exp(-|x|)."""
    return wp.exp(-wp.abs(x))
