"""Model facts of the G1 description and of the scenes built around it."""

from pathlib import Path

import mujoco
import mujoco_warp as mjw
import numpy as np
import pytest
from conftest import foot_geoms, lowest_point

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


def test_targets_past_a_joint_range_push_with_kp_times_the_gap(g1):
    """Targets are not clamped to the joint range (Isaac Lab's and mjlab's servos): an ankle-roll target 0.5 rad
    past the joint's limit gives kp x (target - q) - kd x qdot, by hand, until the effort caps it; native MuJoCo
    and MJWarp alike."""
    import mujoco_warp as mjw

    d = mujoco.MjData(g1)
    mujoco.mj_resetDataKeyframe(g1, d, 0)
    act = mujoco.mj_name2id(g1, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_ankle_roll")
    joint = g1.actuator_trnid[act, 0]
    upper = g1.jnt_range[joint, 1]
    q, qd = d.qpos[g1.jnt_qposadr[joint]], d.qvel[g1.jnt_dofadr[joint]]
    kp, kd, effort = g1.actuator_gainprm[act, 0], -g1.actuator_biasprm[act, 2], g1.actuator_forcerange[act, 1]
    assert not g1.actuator_ctrllimited.any()
    for target in (upper + 0.5, upper + 3.0):
        d.ctrl[act] = target
        mujoco.mj_forward(g1, d)
        by_hand = min(kp * (target - q) - kd * qd, effort)
        assert d.actuator_force[act] == pytest.approx(by_hand, rel=1e-6)
        assert by_hand > kp * (upper - q)  # more than the clamped target could give
        m, dw = mjw.put_model(g1), mjw.put_data(g1, d)
        mjw.forward(m, dw)
        assert dw.actuator_force.numpy()[0, act] == pytest.approx(by_hand, rel=1e-5)
    assert kp * 3.0 > effort  # the second target saturates


def _joint(m, q, name):
    return q[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]]


def test_keyframes(g1):
    carry, home = g1.key("carry"), g1.key("home")
    assert g1.key_qpos[0] == pytest.approx(carry.qpos)  # the carry pose is keyframe 0, the reset pose
    # the public COLA release's pose (G1_HAND_FIXED_CFG); every joint not named is 0
    release = {"hip_pitch": -0.2, "knee": 0.42, "ankle_pitch": -0.23, "right_wrist_roll": np.pi / 2,
               "left_wrist_roll": -np.pi / 2}  # fmt: skip
    for j in range(1, g1.njnt):
        name = g1.joint(j).name
        want = [v for k, v in release.items() if k in name]
        assert _joint(g1, carry.qpos, name) == pytest.approx(want[0] if want else 0.0, abs=1e-6), name
    np.testing.assert_allclose(carry.qpos[3:7], [1, 0, 0, 0])
    np.testing.assert_allclose(carry.ctrl, carry.qpos[7:36])
    # the reference's standing pose
    assert home.qpos[2] == pytest.approx(0.7837)
    for side in ("left", "right"):
        assert _joint(g1, home.qpos, f"{side}_knee_joint") == pytest.approx(0.3)
        assert _joint(g1, home.qpos, f"{side}_elbow_joint") == pytest.approx(1.28)
    np.testing.assert_allclose(home.ctrl, home.qpos[7:36])


