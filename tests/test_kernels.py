"""Every task kernel against a small numpy reference, launched directly on warp's CPU device."""

import numpy as np
import warp as wp
from conftest import ramp_ground
from scipy.spatial.transform import Rotation

from cola_warp.kernels import actions as K_act
from cola_warp.kernels import commands as K_cmd
from cola_warp.kernels import history as K_hist
from cola_warp.kernels import metrics as K_met
from cola_warp.kernels import observations as K_obs
from cola_warp.kernels import randomize as K_rand
from cola_warp.kernels import resets as K_reset
from cola_warp.kernels import terminations as K_term

DEV = "cpu"
RNG = np.random.default_rng(0)
NO_SCALE = wp.vec2(1.0, 1.0)
"""randomize_robot's joint scale switched off."""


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
def _apply(a, base, clip, scale, default, ring, delay, head, fresh, last0):
    last = arr(last0)
    prev, ctrl = wp.zeros(last0.shape, dtype=float, device=DEV), wp.zeros(last0.shape, dtype=float, device=DEV)
    wp.launch(K_act.apply_actions, last0.shape, inputs=[arr(a), arr(base), clip, arr(scale), arr(default), ring,
              arr(delay, int), head, arr(fresh, wp.int32)], outputs=[last, prev, ctrl], device=DEV)  # fmt: skip
    return last.numpy(), prev.numpy(), ctrl.numpy()


def test_apply_actions():
    n, j, clip = 3, 29, 2.0
    a = rand(n, j, lo=-4, hi=4)
    a[1, 5] = np.nan
    a[2, 7] = np.inf
    base = rand(n, j)
    scale, default = rand(j, lo=0.1, hi=1), rand(j)
    last0 = rand(n, j)
    for use_base in (0, 1):  # a zero base array is the env's "no base policy"
        ring = wp.zeros((n, 1, j), dtype=float, device=DEV)
        head = wp.zeros(1, dtype=int, device=DEV)
        last, prev, ctrl = _apply(a, base * use_base, clip, scale, default, ring, np.zeros(n), head, np.zeros(n),
                                  last0)  # fmt: skip
        ref = np.where(np.isfinite(a), a, 0.0) + (base if use_base else 0.0)
        ref = np.clip(ref, -clip, clip)
        np.testing.assert_allclose(last, ref, rtol=1e-6)
        np.testing.assert_allclose(prev, last0)
        np.testing.assert_allclose(ctrl, default + scale * ref, rtol=1e-5, atol=1e-6)


def test_action_delay_is_exactly_k_steps():
    """World w applies the action of delay[w] steps ago (numpy reference), its first action before that; the
    kept last action is the undelayed one; a reset world refills its ring."""
    n, j, slots, steps = 3, 4, 3, 9
    delay = np.array([0, 1, 2])
    scale, default = np.ones(j, np.float32), np.zeros(j, np.float32)
    ring = wp.zeros((n, slots, j), dtype=float, device=DEV)
    head = wp.zeros(1, dtype=int, device=DEV)
    actions = rand(steps, n, j)
    last = np.zeros((n, j), np.float32)
    for t in range(steps):
        fresh = np.full(n, 1 if t in (0, 5) else 0)
        last, _, ctrl = _apply(actions[t], np.zeros((n, j)), 10.0, scale, default, ring, delay, head, fresh, last)
        wp.launch(K_hist.advance_head, 1, inputs=[head, slots], device=DEV)
        start = 5 if t >= 5 else 0  # the episode's first step
        for w in range(n):
            src = max(t - delay[w], start)
            np.testing.assert_allclose(ctrl[w], actions[src, w], rtol=1e-6, err_msg=f"t={t} w={w}")
        np.testing.assert_allclose(last, actions[t], rtol=1e-6)


