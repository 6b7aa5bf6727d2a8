"""What to draw: the scene's geoms sorted into robot, object, support body and terrain, plus rotation helpers."""

from dataclasses import dataclass, field

import mujoco
import numpy as np

SPHERE, CAPSULE, ELLIPSOID, BOX = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                                   int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), int(mujoco.mjtGeom.mjGEOM_BOX))  # fmt: skip
DRAWN_TYPES = (SPHERE, CAPSULE, ELLIPSOID, BOX)
"""Geom types drawn as rerun primitives; others (meshes, cylinders) are skipped."""
ROBOT_RGBA = (0.55, 0.62, 0.75, 1.0)
"""Robot colour (the model's green would be confused with the green goal arrow)."""


@dataclass(frozen=True)
class GeomGroup:
    """Geoms of one part of the scene (robot, object or support body), split by primitive type."""

    name: str
    """Entity name under `world_{i}/`."""
    by_type: dict[int, np.ndarray] = field(default_factory=dict)
    """Geom type -> geom ids of that type."""
    rgba: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """(ngeom, 4) colour of every geom of the model, 0..1."""

    @property
    def geom_ids(self) -> np.ndarray:
        """Every geom of the group."""
        return np.concatenate(list(self.by_type.values())) if self.by_type else np.zeros(0, dtype=int)


@dataclass(frozen=True)
class StaticGeom:
    """A terrain geom (world body), drawn once as a box."""

    name: str
    half_size: np.ndarray
    center: np.ndarray
    quat_xyzw: np.ndarray
    rgba: np.ndarray


def _group(model: mujoco.MjModel, name: str, geoms: np.ndarray, rgba: np.ndarray) -> GeomGroup:
    types = model.geom_type[geoms]
    by_type = {t: geoms[types == t] for t in DRAWN_TYPES if np.any(types == t)}
    return GeomGroup(name=name, by_type=by_type, rgba=rgba)


def scene_groups(model: mujoco.MjModel, obj_body: int, support_body: int) -> list[GeomGroup]:
    """Robot, object and support-body geom groups (object and support only when the scene has them)."""
    body = model.geom_bodyid
    ids = np.arange(model.ngeom)
    rgba = model.geom_rgba.astype(np.float64).copy()
    robot = ids[(body != 0) & (body != obj_body) & (body != support_body)]
    rgba[robot] = ROBOT_RGBA
    groups = [_group(model, "robot", robot, rgba)]
    if obj_body >= 0:
        groups.append(_group(model, "object", ids[body == obj_body], rgba))
    if support_body >= 0:
        groups.append(_group(model, "support", ids[body == support_body], rgba))
    return groups


def terrain_geoms(model: mujoco.MjModel, floor_half: tuple[float, float] = (8.0, 2.0)) -> list[StaticGeom]:
    """The floor (a plane, drawn as a thin box of `floor_half` extent) and any world-body boxes (the slope)."""
    out = []
    for g in np.flatnonzero((model.geom_bodyid == 0) & (model.geom_rgba[:, 3] > 0)):  # not the soles' planes
        name = model.geom(g).name or f"geom{g}"
        quat = wxyz_to_xyzw(model.geom_quat[g])
        if model.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE):
            half, centre = (
                np.array([*floor_half, 0.0025]),
                model.geom_pos[g] + np.array([floor_half[0] - 2, 0, -0.0025]),
            )
        elif model.geom_type[g] == BOX:
            half, centre = model.geom_size[g].copy(), model.geom_pos[g].copy()
        else:
            continue
        out.append(StaticGeom(name, half, centre, quat, model.geom_rgba[g].copy()))
    return out


def heightfield_mesh(grid, stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3), triangles (M, 3)) of a `TerrainGrid`, every `stride`-th sample, cells split along the same
    diagonal as MuJoCo's heightfield."""
    h = grid.heights[::stride, ::stride]
    nrow, ncol = h.shape
    ys, xs = np.mgrid[0:nrow, 0:ncol] * (grid.resolution * stride)
    vertices = np.stack([xs + grid.origin[0], ys + grid.origin[1], h], axis=-1).reshape(-1, 3)
    i = np.arange(nrow * ncol).reshape(nrow, ncol)[:-1, :-1].ravel()
    a, b, c, d = i, i + 1, i + ncol, i + ncol + 1  # (r, c), (r, c+1), (r+1, c), (r+1, c+1)
    triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return vertices.astype(np.float32), triangles.astype(np.uint32)


def height_colors(z: np.ndarray) -> np.ndarray:
    """Grey-green shading by height, (N, 3) uint8."""
    t = (z - z.min()) / max(float(np.ptp(z)), 1e-6)
    low, high = np.array([120, 130, 115]), np.array([200, 205, 190])
    return (low + t[:, None] * (high - low)).astype(np.uint8)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternions -> rerun (x, y, z, w)."""
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def mat_to_quat_xyzw(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (x, y, z, w), vectorized Shepperd's method."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    t = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=-1)
    k = np.argmax(t, axis=-1)
    r = np.sqrt(np.maximum(np.take_along_axis(t, k[..., None], -1)[..., 0], 1e-12))
    a, b = r / 2, 1 / (2 * r)
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s01, s02, s12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    cand = np.stack([
        np.stack([d21 * b, d02 * b, d10 * b, a], -1),  # w largest
        np.stack([a, s01 * b, s02 * b, d21 * b], -1),  # x largest
        np.stack([s01 * b, a, s12 * b, d02 * b], -1),  # y largest
        np.stack([s02 * b, s12 * b, a, d10 * b], -1),  # z largest
    ], axis=-2)  # fmt: skip
    q = np.take_along_axis(cand, k[..., None, None], -2)[..., 0, :]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def yaw_rotate(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotates (..., 2) planar vectors by (...,) yaw angles (heading frame -> world)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def quat_yaw(q_wxyz: np.ndarray) -> np.ndarray:
    """Yaw of (..., 4) (w, x, y, z) quaternions."""
    w, x, y, z = (q_wxyz[..., i] for i in range(4))
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
