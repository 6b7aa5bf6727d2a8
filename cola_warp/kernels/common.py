"""Small @wp.func helpers shared by the task kernels (MuJoCo quaternions are w-first)."""

import numpy as np
import warp as wp


@wp.func
def qpos_quat(qpos: wp.array2d[float], w: int, adr: int) -> wp.quat:
    """The w-first quaternion at qpos[w, adr:adr+4] as a warp (x, y, z, w) quaternion."""
    return wp.normalize(wp.quat(qpos[w, adr + 1], qpos[w, adr + 2], qpos[w, adr + 3], qpos[w, adr]))


@wp.func
def write_yaw_quat(qpos: wp.array2d[float], w: int, adr: int, yaw: float):
    """qpos[w, adr:adr+4] = the w-first quaternion of a pure yaw (a level free body turned about world z)."""
    qpos[w, adr] = wp.cos(0.5 * yaw)
    qpos[w, adr + 1] = 0.0
    qpos[w, adr + 2] = 0.0
    qpos[w, adr + 3] = wp.sin(0.5 * yaw)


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
def heading_of(qpos: wp.array2d[float], w: int) -> wp.quat:
    """The robot's heading (its root's yaw about world z) as a rotation."""
    return yaw_quat(yaw_of(qpos_quat(qpos, w, 3)))


@wp.struct
class Ground:
    """The ground under the robots: flat, a ramp along +x, or a tiled heightfield."""

    slope_start: float
    """Ramp: x where it starts rising, m."""
    slope_tan: float
    """Ramp: gradient (0: flat)."""
    tiled: int
    """1: the heightfield below; 0: flat or ramp."""
    heights: wp.array2d[float]
    """(nrow, ncol) heights, sample (r, c) at origin + (c, r) * resolution."""
    origin: wp.vec2
    """World (x, y) of sample (0, 0)."""
    resolution: float
    """Grid spacing, m."""


def make_ground(grid, slope_start: float = 0.0, slope_tan: float = 0.0, device: str = "cpu") -> Ground:
    """The Ground for the kernels: a tiled heightfield when `grid` (heights, origin, resolution) is given, else flat
    or the ramp that `slope_start` and `slope_tan` describe (an unused 2x2 grid stands in for the heights)."""
    g = Ground()
    g.slope_start, g.slope_tan, g.tiled = float(slope_start), float(slope_tan), int(grid is not None)
    heights = grid.heights if grid is not None else np.zeros((2, 2))
    g.heights = wp.array(np.asarray(heights, dtype=np.float32), dtype=float, device=device)
    g.origin = wp.vec2(*(grid.origin if grid is not None else (0.0, 0.0)))
    g.resolution = float(grid.resolution if grid is not None else 1.0)
    return g


@wp.func
def ground_plane(g: Ground, x: float, y: float) -> wp.vec3:
    """(h, dh/dx, dh/dy) of the ground at (x, y): the ramp's, or on a heightfield as MuJoCo has it, that of the
    triangle under (x, y) (each cell two triangles split along the diagonal from sample (r, c) to (r + 1, c + 1))."""
    if g.tiled == 0:
        up = x > g.slope_start
        return wp.vec3(wp.max(0.0, (x - g.slope_start) * g.slope_tan), wp.where(up, g.slope_tan, 0.0), 0.0)
    u = (x - g.origin[0]) / g.resolution
    v = (y - g.origin[1]) / g.resolution
    c0 = wp.clamp(int(wp.floor(u)), 0, g.heights.shape[1] - 2)
    r0 = wp.clamp(int(wp.floor(v)), 0, g.heights.shape[0] - 2)
    fu = wp.clamp(u - float(c0), 0.0, 1.0)
    fv = wp.clamp(v - float(r0), 0.0, 1.0)
    h00 = g.heights[r0, c0]
    h10 = g.heights[r0, c0 + 1]
    h01 = g.heights[r0 + 1, c0]
    h11 = g.heights[r0 + 1, c0 + 1]
    if fu >= fv:
        du, dv = h10 - h00, h11 - h10
    else:
        du, dv = h11 - h01, h01 - h00
    return wp.vec3(h00 + fu * du + fv * dv, du / g.resolution, dv / g.resolution)


@wp.func
def ground_height(g: Ground, x: float, y: float) -> float:
    """Ground height at (x, y) (see `ground_plane`)."""
    return ground_plane(g, x, y)[0]


@wp.func
def height_above_ground(g: Ground, p: wp.vec3) -> float:
    """Distance of p from the plane of the ground under it (along that plane's normal), m: exact for a point over
    a plane, the ramp or the heightfield triangle it is over."""
    plane = ground_plane(g, p[0], p[1])
    return (p[2] - plane[0]) / wp.sqrt(1.0 + plane[1] * plane[1] + plane[2] * plane[2])


@wp.func
def phi(x: float) -> float:
    """The paper's kernel φ(x) = exp(-|x|)."""
    return wp.exp(-wp.abs(x))


GAIT_STANCE = 0.55  # share of a period each foot stands on the gait clock's schedule (unitree_rl_gym's G1)


@wp.func
def gait_phase(step: int, dt: float, period: float) -> float:
    """The gait clock's phase in [0, 1) after `step` policy steps of `dt`: the left foot's; the right's is half a
    period on. In double precision, so that the phase stays exact at any step count."""
    t = wp.float64(step) * wp.float64(dt) / wp.float64(period)
    return float(t - wp.floor(t))
