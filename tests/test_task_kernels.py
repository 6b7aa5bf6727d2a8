"""The task kernels that read the named derived state (support, interaction force, state, rewards,
terminations, metrics, observations, object reset), each against a small numpy reference on random inputs."""

import numpy as np
import pytest
import warp as wp
from conftest import ramp_ground
from scipy.spatial.transform import Rotation

from cola_warp.assets.objects import OBJECTS, resolve_objects
from cola_warp.kernels import commands as K_cmd
from cola_warp.kernels import metrics as K_met
from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import resets as K_reset
from cola_warp.kernels import rewards as K_rew
from cola_warp.kernels import state as K_state
from cola_warp.kernels import support as K_sup
from cola_warp.kernels import terminations as K_term
from cola_warp.tasks.config import CARRY_ONLY, RewardWeights

DEV = "cpu"
RNG = np.random.default_rng(1)
ROBOT = {"lin_vel": (3,), "ang_vel": (3,), "ang_vel_b": (3,), "gravity_b": (3,), "torso_gravity_b": (3,), "height": (),
         "foot_pos": (2, 3), "foot_vel": (2, 3), "foot_contact": (2,), "foot_clearance": (2,), "foot_height": (2,),
         "air_time": (2,), "contact_time": (2,), "landing_air_time": (2,), "swing_reached": (2,), "knee_pos": (2, 3),
         "foot_forward_b": (2, 3), "grasp_pos": (2, 3), "grasp_quat": (2, 4)}  # fmt: skip
CARRY = {"robot_end": (3,), "human_end": (3,), "com": (3,), "quat": (4,), "com_vel": (3,), "ang_vel": (3,),
         "support_vel": (3,), "support_yaw_rate": (), "force": (3,), "force_sum": (3,)}  # fmt: skip


def rand(*shape, lo=-1.0, hi=1.0):
    return RNG.uniform(lo, hi, shape).astype(np.float32)


def arr(x, dtype=float):
    x = np.asarray(x, np.int32 if dtype is wp.int32 or dtype is int else np.float32)
    return wp.array(x, dtype=dtype, device=DEV)


def struct(cls, shapes, n, values=None):
    """A warp struct of arrays filled from `values` (numpy, by field) or random; returns (struct, numpy dict)."""
    out, host = cls(), {}
    values = values or {}
    for name, shape in shapes.items():
        dtype = cls.vars[name].type.dtype
        v = values.get(name)
        if v is None:
            v = RNG.integers(0, 2, (n, *shape)) if dtype == wp.int32 else rand(n, *shape)
        v = np.asarray(v, np.int32 if dtype == wp.int32 else np.float32)
        host[name] = v
        setattr(out, name, wp.array(v, dtype=dtype, device=DEV))
    return out, host


def quat_xyzw(n):
    return Rotation.random(n, random_state=3).as_quat().astype(np.float32)


def qpos_with(quat_xyzw_, n, nq, height=0.75):
    q = rand(n, nq, lo=-0.3, hi=0.3)
    q[:, 2] = height
    q[:, 3:7] = quat_xyzw_[:, [3, 0, 1, 2]]
    return q


def yaw_of(q_xyzw):
    fwd = Rotation.from_quat(q_xyzw).apply([1.0, 0, 0])
    return np.arctan2(fwd[:, 1], fwd[:, 0])


# -- support -----------------------------------------------------------------------------------------------
def _limits(**kw):
    lim = K_sup.SupportLimits()
    vals = dict(force_cap=100.0, integral_cap=15.0, vel_slew=2.0, vel_deadband=0.005, acc_alpha=0.6, lift_cap=300.0,
                height_slew=0.2, yaw_cap=10.0, level_cap=10.0) | kw  # fmt: skip
    for k, v in vals.items():
        setattr(lim, k, v)
    return lim, vals


def _support_ref(qpos, qvel, g, L, ms, mo, share, tv, th, twz, st, dt, grav):
    """The controller in numpy, one world at a time (same order of operations as the kernel)."""
    out, new = [], {k: v.copy() for k, v in st.items()}
    for w in range(qpos.shape[0]):
        q = qpos[w, 3:7][[1, 2, 3, 0]]
        rot = Rotation.from_quat(q)
        v = qvel[w, :3]
        om = rot.apply(qvel[w, 3:6])
        ref = st["vel_ref"][w] + _clamp_norm(tv[w] - st["vel_ref"][w], L["vel_slew"] * dt)
        a = L["acc_alpha"] * st["acc"][w] + (1 - L["acc_alpha"]) * (v[:2] - st["prev_vel"][w]) / dt
        err = ref - v[:2]
        if np.linalg.norm(err) < L["vel_deadband"]:
            err = np.zeros(2)
        f_i = _clamp_norm(g[w, 1] * st["integ"][w], L["integral_cap"])
        f_raw = g[w, 0] * err + f_i - g[w, 2] * a
        f = _clamp_norm(f_raw, L["force_cap"])
        grow = err * dt
        if np.linalg.norm(f_raw) > L["force_cap"] and grow @ f_raw > 0:
            dirn = f_raw / np.linalg.norm(f_raw)
            grow = grow - (grow @ dirn) * dirn
        integ = st["integ"][w] + grow
        if np.linalg.norm(g[w, 1] * integ) > L["integral_cap"]:
            integ = integ * L["integral_cap"] / np.linalg.norm(g[w, 1] * integ)
        ff = (ms + share[w] * mo[w]) * grav
        step = np.clip(th[w] - st["height_ref"][w], -L["height_slew"] * dt, L["height_slew"] * dt)
        h_ref = st["height_ref"][w] + step
        fz = np.clip(g[w, 3] * (h_ref - qpos[w, 2]) + g[w, 4] * (step / dt - v[2]) + ff, -L["lift_cap"], L["lift_cap"])
        yaw_ref = st["yaw_ref"][w] + twz[w] * dt
        yaw = yaw_of(q[None])[0]
        e = np.arctan2(np.sin(yaw_ref - yaw), np.cos(yaw_ref - yaw))
        tz = np.clip(g[w, 5] * e + g[w, 6] * (twz[w] - om[2]), -L["yaw_cap"], L["yaw_cap"])
        tilt = np.cross(rot.apply([0, 0, 1.0]), [0, 0, 1.0])
        lvl = _clamp_norm(g[w, 7] * tilt[:2] - g[w, 8] * om[:2], L["level_cap"])
        out.append([f[0], f[1], fz, lvl[0], lvl[1], tz])
        for k, val in (("vel_ref", ref), ("acc", a), ("prev_vel", v[:2]), ("integ", integ), ("height_ref", h_ref),
                       ("yaw_ref", yaw_ref)):  # fmt: skip
            new[k][w] = val
        new["effort"][w] += np.linalg.norm(f) + abs(fz - ff)
    return np.array(out), new


