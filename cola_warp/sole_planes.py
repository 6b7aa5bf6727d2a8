"""Sole spheres on the tiled terrain through planes the world moves under them.

MJWarp collides a sphere with a heightfield by a GJK test per heightfield prism under it and keeps up to four
contacts; for a sphere on a triangulated surface the one contact that matters is the surface point nearest its
centre. Each sole sphere therefore meets only a plane of its own (on a mocap body, which this kernel poses before
every physics step): the tangent plane at the terrain point nearest the sphere's centre, which MJWarp's analytic
plane-sphere test then collides exactly like the surface (one contact, the same distance). MJWarp's step computes
geom poses from the qpos it starts from and leaves them there, so before the second and later physics steps of an
env step the kernel moves each centre on by one timestep of the velocity the step integrated the positions with.
"""

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from cola_warp.assets.scene import Scene
from cola_warp.kernels.common import Ground, ground_plane, make_ground

NEIGHBOURHOOD = 1
"""Cells searched on each side of the cell under a sphere's centre (0.1 m cells against 1 cm spheres)."""


@wp.func
def _closest_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec3:
    """The point of triangle abc nearest p (Ericson, Real-Time Collision Detection, 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = wp.dot(ab, ap), wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a
    bp = p - b
    d3, d4 = wp.dot(ab, bp), wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + ab * (d1 / (d1 - d3))
    cp = p - c
    d5, d6 = wp.dot(ab, cp), wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + ac * (d2 / (d2 - d6))
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


@wp.func
def _sample(g: Ground, r: int, c: int) -> wp.vec3:
    return wp.vec3(g.origin[0] + float(c) * g.resolution, g.origin[1] + float(r) * g.resolution, g.heights[r, c])


@wp.func
def _face_under(g: Ground, x: float, y: float) -> wp.spatial_vector:
    """(point on the surface under (x, y), upward unit normal of the triangle there)."""
    plane = ground_plane(g, x, y)
    return wp.spatial_vector(wp.vec3(x, y, plane[0]), wp.normalize(wp.vec3(-plane[1], -plane[2], 1.0)))


@wp.func
def nearest_surface(g: Ground, p: wp.vec3) -> wp.spatial_vector:
    """(point q of the tiled terrain's surface nearest p, the unit normal of the plane through q that the surface
    meets p with): (p - q) / |p - q| for a p above the surface; for a p on or under it, the triangle under p and its
    face normal (a centre sunk that deep has its plane from the face it went through)."""
    face = _face_under(g, p[0], p[1])
    on = wp.spatial_top(face)
    if p[2] <= on[2]:
        return face
    c0 = int(wp.floor((p[0] - g.origin[0]) / g.resolution))
    r0 = int(wp.floor((p[1] - g.origin[1]) / g.resolution))
    best, best_d2 = on, wp.length_sq(p - on)
    for r in range(wp.max(r0 - NEIGHBOURHOOD, 0), wp.min(r0 + NEIGHBOURHOOD + 1, g.heights.shape[0] - 1)):
        for c in range(wp.max(c0 - NEIGHBOURHOOD, 0), wp.min(c0 + NEIGHBOURHOOD + 1, g.heights.shape[1] - 1)):
            s00, s11 = _sample(g, r, c), _sample(g, r + 1, c + 1)
            q = _closest_on_triangle(p, s00, _sample(g, r, c + 1), s11)  # the cell's two triangles, MuJoCo's split
            if wp.length_sq(p - q) < best_d2:
                best, best_d2 = q, wp.length_sq(p - q)
            q = _closest_on_triangle(p, s00, s11, _sample(g, r + 1, c))
            if wp.length_sq(p - q) < best_d2:
                best, best_d2 = q, wp.length_sq(p - q)
    if best_d2 < 1.0e-18:
        return face
    return wp.spatial_vector(best, (p - best) / wp.sqrt(best_d2))


@wp.func
def _z_to(n: wp.vec3) -> wp.quat:
    """The shortest rotation taking +z to the unit vector n, as MuJoCo's (w, x, y, z) quaternion."""
    if n[2] < -0.999999:
        return wp.quat(0.0, 1.0, 0.0, 0.0)
    q = wp.vec4(1.0 + n[2], -n[1], n[0], 0.0)
    q = q / wp.length(q)
    return wp.quat(q[0], q[1], q[2], q[3])


@wp.func
def _point_velocity(cdof: wp.array2d[wp.spatial_vector], qvel: wp.array2d[float], body_parentid: wp.array[int],
                    body_dofadr: wp.array[int], body_dofnum: wp.array[int], com: wp.vec3, w: int, b: int,
                    p: wp.vec3) -> wp.vec3:  # fmt: skip
    """Velocity of the point p fixed to body b under the DoF velocities qvel (the ones the next position update
    integrates), from the motion axes cdof, which are taken about the subtree centre of mass com."""
    v = wp.spatial_vector()
    while b > 0:
        for j in range(body_dofnum[b]):
            v = v + cdof[w, body_dofadr[b] + j] * qvel[w, body_dofadr[b] + j]
        b = body_parentid[b]
    return wp.spatial_bottom(v) + wp.cross(wp.spatial_top(v), p - com)