def test_carry_keyframe_grasp_andfoot_geoms(g1):
    """Palms where the release puts them (its palm point, in the pelvis frame), facing each other; feet on the floor."""
    d = mujoco.MjData(g1)
    mujoco.mj_resetDataKeyframe(g1, d, 0)
    mujoco.mj_kinematics(g1, d)
    release = {"left": ((0.2413, 0.1517, 0.0952), (0.707, -0.707, 0, 0)),
               "right": ((0.2413, -0.1516, 0.0952), (0.707, 0.707, 0, 0))}  # fmt: skip
    for side, (pos, quat) in release.items():
        site = mujoco.mj_name2id(g1, mujoco.mjtObj.mjOBJ_SITE, f"{side}_grasp")
        assert np.linalg.norm(d.site_xpos[site] - d.qpos[:3] - pos) < 0.02, side
        hand = d.xquat[mujoco.mj_name2id(g1, mujoco.mjtObj.mjOBJ_BODY, f"{side}_wrist_yaw_link")]
        assert abs(np.dot(hand, np.array(quat) / np.linalg.norm(quat))) > np.cos(0.05 / 2), side
    feet = [g for g in range(g1.ngeom) if "foot" in g1.geom(g).name]
    lowest = min(d.geom_xpos[g][2] - g1.geom_size[g][0] for g in feet)
    assert abs(lowest) < 0.002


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
    # the 6-DoF joint: friction, damping and limits, no spring
    for i in range(6):
        j = m.body_jntadr[obj_body] + i
        assert m.jnt_stiffness[j] == 0 and m.jnt_limited[j] and m.jnt_range[j, 1] > 0
        assert m.dof_damping[m.jnt_dofadr[j]] > 0 and m.dof_frictionloss[m.jnt_dofadr[j]] > 0
    # the object meets the floor and the robot's legs and torso, not the forearms and hands; the support body
    # meets nothing
    pelvis, objects = scene.body("pelvis"), _subtree_geoms(m, obj_body)
    holding = set(_subtree_geoms(m, scene.body("left_elbow_link")) + _subtree_geoms(m, scene.body("right_elbow_link")))
    robot = _subtree_geoms(m, pelvis)
    for name in ("left_thigh_collision", "right_shin_collision", "torso_collision", "pelvis_collision"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert all(_collides(m, g, o) for o in objects), name
    for g in holding:
        assert not any(_collides(m, g, o) for o in objects), m.geom(g).name
    for g in _subtree_geoms(m, support):
        if g not in objects:
            assert not any(_collides(m, g, r) for r in range(m.ngeom)), m.geom(g).name
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert all(_collides(m, o, floor) for o in objects)
    assert not any(_collides(m, a, b) for a in robot for b in robot)
    # the keyframe: palms welded in the carry pose, and no robot geom inside the object but the holding hands
    # (the rod's cross-bar and the stretcher's poles run through the palms: that is the grasp)
    assert m.nkey == 1
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max() < 1e-6
    for r in set(robot) - holding:
        for o in objects:
            if m.geom_size[o].max() > 2e-3:  # unused box slots are points at the grasp
                assert mujoco.mj_geomDistance(m, d, r, o, 0.05, None) > 0.0, (m.geom(r).name, m.geom(o).name)


def _swing_leg(scene, seconds=1.0) -> tuple[float, float]:
    """Native MuJoCo: robot and support body anchored in place, the left hip driven to swing the thigh up into
    the box. Returns the smallest signed distance between the left leg and the box, and the final hip angle."""
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    hip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_hip_pitch")
    d.ctrl[hip] = -2.5
    support = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "support_free")]
    sdof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "support_free")]
    anchor = d.qpos.copy()
    leg = _subtree_geoms(m, scene.body("left_hip_pitch_link"))
    box = _subtree_geoms(m, scene.body("object"))[0]
    closest = np.inf
    for _ in range(int(seconds / m.opt.timestep)):
        d.qpos[:7], d.qvel[:6] = anchor[:7], 0.0
        d.qpos[support : support + 7], d.qvel[sdof : sdof + 6] = anchor[support : support + 7], 0.0
        mujoco.mj_step(m, d)
        closest = min(closest, *(mujoco.mj_geomDistance(m, d, g, box, 0.1, None) for g in leg))
    return closest, float(d.qpos[m.jnt_qposadr[m.actuator_trnid[hip, 0]]])


