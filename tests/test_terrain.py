"""The tiled terrain: heights as MuJoCo has them, spawns above the ground, the curriculum's level rule."""

import dataclasses
import itertools

import mujoco
import numpy as np
import pytest
import torch
import warp as wp
from conftest import foot_geoms, lowest_point
from scipy.spatial.transform import Rotation

from cola_warp.assets.scene import SceneConfig, build_scene
from cola_warp.assets.terrain import TILE_TYPES
from cola_warp.kernels import common as K_common
from cola_warp.kernels import curriculum as K_cur
from cola_warp.kernels import terminations as K_term
from cola_warp.tasks.config import WBC_RESETS, RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import ColaEnv

DEV = "cpu"


@pytest.fixture(scope="module")
def tiles():
    return build_scene(SceneConfig(object=None, terrain="tiles", terrain_levels=4))


def _ray_heights(scene, xy):
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    geom = np.zeros(1, np.int32)
    return np.array([5.0 - mujoco.mj_ray(m, d, np.array([x, y, 5.0]), np.array([0, 0, -1.0]), None, 1, -1, geom)
                     for x, y in xy])  # fmt: skip


def test_heights_are_mujocos(tiles):
    """The numpy rule and the kernels' `ground_height` both give the heightfield's surface as MuJoCo casts rays on
    it, on every tile type and level."""
    g = tiles.grid
    rng = np.random.default_rng(0)
    xy = np.c_[rng.uniform(g.origin[0] + 0.05, g.origin[0] + len(g.types) * g.tile_size - 0.05, 300),
               rng.uniform(g.origin[1] + 0.05, g.origin[1] + g.levels * g.tile_size - 0.05, 300)]  # fmt: skip
    native = _ray_heights(tiles, xy)
    np.testing.assert_allclose(g.height_at(xy[:, 0], xy[:, 1]), native, atol=1e-6)
    ground = K_common.make_ground(g, device=DEV)

    @wp.kernel
    def sample(ground: K_common.Ground, xy: wp.array[wp.vec2], out: wp.array[float]):
        i = wp.tid()
        out[i] = K_common.ground_height(ground, xy[i][0], xy[i][1])

    out = wp.zeros(len(xy), dtype=float, device=DEV)
    wp.launch(sample, len(xy), inputs=[ground, wp.array(xy.astype(np.float32), dtype=wp.vec2, device=DEV)],
              outputs=[out], device=DEV)  # fmt: skip
    np.testing.assert_allclose(out.numpy(), native, atol=2e-5)
    # the flat column is flat at every level; every tile meets its neighbours at height 0; the hardest pyramid
    # rises at 0.4 rad
    n = int(round(g.tile_size / g.resolution))
    np.testing.assert_array_equal(g.heights[:, : n + 1], 0.0)
    np.testing.assert_allclose(g.heights[::n, :], 0.0, atol=1e-9)
    np.testing.assert_allclose(g.heights[:, ::n], 0.0, atol=1e-9)
    top, col = (g.levels - 1) * n, g.types.index("pyramid") * n
    rise = np.diff(g.heights[top + n // 2, col : col + n // 2]) / g.resolution
    assert np.tan(0.4) == pytest.approx(rise[: n // 4].mean(), rel=1e-6)


@pytest.mark.parametrize("scaled", [False, True], ids=["keyframe", "scaled-joints"])
@pytest.mark.parametrize("terrain", ["tiles", *TILE_TYPES[1:]])
def test_robot_spawns_above_the_ground_on_every_tile(terrain, scaled):
    """Worlds reset onto tiles of every level: the feet are on the ground and nothing of the robot is inside it;
    with stage 1's scaled joints (0.5-1.5 x the keyframe) the root is raised so that the feet start at most the
    raise plus the shortest scaled leg's lift above it (the longest scaled leg touches)."""
    levels = 4
    rz = dataclasses.replace(RandomizationConfig.off(), root_position=0.5, root_yaw=np.pi)
    resets = WBC_RESETS if scaled else ResetConfig(joint_noise=0.0)
    cfg = stage_config("wbc", terrain=terrain, num_envs=8, randomization=rz, resets=resets)
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, terrain_levels=levels))
    env = ColaEnv(cfg)
    env.set_terrain_levels(np.arange(8) % levels)  # resets every world onto its tile of that level
    assert env.t_level.tolist() == [0, 1, 2, 3, 0, 1, 2, 3] and float(env.t_level_mean[0]) == 1.5
    m, grid = env.scene.model, env.scene.grid
    d = mujoco.MjData(m)
    robot = np.flatnonzero(m.body_rootid[m.geom_bodyid] == env.scene.body("pelvis"))
    for w in range(8):
        d.qpos[:] = env.world.qpos[w].numpy()
        mujoco.mj_forward(m, d)
        level, column = int(env.t_level[w]), w % len(grid.types)
        centre = grid.tile_center(level, column)
        assert np.linalg.norm(d.qpos[:2] - centre) <= 0.5 * np.sqrt(2) + 1e-6
        depth = [c.dist for c in d.contact[: d.ncon] if c.geom1 in robot or c.geom2 in robot]
        assert not depth or min(depth) > -0.002, (terrain, w, min(depth))
        lowest = min(lowest_point(m, d, g) - grid.height_at(*d.geom_xpos[g][:2]) for g in foot_geoms(m))
        assert -0.002 < lowest < (0.06 if scaled else 0.01), (terrain, w, lowest)
        clear = min(lowest_point(m, d, g) - grid.height_at(*d.geom_xpos[g][:2]) for g in env.body_geoms)
        assert clear > 0.01, (terrain, w, clear)  # the rest of the robot (not colliding with the terrain) is clear


def test_terrain_levels_are_checked():
    env = ColaEnv(stage_config("wbc", terrain="tiles", num_envs=3))
    for bad, message in (([0, 1], "3 integers"), ([0.5, 1.0, 2.0], "3 integers"), ([0, -1, 2], "lie in 0.."),
                         ([0, 1, env.scene.grid.levels], "lie in 0..")):  # fmt: skip
        with pytest.raises(ValueError, match=message):
            env.set_terrain_levels(np.array(bad))
    with pytest.raises(ValueError, match="tiled terrain"):
        ColaEnv(stage_config("wbc", terrain="flat", num_envs=3)).set_terrain_levels(np.zeros(3, int))


def test_levels_move_up_and_down():
    """Off the tile's half-width: up; under half the commanded distance: down; between: kept; past the top: a
    random level; the mean over worlds is reported."""
    t = K_cur.Tiles()
    t.origin, t.size, t.levels, t.columns = wp.vec2(-4.0, -4.0), 8.0, 3, 2
    level = wp.array(np.array([0, 1, 1, 2, 2, 0], np.int32), dtype=int, device=DEV)
    centres = np.array([[(w % 2 + 0.5) * 8 - 4, (lv + 0.5) * 8 - 4] for w, lv in enumerate([0, 1, 1, 2, 2, 0])])
    walked = np.array([5.0, 0.5, 3.0, 5.0, 3.0, 3.0])  # along +x from each centre
    qpos = np.zeros((6, 7), np.float32)
    qpos[:, :2] = centres + np.c_[walked, np.zeros(6)]
    goal = np.zeros((6, 4), np.float32)
    goal[:, 0] = [0.5, 0.5, 0.2, 0.5, 0.2, 1.0]  # asked: 0.5 m/s x 10 s = 5 m, ...
    done = np.array([1, 1, 1, 1, 1, 0], np.int32)
    rng = wp.zeros(6, dtype=wp.uint32, device=DEV)
    start = np.array([0, 0, 0, 0, 0, 0], np.int32)
    wp.launch(K_cur.update_levels, 6, inputs=[wp.array(done, dtype=wp.int32, device=DEV), rng, t,
              wp.array(qpos, dtype=float, device=DEV), wp.array(goal, dtype=float, device=DEV),
              wp.array(np.full(6, 500, np.int32), dtype=int, device=DEV), wp.array(start, dtype=int, device=DEV),
              0.02], outputs=[level], device=DEV)  # fmt: skip
    got = level.numpy()
    assert got[0] == 1  # 5 m > 4 m: up
    assert got[1] == 0  # 0.5 m < half of 5 m: down
    assert got[2] == 1  # 3 m: neither
    assert 0 <= got[3] <= 2  # past the top: random
    assert got[4] == 2 and got[5] == 0  # kept; not done
    mean = wp.zeros(1, dtype=float, device=DEV)
    wp.launch(K_cur.mean_level, 6, inputs=[level], outputs=[mean], device=DEV)
    assert mean.numpy()[0] == pytest.approx(got.mean())


def test_an_episode_begun_at_a_random_step_keeps_its_level():
    """After a 10 s counter at 0.5 m/s: a world whose episode began at step 400 (the first after a resume) keeps
    its level 0.3 m from its tile's centre (under half of the 1 m of its 2 s, too) and 5 m from it (past the
    half-width); a full episode 0.6 m from the centre (asked for 5 m) goes down."""
    t = K_cur.Tiles()
    t.origin, t.size, t.levels, t.columns = wp.vec2(-4.0, -4.0), 8.0, 3, 1
    qpos = np.zeros((3, 7), np.float32)
    qpos[:, :2] = [[0.3, 8.0], [0.6, 8.0], [5.0, 8.0]]  # from the centre (0, 8) of tile (level 1, column 0)
    goal = np.tile(np.float32([0.5, 0.0, 0.0, 0.75]), (3, 1))
    level = wp.array(np.array([1, 1, 1], np.int32), dtype=int, device=DEV)
    wp.launch(K_cur.update_levels, 3, inputs=[wp.array(np.ones(3, np.int32), dtype=wp.int32, device=DEV),
              wp.zeros(3, dtype=wp.uint32, device=DEV), t, wp.array(qpos, dtype=float, device=DEV),
              wp.array(goal, dtype=float, device=DEV), wp.array(np.full(3, 500, np.int32), dtype=int, device=DEV),
              wp.array(np.array([400, 0, 400], np.int32), dtype=int, device=DEV), 0.02], outputs=[level],
              device=DEV)  # fmt: skip
    assert level.numpy().tolist() == [1, 0, 1]


@pytest.mark.parametrize("terrain", ["pyramid", "rough"])
def test_carry_set_spawns_on_its_tile(terrain):
    """The carry env on tiles: robot, object and human move onto each world's tile together (turned as a set);
    nothing of the robot or the object is inside the ground, and the human's height reference moved with its
    hands (its target is then above the ground under it, `test_support_wrench`)."""
    levels, n = 3, 6
    cfg = stage_config("teacher", object="box", terrain=terrain, num_envs=n,
                       resets=ResetConfig(joint_noise=0.0, randomize_object=False))  # fmt: skip
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, terrain_levels=levels))
    env = ColaEnv(cfg)
    env.t_level.copy_(torch.arange(n, dtype=torch.int32) % levels)
    env.reset()
    m, grid = env.scene.model, env.scene.grid
    d = mujoco.MjData(m)
    pelvis = env.scene.body("pelvis")
    solid = np.flatnonzero((m.body_rootid[m.geom_bodyid] != 0) & (m.geom_contype != 0))
    s = env.support_qpos
    for w in range(n):
        d.qpos[:] = env.world.qpos[w].numpy()
        mujoco.mj_forward(m, d)
        centre = grid.tile_center(int(env.t_level[w]), w % len(grid.types))
        assert np.linalg.norm(d.qpos[:2] - centre) < 1e-4
        assert 0.5 < np.linalg.norm(d.qpos[s : s + 2] - centre) < 2.5  # the human stands on the same tile
        floor = [c.dist for c in d.contact[: d.ncon] if (c.geom1 in solid) != (c.geom2 in solid)]
        assert not floor or min(floor) > -0.002, (terrain, w, min(floor))
        assert env.t_support_height_ref[w].item() == pytest.approx(d.qpos[s + 2], abs=1e-5)
        assert d.qpos[2] - grid.height_at(*centre) == pytest.approx(env.scene.model.key_qpos[0, 2], abs=1e-4)
        # the just-reset privileged frame: the object's centre of mass about the pelvis, as MuJoCo places it
        heading = Rotation.from_euler("z", Rotation.from_quat(d.qpos[[4, 5, 6, 3]]).as_euler("ZYX")[0])
        com = heading.inv().apply(d.xipos[env.obj_body] - d.qpos[:3])
        np.testing.assert_allclose(env.t_priv_frame[w, :3].numpy(), com, atol=2e-3)
    assert m.body_rootid[pelvis] == pelvis


