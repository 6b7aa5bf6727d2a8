"""World: zero-copy views, captured vs uncaptured steps, masked resets, input errors."""

from unittest import mock

import mujoco
import numpy as np
import pytest
import torch
import warp as wp

from cola_warp.assets.scene import SceneConfig, build_scene
from cola_warp.world import (
    HFIELD_CONTACTS,
    World,
    WorldConfig,
    buffer_sizes,
    check_device,
    constraint_rows_without_contacts,
    planes_under_terrain,
)


@pytest.fixture(scope="module")
def scene(scenes):
    return scenes("box")


@pytest.fixture(scope="module")
def worlds(scene):
    return {cap: World(scene, WorldConfig(num_worlds=2, capture=cap, decimation=2)) for cap in (True, False)}


def test_torch_view_shares_memory(worlds):
    w = worlds[False]
    w.reset()
    assert w.qpos.data_ptr() == w.data.qpos.ptr
    assert w.ctrl.data_ptr() == w.data.ctrl.ptr
    w.qpos[1, 0] = 0.25
    assert w.data.qpos.numpy()[1, 0] == pytest.approx(0.25)
    w.qvel[1, 0] = 1.0
    w.step()
    # the physics step read the planted state: world 1 moved from 0.25 with +1 m/s, world 0 did not
    x = w.data.qpos.numpy()[:, 0]
    assert x[1] > 0.25 and abs(x[0]) < 0.01
    w.reset()
    assert w.qpos[1, 0].item() == pytest.approx(0.0, abs=1e-6)


def test_captured_matches_uncaptured(worlds):
    out = {}
    for cap, w in worlds.items():
        w.reset()
        w.ctrl[:, 3] += 0.2
        for _ in range(5):
            w.step()
        out[cap] = w.qpos.clone()
    assert torch.isfinite(out[True]).all()
    torch.testing.assert_close(out[True], out[False], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("capture", [True, False])
def test_body_poses_are_those_of_the_new_qpos(worlds, scene, capture):
    """After a step every body, geom and site pose is native MuJoCo's kinematics of the world's qpos (a MuJoCo step
    alone leaves them at the qpos it started from)."""
    w = worlds[capture]
    w.reset()
    w.ctrl[:, 3] += 0.4
    for _ in range(3):
        w.step()
    m, d = scene.model, mujoco.MjData(scene.model)
    for i in range(w.num_worlds):
        d.qpos[:] = w.qpos[i].numpy()
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(w.xpos[i].numpy(), d.xpos, atol=1e-5)
        np.testing.assert_allclose(w.site_xpos[i].numpy(), d.site_xpos, atol=1e-5)
        np.testing.assert_allclose(w.geom_xpos[i].numpy(), d.geom_xpos, atol=1e-5)
    assert w.qvel.abs().max() > 0.1  # the worlds moved during the steps, so a pose one step old would differ


def test_masked_reset(worlds):
    w = worlds[True]
    w.reset()
    for _ in range(3):
        w.step()
    before = w.qpos.clone()
    w.reset(torch.tensor([0, 1]))
    key = torch.as_tensor(w.mjm.key_qpos[0], dtype=before.dtype)
    torch.testing.assert_close(w.qpos[0], before[0], rtol=0, atol=0)
    torch.testing.assert_close(w.qpos[1], key, rtol=0, atol=1e-6)
    assert torch.all(w.qvel[1] == 0)
    with pytest.raises(ValueError, match="reset mask must have shape"):
        w.reset(torch.ones(3))


def test_masked_reset_without_refresh_zeroes_body_velocities(worlds):
    """The env step skips the kinematics pass after a reset; the reset world's cvel (which MJWarp's
    equality constraints read before recomputing it) must still be that of a robot at rest."""
    w = worlds[True]
    w.reset()
    for _ in range(3):
        w.step()
    assert torch.any(w.cvel[1] != 0)
    other = w.cvel[0].clone()
    w.reset_mask_t.copy_(torch.tensor([0, 1], dtype=torch.int32))
    w.replay(None, lambda: w.reset_masked(refresh=False))
    assert torch.all(w.cvel[1] == 0)
    assert torch.all(wp.to_torch(w.data.cdof_dot)[1] == 0)
    assert torch.equal(w.cvel[0], other)


def test_health_flags_nan(worlds):
    w = worlds[False]
    w.reset()
    w.qpos[0, 10] = float("nan")
    w.step()
    assert w.bad_worlds.tolist() == [1, 0]
    w.reset()
    w.step()
    assert w.bad_worlds.tolist() == [0, 0]


def test_overflow_is_flagged_without_device_prints(scene, capfd):
    """A world whose constraint buffer is too small for the scene is flagged (bit 2 of `bad`), and MJWarp prints
    nothing (a print per world per step floods the terminal on thousands of worlds)."""
    w = World(scene, WorldConfig(num_worlds=2, njmax=58))  # exactly the keyframe's rows: any new contact overflows
    w.reset()
    capfd.readouterr()
    flagged = torch.zeros(2, dtype=torch.bool)
    for _ in range(60):
        w.step()
        flagged |= (w.bad_worlds & 2) != 0
    assert flagged.all()
    assert "overflow" not in capfd.readouterr().out


def test_bad_inputs(scene):
    with pytest.raises(ValueError, match="unknown device 'tpu'"):
        check_device("tpu")
    with pytest.raises(ValueError, match="unknown device"):
        World(scene, WorldConfig(num_worlds=1, device="tpu"))
    with pytest.raises(ValueError, match="num_worlds must be at least 1"):
        World(scene, WorldConfig(num_worlds=0))
    with pytest.raises(ValueError, match="decimation must be at least 1"):
        World(scene, WorldConfig(num_worlds=1, decimation=0))
    with mock.patch.object(wp, "is_cuda_available", return_value=False):
        with pytest.raises(RuntimeError, match="pass --device cpu"):
            check_device("cuda")
        with pytest.raises(RuntimeError, match="pass --device cpu"):
            World(scene, WorldConfig(num_worlds=1, device="cuda:0"))
    with pytest.raises(ValueError, match="unknown object"):
        build_scene(SceneConfig(object="sofa"))
    with pytest.raises(ValueError, match="unknown terrain"):
        build_scene(SceneConfig(terrain="stairs"))


def test_scene_compile_error_carries_mujoco_message(monkeypatch):
    from cola_warp.assets import scene as scene_mod

    real = scene_mod._robot_spec

    def broken(cfg):
        spec = real(cfg)
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY, name1="pelvis",
                          name2="no_such_body")  # fmt: skip
        return spec

    monkeypatch.setattr(scene_mod, "_robot_spec", broken)
    with pytest.raises(ValueError, match="scene failed to compile: ") as err:
        build_scene(SceneConfig(object=None))
    assert "no_such_body" in str(err.value)


