"""Sole spheres meet the tiled terrain through planes posed under them (`cola_warp.sole_planes`): the nearest
surface point against a numpy reference, the contacts against native MuJoCo's heightfield collider, the lead
against the next step's poses, resets, friction."""

import dataclasses
from types import SimpleNamespace

import mujoco
import mujoco_warp as mjw
import numpy as np
import onnxruntime as ort
import pytest
import torch
import warp as wp

from cola_warp.assets.scene import SceneConfig, build_scene
from cola_warp.kernels import common as K_common
from cola_warp.sole_planes import SolePlanes, nearest_surface
from cola_warp.tasks.config import RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.geometry import terrain_geoms
from cola_warp.world import World, WorldConfig

DEV = "cpu"
WBC = "cola_warp/policies/wbc.onnx"


def _closest_numpy(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Nearest point of triangle tri (3, 3) to p: the projection on its plane when that lies inside, else the
    nearest of the three edges' nearest points (a different route from the kernel's Voronoi regions)."""
    a, b, c = tri
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    proj = p - np.dot(p - a, n) * n
    m = np.array([b - a, c - a]).T
    uv = np.linalg.lstsq(m, proj - a, rcond=None)[0]
    if uv.min() >= 0 and uv.sum() <= 1:
        return proj
    best = None
    for s, e in ((a, b), (b, c), (c, a)):
        t = np.clip(np.dot(p - s, e - s) / np.dot(e - s, e - s), 0, 1)
        q = s + t * (e - s)
        if best is None or np.linalg.norm(p - q) < np.linalg.norm(p - best):
            best = q
    return best


def test_nearest_surface_matches_a_numpy_reference():
    """Points just over, on and under a rough grid: the kernel's nearest point is the nearest point of all the
    triangles around (MuJoCo's split of each cell), its normal (p - q) / |p - q| over the surface and the face's under
    it."""
    rng = np.random.default_rng(0)
    res, origin = 0.1, np.array([-0.3, -0.2])
    heights = rng.uniform(-0.06, 0.06, (9, 9))
    xy = rng.uniform(origin + 0.25, origin + 0.55, (200, 2))
    u, v = (xy - origin).T / res
    c0, r0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - c0, v - r0
    h00, h10, h01, h11 = heights[r0, c0], heights[r0, c0 + 1], heights[r0 + 1, c0], heights[r0 + 1, c0 + 1]
    below = np.where(fu >= fv, h00 + fu * (h10 - h00) + fv * (h11 - h10), h00 + fv * (h01 - h00) + fu * (h11 - h01))
    p = np.c_[xy, below + rng.uniform(-0.01, 0.04, 200)]

    @wp.kernel
    def run(g: K_common.Ground, p: wp.array[wp.vec3], q: wp.array[wp.vec3], n: wp.array[wp.vec3]):
        i = wp.tid()
        s = nearest_surface(g, p[i])
        q[i] = wp.spatial_top(s)
        n[i] = wp.spatial_bottom(s)

    q, n = (wp.zeros(200, dtype=wp.vec3, device=DEV) for _ in range(2))
    ground = K_common.make_ground(SimpleNamespace(heights=heights, origin=origin, resolution=res), device=DEV)
    wp.launch(run, 200, inputs=[ground, wp.array(p.astype(np.float32), dtype=wp.vec3, device=DEV)], outputs=[q, n],
              device=DEV)  # fmt: skip
    q, n = q.numpy(), n.numpy()
    sample = lambda r, c: np.array([origin[0] + c * res, origin[1] + r * res, heights[r, c]])  # noqa: E731
    for i in range(200):
        if p[i, 2] <= below[i]:  # under the surface: the face under it
            np.testing.assert_allclose(q[i], [*xy[i], below[i]], atol=1e-5)
            continue
        near = [_closest_numpy(p[i], np.array(t)) for r in range(8) for c in range(8)
                for t in ((sample(r, c), sample(r, c + 1), sample(r + 1, c + 1)),
                          (sample(r, c), sample(r + 1, c + 1), sample(r + 1, c)))]  # fmt: skip
        ref = near[int(np.argmin([np.linalg.norm(p[i] - x) for x in near]))]
        assert np.linalg.norm(p[i] - q[i]) == pytest.approx(np.linalg.norm(p[i] - ref), abs=2e-6)
        np.testing.assert_allclose(n[i], (p[i] - ref) / np.linalg.norm(p[i] - ref), atol=2e-3)
    assert (p[:, 2] <= below).sum() > 20 and (p[:, 2] > below).sum() > 100


def _walker(terrain: str, contact: str, n: int = 8, randomize: bool = False, levels=None) -> ColaEnv:
    """The shipped WBC's env on tiles of one type, levels 6-9 unless given."""
    off = {} if randomize else {"randomization": RandomizationConfig.off()}
    cfg = stage_config("wbc", terrain=terrain, num_envs=n, device=DEV, **off)
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, terrain_levels=10, sole_contact=contact))
    env = ColaEnv(cfg)
    env.set_terrain_levels(6 + np.arange(n) % 4 if levels is None else np.full(n, levels))
    return env


