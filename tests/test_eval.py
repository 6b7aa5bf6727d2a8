"""The evaluation harness: determinism, known errors read back, the sweeps' onset detection, plots written."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cola_warp.eval import carry, sweeps
from cola_warp.eval.__main__ import main
from cola_warp.eval.wbc import PROBE_COMMANDS, PROBE_HEIGHT, evaluate_tracking, gait_probe, probe_commands, wbc_env
from cola_warp.tasks.config import PushConfig, RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.policy import load_policy, zero_policy

WBC = Path(__file__).resolve().parent.parent / "checkpoints" / "wbc" / "latest.pt"


def same(a: dict, b: dict) -> bool:
    """Equal results, NaN (a metric with nothing to average) equal to NaN."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_carry_table_is_deterministic(capsys):
    cases = carry.scenarios(("box",), ("follower",), ("flat",), ("nominal", "heavy"))
    policies = {"zeros": zero_policy}
    run = lambda: carry.evaluate(policies, {"zeros": "student"}, cases, [1, 2], 2, 0.5, "cpu")  # noqa: E731
    first, second = run(), run()
    assert same(first, second)
    table = carry.markdown(first, by_scenario=True)
    assert table.count("\n") == 1 + 1 + len(cases) and "Avg E.F." in table
    heavy = first["zeros"]["scenarios"]["box/follower/flat/heavy"]
    assert all(np.isfinite(v[0]) for v in heavy.values())


def test_carry_eval_reports_each_rollout_as_it_ends():
    cases = carry.scenarios(("box",), ("follower",), ("flat",), ("nominal", "heavy"))
    lines = []
    result = carry.evaluate({"zeros": zero_policy}, {"zeros": "student"}, cases, [1, 2], 2, 0.2, "cpu",
                            progress=lines.append)  # fmt: skip
    assert [line.split("]")[0] for line in lines] == ["[1/4", "[2/4", "[3/4", "[4/4"]
    assert "box/follower/flat/heavy seed 2" in lines[-1]
    force = result["zeros"]["scenarios"]["box/follower/flat/heavy"]["interaction_force"][0]
    said = [float(line.split("Avg E.F. ")[1].split(" N")[0]) for line in lines[2:]]
    assert np.mean(said) == pytest.approx(force, abs=0.01)


def test_carry_results_split_over_seeds_or_scenarios_merge_into_the_whole(tmp_path, capsys):
    """Evaluations of seed 1 and seed 2 apart, pooled by merge (in memory, and from --json files by the CLI), equal
    one evaluation of both seeds; so do the two scenarios run apart. A run found twice, a scenario short of a seed,
    results without runs and an unreadable file are refused."""
    cases = carry.scenarios(("box",), ("follower",), ("flat",), ("nominal", "heavy"))

    def run(scenarios, seeds):
        return carry.evaluate({"zeros": zero_policy}, {"zeros": "student"}, scenarios, seeds, 2, 0.2, "cpu")

    whole, one, two = run(cases, [1, 2]), run(cases, [1]), run(cases, [2])
    assert same(carry.merge([one, two]), whole)
    assert whole["zeros"]["seeds"] == [1, 2] and set(whole["zeros"]["runs"][cases[0].name]) == {"1", "2"}
    nominal, heavy = run(cases[:1], [1, 2]), run(cases[1:], [1, 2])
    assert same(carry.merge([nominal, heavy]), whole)
    paths = [tmp_path / "one.json", tmp_path / "two.json"]
    for path, result in zip(paths, (one, two), strict=True):
        path.write_text(json.dumps(result))
    assert main(["merge", *map(str, paths), "--json", str(tmp_path / "all.json")]) == 0
    assert same(json.loads((tmp_path / "all.json").read_text()), whole)
    assert "2 scenarios x 2 seeds, pooled from 2 results" in capsys.readouterr().out
    with pytest.raises(ValueError, match="in two of the results"):
        carry.merge([one, one])
    with pytest.raises(ValueError, match="other scenarios on"):
        carry.merge([nominal, run(cases[1:], [1])])
    with pytest.raises(ValueError, match="no per-seed runs"):
        carry.merge([{"zeros": {k: v for k, v in one["zeros"].items() if k != "runs"}}])
    (tmp_path / "bad.json").write_text("| not json")
    assert main(["merge", str(tmp_path / "bad.json")]) == 2
    assert "not a readable carry --json result" in capsys.readouterr().err