@wp.kernel
def place_planes(
    ground: Ground,
    spheres: wp.array[int],
    mocaps: wp.array[int],
    sphere_bodies: wp.array[int],
    body_rootid: wp.array[int],
    body_parentid: wp.array[int],
    body_dofadr: wp.array[int],
    body_dofnum: wp.array[int],
    geom_xpos: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    subtree_com: wp.array2d[wp.vec3],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    fresh: wp.array2d[wp.int32],
    lead: float,
    mocap_pos: wp.array2d[wp.vec3],
    mocap_quat: wp.array2d[wp.quat],
):
    """Plane k of world w onto the terrain point nearest sole sphere k's centre, moved on by `lead` seconds of its
    velocity. A world reset since its last physics step (`fresh`) has the geom poses of before the reset: its
    planes lie on the face under its root (the spawn platform) until the step computes the new poses. Each plane
    has its own flag, so its thread clears it without racing the world's other planes."""
    w, k = wp.tid()
    if fresh[w, k] != 0:
        face = _face_under(ground, qpos[w, 0], qpos[w, 1])
        fresh[w, k] = 0
    else:
        p = geom_xpos[w, spheres[k]]
        b = sphere_bodies[k]
        if lead > 0.0:
            com = subtree_com[w, body_rootid[b]]
            p = p + lead * _point_velocity(cdof, qvel, body_parentid, body_dofadr, body_dofnum, com, w, b, p)
        face = nearest_surface(ground, p)
    mocap_pos[w, mocaps[k]] = wp.spatial_top(face)
    mocap_quat[w, mocaps[k]] = _z_to(wp.spatial_bottom(face))


@wp.kernel
def _clear(fresh: wp.array2d[wp.int32]):
    w, k = wp.tid()
    fresh[w, k] = 0


@wp.kernel
def _mark(mask: wp.array[wp.int32], fresh: wp.array2d[wp.int32]):
    w, k = wp.tid()
    if mask[w] != 0:
        fresh[w, k] = 1


class SolePlanes:
    """The planes of a scene's sole spheres (`Scene.sole_planes`) and the launches that place them."""

    def __init__(self, scene: Scene, model: mjw.Model, data: mjw.Data, num_worlds: int, device: str):
        grid, m = scene.grid, scene.model
        if grid is None or not len(scene.sole_planes):
            raise ValueError("sole planes need a scene with a tiled terrain, sphere feet and sole_contact 'planes'")
        self.model, self.data, self.num_worlds, self.device = model, data, num_worlds, device
        pairs = scene.sole_planes
        self.count = len(pairs)
        self.ground = make_ground(grid, device=device)
        self.spheres = wp.array(pairs[:, 0].astype(np.int32), dtype=int, device=device)
        self.mocaps = wp.array(m.body_mocapid[m.geom_bodyid[pairs[:, 1]]].astype(np.int32), dtype=int, device=device)
        self.bodies = wp.array(m.geom_bodyid[pairs[:, 0]].astype(np.int32), dtype=int, device=device)
        self.fresh = wp.ones((num_worlds, self.count), dtype=wp.int32, device=device)
        self.timestep = float(m.opt.timestep)
        if m.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or m.jnt_qposadr[0] != 0:
            raise ValueError("sole planes read the robot's root from qpos[0:2]: its free joint must come first")

    def place(self, lead: float) -> None:
        """Every world's planes under its spheres, `lead` seconds ahead of the geom poses MJWarp last computed."""
        m, d = self.model, self.data
        wp.launch(place_planes, (self.num_worlds, self.count), inputs=[self.ground, self.spheres, self.mocaps,
                  self.bodies, m.body_rootid, m.body_parentid, m.body_dofadr, m.body_dofnum, d.geom_xpos, d.cdof,
                  d.subtree_com, d.qpos, d.qvel, self.fresh, lead], outputs=[d.mocap_pos, d.mocap_quat],
                  device=self.device)  # fmt: skip

    def clear_reset(self) -> None:
        """Every world's geom poses are of its qpos again."""
        wp.launch(_clear, (self.num_worlds, self.count), inputs=[self.fresh], device=self.device)

    def mark_reset(self, mask: wp.array) -> None:
        """The masked worlds were reset: their geom poses are stale until their next physics step."""
        wp.launch(_mark, (self.num_worlds, self.count), inputs=[mask, self.fresh], device=self.device)
