"""Every task kernel against a small numpy reference, launched directly on warp's CPU device."""

import numpy as np
import pytest
import warp as wp

from cola_warp.kernels import actions as K_act
from cola_warp.kernels import commands as K_cmd
from cola_warp.kernels import history as K_hist
from cola_warp.kernels import metrics as K_met
from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import resets as K_reset
from cola_warp.kernels import rewards as K_rew
from cola_warp.kernels import state as K_state
from cola_warp.kernels import support as K_sup
from cola_warp.kernels import terminations as K_term

DEV = "cpu"
RNG = np.random.default_rng(0)


def arr(x, dtype=float):
    return wp.array(np.asarray(x, dtype=np.float32) if dtype is not wp.int32 else np.asarray(x, np.int32),
                    dtype=dtype, device=DEV)  # fmt: skip


def rand(*shape, lo=-1.0, hi=1.0):
    return RNG.uniform(lo, hi, shape).astype(np.float32)


def identity_qpos(n, nq, height=0.75):
    q = rand(n, nq, lo=-0.3, hi=0.3)
    q[:, 2] = height
    q[:, 3:7] = [1, 0, 0, 0]
    return q


# -- actions -----------------------------------------------------------------------------------------------
def test_apply_actions():
    n, j, clip = 3, 29, 2.0
    a = rand(n, j, lo=-4, hi=4)
    a[1, 5] = np.nan
    a[2, 7] = np.inf
    base = rand(n, j)
    scale, default = rand(j, lo=0.1, hi=1), rand(j)
    last0 = rand(n, j)
    for use_base in (0, 1):  # a zero base array is the env's "no base policy"
        last, prev, ctrl = (
            arr(last0),
            wp.zeros((n, j), dtype=float, device=DEV),
            wp.zeros((n, j), dtype=float, device=DEV),
        )
        wp.launch(K_act.apply_actions, (n, j), inputs=[arr(a), arr(base * use_base), clip, arr(scale), arr(default)],
                  outputs=[last, prev, ctrl], device=DEV)  # fmt: skip
        ref = np.where(np.isfinite(a), a, 0.0) + (base if use_base else 0.0)
        ref = np.clip(ref, -clip, clip)
        np.testing.assert_allclose(last.numpy(), ref, rtol=1e-6)
        np.testing.assert_allclose(prev.numpy(), last0)
        np.testing.assert_allclose(ctrl.numpy(), default + scale * ref, rtol=1e-5, atol=1e-6)


# -- support -----------------------------------------------------------------------------------------------
def _support_ref(qpos, qvel, gains, caps, acc_filter, comp, tv, th, twz, integ, prev, acc, yaw_ref, dt, g):
    """numpy reference for a level, yaw-free support body (identity orientation)."""
    vxy = qvel[:, :2]
    a = acc + acc_filter * ((vxy - prev) / dt - acc)
    err = tv - vxy
    f = gains[:, [0]] * err + gains[:, [1]] * integ - gains[:, [2]] * a
    norm = np.linalg.norm(f, axis=1, keepdims=True)
    sat = norm[:, 0] > caps[0]
    f = np.where(sat[:, None], f * caps[0] / np.maximum(norm, 1e-9), f)
    integ_new = np.where(sat[:, None], integ, integ + err * dt)
    fz = np.clip(gains[:, 3] * (th - qpos[:, 2]) - gains[:, 4] * qvel[:, 2], -caps[1], caps[1]) + comp * g
    yaw_new = yaw_ref + twz * dt
    yaw_err = np.arctan2(np.sin(yaw_new), np.cos(yaw_new))
    tz = np.clip(gains[:, 5] * yaw_err + gains[:, 6] * (twz - qvel[:, 5]), -caps[2], caps[2])
    txy = -gains[:, 8:9] * qvel[:, 3:5]
    return f, fz, tz, txy, integ_new, a, yaw_new