def test_carry_eval_reads_how_long_each_world_lived():
    """A limp robot (zero actions) fails within 3 s: the table's lived seconds are the mean over worlds of the steps
    up to and including each world's first ending, counted here by stepping the same env by hand; its falls and
    drops are those endings' flags."""
    case = carry.Scenario("box", "follower", "flat", "nominal")
    first = carry.carry_env(case, "student", 4, "cpu", 5, 10)
    result = carry.rollout_metrics(first, zero_policy(first), 3.0)
    env = carry.carry_env(case, "student", 4, "cpu", 5, 10)  # the same seed: the same goals
    env.reset()
    first_end, reason = np.full(4, -1), np.zeros((4, 2), dtype=bool)
    for k in range(int(round(3.0 / env.dt))):
        _, _, done, _ = env.step(torch.zeros(4, 29))
        for w in np.flatnonzero(done.numpy().astype(bool) & (first_end < 0)):
            first_end[w], reason[w] = k, env.t_failures[w, :2].numpy() == 1
    assert (first_end >= 0).all(), "the limp robots did not all fail within 3 s"
    assert result["lived_s"] == pytest.approx(np.mean(first_end + 1) * env.dt, abs=1e-6)
    assert result["lived_s"] < 3.0
    assert result["fell"] == pytest.approx(reason[:, 0].mean())
    assert result["dropped"] == pytest.approx(reason[:, 1].mean())


def test_human_lag_and_intent_made_are_the_humans_shortfall_from_the_velocity_it_means():
    """Human lag is the mean over alive steps of |applied velocity - the human's velocity| (horizontal), here from
    the support body's free joint in MJWarp's qvel and the sampled applied velocity, stepping the same env by hand;
    behind a limp robot the human falls short of what it means to walk. Intent made is, over the alive steps where
    the human means at least 0.2 m/s, its speed along the intended direction summed over the intended speed."""
    case = carry.Scenario("box", "follower", "flat", "nominal")
    first = carry.carry_env(case, "student", 4, "cpu", 3, 10)
    result = carry.rollout_metrics(first, zero_policy(first), 2.0)
    env = carry.carry_env(case, "student", 4, "cpu", 3, 10)
    env.reset()
    lags, alive, a = [], np.ones(4, dtype=bool), env.support_qvel
    made = meant = 0.0
    for _ in range(int(round(2.0 / env.dt))):
        _, _, done, _ = env.step(torch.zeros(4, 29))
        done = done.numpy().astype(bool)
        alive &= ~(done & ~env.t_truncated.numpy().astype(bool))
        intent, v_human = env.t_applied[:, :2].numpy(), env.world.qvel.numpy()[:, a : a + 2]
        lag = np.linalg.norm(intent - v_human, axis=1)
        lags += list(lag[alive & ~done])
        speed = np.linalg.norm(intent, axis=1)
        walking = alive & ~done & (speed >= 0.2)
        made += float(((v_human * intent).sum(1) / np.maximum(speed, 1e-6))[walking].sum())
        meant += float(speed[walking].sum())
    assert len(lags) > 0 and np.mean(lags) > 0.02
    assert result["human_lag"] == pytest.approx(np.mean(lags), rel=1e-4)
    assert result["human_lag"] != pytest.approx(result["lin_vel_err"], rel=0.05)
    assert meant > 0, "the human never meant to walk in this rollout"
    assert result["intent_made"] == pytest.approx(made / meant, rel=1e-3, abs=1e-4)
    assert result["intent_made"] < 0.9  # a limp robot holds the human back