@pytest.mark.parametrize("obj", [None, "desk"])
def test_rows_without_contacts_match_native_mujoco(obj):
    """Every limited joint driven past its upper limit, contacts off: MuJoCo's own nefc is the count."""
    m = build_scene(SceneConfig(object=obj)).model
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for j in range(m.njnt):
        if m.jnt_limited[j] and int(m.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            d.qpos[m.jnt_qposadr[j]] = m.jnt_range[j, 1] + 0.1
    mujoco.mj_forward(m, d)
    assert d.nefc == constraint_rows_without_contacts(m)
    assert (obj is None) == (d.nefc == 29)  # the G1's 29 joints; the carry scene adds the welds and support joint


@pytest.mark.parametrize("obj", [None, "desk"])
def test_buffer_sizes_hold_a_fallen_robot(obj):
    """A limp G1 (with its object) collapsed on the floor in native MuJoCo fits the sized buffers with room."""
    m = build_scene(SceneConfig(object=obj)).model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.ctrl[:] = 0.0
    nconmax, njmax = buffer_sizes(m)
    most_con = most_efc = 0
    for _ in range(int(3.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        most_con, most_efc = max(most_con, d.ncon), max(most_efc, d.nefc)
    assert 0 < most_con < nconmax and 0 < most_efc < njmax
    per_contact = 2 * (int(m.geom_condim.max()) - 1)
    assert njmax == per_contact * nconmax + constraint_rows_without_contacts(m)


def test_only_the_floor_under_the_tiles_is_left_out_of_the_buffers():
    """The floor under the heightfield (below its lowest sample) is left out; a floor level with the ground, or one
    under a ramp, is counted; the G1 alone on the tiles keeps four contacts per sole sphere on the heightfield and
    one on its plane (`sole_planes`)."""
    for terrain, left_out in (("flat", []), ("slope", []), ("tiles", ["floor"]), ("rough", ["floor"])):
        m = build_scene(SceneConfig(object=None, terrain=terrain)).model
        grounds = np.flatnonzero(m.body_weldid[m.geom_bodyid] == 0)
        assert [m.geom(int(g)).name for g in planes_under_terrain(m, grounds)] == left_out
    for contact, per_sphere in (("heightfield", HFIELD_CONTACTS), ("planes", 1)):
        m = build_scene(SceneConfig(object=None, terrain="tiles", sole_contact=contact)).model
        spheres = sum(1 for g in range(m.ngeom) if m.geom(g).name.endswith("_collision") and "sole" in m.geom(g).name)
        assert spheres == 8
        nconmax, njmax = buffer_sizes(m)
        assert nconmax == per_sphere * spheres
        assert njmax == 4 * nconmax + constraint_rows_without_contacts(m)