def test_fall_check_agrees_with_native_contacts(tiles):
    """A limp G1 falling down the hardest pyramid's slope (0.4 rad) in native MuJoCo, its non-foot geoms made to
    collide with the heightfield there: the fall check flags the states in which MuJoCo has one of them touching the
    terrain and not the others, but for states within 0.3 mm of touching."""
    cfg = stage_config("wbc", terrain="pyramid", num_envs=1)
    env = ColaEnv(dataclasses.replace(cfg, scene=tiles.config))
    m, grid = mujoco.MjModel.from_xml_string(env.scene.xml), env.scene.grid
    body = env.body_geoms
    m.geom_conaffinity[body] |= 8
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    level = grid.levels - 1
    x, y = grid.tile_center(level, grid.types.index("pyramid")) + np.array([2.0, 0.3])
    d.qpos[:2] = x, y
    d.qpos[2] += grid.height_at(x, y) + 0.02
    d.qpos[3:7] = Rotation.from_euler("y", 0.3).as_quat()[[3, 0, 1, 2]]  # leaning downhill (+x)
    d.ctrl[:] = 0.0
    xpos, xmat, touching = [], [], []
    for step in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        if step % 5 == 0:
            xpos.append(d.geom_xpos.copy())
            xmat.append(d.geom_xmat.reshape(-1, 3, 3).copy())
            touching.append(any(c.dist <= 0 and (c.geom1 in body or c.geom2 in body) for c in d.contact[: d.ncon]))
    xpos, xmat, touching = np.array(xpos), np.array(xmat), np.array(touching)
    n = len(xpos)
    flags = wp.zeros(n, dtype=wp.int32, device=DEV)
    wp.launch(K_term.flag_grounded_bodies, (n, len(body)), inputs=[
        wp.array(xpos.astype(np.float32), dtype=wp.vec3, device=DEV),
        wp.array(xmat.astype(np.float32), dtype=wp.mat33, device=DEV), wp.array(body, dtype=int, device=DEV),
        wp.array(env.body_geom_radius.astype(np.float32), dtype=float, device=DEV),
        wp.array(env.body_geom_half_length.astype(np.float32), dtype=float, device=DEV), env.ground],
        outputs=[flags], device=DEV)  # fmt: skip
    clearance = np.full(n, np.inf)
    for i, g in enumerate(body):
        for k in (-1.0, 0.0, 1.0):
            p = xpos[:, g] + k * env.body_geom_half_length[i] * xmat[:, g, :, 2]
            normal_z = np.cos(np.arctan(np.tan(0.4)))  # the slope everywhere the robot falls here
            above = (p[:, 2] - grid.height_at(p[:, 0], p[:, 1])) * normal_z - env.body_geom_radius[i]
            clearance = np.minimum(clearance, above)
    sure = np.abs(clearance) > 3e-4
    assert touching.any() and (~touching).any()
    np.testing.assert_array_equal(flags.numpy().astype(bool)[sure], touching[sure])
    assert sure.mean() > 0.9