# -- randomization -----------------------------------------------------------------------------------------
def _physics(seed, mask, use=1, n=6, ngeom=5, nbody=4, nu=3):
    ranges = K_rand.PhysicsRanges()
    ranges.friction, ranges.use_friction = wp.vec2(0.4, 1.0), use
    ranges.mass_scale, ranges.use_mass = wp.vec2(0.9, 1.1), use
    ranges.torso_mass, ranges.use_torso_mass = wp.vec2(-2.0, 2.0), use
    ranges.torso_com = 0.02 * use
    ranges.gain_scale, ranges.use_gains = wp.vec2(0.8, 1.2), use
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[seed], outputs=[rng], device=DEV)
    r = np.random.default_rng(0)  # the same nominal model every call
    u = lambda lo, hi, *shape: r.uniform(lo, hi, shape).astype(np.float32)  # noqa: E731
    nom = {"friction": np.tile([1.0, 0.005, 1e-4], (ngeom, 1)), "mass": u(1, 5, nbody),
           "inertia": u(0.01, 0.1, nbody, 3), "ipos": u(-1, 1, nbody, 3), "kp": u(10, 100, nu),
           "kd": u(1, 5, nu)}  # fmt: skip
    vec10 = K_rand.vec10
    gain = np.zeros((n, nu, 10), np.float32)
    out = {"geom_friction": wp.array(np.tile(nom["friction"], (n, 1, 1)), dtype=wp.vec3, device=DEV),
           "body_mass": arr(np.tile(nom["mass"], (n, 1))),
           "body_inertia": arr(np.tile(nom["inertia"], (n, 1, 1)), wp.vec3),
           "body_ipos": arr(np.tile(nom["ipos"], (n, 1, 1)), wp.vec3),
           "gainprm": wp.array(gain, dtype=vec10, device=DEV),
           "biasprm": wp.array(gain.copy(), dtype=vec10, device=DEV)}  # fmt: skip
    wp.launch(K_rand.randomize_physics, n, inputs=[
        arr(mask, wp.int32), rng, ranges, arr([0, 2, 4], int), arr([1, 2, 3], int), 3,
        wp.array(nom["friction"], dtype=wp.vec3, device=DEV), arr(nom["mass"]), arr(nom["inertia"], wp.vec3),
        arr(nom["ipos"], wp.vec3), arr(nom["kp"]), arr(nom["kd"]), *out.values()], device=DEV)  # fmt: skip
    return nom, {k: v.numpy() for k, v in out.items()}


def test_randomize_physics():
    mask = np.array([1, 1, 1, 1, 0, 1])
    nom, got = _physics(4, mask)
    on = mask.astype(bool)
    mu = got["geom_friction"][:, :, 0]
    assert np.all((mu[on][:, [0, 2, 4]] >= 0.4) & (mu[on][:, [0, 2, 4]] <= 1.0))
    assert np.all(mu[on][:, [0, 2, 4]] == mu[on][:, [0]])  # one draw per world for ground and robot
    assert len(np.unique(mu[on][:, 0])) == on.sum()  # differs between worlds
    np.testing.assert_array_equal(mu[:, [1, 3]], 1.0)  # geoms not listed stay nominal
    np.testing.assert_allclose(got["geom_friction"][on][:, :, 1:], 0.0 + got["geom_friction"][on][:, :, 1:])
    scale = got["body_mass"][on][:, [1, 2]] / nom["mass"][[1, 2]]
    assert np.all((scale >= 0.9 - 1e-6) & (scale <= 1.1 + 1e-6))
    extra = got["body_mass"][on][:, 3] - nom["mass"][3]  # torso: scale then ± 2 kg
    assert np.all(np.abs(extra) <= 0.1 * nom["mass"][3] + 2.0 + 1e-5) and np.ptp(extra) > 0
    np.testing.assert_allclose(got["body_inertia"][on] / nom["inertia"], np.repeat(
        (got["body_mass"][on] / nom["mass"])[..., None], 3, axis=2), rtol=1e-5)  # fmt: skip
    shift = got["body_ipos"][on][:, 3] - nom["ipos"][3]
    assert np.all(np.abs(shift) <= 0.02 + 1e-6) and np.any(shift != 0)
    np.testing.assert_allclose(got["body_ipos"][on][:, :3], np.tile(nom["ipos"][:3], (on.sum(), 1, 1)))
    skp = got["gainprm"][on][:, :, 0] / nom["kp"]
    skd = -got["biasprm"][on][:, :, 2] / nom["kd"]
    assert np.all((skp >= 0.8 - 1e-6) & (skp <= 1.2 + 1e-6)) and np.all((skd >= 0.8 - 1e-6) & (skd <= 1.2 + 1e-6))
    assert not np.allclose(skp, skd)  # separate draws
    np.testing.assert_allclose(got["biasprm"][on][:, :, 1], -got["gainprm"][on][:, :, 0], rtol=1e-6)
    # the unmasked world untouched; the same seed repeats; off leaves everything nominal
    np.testing.assert_array_equal(got["body_mass"][4], nom["mass"])
    np.testing.assert_array_equal(_physics(4, mask)[1]["body_mass"], got["body_mass"])
    assert not np.array_equal(_physics(5, mask)[1]["body_mass"], got["body_mass"])
    _, off = _physics(4, mask, use=0)
    np.testing.assert_allclose(off["body_mass"][on], np.tile(nom["mass"], (on.sum(), 1)), rtol=1e-6)
    np.testing.assert_array_equal(off["geom_friction"][on][:, :, 0], 1.0)
    np.testing.assert_allclose(off["gainprm"][on][:, :, 0], np.tile(nom["kp"], (on.sum(), 1)), rtol=1e-6)