def test_support_wrench():
    n, dt, g = 6, 0.005, 9.81
    qpos = np.zeros((n, 7), np.float32)
    qpos[:, 2] = rand(n, lo=0.5, hi=0.8)
    qpos[:, 3] = 1.0
    qvel = rand(n, 6)
    gains = np.tile(np.float32([30, 60, 0.1, 800, 35, 40, 4, 3000, 150]), (n, 1)) * rand(n, 9, lo=0.8, hi=1.2)
    caps = np.float32([60.0, 100.0, 5.0])
    tv = rand(n, 2, lo=-2, hi=2)
    tv[0] = [30.0, 0.0]  # saturates: integral must freeze
    th, twz = rand(n, lo=0.5, hi=0.9), rand(n)
    integ, prev, acc = rand(n, 2), rand(n, 2), rand(n, 2)
    yaw_ref = rand(n, lo=-0.3, hi=0.3)
    support_mass, share, obj_mass = 10.0, 0.5, rand(n, lo=0, hi=20)
    comp = support_mass + share * obj_mass
    w = {k: arr(v) for k, v in (("integ", integ), ("prev", prev), ("acc", acc))}
    w = {k: wp.array(v.numpy(), dtype=wp.vec2, device=DEV) for k, v in w.items()}
    yaw_w, effort = arr(yaw_ref), wp.zeros(n, dtype=float, device=DEV)
    xfrc = wp.zeros((n, 2), dtype=wp.spatial_vector, device=DEV)
    wp.launch(K_sup.support_wrench, n, inputs=[
        arr(qpos), arr(qvel), 0, 0, 1, dt, g, arr(gains), wp.vec3(*caps), 0.2, support_mass,
        wp.zeros((n, 2), dtype=wp.vec3, device=DEV), 0, arr(obj_mass), share,  # object COM at the support: no moment
        wp.array(tv, dtype=wp.vec2, device=DEV), arr(th), arr(twz), w["integ"], w["prev"], w["acc"], yaw_w, effort,
        xfrc], device=DEV)  # fmt: skip
    f, fz, tz, txy, integ_new, a, yaw_new = _support_ref(qpos, qvel, gains, caps, 0.2, comp, tv, th, twz, integ, prev,
                                                         acc, yaw_ref, dt, g)  # fmt: skip
    out = xfrc.numpy()[:, 1]
    np.testing.assert_allclose(out[:, :2], f, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(out[:, 2], fz, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(out[:, 5], tz, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(out[:, 3:5], txy, rtol=1e-4, atol=1e-3)
    assert np.all(np.linalg.norm(out[:, :2], axis=1) <= caps[0] * (1 + 1e-5))
    assert np.all(np.abs(out[:, 2] - comp * g) <= caps[1] * (1 + 1e-5))
    np.testing.assert_allclose(w["integ"].numpy(), integ_new, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(w["integ"].numpy()[0], integ[0])  # anti-windup
    np.testing.assert_allclose(w["acc"].numpy(), a, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(w["prev"].numpy(), qvel[:, :2])
    np.testing.assert_allclose(yaw_w.numpy(), yaw_new, rtol=1e-5, atol=1e-6)
    assert np.all(xfrc.numpy()[:, 0] == 0)  # other bodies untouched
    assert np.all(effort.numpy() > 0)


def test_support_level_hold_restores_tilt():
    """A support tilted about x gets a torque back towards level (and zero tilt gets none)."""
    n = 2
    qpos = np.zeros((n, 7), np.float32)
    qpos[:, 2] = 0.6
    angle = 0.1
    qpos[0, 3:7] = [np.cos(angle / 2), np.sin(angle / 2), 0, 0]
    qpos[1, 3] = 1.0
    gains = np.tile(np.float32([30, 60, 0.1, 800, 35, 40, 4, 3000, 150]), (n, 1))
    xfrc = wp.zeros((n, 1), dtype=wp.spatial_vector, device=DEV)
    v2 = lambda: wp.zeros(n, dtype=wp.vec2, device=DEV)  # noqa: E731
    wp.launch(K_sup.support_wrench, n, inputs=[
        arr(qpos), arr(np.zeros((n, 6))), 0, 0, 0, 0.005, 9.81, arr(gains), wp.vec3(100.0, 300.0, 30.0), 0.2,
        0.0, wp.zeros((n, 1), dtype=wp.vec3, device=DEV), 0, arr(np.zeros(n)), 0.5,
        v2(), arr(np.full(n, 0.6)), arr(np.zeros(n)), v2(), v2(), v2(),
        wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV), xfrc], device=DEV)  # fmt: skip
    out = xfrc.numpy()[:, 0]
    assert out[0, 3] == pytest.approx(-3000 * np.sin(angle), rel=1e-3)
    np.testing.assert_allclose(out[1, 3:6], 0.0, atol=1e-6)


def test_support_carries_its_share_of_the_object_moment():
    """Level support at rest, object COM 1 m behind it: the feed-forward torque is share * m * g * 1 m about +y."""
    n, share, mass, g = 1, 0.5, 2.0, 9.81
    qpos = np.zeros((n, 7), np.float32)
    qpos[:, 2], qpos[:, 3] = 0.6, 1.0
    xipos = wp.array(np.array([[[0.0, 0.0, 0.6], [-1.0, 0.0, 0.6]]], np.float32), dtype=wp.vec3, device=DEV)
    gains = np.tile(np.float32([30, 60, 0.1, 800, 35, 40, 4, 3000, 150]), (n, 1))
    xfrc = wp.zeros((n, 1), dtype=wp.spatial_vector, device=DEV)
    v2 = lambda: wp.zeros(n, dtype=wp.vec2, device=DEV)  # noqa: E731
    wp.launch(K_sup.support_wrench, n, inputs=[
        arr(qpos), arr(np.zeros((n, 6))), 0, 0, 0, 0.005, g, arr(gains), wp.vec3(100.0, 300.0, 30.0), 0.2,
        10.0, xipos, 1, arr(np.full(n, mass)), share,
        v2(), arr(np.full(n, 0.6)), arr(np.zeros(n)), v2(), v2(), v2(),
        wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV), xfrc], device=DEV)  # fmt: skip
    out = xfrc.numpy()[0, 0]
    np.testing.assert_allclose(out[3:6], [0.0, share * mass * g * 1.0, 0.0], atol=1e-4)
    assert out[2] == pytest.approx((10.0 + share * mass) * g, rel=1e-5)


# -- commands ----------------------------------------------------------------------------------------------
def _run_commands(seed, n, steps, goal_steps, vx, vy, wz, height, noise, standing=0.0):
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[seed], outputs=[rng], device=DEV)
    goal, applied = wp.zeros((n, 4), dtype=float, device=DEV), wp.zeros((n, 4), dtype=float, device=DEV)
    ee_t, ee_g = wp.zeros((n, 2), dtype=wp.transform, device=DEV), wp.zeros((n, 2), dtype=wp.transform, device=DEV)
    goals, applieds, ees = [], [], []
    for k in range(steps):
        reset = arr(np.full(n, 1 if k == 0 else 0), wp.int32)
        wp.launch(K_cmd.sample_commands, n, inputs=[rng, reset, goal_steps, wp.vec2(*vx), wp.vec2(*vy), wp.vec2(*wz),
                  wp.vec2(*height), standing, noise, 0.15, 0.5, 0.05, arr(np.full(n, k), int)],
                  outputs=[goal, applied, ee_t, ee_g], device=DEV)  # fmt: skip
        goals.append(goal.numpy().copy())
        applieds.append(applied.numpy().copy())
        ees.append(ee_g.numpy().copy())
    return np.array(goals), np.array(applieds), np.array(ees)


def test_sample_commands_ranges_and_rate():
    n, steps, gs, noise = 64, 41, 10, 0.1
    vx, vy, wz, h = (-0.6, 1.0), (-0.3, 0.3), (-0.8, 0.8), (0.5, 0.85)
    goals, applied, _ = _run_commands(1, n, steps, gs, vx, vy, wz, h, noise)
    for i, (lo, hi) in enumerate((vx, vy, wz, h)):
        assert goals[..., i].min() >= lo - 1e-6 and goals[..., i].max() <= hi + 1e-6
    # applied velocity in (0, G) plus noise, componentwise
    g3, a3 = goals[..., :3], applied[..., :3]
    assert np.all(a3 >= np.minimum(0, g3) - noise - 1e-6)
    assert np.all(a3 <= np.maximum(0, g3) + noise + 1e-6)
    np.testing.assert_array_equal(applied[..., 3], goals[..., 3])
    # goal changes only at multiples of goal_steps; applied at multiples of goal_steps / 2
    goal_changed = np.any(goals[1:] != goals[:-1], axis=(1, 2))
    applied_changed = np.any(applied[1:] != applied[:-1], axis=(1, 2))
    ks = np.arange(1, steps)
    np.testing.assert_array_equal(goal_changed, ks % gs == 0)
    np.testing.assert_array_equal(applied_changed, ks % (gs // 2) == 0)


def test_sample_commands_seeded_and_standing():
    a = _run_commands(7, 8, 12, 4, (-1, 1), (-1, 1), (-1, 1), (0.5, 0.9), 0.1)
    b = _run_commands(7, 8, 12, 4, (-1, 1), (-1, 1), (-1, 1), (0.5, 0.9), 0.1)
    c = _run_commands(8, 8, 12, 4, (-1, 1), (-1, 1), (-1, 1), (0.5, 0.9), 0.1)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    # worlds get independent streams
    assert not np.array_equal(a[0][0, 0], a[0][0, 1])
    goals, applied, ee = _run_commands(3, 16, 3, 4, (-1, 1), (-1, 1), (-1, 1), (0.5, 0.9), 0.0, standing=1.0)
    np.testing.assert_array_equal(goals[..., :3], 0.0)
    np.testing.assert_array_equal(applied[..., :3], 0.0)
    # EE goal starts at identity and moves towards its target, staying within the cube
    assert np.all(np.abs(ee[..., :3]) <= 0.075 + 1e-6)
    np.testing.assert_allclose(np.linalg.norm(ee[..., 3:], axis=-1), 1.0, rtol=1e-5)


# -- history -----------------------------------------------------------------------------------------------
def test_push_and_read():
    n, length, dim = 3, 4, 5
    ring = wp.zeros((n, length, dim), dtype=float, device=DEV)
    out = wp.zeros((n, length * dim), dtype=float, device=DEV)
    head = wp.zeros(1, dtype=int, device=DEV)
    frames = []
    for t in range(9):
        frame = np.full((n, dim), float(t), np.float32) + np.arange(dim) * 0.01
        frames.append(frame)
        reset = np.zeros(n, np.int32)
        if t == 0:
            reset[:] = 1
        if t == 6:
            reset[1] = 1
        wp.launch(K_hist.push_and_read, (n, dim), inputs=[arr(frame), arr(reset, wp.int32), head],
                  outputs=[ring, out], device=DEV)  # fmt: skip
        wp.launch(K_hist.advance_head, 1, inputs=[head, length], device=DEV)
        got = out.numpy().reshape(n, length, dim)
        for w in range(n):
            start = 6 if (w == 1 and t >= 6) else 0
            idx = [max(start, t - length + 1 + k) for k in range(length)]  # oldest..newest; reset fills
            np.testing.assert_allclose(got[w], np.stack([frames[i][w] for i in idx]), err_msg=f"t={t} w={w}")


# -- rewards -----------------------------------------------------------------------------------------------
def test_compute_rewards():
    n, j, dt = 4, 29, 0.02
    qpos = identity_qpos(n, 7 + j + 13)
    qacc, tau = rand(n, 6 + j + 12, lo=-5, hi=5), rand(n, j, lo=-20, hi=20)
    base = rand(n, 15)
    base[:, 6:9] = [0, 0, -1]
    foot_pos = rand(n, 2, 3)
    foot_pos[:, 0, 2] = 0.01  # left foot in contact
    foot_pos[:, 1, 2] = 0.2  # right in the air
    foot_vel, palm_rel, palm_default = rand(n, 2, 3), rand(n, 2, 3), rand(2, 3)
    obj_pose, obj_vel = rand(n, 3, 3), rand(n, 2, 3)
    goal, applied = rand(n, 4), rand(n, 4)
    ee = np.zeros((n, 2, 7), np.float32)
    ee[..., 6] = 1.0
    last, prev = rand(n, j), rand(n, j)
    lo, hi = np.full(j, -0.2, np.float32), np.full(j, 0.2, np.float32)
    weights = rand(18, lo=0.5, hi=1.5)
    default = rand(j, lo=-0.3, hi=0.3)
    air0 = np.array([[0.5, 0.3]] * n, np.float32)
    for has_object in (0, 1):
        air = arr(air0)
        terms, reward = wp.zeros((n, 18), dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV)
        sums = arr(np.ones((n, 18)))
        vec3 = lambda x: wp.array(x, dtype=wp.vec3, device=DEV)  # noqa: E731
        wp.launch(K_rew.compute_rewards, n, inputs=[
            arr(qpos), arr(qacc), arr(tau), arr(base), vec3(foot_pos), vec3(foot_vel), vec3(palm_rel),
            vec3(palm_default), vec3(obj_pose), vec3(obj_vel), arr(goal), arr(applied),
            wp.array(ee, dtype=wp.transform, device=DEV), arr(last), arr(prev), arr(default), arr(lo), arr(hi),
            arr(weights),
            dt, wp.vec2(1.0, 0.0), has_object], outputs=[air, terms, reward, sums], device=DEV)  # fmt: skip
        t = terms.numpy() / (weights * dt)
        yaw = np.zeros(n)  # identity orientation: heading frame = world
        assert np.allclose(yaw, 0)
        ref_lin = np.exp(-((base[:, 0] - goal[:, 0]) ** 2 + (base[:, 1] - goal[:, 1]) ** 2) / 0.25)
        np.testing.assert_allclose(t[:, 0], ref_lin, rtol=1e-4)
        np.testing.assert_allclose(t[:, 1], np.exp(-((base[:, 5] - goal[:, 2]) ** 2) / 0.25), rtol=1e-4)
        np.testing.assert_allclose(t[:, 2], np.exp(-((qpos[:, 2] - goal[:, 3]) ** 2) / 0.01), rtol=1e-4)
        d = palm_rel - palm_default[None]
        np.testing.assert_allclose(t[:, 3], np.exp(-(d**2).sum(-1) / 0.01).sum(-1), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(t[:, 4], ((last - prev) ** 2).sum(1), rtol=1e-4)
        np.testing.assert_allclose(t[:, 5], (qacc[:, 6 : 6 + j] ** 2).sum(1), rtol=1e-4)
        np.testing.assert_allclose(t[:, 6], (tau**2).sum(1), rtol=1e-4)
        x = qpos[:, 7 : 7 + j]
        np.testing.assert_allclose(t[:, 7], (np.maximum(lo - x, 0) + np.maximum(x - hi, 0)).sum(1), rtol=1e-4)
        np.testing.assert_allclose(t[:, 8], base[:, 6] ** 2 + base[:, 7] ** 2, atol=1e-6)
        np.testing.assert_allclose(t[:, 9], (foot_vel[:, 0, :2] ** 2).sum(-1), rtol=1e-4)
        np.testing.assert_allclose(t[:, 11], 1.0, rtol=1e-5)
        pose = ((qpos[:, 7 : 7 + j] - default) ** 2).mean(1)
        np.testing.assert_allclose(t[:, 17], np.exp(-pose / 0.09), rtol=1e-4)
        np.testing.assert_allclose(air.numpy()[:, 0], 0.0)
        np.testing.assert_allclose(air.numpy()[:, 1], 0.3 + dt, rtol=1e-5)
        if has_object:
            np.testing.assert_allclose(t[:, 13], np.exp(-np.abs(base[:, 5] - applied[:, 2])), rtol=1e-4)
            np.testing.assert_allclose(t[:, 14], np.abs(obj_vel[:, 0, 2]), rtol=1e-4)
            np.testing.assert_allclose(t[:, 15], np.abs(obj_pose[:, 1, 2] - obj_pose[:, 0, 2]), rtol=1e-4)
            np.testing.assert_allclose(t[:, 16], np.linalg.norm(base[:, 11:13], axis=1), rtol=1e-4)
        else:
            np.testing.assert_array_equal(t[:, 12:17], 0.0)
        np.testing.assert_allclose(reward.numpy(), terms.numpy().sum(1), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(sums.numpy(), 1.0 + terms.numpy(), rtol=1e-5)


# -- terminations ------------------------------------------------------------------------------------------
def test_check_terminations():
    n = 7
    base = np.zeros((n, 15), np.float32)
    base[:, 8] = -1.0
    base[:, 9] = 0.7
    base[1, 9] = 0.2  # fell (height)
    base[2, 6], base[2, 8] = 0.9, -np.sqrt(1 - 0.81)  # fell (tilt)
    obj_pose = np.zeros((n, 3, 3), np.float32)
    obj_pose[3, 1, 2] = 0.5  # human end 0.5 above robot end: object lost
    quat = np.tile(np.float32([0, 0, 0, 1]), (n, 1))
    bad = np.zeros(n, np.int32)
    bad[4] = 1
    contact = arr([0, 0, 0, 0, 0, 0, 1], wp.int32)  # world 6: a knee on the ground
    steps = np.array([0, 0, 0, 0, 0, 99, 0], np.int32)
    out = [wp.zeros(n, dtype=wp.int32, device=DEV) for _ in range(3)]
    failures = wp.zeros((n, 3), dtype=wp.int32, device=DEV)
    step_w = wp.array(steps, dtype=int, device=DEV)
    wp.launch(K_term.check_terminations, n, inputs=[
        arr(base), wp.array(obj_pose, dtype=wp.vec3, device=DEV), wp.array(quat, dtype=wp.quat, device=DEV),
        arr(bad, wp.int32), contact, step_w, 100, 0.3, float(np.cos(1.0)), float(np.cos(0.8)), 0.35, 1],
        outputs=[*out, failures], device=DEV)  # fmt: skip
    term, trunc, done = (o.numpy() for o in out)
    np.testing.assert_array_equal(term, [0, 1, 1, 1, 1, 0, 1])
    np.testing.assert_array_equal(trunc, [0, 0, 0, 0, 0, 1, 0])
    np.testing.assert_array_equal(done, [0, 1, 1, 1, 1, 1, 1])
    expected = [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [1, 0, 0]]
    np.testing.assert_array_equal(failures.numpy(), expected)
    np.testing.assert_array_equal(step_w.numpy(), steps + 1)
    assert not contact.numpy().any()  # the contact flags are consumed


def test_flag_body_contacts():
    """Only active contacts (dist <= 0, index < nacon) of non-foot robot geoms flag their world."""
    illegal = arr([0, 1, 0, 1], wp.int32)  # geoms 1 and 3: e.g. a shin and the torso; 0 floor, 2 a foot
    geom = wp.array(np.array([[0, 2], [0, 1], [3, 0], [0, 1], [0, 3]], np.int32), dtype=wp.vec2i, device=DEV)
    dist = arr([-0.01, -0.01, 0.0, 0.02, -0.01])
    worldid = wp.array(np.array([0, 1, 2, 3, 4], np.int32), dtype=int, device=DEV)
    nacon = wp.array(np.array([4], np.int32), dtype=int, device=DEV)  # slot 4 is stale
    flags = wp.zeros(5, dtype=wp.int32, device=DEV)
    wp.launch(K_term.flag_body_contacts, 5, inputs=[nacon, geom, dist, worldid, illegal], outputs=[flags], device=DEV)
    np.testing.assert_array_equal(flags.numpy(), [0, 1, 1, 0, 0])


# -- metrics -----------------------------------------------------------------------------------------------
def _metric_inputs(n, yaw):
    qpos = identity_qpos(n, 36)
    qpos[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    return qpos, rand(n, 15), rand(n, 3, 3), rand(n, 4)


def test_wbc_metrics_are_command_tracking_errors():
    n = 4
    yaw = rand(n, lo=-3, hi=3)
    qpos, base, obj_pose, goal = _metric_inputs(n, yaw)
    sums = arr(np.ones((n, 4)))
    wp.launch(K_met.accumulate_metrics, n, inputs=[arr(qpos), arr(base), wp.array(obj_pose, dtype=wp.vec3, device=DEV),
              arr(goal), 0], outputs=[sums], device=DEV)  # fmt: skip
    c, s = np.cos(yaw), np.sin(yaw)  # world velocity into the heading frame
    v_head = np.stack([c * base[:, 0] + s * base[:, 1], -s * base[:, 0] + c * base[:, 1]], 1)
    ref = np.stack([np.linalg.norm(v_head - goal[:, :2], axis=1), np.abs(base[:, 5] - goal[:, 2]),
                    np.abs(qpos[:, 2] - goal[:, 3]), np.zeros(n)], 1)  # fmt: skip
    np.testing.assert_allclose(sums.numpy(), 1 + ref, rtol=1e-5, atol=1e-6)


def test_metrics():
    n = 3
    qpos, base, obj_pose, goal = _metric_inputs(n, rand(n))
    sums = arr(np.ones((n, 4)))
    wp.launch(K_met.accumulate_metrics, n, inputs=[arr(qpos), arr(base), wp.array(obj_pose, dtype=wp.vec3, device=DEV),
              arr(goal), 1], outputs=[sums], device=DEV)  # fmt: skip
    ref = np.stack([
        np.linalg.norm(base[:, 0:2] - base[:, 13:15], axis=1), np.abs(base[:, 5] - base[:, 10]),
        np.abs(obj_pose[:, 1, 2] - obj_pose[:, 0, 2]), np.linalg.norm(base[:, 11:13], axis=1)], 1)  # fmt: skip
    np.testing.assert_allclose(sums.numpy(), 1 + ref, rtol=1e-5)
    done = arr([1, 0, 1], wp.int32)
    finished = arr(np.full((n, 4), -1.0))
    steps = wp.array(np.array([4, 5, 0], np.int32), dtype=int, device=DEV)
    before = sums.numpy().copy()
    wp.launch(K_met.close_episodes, (n, 4), inputs=[done, steps, 0.5, sums], outputs=[finished], device=DEV)
    f, s = finished.numpy(), sums.numpy()
    np.testing.assert_allclose(f[0], before[0] / (4 * 0.5), rtol=1e-6)
    np.testing.assert_allclose(f[1], -1.0)
    np.testing.assert_allclose(f[2], before[2] / 0.5, rtol=1e-6)  # zero steps counts as one
    np.testing.assert_allclose(s[[0, 2]], 0.0)
    np.testing.assert_allclose(s[1], before[1])


# -- observations ------------------------------------------------------------------------------------------
def test_policy_frame_and_tails():
    n, j = 3, 29
    qpos, qvel = identity_qpos(n, 7 + j), rand(n, 6 + j)
    default, last = rand(j), rand(n, j)
    frame = wp.zeros((n, K_obs.POLICY_FRAME), dtype=float, device=DEV)
    wp.launch(K_obs.policy_frame, n, inputs=[arr(qpos), arr(qvel), arr(default), arr(last)], outputs=[frame],
              device=DEV)  # fmt: skip
    f = frame.numpy()
    np.testing.assert_allclose(f[:, :j], qpos[:, 7:] - default, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(f[:, j : 2 * j], qvel[:, 6:] * 0.05, rtol=1e-5)
    np.testing.assert_allclose(f[:, 2 * j : 2 * j + 3], qvel[:, 3:6] * 0.25, rtol=1e-5)
    np.testing.assert_allclose(f[:, 2 * j + 3 : 2 * j + 7], qpos[:, 3:7])
    np.testing.assert_allclose(f[:, 2 * j + 7 : 2 * j + 10], [[0, 0, -1]] * n, atol=1e-6)
    np.testing.assert_allclose(f[:, 2 * j + 10 :], last)

    goal = rand(n, 4)
    ee = np.zeros((n, 2, 7), np.float32)
    ee[..., :3] = rand(n, 2, 3)
    ee[..., 6] = 1.0
    for show_goal, show_ee in ((1, 1), (0, 0), (1, 0)):
        out = arr(np.full((n, 20), 7.0))
        wp.launch(K_obs.command_tail, n, inputs=[arr(goal), wp.array(ee, dtype=wp.transform, device=DEV), show_goal,
                  show_ee, 2], outputs=[out], device=DEV)  # fmt: skip
        o = out.numpy()
        np.testing.assert_allclose(o[:, :2], 7.0)  # before the offset untouched
        np.testing.assert_allclose(o[:, 2:6], goal if show_goal else 0.0)
        for h in range(2):
            b = 6 + 7 * h
            np.testing.assert_allclose(o[:, b : b + 3], ee[:, h, :3] if show_ee else 0.0)
            np.testing.assert_allclose(o[:, b + 3], 1.0)  # w-first quaternion
            np.testing.assert_allclose(o[:, b + 4 : b + 7], 0.0)

    mass, length, applied = rand(n), rand(n), rand(n, 4)
    out = wp.zeros((n, 10), dtype=float, device=DEV)
    wp.launch(K_obs.privileged_tail, n, inputs=[arr(mass), arr(length), arr(applied), 3], outputs=[out], device=DEV)
    o = out.numpy()
    np.testing.assert_allclose(o[:, 3], mass)
    np.testing.assert_allclose(o[:, 4], length)
    np.testing.assert_allclose(o[:, 5:9], applied)


def test_privileged_frame_and_critic():
    n, j = 2, 29
    qpos = identity_qpos(n, 7 + j)
    obj_pose, obj_vel = rand(n, 3, 3), rand(n, 2, 3)
    quat = np.tile(np.float32([0, 0, 0, 1]), (n, 1))
    fresh = np.array([0, 1], np.int32)
    end = np.float32([0.3, 0.0, 0.6])
    frame = wp.zeros((n, K_obs.PRIV_FRAME), dtype=float, device=DEV)
    wp.launch(K_obs.privileged_frame, n, inputs=[arr(qpos), wp.array(obj_pose, dtype=wp.vec3, device=DEV),
              wp.array(quat, dtype=wp.quat, device=DEV), wp.array(obj_vel, dtype=wp.vec3, device=DEV),
              arr(fresh, wp.int32), wp.vec3(*end)], outputs=[frame], device=DEV)  # fmt: skip
    f = frame.numpy()
    np.testing.assert_allclose(f[0, :3], obj_pose[0, 2] - qpos[0, :3], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(f[0, 3:7], [1, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(f[0, 7:10], obj_vel[0, 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(f[0, 10:13], obj_vel[0, 1], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(f[1, :3], end - qpos[1, :3], rtol=1e-5, atol=1e-6)  # fresh: reset pose
    np.testing.assert_allclose(f[1, 7:], 0.0)

    qvel, base = rand(n, 6 + j), rand(n, 15)
    base[1, 9:13] = np.nan  # world 1 just reset after diverging: its derived state is stale
    qpos[:, 0], qpos[:, 2] = [0.4, 1.5], [0.75, 0.8]
    foot = np.zeros((n, 2, 3), np.float32)
    foot[:, 1, 2] = 0.3
    air = rand(n, 2, lo=0, hi=1)
    out = wp.zeros((n, K_obs.CRITIC_DIM), dtype=float, device=DEV)
    wp.launch(K_obs.critic_extras, n, inputs=[arr(qpos), arr(qvel), arr(base), wp.array(foot, dtype=wp.vec3,
              device=DEV), arr(air), arr(fresh, wp.int32), wp.vec2(1.0, 0.1)], outputs=[out], device=DEV)  # fmt: skip
    o = out.numpy()
    np.testing.assert_allclose(o[:, :3], qvel[:, :3], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(o[0, 3], base[0, 9])
    np.testing.assert_allclose(o[0, 4:6], base[0, 11:13] * 0.01, rtol=1e-5)
    np.testing.assert_allclose(o[0, 6:8], [1, 0])
    np.testing.assert_allclose(o[1, 3:8], [0.8 - 0.05, 0, 0, 1, 1], rtol=1e-5)  # fresh: standing reset pose
    np.testing.assert_allclose(o[:, 8:10], air)


# -- resets ------------------------------------------------------------------------------------------------
def _randomize_object(randomize, mask, n=8, nbody=4, ngeom=7):
    from cola_warp.assets.objects import OBJECTS

    grip = 0.24
    objs = [OBJECTS["box"], OBJECTS["rod"]]
    boxes = np.stack([o.boxes(grip) for o in objs]).astype(np.float32)
    props = np.array([np.r_[o.mass, np.concatenate(o.mass_properties(grip)), o.length] for o in objs], np.float32)
    ranges = np.array([[*o.mass_range, *o.size_range] for o in objs], np.float32)
    of_world = np.arange(n, dtype=np.int32) % 2
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[5], outputs=[rng], device=DEV)
    qpos = wp.zeros((n, 50), dtype=float, device=DEV)
    v3 = lambda *s: wp.zeros(s, dtype=wp.vec3, device=DEV)  # noqa: E731
    f = lambda *s: wp.zeros(s, dtype=float, device=DEV)  # noqa: E731
    v2 = lambda: wp.array(np.ones((n, 2), np.float32), dtype=wp.vec2, device=DEV)  # noqa: E731
    fields = dict(body_mass=f(n, nbody), body_inertia=v3(n, nbody), body_ipos=v3(n, nbody), body_pos=v3(n, nbody),
                  geom_size=v3(n, ngeom), geom_pos=v3(n, ngeom), geom_rbound=f(n, ngeom),
                  geom_aabb=wp.zeros((n, ngeom, 2), dtype=wp.vec3, device=DEV), jnt_pos=v3(n, 8))  # fmt: skip
    outs = dict(length=f(n), mass=f(n), gains=f(n, 9), integ=v2(), prev=v2(), acc=v2(),
                yaw=arr(np.ones(n)), effort=arr(np.ones(n)))  # fmt: skip
    base_gains = np.arange(1, 10, dtype=np.float32)
    wp.launch(K_reset.randomize_object, n, inputs=[
        arr(mask, wp.int32), rng, randomize, wp.array(boxes, dtype=float, device=DEV), arr(props), arr(ranges),
        wp.array(of_world, dtype=int, device=DEV), 2, 1, 1, 40, wp.vec3(0.3, 0.0, 0.6),
        arr(base_gains), wp.vec2(0.8, 1.2), qpos, *fields.values(), *outs.values()], device=DEV)  # fmt: skip
    return objs, boxes, props, ranges, of_world, qpos.numpy(), {k: v.numpy() for k, v in {**fields, **outs}.items()}


def test_randomize_object():
    n = 8
    mask = np.array([1, 1, 1, 1, 1, 1, 0, 0])
    objs, boxes, props, ranges, ow, qpos, r = _randomize_object(1, mask, n)
    for w in range(n):
        o = ow[w]
        if not mask[w]:
            assert r["mass"][w] == 0 and r["length"][w] == 0 and r["body_mass"][w, 2] == 0
            np.testing.assert_allclose(r["integ"][w], 1.0)
            continue
        sm, sl = r["mass"][w] / props[o, 0], r["length"][w] / props[o, 7]
        assert ranges[o, 0] - 1e-5 <= sm <= ranges[o, 1] + 1e-5
        assert ranges[o, 2] - 1e-5 <= sl <= ranges[o, 3] + 1e-5
        assert r["body_mass"][w, 2] == pytest.approx(r["mass"][w])
        np.testing.assert_allclose(r["body_pos"][w, 2], [-r["length"][w], 0, 0], rtol=1e-5)
        np.testing.assert_allclose(r["body_ipos"][w, 2], [props[o, 1] * sl, props[o, 2], props[o, 3]], rtol=1e-5,
                                   atol=1e-6)  # fmt: skip
        for b in range(boxes.shape[1]):
            hx = boxes[o, b, 0] * (sl if boxes[o, b, 6] else 1.0)
            np.testing.assert_allclose(r["geom_size"][w, 1 + b], [hx, *boxes[o, b, 1:3]], rtol=1e-5)
            np.testing.assert_allclose(r["geom_pos"][w, 1 + b], [boxes[o, b, 3] * sl, *boxes[o, b, 4:6]], rtol=1e-5,
                                       atol=1e-7)  # fmt: skip
            assert r["geom_rbound"][w, 1 + b] == pytest.approx(np.linalg.norm(r["geom_size"][w, 1 + b]), rel=1e-5)
        np.testing.assert_allclose(r["jnt_pos"][w, 1:7, 0], r["length"][w], rtol=1e-6)
        assert qpos[w, 40] == pytest.approx(0.3 + r["length"][w])
        g = r["gains"][w] / np.arange(1, 10)
        assert np.all((g >= 0.8 - 1e-5) & (g <= 1.2 + 1e-5))
        np.testing.assert_allclose(r["integ"][w], 0.0)
        assert r["yaw"][w] == 0 and r["effort"][w] == 0
    # without randomization every world gets the default mass and length
    _, _, props, _, ow, _, r = _randomize_object(0, np.ones(n), n)
    np.testing.assert_allclose(r["mass"], props[ow, 0])
    np.testing.assert_allclose(r["length"], props[ow, 7])


def test_randomize_robot_and_push():
    n, nq = 4, 36
    q0 = identity_qpos(n, nq)
    qpos = arr(q0)
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[3], outputs=[rng], device=DEV)
    fresh, air = wp.zeros(n, dtype=wp.int32, device=DEV), arr(np.ones((n, 2)))
    mask = np.array([1, 0, 1, 0], np.int32)
    wp.launch(K_reset.randomize_robot, n, inputs=[arr(mask, wp.int32), rng, 0.05, 29, qpos, fresh, air], device=DEV)
    q = qpos.numpy()
    np.testing.assert_array_equal(fresh.numpy(), mask)
    np.testing.assert_array_equal(q[:, :7], q0[:, :7])
    np.testing.assert_array_equal(q[[1, 3]], q0[[1, 3]])
    d = q[[0, 2], 7:] - q0[[0, 2], 7:]
    assert np.all(np.abs(d) <= 0.05 + 1e-6) and np.any(d != 0)
    np.testing.assert_array_equal(air.numpy(), [[0, 0], [1, 1], [0, 0], [1, 1]])
    xfrc = wp.zeros((n, 5), dtype=wp.spatial_vector, device=DEV)
    wp.launch(K_reset.push_hands, n, inputs=[rng, 1.0, 20.0, wp.vec2i(1, 3)], outputs=[xfrc], device=DEV)
    x = xfrc.numpy()
    assert np.all(np.abs(x[:, [1, 3], :3]) <= 20.0) and np.any(x[:, [1, 3], :3] != 0)
    np.testing.assert_array_equal(x[:, [0, 2, 4]], 0.0)
    np.testing.assert_array_equal(x[:, :, 3:], 0.0)


# -- state -------------------------------------------------------------------------------------------------
def test_derive_state():
    n, nq, nv, nb, ns = 2, 10, 12, 3, 4
    dt = 0.02
    qpos = np.zeros((n, nq), np.float32)
    qpos[:, :3] = [[0.1, 0.2, 0.75], [1.5, 0.0, 0.8]]
    qpos[:, 3] = 1.0
    qvel = rand(n, nv)
    xpos, xquat = rand(n, nb, 3), np.tile(np.float32([1, 0, 0, 0]), (n, nb, 1))
    site = rand(n, ns, 3)
    qfp, qfc = rand(n, nv), rand(n, nv)
    length = np.float32([1.0, 2.0])
    fresh = np.array([0, 1], np.int32)
    v3 = lambda x: wp.array(x, dtype=wp.vec3, device=DEV)  # noqa: E731
    foot_prev = rand(n, 2, 3)
    pose_prev = rand(n, 3, 3)
    quat_prev = wp.array(np.tile(np.float32([0, 0, 0, 1]), (n, 1)), dtype=wp.quat, device=DEV)
    outs = dict(
        base=wp.zeros((n, 15), dtype=float, device=DEV),
        foot_pos=v3(foot_prev),
        foot_vel=v3(np.zeros((n, 2, 3))),
        palm=v3(np.zeros((n, 2, 3))),
        obj_pose=v3(pose_prev),
        obj_quat=quat_prev,
        obj_vel=v3(np.ones((n, 2, 3))),
    )
    xq = wp.array(xquat, dtype=wp.quat, device=DEV)
    wp.launch(K_state.derive_state, n, inputs=[arr(qpos), arr(qvel), v3(xpos), xq, v3(site), arr(qfp), arr(qfc),
              wp.vec4i(0, 1, 2, 3), 2, 6, 4, dt, wp.vec2(1.0, 0.5), arr(length), arr(fresh, wp.int32)],
              outputs=list(outs.values()), device=DEV)  # fmt: skip
    o = {k: v.numpy() for k, v in outs.items()}
    b = o["base"]
    np.testing.assert_allclose(b[:, :6], qvel[:, :6], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b[:, 6:9], [[0, 0, -1]] * n, atol=1e-6)
    np.testing.assert_allclose(b[:, 9], [0.75, 0.8 - 0.5 * 0.5], rtol=1e-5)  # slope from x=1 with tan 0.5
    np.testing.assert_allclose(b[:, 10], qvel[:, 11], rtol=1e-6)
    np.testing.assert_allclose(b[:, 11:13], qfp[:, 4:6] + qfc[:, 4:6], rtol=1e-5)
    np.testing.assert_allclose(b[:, 13:15], qvel[:, 6:8], rtol=1e-6)
    np.testing.assert_allclose(o["foot_pos"], site[:, :2], rtol=1e-6)
    np.testing.assert_allclose(o["foot_vel"][0], (site[0, :2] - foot_prev[0]) / dt, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(o["foot_vel"][1], 0.0)
    np.testing.assert_allclose(o["palm"], site[:, 2:4] - qpos[:, None, :3], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(o["obj_pose"][:, 0], xpos[:, 2], rtol=1e-6)
    np.testing.assert_allclose(o["obj_pose"][:, 1], xpos[:, 2] + np.c_[length, 0 * length, 0 * length], rtol=1e-5)
    np.testing.assert_allclose(o["obj_vel"][0, 0], (xpos[0, 2] - pose_prev[0, 2]) / dt, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(o["obj_vel"][0, 1], 0.0, atol=1e-5)  # same orientation
    np.testing.assert_allclose(o["obj_vel"][1], 0.0)
    np.testing.assert_allclose(o["obj_quat"], [[0, 0, 0, 1]] * n, atol=1e-6)


def test_episode_stats():
    """Means over this step's finished worlds, failure causes as shares; kept when no world finished."""
    n, nr, nm = 5, 3, 2
    done = np.array([1, 0, 1, 0, 1], np.int32)
    rew, met = rand(n, nr), rand(n, nm)
    fail = np.array([[1, 0, 0], [1, 1, 1], [0, 0, 1], [0, 0, 0], [0, 0, 0]], np.int32)
    sums, stats = wp.zeros(nr + nm + 4, dtype=float, device=DEV), arr(np.full(nr + nm + 4, 7.0))

    def launch(d):
        wp.launch(K_met.zero_stats, sums.shape[0], outputs=[sums], device=DEV)
        wp.launch(K_met.accumulate_stats, n, inputs=[arr(d, wp.int32), arr(rew), arr(met), arr(fail, wp.int32)],
                  outputs=[sums], device=DEV)  # fmt: skip
        wp.launch(K_met.finalize_stats, sums.shape[0], inputs=[sums], outputs=[stats], device=DEV)

    launch(done)
    m = done.astype(bool)
    ref = np.concatenate([rew[m].mean(0), met[m].mean(0), fail[m].mean(0), [m.sum()]])
    np.testing.assert_allclose(stats.numpy(), ref, rtol=1e-5)
    launch(np.zeros(n, np.int32))
    np.testing.assert_allclose(stats.numpy()[:-1], ref[:-1], rtol=1e-5)  # nothing finished: kept
    assert stats.numpy()[-1] == 0
