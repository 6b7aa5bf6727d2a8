"""Model facts of the G1 description and of the scenes built around it."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from cola_warp.assets.objects import OBJECTS, resolve_objects
from cola_warp.assets.scene import (
    G1_XML,
    OBJECT_JOINTS,
    SceneConfig,
    _compile,
    build_scene,
)

W = 2 * np.pi * 10.0
# joint-name fragment -> (armature, effort)
MOTORS = {
    "hip_roll": (0.025101925, 139.0),
    "knee": (0.025101925, 139.0),
    "hip_pitch": (0.01017752, 88.0),
    "hip_yaw": (0.01017752, 88.0),
    "waist_yaw": (0.01017752, 88.0),
    "ankle_pitch": (2 * 0.003609725, 50.0),
    "ankle_roll": (2 * 0.003609725, 50.0),
    "waist_pitch": (2 * 0.003609725, 50.0),
    "waist_roll": (2 * 0.003609725, 50.0),
    "shoulder_pitch": (0.003609725, 25.0),
    "shoulder_roll": (0.003609725, 25.0),
    "shoulder_yaw": (0.003609725, 25.0),
    "elbow": (0.003609725, 25.0),
    "wrist_roll": (0.003609725, 25.0),
    "wrist_pitch": (0.00425, 5.0),
    "wrist_yaw": (0.00425, 5.0),
}


@pytest.fixture(scope="module")
def g1():
    return mujoco.MjModel.from_xml_path(str(G1_XML))


def _motor(joint_name):
    hits = [v for k, v in MOTORS.items() if k in joint_name]
    assert len(hits) == 1, joint_name
    return hits[0]


def test_total_mass(g1):
    assert abs(g1.body_mass.sum() - 33.34) / 33.34 < 0.01


def test_actuators(g1):
    assert g1.nu == 29
    assert g1.njnt == 30  # free joint + 29 hinges
    for i in range(g1.nu):
        assert g1.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        joint = g1.actuator_trnid[i, 0]
        name = g1.joint(joint).name
        armature, effort = _motor(name)
        dof = g1.jnt_dofadr[joint]
        assert g1.dof_armature[dof] == pytest.approx(armature, rel=1e-6), name
        kp = g1.actuator_gainprm[i, 0]
        # position actuator: gain kp, bias (0, -kp, -kv)
        assert kp == pytest.approx(armature * W**2, rel=1e-4), name
        assert g1.actuator_biasprm[i, 1] == pytest.approx(-kp), name
        assert -g1.actuator_biasprm[i, 2] == pytest.approx(4 * armature * W, rel=1e-4), name
        assert g1.actuator_forcelimited[i]
        np.testing.assert_allclose(g1.actuator_forcerange[i], [-effort, effort])


def test_home_keyframe(g1):
    assert g1.nkey >= 1
    q = g1.key_qpos[0]

    def j(name):
        return q[g1.jnt_qposadr[mujoco.mj_name2id(g1, mujoco.mjtObj.mjOBJ_JOINT, name)]]

    assert q[2] == pytest.approx(0.7837)
    np.testing.assert_allclose(q[3:7], [1, 0, 0, 0])
    for side in ("left", "right"):
        assert j(f"{side}_hip_pitch_joint") == pytest.approx(-0.1)
        assert j(f"{side}_knee_joint") == pytest.approx(0.3)
        assert j(f"{side}_ankle_pitch_joint") == pytest.approx(-0.2)
        assert j(f"{side}_shoulder_pitch_joint") == pytest.approx(0.2)
        assert j(f"{side}_elbow_joint") == pytest.approx(1.28)
    assert j("left_shoulder_roll_joint") == pytest.approx(0.2)
    assert j("right_shoulder_roll_joint") == pytest.approx(-0.2)
    # the keyframe's ctrl holds the same joint targets
    np.testing.assert_allclose(g1.key_ctrl[0], q[7:36])


def test_no_meshes_and_sites(g1):
    assert g1.nmesh == 0
    assert "<mesh" not in Path(G1_XML).read_text()
    for site in ("left_palm", "right_palm", "left_foot", "right_foot", "imu_in_pelvis", "imu_in_torso"):
        assert mujoco.mj_name2id(g1, mujoco.mjtObj.mjOBJ_SITE, site) >= 0, site


def test_object_masses():
    assert OBJECTS["rod"].mass == 3.0
    assert OBJECTS["box"].mass == 8.0
    assert OBJECTS["stretcher"].mass == 11.0
    assert "desk" in OBJECTS
    assert len(resolve_objects("mixed")) == 4


def _collides(m, g1, g2):
    return bool((m.geom_contype[g1] & m.geom_conaffinity[g2]) or (m.geom_contype[g2] & m.geom_conaffinity[g1]))


def _subtree_geoms(m, root):
    bodies = {root}
    for b in range(m.nbody):
        p = b
        while p > 0:
            if p == root:
                bodies.add(b)
                break
            p = m.body_parentid[p]
    return [g for g in range(m.ngeom) if m.geom_bodyid[g] in bodies]


@pytest.mark.parametrize("obj", list(OBJECTS))
def test_object_scene(obj, scenes):
    scene = scenes(obj)
    m = scene.model
    assert scene.has_object and scene.objects[0].name == obj
    welds = [i for i in range(m.neq) if m.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
    assert len(welds) == 2 and m.neq == 2
    support = scene.body("support")
    assert m.body_parentid[support] == 0
    jnt = m.body_jntadr[support]
    assert m.body_jntnum[support] == 1 and m.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
    obj_body = scene.body("object")
    assert m.body_parentid[obj_body] == support
    assert m.body_jntnum[obj_body] == 6
    names = [m.joint(m.body_jntadr[obj_body] + i).name for i in range(6)]
    assert names == list(OBJECT_JOINTS)
    assert m.body_mass[obj_body] == pytest.approx(OBJECTS[obj].mass)
    # no collision between robot geoms and object/support geoms
    pelvis = scene.body("pelvis")
    robot = _subtree_geoms(m, pelvis)
    other = _subtree_geoms(m, support)
    assert robot and other
    for g1 in robot:
        for g2 in other:
            assert not _collides(m, g1, g2), (m.geom(g1).name, m.geom(g2).name)
    # robot geoms do not collide with each other either, but do with the floor
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert any(_collides(m, g, floor) for g in robot)
    # the keyframe: palms welded at the home pose, robot at home
    assert m.nkey == 1
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    assert d.qpos[2] == pytest.approx(0.7837)
    assert np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max() < 1e-6


def test_robot_alone_scene():
    scene = build_scene(SceneConfig(object=None))
    assert not scene.has_object and scene.model.neq == 0
    assert scene.model.nu == 29


def test_slope_terrain():
    scene = build_scene(SceneConfig(object=None, terrain="slope", slope_deg=10.0))
    m = scene.model
    slope = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "slope")
    assert slope >= 0
    # top surface passes through the slope start and rises along +x
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    normal = d.geom_xmat[slope].reshape(3, 3)[:, 2]
    assert normal[0] < 0 and np.degrees(np.arccos(normal[2])) == pytest.approx(10.0)
    # the flat scene has no slope geom
    flat = build_scene(SceneConfig(object=None))
    assert mujoco.mj_name2id(flat.model, mujoco.mjtObj.mjOBJ_GEOM, "slope") < 0


def test_unknown_object_and_terrain():
    with pytest.raises(ValueError, match="unknown object 'piano'"):
        SceneConfig(object="piano")
    with pytest.raises(ValueError, match="unknown terrain 'moon'"):
        SceneConfig(terrain="moon")
    with pytest.raises(ValueError, match="timestep must be positive"):
        SceneConfig(timestep=0.0)


def test_compile_error_is_value_error():
    spec = mujoco.MjSpec.from_string("<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>")
    body = spec.worldbody.add_body(name="b")
    body.add_joint(
        name="j", type=mujoco.mjtJoint.mjJNT_HINGE, range=[1.0, -1.0], limited=mujoco.mjtLimited.mjLIMITED_TRUE
    )
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0])
    with pytest.raises(ValueError, match="scene failed to compile"):
        _compile(spec)