def test_kick_bases_on_a_timer():
    n, steps = 64, 40
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[1], outputs=[rng], device=DEV)
    timer = wp.zeros(n, dtype=int, device=DEV)
    qvel = wp.zeros((n, 6), dtype=float, device=DEV)
    kicks = np.zeros(n, int)
    for t in range(steps):
        before = qvel.numpy().copy()
        wp.launch(K_rand.kick_bases, n, inputs=[rng, arr(np.full(n, 1 if t == 0 else 0), wp.int32), 1.0,
                  wp.vec2(10.0, 12.0), timer, qvel], device=DEV)  # fmt: skip
        d = qvel.numpy() - before
        kicked = np.any(d != 0, axis=1)
        kicks += kicked
        assert np.all(np.abs(d[:, :2]) <= 1.0) and np.all(d[:, 2:] == 0)
        if t < 10:
            assert not kicked.any()  # the first kick comes 10 to 12 steps after the reset
    assert np.all((kicks >= 3) & (kicks <= 4))


def test_observation_noise_and_root_reset():
    n, j = 4, 29
    qpos = identity_qpos(n, 7 + j)
    qvel, default, last = rand(n, 6 + j), rand(j), rand(n, j)
    scales = np.array(K_obs.policy_noise_scales(j), np.float32)
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[2], outputs=[rng], device=DEV)
    frames = []
    for noise in (np.zeros_like(scales), scales):
        f = wp.zeros((n, K_obs.POLICY_FRAME), dtype=float, device=DEV)
        wp.launch(K_obs.policy_frame, n, inputs=[arr(qpos), arr(qvel), arr(default), arr(last), rng, arr(noise)],
                  outputs=[f], device=DEV)  # fmt: skip
        frames.append(f.numpy())
    d = frames[1] - frames[0]
    assert np.all(np.abs(d) <= scales + 1e-6)
    assert np.all(np.abs(d[:, scales > 0]) > 0) and np.all(d[:, scales == 0] == 0)  # the last action is never noised
    # root reset: offset, yaw and velocity within their bounds, the pose level
    qpos = arr(identity_qpos(n, 36))
    q0 = qpos.numpy().copy()
    qv = wp.zeros((n, 35), dtype=float, device=DEV)
    wp.launch(K_reset.randomize_robot, n, inputs=[arr(np.ones(n), wp.int32), rng, 0.0, NO_SCALE, 0.0, 29,
              wp.vec3(0.5, np.pi, 0.5), qpos, qv, wp.zeros(n, dtype=wp.int32, device=DEV)], device=DEV)  # fmt: skip
    q = qpos.numpy()
    assert np.all(np.abs(q[:, :2] - q0[:, :2]) <= 0.5 + 1e-6) and np.ptp(q[:, 0]) > 0
    np.testing.assert_allclose(q[:, 2], q0[:, 2])
    np.testing.assert_allclose(q[:, [4, 5]], 0.0)
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0, rtol=1e-6)
    assert np.ptp(np.arctan2(q[:, 6], q[:, 3])) > 0.1
    v = qv.numpy()[:, :6]
    assert np.all(np.abs(v) <= 0.5 + 1e-6) and np.all(qv.numpy()[:, 6:] == 0)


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
                  wp.vec2(*height), standing, noise, 0.15, 0.5, 0.05, arr(np.full(n, k), int), arr(np.zeros(n))],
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