def _world_yaw_rate(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """z of a free joint's angular velocity in the world: MuJoCo keeps it in the body frame, rotate it by the
    joint's quaternion (w, x, y, z)."""
    w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
    third_row = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return (third_row * qvel[:, 3:6]).sum(axis=1)


def test_slow_ang_vel_error_averages_both_yaw_rates_over_half_a_second():
    """Ang. Vel. over 0.5 s is the mean, over the steps that close a 25-step window a world lived through, of
    |mean over the window of (w_robot - w_human)|, here from both free joints' qpos and qvel in MJWarp's state (the
    angular velocity rotated out of the body frame by hand), stepping the same env by hand; averaging first reads
    less than Ang. Vel., which the same steps give (to 1e-4) as the mean of |w_robot - w_human|."""
    case = carry.Scenario("box", "follower", "flat", "nominal")
    first = carry.carry_env(case, "student", 4, "cpu", 3, 10)
    result = carry.rollout_metrics(first, zero_policy(first), 2.0)
    env = carry.carry_env(case, "student", 4, "cpu", 3, 10)
    env.reset()
    gaps, lives, alive = [], [], np.ones(4, dtype=bool)
    sq, sv = env.support_qpos, env.support_qvel
    for _ in range(int(round(2.0 / env.dt))):
        _, _, done, _ = env.step(torch.zeros(4, 29))
        done = done.numpy().astype(bool)
        alive &= ~(done & ~env.t_truncated.numpy().astype(bool))
        qpos, qvel = env.world.qpos.numpy(), env.world.qvel.numpy()
        gaps.append(
            _world_yaw_rate(qpos[:, :7], qvel[:, :6]) - _world_yaw_rate(qpos[:, sq : sq + 7], qvel[:, sv : sv + 6])
        )
        lives.append(alive & ~done)
    gaps, lives = np.array(gaps), np.array(lives)
    slow = [
        abs(gaps[t - 24 : t + 1, w].mean())
        for t in range(24, len(gaps))
        for w in range(4)
        if lives[t - 24 : t + 1, w].all()
    ]
    assert len(slow) > 40, "too few full windows: the limp robots fell too soon"
    assert result["ang_vel_err_slow"] == pytest.approx(np.mean(slow), rel=1e-3)
    assert result["ang_vel_err"] == pytest.approx(np.abs(gaps)[lives].mean(), rel=1e-4)
    assert result["ang_vel_err_slow"] < result["ang_vel_err"]


@pytest.mark.parametrize("obj", list(carry.OBJECTS))
def test_slope_scenario_starts_the_human_on_the_ramp_and_the_robot_below_it(obj):
    """At reset in the carry eval's slope scenario the ground under the human's hands (the support body) is the
    ramp's, raised (native MuJoCo's ray down onto the scene), and every robot foot collider lies before the ramp."""
    import mujoco

    env = carry.carry_env(carry.Scenario(obj, "follower", "slope", "nominal"), "student", 1, "cpu", 0, 10)
    env.reset()
    m, d = env.scene.model, mujoco.MjData(env.scene.model)
    d.qpos[:] = env.world.qpos[0].numpy()
    mujoco.mj_forward(m, d)
    hands, ramp = d.xpos[env.support_body], m.geom("slope").id
    down = mujoco.mju_rayGeom(
        d.geom_xpos[ramp],
        d.geom_xmat[ramp],
        m.geom_size[ramp],
        np.array([hands[0], hands[1], 2.0]),
        np.array([0.0, 0.0, -1.0]),
        m.geom_type[ramp],
    )
    start, tan = env.cfg.scene.slope_start, np.tan(np.radians(env.cfg.scene.slope_deg))
    assert 2.0 - down == pytest.approx((hands[0] - start) * tan, abs=1e-5) and 2.0 - down > 0.02
    feet = [g for g in range(m.ngeom) if m.geom_bodyid[g] in env.foot_bodies and m.geom_contype[g]]
    assert feet and all(d.geom_xpos[g][0] + m.geom_rbound[g] < start for g in feet)


class Holder:
    """A hand-built 'policy' that keeps the robot at its reset pose (moving it forward at `speed` once `go()` says
    so), by writing the state before each step; its actions are zeros."""

    def __init__(self, env, go=lambda: False, speed: float = 0.0):
        self.env, self.go, self.speed, self.anchor = env, go, speed, None

    def __call__(self, obs):
        w = self.env.world
        if self.anchor is None:
            self.anchor = w.qpos.clone()
        if self.go():
            self.anchor[:, 0] += self.speed * self.env.dt
        w.qpos.copy_(self.anchor)
        w.qvel.zero_()
        w.qvel[:, 0] = self.speed if self.go() else 0.0
        return torch.zeros(self.env.num_envs, 29)


def test_wbc_eval_reads_a_known_error():
    """Held at its reset pose, the robot's errors are the commands' own sizes, worked out here from the goals the
    env drew (physics at decimation 1, so that the held state barely moves within a step)."""
    env = ColaEnv(stage_config("wbc", num_envs=4, seed=3, decimation=1, pushes=PushConfig(max_force=0.0),
                               randomization=RandomizationConfig.off(), resets=ResetConfig()))  # fmt: skip
    hold, goals = Holder(env), []

    def policy(obs):
        goals.append(env.t_goal.clone())
        return hold(obs)

    result = evaluate_tracking(env, policy, seconds=1.0)
    g = torch.stack(goals)  # (steps, worlds, 4) as the policy saw them
    assert result.survival == 1.0
    assert result.lin_vel_err == pytest.approx(float(g[..., :2].norm(dim=-1).mean()), abs=0.01)
    assert result.ang_vel_err == pytest.approx(float(g[..., 2].abs().mean()), abs=0.01)
    held = hold.anchor[:, 2]
    assert result.height_err == pytest.approx(float((held - g[..., 3]).abs().mean()), abs=0.005)
    # per kind of command: each kind's error is its own commands' size (the held robot still moves a little within
    # a step: 0.1 rad/s); the shares of each partition sum to one
    kinds = result.by_command
    assert sum(kinds[k]["share"] for k in ("standing", "forward", "backward", "lateral", "turning")) == pytest.approx(1)
    assert sum(kinds[k]["share"] for k in ("height low", "height mid", "height high")) == pytest.approx(1)
    moving = g[..., :3].abs().sum(-1) > 1e-3
    turning = moving & (g[..., :3].abs().argmax(-1) == 2)
    assert kinds["turning"]["ang_vel_err"] == pytest.approx(float(g[..., 2].abs()[turning].mean()), abs=0.1)
    ahead = moving & (g[..., :3].abs().argmax(-1) == 0) & (g[..., 0] > 0)
    assert kinds["forward"]["lin_vel_err"] == pytest.approx(float(g[..., :2].norm(dim=-1)[ahead].mean()), abs=0.05)


def test_onset_force_of_a_synthetic_trace():
    t = np.arange(0, 10, 0.02)
    force = 4.0 * t
    speed = np.where(force > 18.0, 0.3, 0.0)
    speed[(force > 10) & (force < 10.3)] = 0.5  # a blip shorter than the hold time is no onset
    tr = sweeps.Trace(t, force, speed, np.zeros_like(t))
    assert sweeps.onset_force(tr) == pytest.approx(18.0, abs=0.1)
    assert sweeps.onset_force(sweeps.Trace(t, force, np.zeros_like(t), np.zeros_like(t))) is None


def test_force_ramp_detects_a_scripted_policy_starting_at_a_known_force():
    """A hand-built policy that holds the robot until the palm force reaches 15 N, then walks it forward at
    0.3 m/s: the sweep reports an onset at 15 N (to a step of the ramp)."""
    env = sweeps.sweep_env(2, "cpu", 1, 10)
    hand = env.hand_bodies[0]
    scripted = Holder(env, go=lambda: float(env.world.xfrc_applied[0, hand, 0]) * 2 >= 15.0, speed=0.3)
    onset = sweeps.onset_force(sweeps.force_ramp(env, scripted, seconds=6.0, max_force=24.0))
    assert onset == pytest.approx(15.0, abs=0.2)
    held = Holder(env)  # never moves: no onset
    assert sweeps.onset_force(sweeps.force_ramp(env, held, seconds=2.0, max_force=24.0)) is None


def test_held_force_sweep_reads_the_speed_a_held_push_leads_to():
    """The same scripted policy under forces switched on at 0.5 s and held: it stands under 10 N and walks at
    0.3 m/s under 20 N, and the sweep reads those speeds (the standing one to within what the held, limp robot
    drifts inside one step)."""
    env = sweeps.sweep_env(2, "cpu", 1, 10)
    hand = env.hand_bodies[0]
    scripted = Holder(env, go=lambda: float(env.world.xfrc_applied[0, hand, 0]) * 2 >= 15.0, speed=0.3)
    speeds = sweeps.held_force(env, scripted, forces=(10.0, 20.0), seconds=2.0, start=0.5, tail=1.0)
    assert list(speeds) == [10.0, 20.0]
    assert abs(speeds[10.0]) < 0.05 and speeds[20.0] == pytest.approx(0.3, abs=0.05)


def test_carry_sweep_human_holds_its_end_but_pushes_nothing_sideways():
    """In the carry sweep's env the human puts no horizontal force or yaw torque on the object (the support body's
    applied wrench, read back every step of a WBC rollout under a forward palm force), carries its end with a
    vertical force, and holds that end near its start height, level with the robot's palms at the keyframe."""
    env = sweeps.sweep_env(2, "cpu", 1, 10, "box", "wbc", "follower")
    start = float(env.scene.robot_end[2])
    policy, _ = load_policy(WBC, env, "student")
    wrenches, ends = [], []

    def watched(obs):
        wrenches.append(env.world.xfrc_applied[:, env.support_body].clone())
        ends.append(env.t_carry_human_end[:, 2].clone())
        return policy(obs)

    sweeps.run(env, watched, 2.0, lambda t: (10.0, 0.0, 0.0))
    w, h = torch.stack(wrenches[1:]), torch.stack(ends[1:])
    assert torch.all(w[..., 0:2] == 0) and torch.all(w[..., 5] == 0)  # force x, y; torque about z
    assert torch.all(w[..., 2] > 10.0)
    assert torch.all(env.t_applied[:, :3] == 0) and torch.allclose(env.t_applied[:, 3], torch.tensor(start))
    assert float((h - start).abs().max()) < 0.05  # a PD of 800 N/m: the end yields a few cm to the robot's pull


def test_vertical_sweep_puts_the_force_on_each_palm():
    """The paper's 10 N and 20 N are per palm: each palm's applied force reads the sweep's force, upward."""
    env = sweeps.sweep_env(1, "cpu", 1, 10, "none")
    seen = []

    def policy(obs):
        seen.append(env.world.xfrc_applied[0, list(env.hand_bodies), :3].clone())
        return torch.zeros(1, 29)

    sweeps.vertical(env, policy, forces=(10.0,), seconds=0.1)
    assert torch.allclose(seen[-1], torch.tensor([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]]))