@pytest.mark.parametrize("stage", ["wbc", "teacher"])
def test_buffers_hold_robots_collapsing_on_every_tile(stage):
    """The buffers leave out the floor under the terrain (`world.planes_under_terrain`): limp robots (zero actions,
    training randomization) collapsing on tiles of every level fall, are reset by the fall check before anything
    reaches that floor, and never overflow a contact or constraint buffer."""
    levels, n = 4, 8
    cfg = stage_config(stage, terrain="tiles", num_envs=n)
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, terrain_levels=levels))
    env = ColaEnv(cfg)
    env.t_level.copy_(torch.arange(n, dtype=torch.int32) % levels)
    env.reset()
    floor = env.scene.model.geom("floor").id
    falls = overflows = peak_rows = 0
    for _ in range(100):
        env.step(torch.zeros(n, 29))
        d = env.world.data
        falls += int(env.t_failures[:, 0].sum())
        overflows += int(env.t_failures[:, 3].sum())
        peak_rows = max(peak_rows, int(d.nefc.numpy().max()))
        geoms = d.contact.geom.numpy()[: int(d.nacon.numpy()[0])]
        assert not ((geoms == floor).sum(axis=1) == 1).any()  # (0, 0): a slot MJWarp counted but left unwritten
    assert falls > 0 and overflows == 0
    assert 0 < peak_rows < env.world.njmax