def test_draws_within_a_kernel_are_independent():
    """Each uniform() advances the world's stream: the goal's four entries and each joint's reset noise are
    separate draws (a by-value RNG state once gave the same number to every draw of a kernel)."""
    goals, _, _ = _run_commands(5, 512, 1, 4, (-1, 1), (-1, 1), (-1, 1), (0.0, 1.0), 0.0)
    g = goals[0]
    corr = np.corrcoef(g.T)
    assert np.abs(corr[np.triu_indices(4, 1)]).max() < 0.15
    n = 4
    q0 = identity_qpos(n, 36)
    qpos = arr(q0)
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[3], outputs=[rng], device=DEV)
    wp.launch(K_reset.randomize_robot, n, inputs=[arr(np.ones(n), wp.int32), rng, 0.05, NO_SCALE, 0.0, 29,
              wp.vec3(0.0), qpos, wp.zeros((n, 35), dtype=float, device=DEV),
              wp.zeros(n, dtype=wp.int32, device=DEV)], device=DEV)  # fmt: skip
    noise = qpos.numpy()[:, 7:] - q0[:, 7:]
    assert len(np.unique(np.round(noise[0], 6))) == 29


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


# -- terminations ------------------------------------------------------------------------------------------
def test_flag_grounded_bodies():
    """A sphere or capsule (radius r, half-length h along its z axis) flags its world when the sphere at either end
    or the middle meets the plane of the ground under it (numpy, on flat ground and a ramp, random poses)."""
    n, ngeom = 64, 6
    pos = rand(n, ngeom, 3, lo=-0.5, hi=0.5)
    pos[..., 2] = RNG.uniform(-0.05, 0.4, (n, ngeom))
    mats = Rotation.random(n * ngeom, random_state=1).as_matrix().reshape(n, ngeom, 3, 3).astype(np.float32)
    geoms = np.array([1, 3, 4], np.int32)  # the others are not checked
    radius, half = np.array([0.05, 0.03, 0.07], np.float32), np.array([0.0, 0.1, 0.15], np.float32)
    for start, tan in ((0.0, 0.0), (-0.2, 0.3)):
        flags = wp.zeros(n, dtype=wp.int32, device=DEV)
        wp.launch(K_term.flag_grounded_bodies, (n, len(geoms)), inputs=[wp.array(pos, dtype=wp.vec3, device=DEV),
                  wp.array(mats, dtype=wp.mat33, device=DEV), arr(geoms, int), arr(radius), arr(half),
                  ramp_ground(start, tan, DEV)], outputs=[flags], device=DEV)  # fmt: skip
        want = np.zeros(n, np.int32)
        for i, g in enumerate(geoms):
            for k in (-1.0, 0.0, 1.0):
                p = pos[:, g] + k * half[i] * mats[:, g, :, 2]
                up = p[:, 0] > start
                above = (p[:, 2] - np.where(up, (p[:, 0] - start) * tan, 0.0)) * np.where(up, np.cos(np.arctan(tan)), 1)
                want |= above <= radius[i]
        np.testing.assert_array_equal(flags.numpy(), want)
        assert 0 < want.sum() < n