def test_a_leg_swung_into_the_box_is_stopped():
    # the palms clamp the box here (torquescale 1): held at two points only, it pivots up out of the thigh's way
    clamp = dict(object="box", grasp_torquescale=1.0)
    stopped, hip_stopped = _swing_leg(build_scene(SceneConfig(**clamp)))
    through, hip_through = _swing_leg(build_scene(SceneConfig(**clamp, object_meets_robot=False)))
    # without the contact the thigh swings through the box almost to its target (-2.5 rad); with it, the box
    # stops the leg more than 0.3 rad short of that (MuJoCo's soft contact lets the 88 N m hip press a few cm in)
    assert through < 0 and hip_through < -2.3
    assert hip_stopped > hip_through + 0.3
    assert stopped > -0.08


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
    start, geomid = SceneConfig().slope_start, np.zeros(1, np.int32)
    for x in (start + 0.01, start + 1.0):  # rays down onto the ramp: it rises from slope_start at 10 degrees
        hit = 2.0 - mujoco.mj_ray(m, d, np.array([x, 0.0, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
        assert hit == pytest.approx((x - start) * np.tan(np.radians(10.0)), abs=1e-6)
    # the flat scene has no slope geom
    flat = build_scene(SceneConfig(object=None))
    assert mujoco.mj_name2id(flat.model, mujoco.mjtObj.mjOBJ_GEOM, "slope") < 0


def test_sole_colliders_bound_the_foot_capsules():
    """The "box" foot is the box around the reference's seven capsules (they lie inside it), "spheres" are four
    spheres of their radius inside that box's bottom corners, "capsules" keeps them: the same lowest point, the
    same masses. The feet meet the heightfield; no other robot geom does. Sphere feet show that box, colliding with
    nothing. (Sphere feet on their own planes: `test_sole_planes.py`.)"""
    tiles = dict(object=None, terrain="tiles", terrain_levels=2, sole_contact="heightfield")
    scenes = {c: build_scene(SceneConfig(foot_collider=c, **tiles)) for c in ("spheres", "box", "capsules")}
    for collider, count in (("spheres", 8), ("box", 2), ("capsules", 14)):
        m = scenes[collider].model
        np.testing.assert_array_equal(m.body_mass, scenes["capsules"].model.body_mass)
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_kinematics(m, d)
        feet = foot_geoms(m)
        assert len(feet) == count
        assert min(lowest_point(m, d, g) for g in feet) == pytest.approx(0.0, abs=0.002)
        terrain = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "terrain")
        robot = np.flatnonzero((m.body_rootid[m.geom_bodyid] == 1) & (m.geom_contype != 0))
        meets = robot[(m.geom_conaffinity[robot] & m.geom_contype[terrain]) != 0]
        assert sorted(meets) == sorted(feet)
    m, d = scenes["capsules"].model, mujoco.MjData(scenes["capsules"].model)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_kinematics(m, d)
    spheres = scenes["spheres"].model
    for side in ("left", "right"):
        box = scenes["box"].model.geom(f"{side}_sole_collision")
        for g in foot_geoms(m):
            if m.geom(g).name.startswith(side):
                rot, (r, half) = d.geom_xmat[g].reshape(3, 3), m.geom_size[g][:2]
                body = m.geom_bodyid[g]
                for end in (-1, 1):  # in the foot body's frame
                    p = d.xmat[body].reshape(3, 3).T @ (d.geom_xpos[g] + end * half * rot[:, 2] - d.xpos[body])
                    assert np.all(np.abs(p - box.pos) <= box.size - r + 1e-9), (side, m.geom(g).name)
        corners = np.array([spheres.geom(f"{side}_sole{i}_collision").pos for i in range(4)])
        r = spheres.geom(f"{side}_sole0_collision").size[0]
        np.testing.assert_allclose(corners.min(0)[:2] - r, box.pos[:2] - box.size[:2], atol=1e-9)
        np.testing.assert_allclose(corners.max(0)[:2] + r, box.pos[:2] + box.size[:2], atol=1e-9)
        np.testing.assert_allclose(corners[:, 2] - r, box.pos[2] - box.size[2], atol=1e-9)
        plate = spheres.geom(f"{side}_sole_visual")
        np.testing.assert_allclose(plate.pos, box.pos, atol=1e-12)
        np.testing.assert_allclose(plate.size, box.size, atol=1e-12)
        assert plate.contype == 0 and plate.conaffinity == 0
    d = mujoco.MjData(spheres)  # standing at the keyframe, the soles touch the ground and the plates do not
    mujoco.mj_resetDataKeyframe(spheres, d, 0)
    mujoco.mj_forward(spheres, d)
    touching = {spheres.geom(int(g)).name for g in d.contact.geom.ravel()[: 2 * d.ncon]}
    assert not {"left_sole_visual", "right_sole_visual"} & touching
    assert {"left_sole0_collision", "right_sole0_collision"} <= touching  # the heels (the toes rest within 1 mm)


def _upright(scene, xy: tuple[float, float] = (0.0, 0.0)) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The scene with the pelvis over xy free to move only up and down (feet at the keyframe's height above the
    ground there, plus 5 cm on a tiled terrain), the joints at the keyframe and their PD holding it."""
    spec = mujoco.MjSpec.from_string(scene.xml)
    for key in list(spec.keys):
        spec.delete(key)
    pelvis = spec.body("pelvis")
    spec.delete(pelvis.joints[0])
    pelvis.pos = [xy[0], xy[1], pelvis.pos[2]]
    pelvis.add_joint(name="lift", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    m = spec.compile()
    d = mujoco.MjData(m)
    key = scene.model.key_qpos[0]
    ground = float(scene.grid.height_at(*xy)) + 0.05 if scene.grid is not None and any(xy) else 0.0
    d.qpos[0], d.qpos[1:] = key[2] - pelvis.pos[2] + ground, key[7:]
    d.ctrl[:] = scene.model.key_ctrl[0]
    return m, d


def test_standing_height_is_the_same_on_every_foot_and_ground():
    """A G1 held upright (the pelvis on a vertical slide, the PD at the keyframe) settles in native MuJoCo as high on
    sole spheres or boxes as on the capsules, on the plane as on the heightfield's flat tile; MJWarp's heightfield
    collider holds it there too (default feet)."""
    settled = {}
    for collider in ("spheres", "box", "capsules"):
        for terrain in ("flat", "tiles"):
            m, d = _upright(build_scene(SceneConfig(object=None, terrain=terrain, terrain_levels=2,
                                                    foot_collider=collider)))  # fmt: skip
            for _ in range(int(1.0 / m.opt.timestep)):
                mujoco.mj_step(m, d)
            settled[collider, terrain] = d.qpos[0]
    assert np.ptp(list(settled.values())) < 0.001, settled
    m, d = _upright(build_scene(SceneConfig(object=None, terrain="tiles", terrain_levels=2)))
    mw, dw = mjw.put_model(m), mjw.put_data(m, d, nconmax=64, njmax=256)
    for _ in range(int(1.0 / m.opt.timestep)):
        mjw.step(mw, dw)
    assert dw.qpos.numpy()[0, 0] == pytest.approx(settled["spheres", "tiles"], abs=0.001)
    assert dw.nacon.numpy()[0] >= 8  # at least one per sphere


@pytest.mark.parametrize("terrain", ["rough", "waves", "pyramid"])
def test_mjwarp_stands_where_native_mujoco_does_on_uneven_tiles(terrain):
    """The upright G1 lowered onto the hardest tile of each uneven type, 2 m off the platform (on the slope, the
    bumps, the waves): after 1 s MJWarp's heightfield collider holds the sphere feet where native MuJoCo does."""
    scene = build_scene(SceneConfig(object=None, terrain=terrain, terrain_levels=3))
    xy = tuple(scene.grid.tile_center(scene.grid.levels - 1, 0) + np.array([2.0, 1.3]))
    m, d = _upright(scene, xy)
    mw, dw = mjw.put_model(m), mjw.put_data(m, d, nconmax=64, njmax=256)
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        mjw.step(mw, dw)
    assert d.ncon > 0 and dw.nacon.numpy()[0] > 0
    assert dw.qpos.numpy()[0, 0] == pytest.approx(d.qpos[0], abs=0.002)


def test_unknown_object_and_terrain():
    with pytest.raises(ValueError, match="unknown object 'piano'"):
        SceneConfig(object="piano")
    with pytest.raises(ValueError, match="unknown terrain 'moon'"):
        SceneConfig(terrain="moon")
    with pytest.raises(ValueError, match="unknown foot_collider 'paws'"):
        SceneConfig(foot_collider="paws")
    with pytest.raises(ValueError, match="timestep must be positive"):
        SceneConfig(timestep=0.0)
    with pytest.raises(ValueError, match="slope_start must not be negative"):
        SceneConfig(terrain="slope", slope_start=-0.2)


def test_compile_error_is_value_error():
    spec = mujoco.MjSpec.from_string("<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>")
    body = spec.worldbody.add_body(name="b")
    body.add_joint(
        name="j", type=mujoco.mjtJoint.mjJNT_HINGE, range=[1.0, -1.0], limited=mujoco.mjtLimited.mjLIMITED_TRUE
    )
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0])
    with pytest.raises(ValueError, match="scene failed to compile"):
        _compile(spec)