def _clamp_norm(v, cap):
    n = np.linalg.norm(v)
    return v * (cap / n) if n > cap else v


@pytest.mark.parametrize("push", [0.3, 20.0])
def test_support_wrench(push):
    """Small targets (inside every cap) and far ones (every cap active) against the numpy controller."""
    n, dt, grav, ms = 6, 0.005, 9.81, 3.0
    q = quat_xyzw(n)
    small = Rotation.from_quat(q).as_rotvec() * 0.1  # nearly level hands
    q = Rotation.from_rotvec(small).as_quat().astype(np.float32)
    qpos, qvel = qpos_with(q, n, 7), rand(n, 6, lo=-0.5, hi=0.5)
    gains = (np.array([30, 60, 0.1, 800, 35, 40, 4, 100, 5], np.float32) * rand(n, 9, lo=0.8, hi=1.2)).astype(
        np.float32
    )
    st = {"vel_ref": rand(n, 2), "integ": rand(n, 2, lo=-0.5, hi=0.5), "prev_vel": rand(n, 2), "acc": rand(n, 2),
          "height_ref": rand(n, lo=0.6, hi=0.9), "yaw_ref": rand(n), "effort": rand(n, lo=0, hi=5)}  # fmt: skip
    tv, th, twz = rand(n, 2) * push, rand(n, lo=0.5, hi=0.9) * (push / 5 + 0.8), rand(n) * push
    mo, share = rand(n, lo=3, hi=11), rand(n, lo=0.3, hi=0.7)
    if push > 1:
        st["vel_ref"] = tv.copy()  # the reference has slewed to a far target: the force cap holds
    L, vals = _limits()
    state, _ = struct(K_sup.SupportState, {k: v.shape[1:] for k, v in st.items()}, n, st)
    xfrc = wp.zeros((n, 2), dtype=wp.spatial_vector, device=DEV)
    qpos[:, 0] = rand(n, lo=0.0, hi=3.0)  # on and off a ramp: the height target is above the ground there
    wp.launch(K_sup.support_wrench, n, inputs=[
        arr(qpos), arr(qvel), 0, 0, 1, dt, grav, arr(gains), L, ms, arr(mo), arr(share), arr(tv, wp.vec2), arr(th),
        arr(twz), ramp_ground(1.0, 0.2, DEV), state], outputs=[xfrc], device=DEV)  # fmt: skip
    above = th + np.maximum(qpos[:, 0] - 1.0, 0.0) * 0.2
    ref, new = _support_ref(qpos, qvel, gains, vals, ms, mo, share, tv, above, twz, st, dt, grav)
    np.testing.assert_allclose(xfrc.numpy()[:, 1], ref, rtol=2e-4, atol=2e-3)
    np.testing.assert_array_equal(xfrc.numpy()[:, 0], 0.0)
    for k in st:
        np.testing.assert_allclose(getattr(state, k).numpy(), new[k], rtol=1e-4, atol=1e-4, err_msg=k)
    f = xfrc.numpy()[:, 1]
    # the caps bound what the human can put on the object
    assert np.all(np.linalg.norm(f[:, :2], axis=1) <= 100.0 + 1e-3)
    assert np.all(np.abs(f[:, 2]) <= 300.0 + 1e-3) and np.all(np.abs(f[:, 5]) <= 10.0 + 1e-4)
    assert np.all(np.linalg.norm(f[:, 3:5], axis=1) <= 10.0 + 1e-4)
    if push > 1:
        assert np.allclose(np.linalg.norm(f[:, :2], axis=1), 100.0, rtol=1e-4)  # saturated


def test_interaction_force_is_newton_on_the_support_body():
    n, ms, grav = 5, 3.0, 9.81
    xf = rand(n, 3, 6) * 50
    qacc = rand(n, 20) * 3
    force_sum = rand(n, 3)
    carry, _ = struct(K_state.CarryState, CARRY, n, {"force_sum": force_sum})
    wp.launch(K_state.accumulate_interaction_force, n, inputs=[arr(xf, wp.spatial_vector), arr(qacc), 2, 7, ms,
              grav, carry], device=DEV)  # fmt: skip
    ref = force_sum + xf[:, 2, :3] + ms * (np.array([0, 0, -grav]) - qacc[:, 7:10])
    np.testing.assert_allclose(carry.force_sum.numpy(), ref, rtol=1e-5, atol=1e-4)