def test_scaled_reset_lift_is_the_deepest_scaled_leg():
    """Straightening the legs (hip pitch, knee and ankle pitch at 0.5 x the keyframe) lowers the soles by more than
    a centimetre, as native MuJoCo's kinematics gives it; the reset's raise is at least that and no more than the
    deepest sole over a fine grid of factors."""
    env = ColaEnv(stage_config("wbc", num_envs=2))
    m = env.scene.model
    d = mujoco.MjData(m)

    def lowest(factors: tuple[float, float, float]) -> float:
        d.qpos[:] = m.key_qpos[0]
        for side in ("left", "right"):
            for joint, f in zip(("hip_pitch", "knee", "ankle_pitch"), factors, strict=True):
                d.qpos[m.joint(f"{side}_{joint}_joint").qposadr[0]] *= f
        mujoco.mj_kinematics(m, d)
        return min(lowest_point(m, d, g) for g in foot_geoms(m))

    key = lowest((1.0, 1.0, 1.0))
    straight = key - lowest((0.5, 0.5, 0.5))
    deepest = max(key - lowest(f) for f in itertools.product(np.linspace(0.5, 1.5, 5), repeat=3))
    assert straight > 0.01
    assert straight - 1e-4 <= env.reset_lift <= deepest + 1e-4