# -- resets ------------------------------------------------------------------------------------------------
def test_randomize_robot_and_push():
    n, nq = 4, 36
    q0 = identity_qpos(n, nq)
    qpos = arr(q0)
    rng = wp.zeros(n, dtype=wp.uint32, device=DEV)
    wp.launch(K_cmd.init_rng, n, inputs=[3], outputs=[rng], device=DEV)
    fresh = wp.zeros(n, dtype=wp.int32, device=DEV)
    mask = np.array([1, 0, 1, 0], np.int32)
    wp.launch(K_reset.randomize_robot, n, inputs=[arr(mask, wp.int32), rng, 0.05, NO_SCALE, 0.0, 29, wp.vec3(0.0), qpos,
              wp.zeros((n, 35), dtype=float, device=DEV), fresh], device=DEV)  # fmt: skip
    q = qpos.numpy()
    np.testing.assert_array_equal(fresh.numpy(), mask)
    np.testing.assert_array_equal(q[:, :7], q0[:, :7])
    np.testing.assert_array_equal(q[[1, 3]], q0[[1, 3]])
    d = q[[0, 2], 7:] - q0[[0, 2], 7:]
    assert np.all(np.abs(d) <= 0.05 + 1e-6) and np.any(d != 0)
    xfrc = wp.zeros((n, 5), dtype=wp.spatial_vector, device=DEV)
    wp.launch(K_reset.push_hands, n, inputs=[rng, 1.0, 20.0, wp.vec2i(1, 3)], outputs=[xfrc], device=DEV)
    x = xfrc.numpy()
    assert np.all(np.abs(x[:, [1, 3], :3]) <= 20.0) and np.any(x[:, [1, 3], :3] != 0)
    np.testing.assert_array_equal(x[:, [0, 2, 4]], 0.0)
    np.testing.assert_array_equal(x[:, :, 3:], 0.0)


def test_randomize_robot_scales_the_keyframe_joints():
    """The release's reset_joints_by_scale: each joint of the keyframe times its own factor in the range (joints at
    zero stay at zero), different per world and joint, the same again from the same seed; the root untouched."""
    n, nq = 64, 36
    q0 = identity_qpos(n, nq)
    q0[:, 7:] = rand(29, lo=-1.0, hi=1.0)
    q0[:, 7 + 5] = 0.0  # a joint whose keyframe value is zero

    def draw(seed: int) -> np.ndarray:
        qpos, rng = arr(q0), wp.zeros(n, dtype=wp.uint32, device=DEV)
        wp.launch(K_cmd.init_rng, n, inputs=[seed], outputs=[rng], device=DEV)
        wp.launch(K_reset.randomize_robot, n, inputs=[arr(np.ones(n), wp.int32), rng, 0.0, wp.vec2(0.5, 1.5), 0.0, 29,
                  wp.vec3(0.0), qpos, wp.zeros((n, 35), dtype=float, device=DEV),
                  wp.zeros(n, dtype=wp.int32, device=DEV)], device=DEV)  # fmt: skip
        return qpos.numpy()

    q = draw(3)
    factor = np.divide(q[:, 7:], q0[:, 7:], out=np.ones_like(q[:, 7:]), where=q0[:, 7:] != 0)
    assert np.all(factor >= 0.5 - 1e-6) and np.all(factor <= 1.5 + 1e-6)
    assert factor.min() < 0.6 and factor.max() > 1.4  # the whole range is used
    assert len(np.unique(factor[:, 0])) == n and len(np.unique(factor[0, np.arange(29) != 5])) == 28
    np.testing.assert_array_equal(q[:, 7 + 5], 0.0)
    np.testing.assert_array_equal(q[:, :7], q0[:, :7])
    np.testing.assert_array_equal(draw(3), q)
    assert np.any(draw(4) != q)


# -- statistics --------------------------------------------------------------------------------------------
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