def test_sweep_refuses_a_policy_reading_privileged_state():
    """A residual teacher reads the privileged group and is refused; a teacher-stage policy on proprioception alone
    (the vanilla-MLP baseline) is swept in the teacher's env."""
    with pytest.raises(ValueError, match="teacher reads the human's intended velocity"):
        sweeps.sweep_env(1, "cpu", 1, 10, "box", "teacher", "leader", ("policy", "privileged"))
    env = sweeps.sweep_env(1, "cpu", 1, 10, "box", "teacher", "follower", ("policy",))
    assert "privileged" in env.obs.keys() and env.cfg.mode == "follower"


def test_sweep_cli_writes_plots(tmp_path, capsys):
    from test_viz import entity_rows

    rrd = tmp_path / "sweeps.rrd"
    args = ["sweep", "--policy", f"wbc={WBC}", "--num-envs", "1", "--out", str(tmp_path), "--rrd", str(rrd)]
    assert main(args) == 0
    for name in ("force_ramp.png", "vertical.png"):
        png = tmp_path / name
        assert png.is_file() and png.stat().st_size > 10_000
    assert "pelvis" in capsys.readouterr().out
    rows = entity_rows(rrd)  # one row per policy step of each sweep (10 s ramp, 5 s per upward force)
    assert rows["/force_ramp/wbc/force"] == rows["/force_ramp/wbc/forward_speed"] == 500
    for force in ("0", "10", "20"):
        assert rows[f"/vertical/wbc/up_{force}N/pelvis_height"] > 100