def _walk(env: ColaEnv, steps: int, sess) -> None:
    for _ in range(steps):
        env.step(torch.as_tensor(sess.run(None, {"obs": env.obs["policy"].numpy()})[0]))


@pytest.mark.parametrize("terrain", ["rough", "pyramid"])
def test_sole_contacts_are_native_heightfield_contacts(terrain):
    """States of the WBC walking on rough and pyramid tiles: each sole sphere's contact with its plane has the
    distance native MuJoCo's heightfield collider gives that sphere (its deepest), in the same worlds, and neither
    finds a clear contact the other misses."""
    env = _walker(terrain, "planes")
    sess = ort.InferenceSession(WBC, providers=["CPUExecutionProvider"])
    native = mujoco.MjModel.from_xml_string(env.scene.xml)
    nd = mujoco.MjData(native)
    spheres = env.scene.sole_planes[:, 0]
    w = env.world
    compared = 0
    for _ in range(6):
        _walk(env, 10, sess)
        w.refresh_kinematics()
        w.sole_planes.place(0.0)
        mjw.kinematics(w.model, w.data)
        mjw.collision(w.model, w.data)
        ncon = int(w.data.nacon.numpy()[0])
        geom, dist = w.data.contact.geom.numpy()[:ncon], w.data.contact.dist.numpy()[:ncon]
        world = w.data.contact.worldid.numpy()[:ncon]
        for i in range(env.num_envs):
            nd.qpos[:] = w.qpos[i].numpy()
            mujoco.mj_forward(native, nd)
            for s in spheres:
                ours = dist[(world == i) & (geom == s).any(1)]
                theirs = [c.dist for c in nd.contact[: nd.ncon] if s in (c.geom1, c.geom2)]
                assert len(ours) <= 1
                if len(ours) and theirs:
                    assert ours[0] == pytest.approx(min(theirs), abs=2e-4)
                    compared += 1
                else:
                    assert min([*ours, *theirs, 0.0]) > -3e-4, (i, s, ours, theirs)
    assert compared > 40


def test_the_lead_puts_planes_under_the_next_centres():
    """Before the later physics steps of an env step MJWarp's geom poses are one step old: on flat ground the plane
    placed with one timestep of lead lies under where each sphere is after the step, not where it was (level 0 of the
    pyramids is flat)."""
    env = _walker("pyramid", "planes", n=4, levels=0)
    sess = ort.InferenceSession(WBC, providers=["CPUExecutionProvider"])
    _walk(env, 20, sess)
    w = env.world
    mjw.step(w.model, w.data)  # poses of the state it started from
    before = w.data.geom_xpos.numpy()[:, env.scene.sole_planes[:, 0], :2]
    for lead, name in ((w.sole_planes.timestep, "lead"), (0.0, "none")):
        w.sole_planes.place(lead)
        placed = w.data.mocap_pos.numpy()[:, w.sole_planes.mocaps.numpy(), :2]
        if name == "lead":
            with_lead = placed
    mjw.kinematics(w.model, w.data)
    after = w.data.geom_xpos.numpy()[:, env.scene.sole_planes[:, 0], :2]
    moved = np.linalg.norm(after - before, axis=-1)
    assert moved.max() > 1e-3  # the feet move
    np.testing.assert_allclose(placed, before, atol=1e-6)
    assert np.abs(with_lead - after).max() < 0.05 * moved.max()