def test_the_simulated_scene_has_no_sensors(scenes):
    """The G1 description keeps its IMU; the simulated scenes drop it (observations come from qpos and qvel), so
    MJWarp evaluates no sensor, and no accelerometer's post-constraint pass, on any physics step."""
    import mujoco

    from cola_warp.assets.scene import G1_XML

    assert mujoco.MjModel.from_xml_path(str(G1_XML)).nsensor > 0
    for obj in (None, "box"):
        assert scenes(obj).model.nsensor == 0, obj


@pytest.mark.parametrize("obj", list(OBJECTS))
def test_grasp_passes_forces_not_torques(obj):
    """Native MuJoCo at the carry keyframe, under gravity, one step on: by default each palm weld's three angular
    rows have an all-zero Jacobian and carry no torque (the palms hold points of the object), while its linear rows
    act; the rigid clamp (torquescale 1) loads the wrists with a moment."""
    torques = {}
    for scale in (0.0, 1.0):
        m = build_scene(SceneConfig(object=obj, grasp_torquescale=scale)).model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        eq = np.array([i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_EQUALITY])
        assert len(eq) == 12
        jac = d.efc_J.reshape(d.nefc, m.nv)[eq].reshape(2, 6, m.nv)
        f = d.efc_force[eq].reshape(2, 6)
        assert (np.abs(jac[:, :3]).max(axis=(1, 2)) > 0.1).all()
        if scale == 0.0:
            assert np.abs(jac[:, 3:]).max() == 0.0
        torques[scale] = np.linalg.norm(f[:, 3:], axis=1)
    assert (torques[0.0] == 0.0).all(), torques
    assert (torques[1.0] > 1e-3).all(), torques
    with pytest.raises(ValueError, match="grasp_torquescale"):
        SceneConfig(grasp_torquescale=1.5)