def test_learning_curves(tmp_path):
    """progress.jsonl rows (some metrics missing early, as the first iterations log NaN) become one PNG; the
    smoothing is a trailing mean of the finite values; unreadable logs are one-line errors."""
    import json

    from cola_warp.eval import curves

    rng = np.random.default_rng(0)
    run = tmp_path / "wbc"
    run.mkdir()
    rows = [{"it": i, "reward": float(i) + rng.normal(), "episode_length": 10.0 * i, "terrain_level": 0.01 * i,
             "metric_lin_vel_err": float("nan") if i < 3 else 1.0 / i} for i in range(1, 60)]  # fmt: skip
    rows[5] |= {"episode_length": float("nan"), "metric_lin_vel_err": 0.0}  # no episode ended: zeros are not data
    (run / "progress.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    got = curves.read_progress(run)
    np.testing.assert_array_equal(got["it"], np.arange(1, 60))
    assert np.isnan(got["metric_lin_vel_err"][5]) and np.isnan(got["terrain_level"][5]) and got["reward"][5] > 0
    x = got["metric_lin_vel_err"]
    smooth = curves.trailing_mean(x, 5)
    for i in range(len(x)):
        window = x[max(0, i - 4) : i + 1]
        finite = window[np.isfinite(window)]
        assert (np.isnan(smooth[i]) and finite.size == 0) or smooth[i] == pytest.approx(finite.mean())
    yaw = np.array([0.5, 0.5, 0.1, 0.5, 0.1, 0.1, 0.1])
    timed = {"it": np.arange(1, 8.0), "time": 100.0 + 2 * np.arange(7.0), "metric_lin_vel_err": np.full(7, 0.1),
             "metric_ang_vel_err": yaw, "metric_height_err": np.zeros(7)}  # fmt: skip
    assert curves.first_meeting(timed, curves.STAGE1_GOALS, smooth=1) == (3, 4.0)
    assert curves.first_meeting(timed, curves.STAGE1_GOALS, smooth=2) == (6, 10.0)  # means (0.5+0.1)/2 fail
    assert curves.first_meeting(got, curves.STAGE1_GOALS) is None  # no yaw or height metric logged
    # a resume: long episodes tracking badly, then a few iterations whose ended episodes lasted 10 steps (worlds that
    # began near their episode's end) and tracked well in them: not a meeting, though their plain mean passes
    err = np.array([0.5] * 6 + [0.0] * 3 + [0.5] * 6)
    resumed = {"it": np.arange(1, 16.0), "time": np.arange(15.0), "metric_lin_vel_err": err, "metric_ang_vel_err": err,
               "metric_height_err": np.zeros(15), "episode_length": np.where(err == 0.0, 10.0, 900.0)}  # fmt: skip
    assert curves.trailing_mean(err, 4)[8] == 0.125  # within the yaw and linear goals
    assert curves.first_meeting(resumed, curves.STAGE1_GOALS, smooth=4) is None
    assert curves.first_meeting(resumed | {"episode_length": np.full(15, 900.0)}, curves.STAGE1_GOALS, smooth=4) == (
        9, 8.0)  # fmt: skip
    assert curves.first_meeting(timed, curves.STAGE1_GOALS, smooth=8) is None  # the window is never full
    out = tmp_path / "curves.png"
    assert main(["curves", "--run", f"wbc={run}", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert curves.plot_curves({"wbc": got}, str(tmp_path / "b.png")) == [
        "reward", "episode_length", "metric_lin_vel_err", "terrain_level"]  # fmt: skip
    (tmp_path / "empty.jsonl").write_text("")
    (tmp_path / "text.jsonl").write_text("not json\n")
    for bad in ("empty.jsonl", "text.jsonl", "missing"):
        with pytest.raises(ValueError):
            curves.read_progress(tmp_path / bad)


def test_curves_keep_each_runs_colour_in_every_panel(tmp_path, monkeypatch):
    """A teacher logs no distillation loss and a student does: the student's line has the same colour in the loss
    panel as in the reward panel (the loss panel is not coloured by its own order of lines), and so has the legend."""
    import matplotlib.pyplot as plt

    from cola_warp.eval import curves

    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    it = np.arange(1, 31.0)
    teacher = {"it": it, "reward": np.linspace(0, 1, 30)}
    student = {"it": it, "reward": np.linspace(1, 0, 30), "loss_behavior": np.linspace(2, 0, 30)}
    assert curves.plot_curves({"teacher": teacher, "student": student}, str(tmp_path / "c.png")) == [
        "reward", "loss_behavior"]  # fmt: skip
    axes = [ax for ax in figures[0].axes if ax.lines]
    colour = {line.get_label(): line.get_color() for line in axes[0].lines}
    assert colour["teacher"] != colour["student"]
    assert [line.get_color() for line in axes[1].lines] == [colour["student"]]
    legend = figures[0].axes[-1].get_legend() or figures[0].legends[0]
    assert [h.get_color() for h in legend.legend_handles] == [colour["teacher"], colour["student"]]
    plt.close(figures[0])


def test_gait_probe_reads_a_lifted_leg_and_a_held_velocity():
    """The probe's env only ever commands its fixed command. A robot whose left hip pitches -0.8 rad and knee bends
    1.2 rad stands on its right foot for the first 0.4 s (before it tips): single stance on every counted step and
    the left foot's lowest point over 2 cm off the floor; set down again after 0.16 s, that foot lands once in the
    0.5 s counted (one touchdown per world in 0.5 s: a cadence of 2 steps/s); held still it neither lifts a foot,
    lands one nor moves (no swing to time); held moving forward at 0.3 m/s it reads 0.3 m/s."""
    env = wbc_env(2, "cpu", seed=0, commands=probe_commands((0.6, 0.0, 0.0)))
    lift = torch.zeros(2, 29)
    for joint, delta in (("left_hip_pitch_joint", -0.8), ("left_knee_joint", 1.2)):
        j = env.joint_names.index(joint)
        lift[:, j] = delta / float(env.action_scale[j])
    r = gait_probe(env, lambda obs: lift, seconds=0.4, settle=0.2)
    assert torch.allclose(env.t_goal, torch.tensor([0.6, 0.0, 0.0, PROBE_HEIGHT]).expand(2, 4))
    assert r.single_stance == 1.0 and 0.02 < r.foot_lift < 0.25 and r.falls == 0
    held = gait_probe(env, Holder(env), seconds=1.0, settle=0.2)
    assert held.single_stance == 0.0 and held.foot_lift < 0.005 and abs(held.vx) < 0.02 and held.cadence == 0.0
    moving = Holder(env, go=lambda: True, speed=0.3)
    assert gait_probe(env, moving, seconds=1.0, settle=0.2).vx == pytest.approx(0.3, abs=0.01)
    steps = iter(range(10**6))
    one_step = gait_probe(env, lambda obs: lift if next(steps) < 8 else 0.0 * lift, seconds=0.6, settle=0.1)
    assert one_step.cadence == pytest.approx(2.0) and one_step.falls == 0
    assert 0.1 < one_step.swing < 0.2  # the leg was held up for 8 steps (0.16 s)
    assert held.swing == 0.0


def test_wbc_cli_probe_writes_every_fixed_command(tmp_path, capsys):
    out = tmp_path / "wbc.json"
    assert main(["wbc", "--checkpoint", str(WBC), "--num-envs", "2", "--seconds", "0.2", "--probe",
                 "--json", str(out)]) == 0  # fmt: skip
    probe = json.loads(out.read_text())["probe"]
    assert list(probe) == list(PROBE_COMMANDS)
    assert all(0.0 <= r["single_stance"] <= 1.0 and r["falls"] >= 0 for r in probe.values())
    assert "| fixed command |" in capsys.readouterr().out


def test_wbc_cli_defaults_to_the_shipped_policy(capsys, monkeypatch):
    """Without --checkpoint `eval wbc` runs the package's stage-1 export, and says so; with none shipped it asks
    for one."""
    import cola_warp.eval.__main__ as cli

    assert main(["wbc", "--num-envs", "1", "--seconds", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "the shipped" in out and "wbc.onnx" in out
    monkeypatch.setattr(cli, "shipped_policy", lambda stage, mode="leader": None)
    assert main(["wbc", "--num-envs", "1", "--seconds", "0.1"]) == 2
    assert "--checkpoint" in capsys.readouterr().err


def test_carry_cli_names_a_missing_or_foreign_policy_file(tmp_path, capsys):
    assert main(["carry", "--policy", f"x={tmp_path / 'none.onnx'}", "--seconds", "0.1"]) == 2
    assert f"--policy x: no file at {tmp_path / 'none.onnx'}" in capsys.readouterr().err
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    assert main(["carry", "--policy", f"y={foreign}", "--seconds", "0.1"]) == 2
    assert "no layout recorded" in capsys.readouterr().err


def test_eval_cli_refuses_a_name_or_seed_given_twice_and_a_rollout_shorter_than_a_step(tmp_path, capsys):
    """Two policies under one name would share a row (the second replacing the first), a repeated seed would
    narrow the spread, and a rollout shorter than one control step measures nothing (its table would read zeros)."""
    onnx = Path(__file__).resolve().parent.parent / "cola_warp" / "policies" / "student_leader.onnx"
    assert main(["carry", "--policy", f"a={onnx}", "--policy", f"a={onnx}", "--seconds", "0.1"]) == 2
    assert "--policy a is given twice" in capsys.readouterr().err
    assert main(["curves", "--run", f"r={tmp_path}", "--run", f"r={tmp_path}"]) == 2
    assert "--run r is given twice" in capsys.readouterr().err
    assert main(["carry", "--policy", f"a={onnx}", "--seeds", "1", "2", "1"]) == 2
    assert "--seeds 1 2 1 repeats a seed" in capsys.readouterr().err
    case = carry.Scenario("box", "leader", "flat", "nominal")
    env = carry.carry_env(case, "student", 1, "cpu", 1, 10)
    with pytest.raises(ValueError, match="shorter than one control step"):
        carry.rollout_metrics(env, zero_policy(env), 0.4 * env.dt)
    assert carry.rollout_metrics(env, zero_policy(env), env.dt)["lived_s"] == pytest.approx(env.dt)