# -- state -------------------------------------------------------------------------------------------------
def test_derive_state():
    n, nbody, nsite, dt = 4, 6, 5, 0.02
    q = quat_xyzw(n)
    qpos = qpos_with(q, n, 20, height=0.8)
    qpos[:, 0] = [0.0, 2.0, 3.0, 0.5]
    human_q = Rotation.random(n, random_state=11).as_quat().astype(np.float32)  # not the robot's
    qpos[:, 16:20] = human_q[:, [3, 0, 1, 2]]
    qvel = rand(n, 19)
    xpos, xipos, site = rand(n, nbody, 3), rand(n, nbody, 3), rand(n, nsite, 3)
    site[:, 0, 2] = 0.01  # left foot on the ground, right one lifted (at swing height in world 2)
    site[:, 1, 2] = 0.3
    site[2, 1, 2] = 0.1 + K_state.SWING_HEIGHT
    xq = quat_xyzw(n * nbody).reshape(n, nbody, 4)
    xquat = xq[..., [3, 0, 1, 2]]
    fresh = np.array([0, 1, 0, 0], np.int32)
    length = rand(n, lo=0.5, hi=1.5)
    timers = {"air_time": rand(n, 2, lo=0, hi=1), "contact_time": rand(n, 2, lo=0, hi=1)}
    robot, r0 = struct(K_state.RobotState, ROBOT, n, timers)
    carry, c0 = struct(K_state.CarryState, CARRY, n, {"quat": quat_xyzw(n)})
    slope = (1.0, 0.1)
    qpos[2, 0] = site[2, 1, 0] = 2.0  # on the slope, 0.1 m up
    feet = (0, 3)  # foot bodies: the left one near the ground, the right one lifted
    xpos[:, 0, 2], xpos[:, 3, 2] = rand(n, lo=0.0, hi=0.06), 0.4
    xpos[2, 0, 0] = 2.0  # on the slope
    sole, radius = rand(2, 3, 3, lo=-0.05, hi=0.05), rand(2, 3, lo=0.0, hi=0.02)
    wp.launch(K_state.derive_state, n, inputs=[
        arr(qpos), arr(qvel), arr(xpos, wp.vec3), arr(xquat, wp.quat), arr(xipos, wp.vec3), arr(site, wp.vec3),
        wp.vec4i(0, 1, 2, 3), wp.vec2i(1, 2), wp.vec2i(3, 5), wp.vec2i(*feet), 2, arr(sole, wp.vec3), arr(radius),
        4, 13, 13, 4, dt, ramp_ground(*slope, DEV), arr(length), arr(fresh, wp.int32), robot, carry],
        device=DEV)  # fmt: skip
    rot = Rotation.from_quat(q)
    ground = lambda x: np.maximum(0.0, (x - slope[0]) * slope[1])  # noqa: E731
    normal_z = lambda x: np.where(x > slope[0], np.cos(np.arctan(slope[1])), 1.0)  # noqa: E731
    clearance = np.zeros((n, 2))
    for f, b in enumerate(feet):
        p = xpos[:, b, None] + np.stack([Rotation.from_quat(xq[:, b]).apply(sole[f, k]) for k in range(3)], axis=1)
        above = (p[..., 2] - ground(p[..., 0])) * normal_z(p[..., 0]) - radius[f]
        clearance[:, f] = above.min(1)
    np.testing.assert_allclose(robot.lin_vel.numpy(), qvel[:, :3], rtol=1e-6)
    np.testing.assert_allclose(robot.ang_vel.numpy(), rot.apply(qvel[:, 3:6]), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(robot.gravity_b.numpy(), rot.inv().apply([0, 0, -1.0]), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(robot.height.numpy(), qpos[:, 2] - ground(qpos[:, 0]), rtol=1e-5)
    np.testing.assert_allclose(robot.foot_clearance.numpy(), clearance, rtol=1e-4, atol=1e-5)
    contact = clearance < K_state.CONTACT_CLEARANCE
    assert contact[:, 0].any() and not contact[:, 1].any()
    np.testing.assert_array_equal(robot.foot_contact.numpy(), contact)
    np.testing.assert_allclose(robot.foot_height.numpy(), site[:, :2, 2] - ground(site[:, :2, 0]), rtol=1e-5)
    np.testing.assert_allclose(robot.knee_pos.numpy(), xpos[:, [3, 5]], rtol=1e-6)
    torso_g = Rotation.from_quat(xq[:, 2]).inv().apply([0, 0, -1.0])
    np.testing.assert_allclose(robot.torso_gravity_b.numpy(), torso_g, rtol=1e-4, atol=1e-5)
    toes = np.stack([rot.inv().apply(Rotation.from_quat(xq[:, b]).apply([1.0, 0, 0])) for b in feet], axis=1)
    np.testing.assert_allclose(robot.foot_forward_b.numpy(), toes, rtol=1e-4, atol=1e-5)
    # gait timers as Isaac Lab's contact sensor keeps them; a just-reset world starts from zero
    air, on = r0["air_time"].copy(), r0["contact_time"].copy()
    air[1], on[1] = 0.0, 0.0
    np.testing.assert_allclose(robot.air_time.numpy(), np.where(contact, 0.0, air + dt), rtol=1e-6)
    np.testing.assert_allclose(robot.contact_time.numpy(), np.where(contact, on + dt, 0.0), rtol=1e-6)
    # a foot on the ground ended its swing this step (world 1, just reset, had none)
    np.testing.assert_allclose(robot.landing_air_time.numpy(), np.where(contact, air, 0.0), rtol=1e-6)
    reached = np.where(contact, 0, r0["swing_reached"])
    reached[1] = 0
    reached[2, 1] = 1  # lifted to within the tolerance of the swing height
    np.testing.assert_array_equal(robot.swing_reached.numpy(), reached)
    fv = (site[:, :2] - r0["foot_pos"]) / dt
    fv[1] = 0.0
    np.testing.assert_allclose(robot.foot_vel.numpy(), fv, rtol=1e-4, atol=1e-4)
    grasp = np.stack([rot.inv().apply(site[:, 2 + f] - qpos[:, :3]) for f in range(2)], axis=1)
    np.testing.assert_allclose(robot.grasp_pos.numpy(), grasp, rtol=1e-4, atol=1e-5)
    for f in range(2):
        rel = (rot.inv() * Rotation.from_quat(xq[:, 1 + f])).as_quat()
        got = robot.grasp_quat.numpy()[:, f]
        np.testing.assert_allclose(np.abs(np.sum(got * rel, axis=1)), 1.0, rtol=1e-4)
    # the object
    oq = xq[:, 4]
    np.testing.assert_allclose(carry.robot_end.numpy(), xpos[:, 4], rtol=1e-6)
    human = xpos[:, 4] + Rotation.from_quat(oq).apply(np.c_[length, np.zeros((n, 2))])
    np.testing.assert_allclose(carry.human_end.numpy(), human, rtol=1e-4, atol=1e-5)
    cv = (xipos[:, 4] - c0["com"]) / dt
    cv[1] = 0.0
    np.testing.assert_allclose(carry.com_vel.numpy(), cv, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(carry.support_vel.numpy(), qvel[:, 13:16], rtol=1e-6)
    human = Rotation.from_quat(human_q)  # the support's free joint at qpos 13 (w-first at 16), qvel 13
    np.testing.assert_allclose(carry.support_yaw_rate.numpy(), human.apply(qvel[:, 16:19])[:, 2], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(carry.force.numpy(), c0["force_sum"] / 4, rtol=1e-5)
    np.testing.assert_array_equal(carry.force_sum.numpy(), 0.0)


# -- rewards -----------------------------------------------------------------------------------------------
def test_term_slots_follow_reward_weights():
    names = RewardWeights.names()
    assert K_rew.NUM_TERMS == len(names) == len(set(names))
    assert [K_rew.TERM[n] for n in names] == list(range(len(names)))
    for name in names:  # every field has a warp constant of its slot, upper-cased
        assert int(getattr(K_rew, name.upper())) == K_rew.TERM[name], name


def _quat_angle(a, b):
    return (Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude()


def test_compute_rewards():
    n, j, dt = 6, 29, 0.02
    q = quat_xyzw(n)
    qpos = qpos_with(q, n, 7 + j)
    qvel, qacc, tau = rand(n, 6 + j), rand(n, 6 + j) * 10, rand(n, j) * 20
    contact = RNG.integers(0, 2, (n, 2))
    contact[2] = [1, 0]  # world 2: single stance under a turn-only command, which earns air time (the release's gate)
    landing = rand(n, 2, lo=-0.3, hi=0.6)  # > 0: a touchdown ending a swing this long (only read on a foot in contact)
    landing[2] = [0.1, 0.0]  # world 2's left foot landed after 0.1 s in the air
    robot, r = struct(K_state.RobotState, ROBOT, n, {"grasp_quat": quat_xyzw(2 * n).reshape(n, 2, 4),
                                                     "height": rand(n, lo=0.4, hi=0.9),
                                                     "foot_contact": contact, "landing_air_time": landing})  # fmt: skip
    carry, c = struct(K_state.CarryState, CARRY, n)
    gd, gqd = rand(2, 3), quat_xyzw(2)
    goal = rand(n, 4)
    goal[:, 3] = rand(n, lo=0.45, hi=0.9)
    goal[1, :3] = 0.0  # a standing command
    applied = rand(n, 4)
    goal[2, :3] = applied[2, :3] = [0.03, -0.02, 0.8]
    ee_q = quat_xyzw(2 * n).reshape(n, 2, 4)
    ee = np.concatenate([rand(n, 2, 3) * 0.1, ee_q], axis=2)
    last, prev, default = rand(n, j), rand(n, j), rand(j)
    group = RNG.integers(0, 4, j).astype(np.int32)
    ankle = RNG.integers(0, 2, j).astype(np.int32)
    lo, hi = rand(j, lo=-0.5, hi=-0.2), rand(j, lo=0.2, hi=0.5)
    qvel[2:, 6:] *= 40.0  # joint speeds on both sides of the soft limits, and beyond them by over 1 rad/s (world 1,
    # the standing command, keeps slow joints so that stand_still is not zero)
    vmax = rand(j, lo=15.0, hi=40.0)
    term = np.array([0, 1, 0, 0, 1, 0], np.int32)
    weights = rand(K_rew.NUM_TERMS, lo=-2, hi=2)
    steps, period = RNG.integers(0, 500, n).astype(np.int32), 0.77  # no phase lands on the 0.55 stance edge
    steps[0] = 0  # phase 0: the left foot is meant to stand, the right one to swing
    for has_object in (0, 1):
        terms = wp.zeros((n, K_rew.NUM_TERMS), dtype=float, device=DEV)
        reward, sums = wp.zeros(n, dtype=float, device=DEV), arr(np.ones((n, K_rew.NUM_TERMS)))
        wp.launch(K_rew.compute_rewards, n, inputs=[
            arr(qpos), arr(qvel), arr(qacc), arr(tau), robot, carry, arr(gd, wp.vec3), arr(gqd, wp.quat), arr(goal),
            arr(applied), arr(ee, wp.transform), arr(last), arr(prev), arr(default), arr(group, int),
            arr(ankle, wp.int32), arr(lo), arr(hi), arr(vmax), arr(term, wp.int32), arr(weights), dt, has_object,
            arr(steps, int), period], outputs=[terms, reward, sums],
            device=DEV)  # fmt: skip
        val = {}
        yaw = yaw_of(q)
        c_, s_ = np.cos(yaw), np.sin(yaw)
        v = r["lin_vel"]
        vh = np.stack([c_ * v[:, 0] + s_ * v[:, 1], -s_ * v[:, 0] + c_ * v[:, 1]], axis=1)
        val["track_lin_vel"] = np.exp(-((vh - goal[:, :2]) ** 2).sum(1) / 0.25)
        val["track_lin_vel_fine"] = np.exp(-((vh - goal[:, :2]) ** 2).sum(1) / 0.04)
        val["track_ang_vel"] = np.exp(-((r["ang_vel"][:, 2] - goal[:, 2]) ** 2) / 0.25)
        loose = np.maximum(np.abs(r["height"] - goal[:, 3]) - 0.02, 0)
        val["height_error"], val["height_tracking"] = loose, np.exp(-loose / 0.0625)
        d = r["grasp_pos"] - (gd[None] + ee[:, :, :3])
        val["ee_position"] = np.exp(-np.linalg.norm(d, axis=2) / 0.0625).sum(1)
        tgt = np.stack([(Rotation.from_quat(ee_q[:, h]) * Rotation.from_quat(gqd[h])).as_quat() for h in range(2)], 1)
        ang = np.stack([_quat_angle(r["grasp_quat"][:, h], tgt[:, h]) for h in range(2)], 1)
        val["ee_orientation"] = np.exp(-ang / 0.0625).sum(1)
        val["lin_vel_z"] = v[:, 2] ** 2
        val["ang_vel_xy"] = (r["ang_vel_b"][:, :2] ** 2).sum(1)
        val["orientation"] = (r["gravity_b"][:, :2] ** 2).sum(1)
        val["torso_orientation"] = (r["torso_gravity_b"][:, :2] ** 2).sum(1)
        val["action_rate"] = ((last - prev) ** 2).sum(1)
        val["ankle_action_rate"] = ((last - prev) ** 2 * ankle).sum(1)
        val["joint_vel_limits"] = np.clip(np.abs(qvel[:, 6:]) - 0.9 * vmax, 0.0, 1.0).sum(1)
        val["joint_acc"] = (qacc[:, 6:] ** 2).sum(1)
        val["energy"] = np.linalg.norm(tau * qvel[:, 6:], axis=1)
        x = qpos[:, 7:]
        beyond = np.maximum(lo - x, 0) + np.maximum(x - hi, 0)
        val["joint_limits"], val["ankle_limits"] = beyond.sum(1), (beyond * ankle).sum(1)
        dev = np.abs(x - default)
        for name, g in (("deviation_hip", 1), ("deviation_arms", 2), ("deviation_waist_yaw", 3)):
            val[name] = (dev * (group == g)).sum(1)
        still = np.abs(goal[:, :3]).sum(1) <= 1e-3
        motion = (v**2).sum(1) + (r["ang_vel_b"] ** 2).sum(1) + ((qvel[:, 6:] ** 2).sum(1) + val["action_rate"]) / j
        val["stand_still"] = np.where(still, np.exp(-motion / 0.25), 0.0)
        contact = r["foot_contact"].astype(bool)
        val["feet_slip"] = (np.linalg.norm(r["foot_vel"][..., :2], axis=2) * contact).sum(1)
        cmd = applied if has_object else goal
        speed = np.linalg.norm(cmd[:, :2], axis=1)
        mode_time = np.where(contact, r["contact_time"], r["air_time"])
        single = contact.sum(1) == 1
        moving = speed + np.abs(cmd[:, 2]) > 0.1
        val["feet_air_time"] = np.where(single & moving, np.minimum(mode_time.min(1), 0.4), 0.0)
        short = np.where(contact & (landing > 0), np.maximum(0.4 - landing, 0.0), 0.0).sum(1)
        val["short_swing"] = np.where(moving, short, 0.0)
        gap = np.where(r["swing_reached"] == 1, 0.0, np.abs(r["foot_height"] - K_state.SWING_HEIGHT))
        val["feet_height"] = np.where(moving, np.maximum(gap.min(1) - 0.02, 0), 0.0)
        val["fly"] = (contact.sum(1) == 0).astype(float)
        phase = (steps * dt / period)[:, None] + np.array([0.0, 0.5])  # left foot, right foot half a period on
        meant_to_stand = phase % 1.0 < 0.55
        val["gait_contact"] = np.where(moving, (contact == meant_to_stand).sum(1), 0.0)
        feet = np.linalg.norm(r["foot_pos"][:, 0] - r["foot_pos"][:, 1], axis=1)
        knees = np.linalg.norm(r["knee_pos"][:, 0] - r["knee_pos"][:, 1], axis=1)
        val["feet_too_near"], val["feet_too_far"] = np.maximum(0.2 - feet, 0), np.maximum(feet - 0.42, 0)
        val["knees_too_near"], val["knees_too_far"] = np.maximum(0.18 - knees, 0), np.maximum(knees - 0.4, 0)
        val["feet_yaw"] = np.maximum(np.abs(r["foot_forward_b"][..., 1]) - 0.2, 0).sum(1)
        val["termination"] = term.astype(float)
        for name in CARRY_ONLY:
            val[name] = np.zeros(n)
        if has_object:
            lag2 = ((v[:, :2] - applied[:, :2]) ** 2).sum(1)
            val["robot_lin_vel"], val["robot_lin_vel_fine"] = np.exp(-lag2 / 0.25), np.exp(-lag2 / 0.04)
            yaw_lag2 = (r["ang_vel"][:, 2] - applied[:, 2]) ** 2
            val["robot_yaw_vel"], val["robot_yaw_vel_fine"] = np.exp(-yaw_lag2 / 0.25), np.exp(-yaw_lag2 / 0.04)
            cv = c["com_vel"]
            val["obj_lin_vel"] = np.exp(-np.linalg.norm(cv[:, :2] - applied[:, :2], axis=1))
            val["obj_yaw_vel"] = np.exp(-np.abs(c["ang_vel"][:, 2] - applied[:, 2]))
            val["obj_z_vel"] = np.abs(cv[:, 2])
            val["end_height"] = np.abs(c["human_end"][:, 2] - c["robot_end"][:, 2])
            val["support_force"] = np.linalg.norm(c["force"][:, :2], axis=1)
        got = terms.numpy()
        assert got[2, K_rew.TERM["feet_air_time"]] != 0.0
        assert got[2, K_rew.TERM["short_swing"]] == pytest.approx(0.3 * weights[K_rew.TERM["short_swing"]] * dt)
        for name in RewardWeights.names():
            k = K_rew.TERM[name]
            np.testing.assert_allclose(got[:, k], val[name] * weights[k] * dt, rtol=2e-4, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(reward.numpy(), got.sum(1), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(sums.numpy(), 1.0 + got, rtol=1e-5)


# -- terminations ------------------------------------------------------------------------------------------
def test_check_terminations():
    n = 8
    grav = np.tile(np.float32([0, 0, -1.0]), (n, 1))
    grav[2] = [0.9, 0, -np.sqrt(1 - 0.81)]  # fell (tilt)
    height = np.full(n, 0.7, np.float32)
    height[1] = 0.2  # fell (height)
    robot, _ = struct(K_state.RobotState, ROBOT, n, {"gravity_b": grav, "height": height})
    human = np.zeros((n, 3), np.float32)
    human[3, 2] = 0.5  # human end 0.5 above the robot end: object lost
    quat = np.tile(np.float32([0, 0, 0, 1]), (n, 1))
    carry, _ = struct(K_state.CarryState, CARRY, n, {"robot_end": np.zeros((n, 3)), "human_end": human, "quat": quat})
    bad = np.zeros(n, np.int32)
    bad[4] = 1  # diverged
    bad[7] = 2  # a buffer overflowed
    contact = arr([0, 0, 0, 0, 0, 0, 1, 0], wp.int32)  # world 6: a knee on the ground
    steps = np.array([0, 0, 0, 0, 0, 99, 0, 0], np.int32)
    out = [wp.zeros(n, dtype=wp.int32, device=DEV) for _ in range(3)]
    failures = wp.zeros((n, 4), dtype=wp.int32, device=DEV)
    step_w = wp.array(steps, dtype=int, device=DEV)
    wp.launch(K_term.check_terminations, n, inputs=[robot, carry, arr(bad, wp.int32), contact, step_w, 100, 0.3,
              float(np.cos(1.0)), float(np.cos(0.8)), 0.35, 1], outputs=[*out, failures], device=DEV)  # fmt: skip
    term, trunc, done = (o.numpy() for o in out)
    np.testing.assert_array_equal(term, [0, 1, 1, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(trunc, [0, 0, 0, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(done, [0, 1, 1, 1, 1, 1, 1, 1])
    expected = [[0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0],
                [0, 0, 0, 1]]  # fmt: skip
    np.testing.assert_array_equal(failures.numpy(), expected)
    np.testing.assert_array_equal(step_w.numpy(), steps + 1)
    assert not contact.numpy().any()  # the contact flags are consumed


# -- metrics -----------------------------------------------------------------------------------------------
def test_metrics():
    n = 5
    q = quat_xyzw(n)
    qpos = qpos_with(q, n, 7)
    robot, r = struct(K_state.RobotState, ROBOT, n)
    carry, c = struct(K_state.CarryState, CARRY, n)
    goal = rand(n, 4)
    for has_object in (0, 1):
        sums = wp.array(np.ones((n, 4), np.float32), dtype=float, device=DEV)
        wp.launch(K_met.accumulate_metrics, n, inputs=[arr(qpos), robot, carry, arr(goal), has_object],
                  outputs=[sums], device=DEV)  # fmt: skip
        v = r["lin_vel"]
        if has_object:
            ref = [np.linalg.norm(v[:, :2] - c["support_vel"][:, :2], axis=1),
                   np.abs(r["ang_vel"][:, 2] - c["support_yaw_rate"]),
                   np.abs(c["human_end"][:, 2] - c["robot_end"][:, 2]),
                   np.linalg.norm(c["force"][:, :2], axis=1)]  # fmt: skip
        else:
            yaw = yaw_of(q)
            vh = np.stack(
                [np.cos(yaw) * v[:, 0] + np.sin(yaw) * v[:, 1], -np.sin(yaw) * v[:, 0] + np.cos(yaw) * v[:, 1]], 1
            )
            ref = [np.linalg.norm(vh - goal[:, :2], axis=1), np.abs(r["ang_vel"][:, 2] - goal[:, 2]),
                   np.abs(r["height"] - goal[:, 3]), np.zeros(n)]  # fmt: skip
        np.testing.assert_allclose(sums.numpy(), 1.0 + np.stack(ref, 1), rtol=1e-4, atol=1e-5)


def test_close_episodes_divides_by_the_steps_lived():
    """Done worlds' episode means: sums over the steps lived since the episode's start (numpy), then the sums and
    the next episode's start are zeroed; worlds not done keep both."""
    n, k = 4, 3
    sums = rand(n, k)
    steps, start = np.array([500, 500, 120, 7], np.int32), np.array([0, 400, 0, 3], np.int32)
    done = np.array([1, 1, 1, 0], np.int32)
    w_sums, finished = arr(sums), wp.zeros((n, k), dtype=float, device=DEV)
    w_done, w_start = wp.array(done, dtype=wp.int32, device=DEV), wp.array(start, dtype=int, device=DEV)
    wp.launch(K_met.close_episodes, (n, k), inputs=[w_done, wp.array(steps, dtype=int, device=DEV), w_start, 0.02,
              w_sums], outputs=[finished], device=DEV)  # fmt: skip
    wp.launch(K_met.start_next_episodes_at_zero, n, inputs=[w_done], outputs=[w_start], device=DEV)
    lived = (steps - start)[:3, None] * 0.02
    np.testing.assert_allclose(finished.numpy()[:3], sums[:3] / lived, rtol=1e-6)
    np.testing.assert_array_equal(w_sums.numpy()[:3], 0.0)
    np.testing.assert_allclose(w_sums.numpy()[3], sums[3])
    assert w_start.numpy().tolist() == [0, 0, 0, 3]


# -- observations ------------------------------------------------------------------------------------------
def test_policy_frame_has_no_absolute_yaw():
    n, j = 4, 29
    q = quat_xyzw(n)
    qpos, qvel = qpos_with(q, n, 7 + j), rand(n, 6 + j)
    default, last = rand(j), rand(n, j)
    frame = wp.zeros((n, K_obs.POLICY_FRAME), dtype=float, device=DEV)
    rng, no_noise = wp.zeros(n, dtype=wp.uint32, device=DEV), wp.zeros(K_obs.POLICY_FRAME, dtype=float, device=DEV)
    wp.launch(K_obs.policy_frame, n, inputs=[arr(qpos), arr(qvel), arr(default), arr(last), rng, no_noise],
              outputs=[frame], device=DEV)  # fmt: skip
    grav = Rotation.from_quat(q).inv().apply([0, 0, -1.0])
    ref = np.concatenate([qpos[:, 7:] - default, qvel[:, 6:] * 0.05, qvel[:, 3:6] * 0.25, grav, last], axis=1)
    np.testing.assert_allclose(frame.numpy(), ref, rtol=1e-4, atol=1e-5)
    # yawing the robot (same body velocities) leaves the frame unchanged
    yawed = qpos.copy()
    yawed[:, 3:7] = (Rotation.from_euler("z", 1.3) * Rotation.from_quat(q)).as_quat()[:, [3, 0, 1, 2]]
    frame2 = wp.zeros_like(frame)
    wp.launch(K_obs.policy_frame, n, inputs=[arr(yawed), arr(qvel), arr(default), arr(last), rng, no_noise],
              outputs=[frame2], device=DEV)  # fmt: skip
    np.testing.assert_allclose(frame2.numpy(), frame.numpy(), atol=1e-5)


def test_gait_clock():
    n, dt, period = 6, 0.02, 0.77
    steps = RNG.integers(0, 5000, n).astype(np.int32)
    out = wp.zeros((n, K_obs.GAIT_DIM), dtype=float, device=DEV)
    wp.launch(K_obs.gait_clock, n, inputs=[arr(steps, int), dt, period], outputs=[out], device=DEV)
    angle = 2 * np.pi * ((steps * dt / period) % 1.0)
    np.testing.assert_allclose(out.numpy(), np.c_[np.sin(angle), np.cos(angle)], atol=1e-5)


def _view(show_velocity, show_ee, world_frame, source, offset=-0.09, nominal=0.78):
    v = K_obs.CommandView()
    v.show_velocity, v.show_ee, v.world_frame, v.height_source = show_velocity, show_ee, world_frame, source
    v.height_offset, v.nominal_height, v.height_range = offset, nominal, wp.vec2(0.45, 0.9)
    return v


@pytest.mark.parametrize("source", [0, 1, 2, 3])
def test_command_tail(source):
    n, off = 5, 3
    q = Rotation.from_euler("z", rand(n, 1) * 3).as_quat().astype(np.float32)
    qpos = qpos_with(q, n, 7)
    goal = rand(n, 4)
    goal[:, 3] = rand(n, lo=0.3, hi=1.0)
    ee = np.concatenate([rand(n, 2, 3), quat_xyzw(2 * n).reshape(n, 2, 4)], axis=2)
    com = rand(n, 3, lo=0.3, hi=1.1)
    qpos[:, 0] = rand(n, lo=0.0, hi=3.0)
    ground = np.maximum(qpos[:, 0] - 1.0, 0.0) * 0.2  # a ramp under some robots
    com[:, 2] += ground
    carry = source != 0
    out = wp.zeros((n, off + K_obs.COMMAND_DIM), dtype=float, device=DEV)
    view = _view(int(source != 2 and source != 3), int(not carry), int(carry), source)
    wp.launch(K_obs.command_tail, n, inputs=[arr(qpos), arr(goal), arr(ee, wp.transform), arr(com, wp.vec3), view,
              ramp_ground(1.0, 0.2, DEV), off], outputs=[out], device=DEV)  # fmt: skip
    o = out.numpy()[:, off:]
    vel = goal[:, :3].copy()
    if carry:  # world frame, rotated into the heading frame
        vel[:, :2] = Rotation.from_quat(q).inv().apply(np.c_[goal[:, :2], np.zeros(n)])[:, :2]
    if source in (2, 3):  # follower: velocities hidden
        vel[:] = 0.0
    np.testing.assert_allclose(o[:, :3], vel, rtol=1e-4, atol=1e-5)
    height = {0: goal[:, 3], 1: np.clip(goal[:, 3] - 0.09, 0.45, 0.9), 2: np.clip(com[:, 2] - ground - 0.09, 0.45, 0.9),
              3: np.full(n, 0.78)}[source]  # fmt: skip
    np.testing.assert_allclose(o[:, 3], height, rtol=1e-5)
    if carry:
        np.testing.assert_allclose(o[:, 4:], np.tile([0, 0, 0, 1, 0, 0, 0], (n, 2)))
    else:
        np.testing.assert_allclose(o[:, 4:7], ee[:, 0, :3], rtol=1e-6)
        np.testing.assert_allclose(o[:, 7:11], ee[:, 0, [6, 3, 4, 5]], rtol=1e-6)


def test_privileged_frame_tail_and_critic():
    n, nb = 4, 6
    q = Rotation.from_euler("z", rand(n, 1) * 3).as_quat().astype(np.float32)
    qpos, qvel = qpos_with(q, n, 7), rand(n, 6)
    carry, c = struct(K_state.CarryState, CARRY, n, {"quat": quat_xyzw(n)})
    robot, r = struct(K_state.RobotState, ROBOT, n)
    fresh = np.array([0, 1, 0, 0], np.int32)
    ipos = rand(n, nb, 3)
    end = (0.24, 0.0, 0.09)  # about the keyframe's root
    frame = wp.zeros((n, K_obs.PRIV_FRAME), dtype=float, device=DEV)
    wp.launch(K_obs.privileged_frame, n, inputs=[arr(qpos), carry, arr(fresh, wp.int32), wp.vec3(*end),
              arr(ipos, wp.vec3), 3, arr(np.zeros(n))], outputs=[frame], device=DEV)  # fmt: skip
    head = Rotation.from_euler("z", yaw_of(q)[:, None])
    com = c["com"].copy()
    com[1] = qpos[1, :3] + np.array(end) + ipos[1, 3]  # the reset pose about the root
    f = frame.numpy()
    np.testing.assert_allclose(f[:, :3], head.inv().apply(com - qpos[:, :3]), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(f[[0, 2, 3], 7:10], head[[0, 2, 3]].inv().apply(c["com_vel"][[0, 2, 3]]), atol=1e-5)
    np.testing.assert_array_equal(f[1, 7:], 0.0)
    rel = (head.inv() * Rotation.from_quat(c["quat"])).as_quat()
    np.testing.assert_allclose(np.abs(np.sum(f[[0, 2, 3]][:, [4, 5, 6, 3]] * rel[[0, 2, 3]], 1)), 1.0, rtol=1e-4)
    # tail: mass, length, applied velocity in the heading frame, yaw rate, height
    mass, length, applied = rand(n, lo=2, hi=10), rand(n, lo=0.5, hi=2), rand(n, 4)
    tail = wp.zeros((n, 2 + K_obs.PRIV_TAIL), dtype=float, device=DEV)
    wp.launch(K_obs.privileged_tail, n, inputs=[arr(qpos), arr(mass), arr(length), arr(applied), 2], outputs=[tail],
              device=DEV)  # fmt: skip
    t = tail.numpy()[:, 2:]
    np.testing.assert_allclose(t[:, 0], mass)
    np.testing.assert_allclose(t[:, 2:4], head.inv().apply(np.c_[applied[:, :2], np.zeros(n)])[:, :2], atol=1e-5)
    np.testing.assert_allclose(t[:, 4:], applied[:, 2:])
    # critic: local base velocity, height, force in the heading frame, the same foot contact flag as the rewards
    out = wp.zeros((n, K_obs.CRITIC_DIM), dtype=float, device=DEV)
    wp.launch(K_obs.critic_extras, n, inputs=[arr(qpos), arr(qvel), robot, carry, 1, arr(fresh, wp.int32),
              ramp_ground(1.0, 0.0, DEV)], outputs=[out], device=DEV)  # fmt: skip
    o = out.numpy()
    np.testing.assert_allclose(o[:, :3], Rotation.from_quat(q).inv().apply(qvel[:, :3]), rtol=1e-4, atol=1e-5)
    live = [0, 2, 3]
    np.testing.assert_allclose(o[live, 3], r["height"][live])
    np.testing.assert_allclose(o[live, 4:6], head[live].inv().apply(c["force"][live])[:, :2] * 0.01, atol=1e-6)
    np.testing.assert_array_equal(o[live, 6:8], r["foot_contact"][live])
    np.testing.assert_array_equal(o[1, 4:8], [0, 0, 1, 1])  # just reset: at rest, standing
    np.testing.assert_allclose(o[live, 8:], r["air_time"][live])
    np.testing.assert_array_equal(o[1, 8:], 0.0)


# -- object reset ------------------------------------------------------------------------------------------
def test_randomize_object():
    """Masked worlds get an object of their kind with mass and length factors in range, and every field that follows
    from them (numpy): mass, CoM, inertia, body and joint positions, box sizes; the human's load share, gains
    and controller state; the support body at the object's far end."""
    n, nbody, ngeom, njnt, nq = 6, 4, 12, 8, 20
    objs = resolve_objects("mixed")
    boxes = np.stack([o.boxes(0.15) for o in objs]).astype(np.float32)
    props = np.array([np.r_[o.mass, np.concatenate(o.mass_properties(0.15)), o.length] for o in objs], np.float32)
    ranges = np.array([[*o.mass_range, *o.size_range] for o in objs], np.float32)
    ranges[3] = [1.0, 1.0, 1.0, 1.0]  # the desk kept nominal
    of_world = np.arange(n, dtype=np.int32) % 4
    mask = np.array([1, 1, 1, 1, 0, 1], np.int32)
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[5], outputs=[rng], device=DEV)
    z3 = lambda *s: wp.zeros(s, dtype=wp.vec3, device=DEV)  # noqa: E731
    zf = lambda *s: wp.zeros(s, dtype=float, device=DEV)  # noqa: E731
    out = {"qpos": zf(n, nq), "body_mass": zf(n, nbody), "body_inertia": z3(n, nbody), "body_ipos": z3(n, nbody),
           "body_pos": z3(n, nbody), "geom_size": z3(n, ngeom), "geom_pos": z3(n, ngeom), "geom_rbound": zf(n, ngeom),
           "geom_aabb": wp.zeros((n, ngeom, 2), dtype=wp.vec3, device=DEV), "jnt_pos": z3(n, njnt),
           "obj_length": zf(n), "obj_mass": zf(n), "load_share": zf(n), "gains": zf(n, 9)}  # fmt: skip
    state, _ = struct(K_sup.SupportState, {"vel_ref": (2,), "integ": (2,), "prev_vel": (2,), "acc": (2,),
                                            "height_ref": (), "yaw_ref": (), "effort": ()}, n)  # fmt: skip
    force_sum = arr(rand(n, 3), wp.vec3)
    base_gains = np.arange(1, 10, dtype=np.float32)
    end = (0.24, 0.0, 0.09)  # about the keyframe's root
    wp.launch(K_reset.randomize_object, n, inputs=[
        arr(mask, wp.int32), rng, arr(boxes), arr(props), arr(ranges), arr(of_world, int), 2, 3, 1, 7, wp.vec3(*end),
        arr(base_gains), wp.vec2(0.8, 1.2), out["qpos"], out["body_mass"], out["body_inertia"], out["body_ipos"],
        out["body_pos"], out["geom_size"], out["geom_pos"], out["geom_rbound"], out["geom_aabb"], out["jnt_pos"],
        out["obj_length"], out["obj_mass"], out["load_share"], out["gains"], state, force_sum], device=DEV)  # fmt: skip
    o = {k: v.numpy() for k, v in out.items()}
    for w in np.flatnonzero(mask):
        k = of_world[w]
        sm, sl = o["obj_mass"][w] / props[k, 0], o["obj_length"][w] / props[k, 7]
        assert ranges[k, 0] - 1e-5 <= sm <= ranges[k, 1] + 1e-5 and ranges[k, 2] - 1e-5 <= sl <= ranges[k, 3] + 1e-5
        np.testing.assert_allclose(o["body_mass"][w, 2], props[k, 0] * sm, rtol=1e-5)
        np.testing.assert_allclose(o["body_ipos"][w, 2], [props[k, 1] * sl, props[k, 2], props[k, 3]], rtol=1e-5,
                                   atol=1e-6)  # fmt: skip
        np.testing.assert_allclose(o["body_inertia"][w, 2], props[k, 4:7] * sm * np.array([1, sl**2, sl**2]), rtol=1e-5)
        np.testing.assert_allclose(o["body_pos"][w, 2], [-props[k, 7] * sl, 0, 0], rtol=1e-5)
        b = boxes[k]
        half = b[:, :3] * np.c_[np.where(b[:, 6] != 0, sl, 1.0), np.ones(5), np.ones(5)]
        np.testing.assert_allclose(o["geom_size"][w, 3:8], half, rtol=1e-5)
        np.testing.assert_allclose(o["geom_pos"][w, 3:8], b[:, 3:6] * [sl, 1, 1], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(o["geom_rbound"][w, 3:8], np.linalg.norm(half, axis=1), rtol=1e-5)
        np.testing.assert_allclose(o["jnt_pos"][w, 1:7], np.tile([props[k, 7] * sl, 0, 0], (6, 1)), rtol=1e-5)
        assert o["qpos"][w, 7] == pytest.approx(end[0] + props[k, 7] * sl, rel=1e-5)
        assert o["load_share"][w] == pytest.approx(props[k, 1] / props[k, 7], rel=1e-5)
        g = o["gains"][w] / base_gains
        assert np.all((g >= 0.8 - 1e-6) & (g <= 1.2 + 1e-6)) and np.ptp(g) > 0
        assert state.height_ref.numpy()[w] == pytest.approx(end[2]) and state.effort.numpy()[w] == 0
        np.testing.assert_array_equal(force_sum.numpy()[w], 0.0)
    assert o["obj_mass"][3] == pytest.approx(OBJECTS["desk"].mass) and o["obj_length"][3] == pytest.approx(1.2)
    np.testing.assert_array_equal(o["body_mass"][4], 0.0)  # not reset: untouched