def test_a_reset_world_stands_on_its_platform_before_its_poses_are_recomputed():
    """A world reset inside the env step keeps the geom poses of where it fell until its next physics step: its
    planes are put on the face under its new root, so its first step is the step of a world whose poses were
    recomputed at the reset; placed from the old poses it would not be."""
    cfg = stage_config("wbc", terrain="pyramid", num_envs=2, device=DEV, randomization=RandomizationConfig.off(),
                       resets=ResetConfig(joint_noise=0.0))  # fmt: skip
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, terrain_levels=10))
    env = ColaEnv(cfg)
    w = env.world
    results = {}
    for case in ("recomputed", "stale", "stale poses used"):
        env.set_terrain_levels(np.array([9, 9]))
        start = w.qpos.clone()
        w.qpos[:, 0] += 2.5  # down the slope, off the platform
        w.qpos[:, 2] -= 0.6
        w.refresh_kinematics()
        w.qpos.copy_(start)  # the reset's state, the geom poses still of the slope
        if case == "recomputed":
            w.refresh_kinematics()
        elif case == "stale":
            w.sole_planes.mark_reset(wp.array(np.ones(2, np.int32), device=DEV))
        w.qvel.zero_()
        w.step()
        results[case] = np.c_[w.qpos.numpy(), w.qvel.numpy()]
    np.testing.assert_allclose(results["stale"], results["recomputed"], atol=1e-4)  # rounding of the normal
    assert np.abs(results["stale poses used"] - results["recomputed"]).max() > 1e-3


@pytest.mark.parametrize("contact", ["planes", "heightfield"])
def test_ground_friction_is_randomized_on_the_tiles(contact):
    """Every sole contact on the tiles has its world's drawn ground friction, which differs between worlds (before,
    the heightfield kept MuJoCo's default of 1, the larger of each pair's two, on every world)."""
    env = _walker("tiles", contact, n=6, randomize=True)
    sess = ort.InferenceSession(WBC, providers=["CPUExecutionProvider"])
    _walk(env, 5, sess)
    d, m = env.world.data, env.world.model
    ncon = int(d.nacon.numpy()[0])
    geom, world = d.contact.geom.numpy()[:ncon], d.contact.worldid.numpy()[:ncon]
    friction = d.contact.friction.numpy()[:ncon, 0]
    names = [env.scene.model.geom(g).name for g in range(env.scene.model.ngeom)]
    spheres = [g for g, name in enumerate(names) if "_sole" in name and name.endswith("_collision")]
    drawn = m.geom_friction.numpy()[:, spheres[0], 0]
    sole = np.isin(geom, spheres).any(1)
    assert sole.sum() > 10
    np.testing.assert_allclose(friction[sole], drawn[world[sole]], rtol=1e-6)
    lo, hi = env.cfg.randomization.friction
    assert lo <= drawn.min() and drawn.max() <= hi and np.ptp(drawn) > 0.05


def test_the_planes_are_neither_drawn_nor_in_the_mjcf():
    """The planes are invisible and left out of the viewer's static geoms; the MJCF has the heightfield for the
    soles (native replay) and every other body and geom under the same id."""
    scene = build_scene(SceneConfig(object="box", terrain="tiles"))
    m, native = scene.model, mujoco.MjModel.from_xml_string(scene.xml)
    assert len(scene.sole_planes) == 8 and (m.geom_rgba[scene.sole_planes[:, 1], 3] == 0).all()
    assert not any(g.name.endswith("_ground") for g in terrain_geoms(m))
    assert native.ngeom == m.ngeom - 8 and native.nbody == m.nbody - 8 and native.nmocap == 0
    for g in range(native.ngeom):
        assert native.geom(g).name == m.geom(g).name
    sphere = scene.sole_planes[0, 0]
    assert native.geom_conaffinity[sphere] & native.geom_contype[native.geom("terrain").id]
    assert not m.geom_conaffinity[sphere] & m.geom_contype[m.geom("terrain").id]
    box = build_scene(SceneConfig(object=None, terrain="tiles", foot_collider="box"))
    world = World(box, WorldConfig(num_worlds=1))
    assert len(box.sole_planes) == 0 and world.sole_planes is None
    with pytest.raises(ValueError, match="sole planes need a scene with a tiled terrain, sphere feet"):
        SolePlanes(box, world.model, world.data, 1, DEV)
    with pytest.raises(ValueError, match="unknown sole_contact"):
        SceneConfig(sole_contact="mesh")
