"""CPU smoke tests of the three stages: 2 iterations on 4 envs each, chained; resume; export; mismatches."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from cola_warp.train.__main__ import main
from cola_warp.train.checkpoints import latest

COMMON = ["--num-envs", "4", "--device", "cpu", "--max-iterations", "2", "--save-interval", "1"]


@pytest.fixture(scope="module")
def chain(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    runs = {s: root / s for s in ("wbc", "teacher", "student")}
    assert main(["wbc", *COMMON, "--run-dir", str(runs["wbc"])]) == 0
    assert main(["teacher", *COMMON, "--run-dir", str(runs["teacher"]), "--base", str(latest(runs["wbc"]))]) == 0
    assert main(["student", *COMMON, "--run-dir", str(runs["student"]), "--base", str(latest(runs["teacher"]))]) == 0
    return runs


def test_each_stage_writes_checkpoints_and_logs(chain):
    for stage, run in chain.items():
        ckpt = torch.load(latest(run), weights_only=False)
        assert ckpt["infos"]["layout"]["stage"] == stage
        assert ckpt["iter"] == 1
        assert (run / "config.json").exists()
        rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
        assert [r["it"] for r in rows] == [1, 2]
        assert rows[0]["time"] <= rows[1]["time"] and rows[1]["steps_per_s"] > 0
        losses = ("behavior",) if stage == "student" else ("value", "surrogate", "entropy")
        for row in rows:  # rsl-rl's update losses, one key each
            assert sorted(k for k in row if k.startswith("loss_")) == sorted(f"loss_{k}" for k in losses)
            assert all(np.isfinite(row[f"loss_{k}"]) for k in losses)
        if stage == "student":
            assert all(r["loss_behavior"] >= 0 for r in rows)


def test_wbc_trains_on_the_tiled_terrain(tmp_path, capsys):
    run = tmp_path / "rough"
    assert main(["wbc", *COMMON, "--terrain", "rough", "--run-dir", str(run)]) == 0
    assert "terrain_level=" in capsys.readouterr().out
    rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
    assert all(0.0 <= r["terrain_level"] <= 9.0 for r in rows)


def test_fixed_learning_rate_is_kept_and_logged(chain, tmp_path):
    """--lr-schedule fixed trains at --learning-rate throughout; every progress row logs the rate (the adaptive
    chain run's too, within rsl-rl's bounds)."""
    run = tmp_path / "fixed"
    assert main(["wbc", *COMMON, "--lr-schedule", "fixed", "--learning-rate", "3e-4", "--run-dir", str(run)]) == 0
    rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
    assert [r["learning_rate"] for r in rows] == pytest.approx([3e-4, 3e-4])
    adaptive = [json.loads(line) for line in (chain["wbc"] / "progress.jsonl").read_text().splitlines()]
    assert all(1e-5 <= r["learning_rate"] <= 1e-2 for r in adaptive)


def test_rate_floor_watch_warns_once_per_stay_at_the_floor():
    """A KL-adaptive rate that sits at rsl-rl's 1e-5 floor means PPO barely updates (the CPU teacher continuations
    stayed there for all of their 186-569 iterations): the watch says so on the patience-th iteration in a row, once per
    stay, and counts again after the rate has left the floor."""
    from cola_warp.train.runner import RateFloorWatch

    watch = RateFloorWatch(patience=3)
    notes = [watch.update(r) for r in (1e-5, 1e-5, 1e-5, 1e-5, 1.5e-5, 1e-5, 1e-5, 1e-5)]
    assert [n is not None for n in notes] == [False, False, True, False, False, False, False, True]
    assert "1e-05 floor for 3 iterations" in notes[2] and "--lr-schedule fixed" in notes[2]
    above = RateFloorWatch(patience=2)
    assert all(above.update(r) is None for r in (2e-5, 1e-3, 2e-5, 1e-3))


def test_episodes_start_at_random_steps(tmp_path, monkeypatch):
    """As in the release, training starts every world at a random step of its episode (uniform over the episode):
    the worlds' step counters differ, so their timeouts do not all come in the same step; the episode statistics
    count from that step and the terrain curriculum leaves such an episode's level alone."""
    import cola_warp.train.runner as runner_module
    from cola_warp.train.stages import TrainArgs

    built = {}
    build = runner_module.build

    def keep(*args, **kwargs):
        built["runner"], built["env"] = build(*args, **kwargs)
        return built["runner"], built["env"]

    monkeypatch.setattr(runner_module, "build", keep)
    runner_module.train(TrainArgs(stage="wbc", num_envs=16, device="cpu", max_iterations=1), tmp_path / "run")
    steps = built["env"].t_step.tolist()
    assert len(set(steps)) > 8 and max(steps) <= built["env"].max_episode_length, steps
    # each world's episode began at its random step (or at 0 after a reset), so it has lived one rollout's steps
    lived = (built["env"].t_step - built["env"].t_start_step).tolist()
    starts = built["env"].t_start_step.tolist()
    assert all(n == 24 or s == 0 for n, s in zip(lived, starts, strict=True)), (lived, starts)
    assert len(set(starts)) > 8


def test_max_seconds_stops_saves_and_resumes(tmp_path, capsys):
    """--max-seconds ends training after the iteration that passes it, with that iteration saved (a job's wall
    limit no longer costs the iterations since the last save), and the run resumes from there."""
    from cola_warp.train.checkpoints import read

    run = tmp_path / "timed"
    assert main(["wbc", *COMMON, "--max-iterations", "50", "--max-seconds", "1e-6", "--run-dir", str(run)]) == 0
    assert "stopped at iteration 1 of 50: --max-seconds 1e-06 reached" in capsys.readouterr().out
    assert read(latest(run))["iter"] == 0
    assert main(["wbc", *COMMON, "--max-iterations", "3", "--resume", str(latest(run)), "--run-dir", str(run)]) == 0
    rows = [json.loads(line)["it"] for line in (run / "progress.jsonl").read_text().splitlines()]
    assert rows == [1, 2, 3] and read(latest(run))["iter"] == 2


def test_resume_trains_at_this_runs_fixed_rate(chain, tmp_path, capsys):
    """Adam's saved state carries the rate its run trained at; a resume under a fixed rate trains at this run's
    --learning-rate instead (PPO after an adaptive run, and distillation), and says that it changed."""
    for stage in ("wbc", "student"):
        saved = torch.load(latest(chain[stage]), weights_only=False)["optimizer_state_dict"]["param_groups"][0]["lr"]
        run = tmp_path / stage
        fixed = ["--lr-schedule", "fixed"] if stage == "wbc" else []
        base = ["--base", str(latest(chain["teacher"]))] if stage == "student" else []
        args = [stage, *COMMON, "--max-iterations", "4", *fixed, "--learning-rate", "2e-4", *base]
        assert main([*args, "--run-dir", str(run), "--resume", str(latest(chain[stage]))]) == 0
        assert f"trained at a rate of {saved:g}: this run's is 0.0002" in capsys.readouterr().out
        rows = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
        assert [(r["it"], r["learning_rate"]) for r in rows] == [(3, pytest.approx(2e-4)), (4, pytest.approx(2e-4))]
        ckpt = torch.load(latest(run), weights_only=False)
        assert ckpt["optimizer_state_dict"]["param_groups"][0]["lr"] == pytest.approx(2e-4)


def test_resume_continues_iterations(chain, tmp_path):
    """--max-iterations is the run's total: resuming model_0 of a 2-iteration run does iteration 1 only, and the
    progress rows after the checkpoint are replaced, not repeated."""
    run = tmp_path / "wbc"
    assert main(["wbc", *COMMON, "--run-dir", str(run)]) == 0
    assert main(["wbc", *COMMON, "--run-dir", str(run), "--resume", str(run / "model_0.pt")]) == 0
    assert torch.load(latest(run), weights_only=False)["iter"] == 1
    rows = [json.loads(line)["it"] for line in (run / "progress.jsonl").read_text().splitlines()]
    assert rows == [1, 2]


def test_resume_with_another_world_count(chain, tmp_path, capsys):
    """A 4-world checkpoint resumes in a 2-world run (as a GPU run resumes on a CPU): the weights go on, the worlds'
    random streams start from the new run's seed, and the run says so."""
    run = tmp_path / "wbc"
    args = [*COMMON, "--num-envs", "2", "--max-iterations", "3"]
    assert main(["wbc", *args, "--run-dir", str(run), "--resume", str(latest(chain["wbc"]))]) == 0
    assert "saved with 4 worlds, this run has 2" in capsys.readouterr().out
    assert torch.load(latest(run), weights_only=False)["iter"] == 2


def test_kill_and_resume(tmp_path):
    """SIGKILL mid-run, resume from the newest checkpoint: every checkpoint loads, the count goes on, and
    progress.jsonl holds each iteration once, in order."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from cola_warp.train.checkpoints import read

    run = tmp_path / "wbc"
    args = ["wbc", "--num-envs", "4", "--device", "cpu", "--save-interval", "2", "--run-dir", str(run)]
    proc = subprocess.Popen([sys.executable, "-m", "cola_warp.train", *args, "--max-iterations", "200"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 300
    while not (run / "model_6.pt").exists():
        assert proc.poll() is None and time.monotonic() < deadline, "the run ended or stalled before model_6"
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    newest = latest(run)
    killed_at = read(newest)["iter"]
    assert main([*args, "--max-iterations", str(killed_at + 4), "--resume", str(newest)]) == 0
    for ckpt in run.glob("model_*.pt"):
        assert "actor_state_dict" in read(ckpt), ckpt
    assert read(latest(run))["iter"] == killed_at + 3
    rows = [json.loads(line)["it"] for line in (run / "progress.jsonl").read_text().splitlines()]
    assert rows == list(range(1, killed_at + 5))


def test_slim_resume_does_not_jump_the_policy(chain, tmp_path):
    """Adam's moments restart at zero on a slim resume, so its first steps are sign steps of the full rate: at the
    configured 1e-3 they moved the 3900 policy by a KL of 11 in the first iteration (it fell within 16 steps for the
    next 30 iterations; here, without the restart, up to 3.2). The adaptive rate restarts at rsl-rl's floor instead
    and climbs: every mini-batch's KL to the rollout policy stays within the band the schedule works in (it lowers
    the rate above twice the desired 0.01, so it overshoots that a little, never by a jump)."""
    from cola_warp.train.checkpoints import slim
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    path = slim(latest(chain["wbc"]), tmp_path / "slim.pt")
    runner, _ = build(TrainArgs(stage="wbc", num_envs=4, device="cpu", max_iterations=100), None)
    runner.load_resume(str(path))
    assert runner.rate_watch is not None  # the adaptive schedule's floor is watched
    alg, kls, rates = runner.alg, [], []
    measure = alg.actor.get_kl_divergence

    def kl(old, new):
        out = measure(old, new)
        kls.append(float(out.mean()))
        rates.append(alg.learning_rate)
        return out

    alg.actor.get_kl_divergence = kl
    runner.learn(1)
    assert rates[0] == pytest.approx(1e-5)
    assert len(kls) == 20 and max(kls) < 0.1, kls


def test_resume_keeps_the_terrain_curriculum(tmp_path, capsys):
    """Checkpoints carry every world's terrain level: a resume puts each world back on its level's tile (chunked
    runs restarted every world at level 0 before), and a run of another size draws its levels from the saved."""
    from cola_warp.train.checkpoints import read, slim
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    args = TrainArgs(stage="wbc", terrain="tiles", num_envs=4, device="cpu", max_iterations=100)
    runner, env = build(args, None)
    levels = [3, 0, 5, 1]
    env.set_terrain_levels(np.array(levels))
    runner.save(str(tmp_path / "full.pt"))
    path = slim(tmp_path / "full.pt", tmp_path / "slim.pt")
    assert read(path)["infos"]["terrain_levels"].tolist() == levels
    resumed, env2 = build(args, None)
    resumed.load_resume(str(path))
    assert env2.t_level.tolist() == levels
    grid = env2.scene.grid
    for w, level in enumerate(levels):
        centre = grid.tile_center(level, w % len(grid.types))
        assert np.linalg.norm(env2.world.qpos[w].numpy()[:2] - centre) < 0.5 * grid.tile_size
    bigger, env3 = build(replace(args, num_envs=6), None)
    bigger.load_resume(str(path))
    assert set(env3.t_level.tolist()) <= set(levels)
    assert "6 worlds draw their terrain levels from the 4 saved" in capsys.readouterr().out


@pytest.mark.parametrize("stage", ["wbc", "student"])
def test_resume_from_a_slim_checkpoint(chain, tmp_path, stage, capsys):
    """A checkpoint without optimizer moments (as kept in git) resumes: weights and iteration continue."""
    slim, source = tmp_path / "slim.pt", latest(chain[stage])
    assert main(["slim", str(source), "--out", str(slim)]) == 0
    assert "optimizer_state_dict" not in torch.load(slim, weights_only=False)
    extra = ["--base", str(latest(chain["teacher"]))] if stage == "student" else []
    run = tmp_path / "run"
    total = str(torch.load(source, weights_only=False)["iter"] + 3)  # two more iterations
    assert main([stage, *COMMON, "--max-iterations", total, "--run-dir", str(run), "--resume", str(slim), *extra]) == 0
    assert "no optimizer moments" in capsys.readouterr().out
    assert torch.load(latest(run), weights_only=False)["iter"] == torch.load(source, weights_only=False)["iter"] + 2


def test_fingerprint_names_a_state_dict_by_its_values():
    from cola_warp.train.checkpoints import fingerprint

    rng = np.random.default_rng(0)
    state = {"b": torch.tensor(rng.normal(size=(3, 2)), dtype=torch.float32), "a": torch.arange(4)}
    same = {"a": torch.arange(4), "b": state["b"].clone()}
    assert fingerprint(state) == fingerprint(same) and len(fingerprint(state)) == 16
    nudged = {**same, "b": same["b"].clone()}
    nudged["b"][1, 0] = torch.nextafter(nudged["b"][1, 0], torch.tensor(1e9))  # one float, one ulp
    assert fingerprint(nudged) != fingerprint(state)
    assert fingerprint({"c": state["b"], "a": state["a"]}) != fingerprint(state)  # names count too


def test_slim_student_leaves_its_teacher_to_the_base(chain, tmp_path, capsys):
    """A student's slim checkpoint holds no copy of its frozen teacher (half its size; `--base` holds the teacher),
    only its fingerprint. A resume takes the student from the file and the teacher from `--base`; under another
    teacher it says so; the export of the slim file acts as the full one's."""
    from cola_warp.train.checkpoints import TEACHER_KEY, fingerprint, read, slim

    full = read(latest(chain["student"]))
    path = slim(latest(chain["student"]), tmp_path / "slim.pt")
    kept = read(path)
    assert TEACHER_KEY not in kept and "student_state_dict" in kept
    assert kept["infos"]["teacher_fingerprint"] == fingerprint(full[TEACHER_KEY])
    assert path.stat().st_size < 0.6 * latest(chain["student"]).stat().st_size

    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    args = TrainArgs(stage="student", num_envs=4, device="cpu", max_iterations=100, base=str(latest(chain["teacher"])))
    runner, _ = build(args, None)
    runner.load_resume(str(path))
    state = runner.alg.save()
    for name, value in full["student_state_dict"].items():
        torch.testing.assert_close(state["student_state_dict"][name], value, rtol=0, atol=0)
    assert fingerprint(state[TEACHER_KEY]) == kept["infos"]["teacher_fingerprint"]
    assert "distilled from teacher" not in capsys.readouterr().out

    other = read(latest(chain["teacher"]))
    other["actor_state_dict"]["mlp.0.bias"] = other["actor_state_dict"]["mlp.0.bias"] + 0.1
    torch.save(other, tmp_path / "other_teacher.pt")
    runner, _ = build(replace(args, base=str(tmp_path / "other_teacher.pt")), None)
    runner.load_resume(str(path))
    assert f"distilled from teacher {kept['infos']['teacher_fingerprint']}" in capsys.readouterr().out

    (tmp_path / "config.json").write_text((chain["student"] / "config.json").read_text())  # export reads it
    for name, source in (("full", latest(chain["student"])), ("slim", path)):
        assert main(["export", str(source), "--out", str(tmp_path / name)]) == 0
    width = sum(json.loads((tmp_path / "full" / "policy.json").read_text())["obs_dims"].values())
    x = torch.randn(3, width)
    full_jit, slim_jit = (torch.jit.load(str(tmp_path / n / "policy.pt")) for n in ("full", "slim"))
    torch.testing.assert_close(slim_jit(x), full_jit(x), rtol=0, atol=0)


def test_resumed_teacher_keeps_its_own_base_and_says_so(chain, tmp_path, capsys):
    """The residual teacher's frozen stage-1 base is part of its checkpoint: a resume under another `--base` goes on
    with the checkpoint's base (its residual was trained on it) and prints a line naming both; under the same
    base it prints none."""
    from cola_warp.train.checkpoints import read
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    wbc = read(latest(chain["wbc"]))["actor_state_dict"]
    args = TrainArgs(stage="teacher", num_envs=4, device="cpu", max_iterations=100, base=str(latest(chain["wbc"])))
    runner, _ = build(args, None)
    runner.load_resume(str(latest(chain["teacher"])))
    assert "carries its own stage-1 base" not in capsys.readouterr().out

    other = read(latest(chain["wbc"]))
    other["actor_state_dict"]["mlp.0.bias"] = other["actor_state_dict"]["mlp.0.bias"] + 0.1
    torch.save(other, tmp_path / "other_wbc.pt")
    runner, _ = build(replace(args, base=str(tmp_path / "other_wbc.pt")), None)
    built = runner.alg.actor.base.state_dict()["mlp.0.bias"]
    torch.testing.assert_close(built, other["actor_state_dict"]["mlp.0.bias"])  # --base built the network
    runner.load_resume(str(latest(chain["teacher"])))
    out = capsys.readouterr().out
    assert "carries its own stage-1 base" in out and "other_wbc.pt" in out
    for name, value in wbc.items():  # the base the teacher was trained on, not the new file's
        torch.testing.assert_close(runner.alg.actor.base.state_dict()[name], value, rtol=0, atol=0)


def test_teacher_checkpoint_is_refused_as_wbc_base(chain, tmp_path, capsys):
    base = latest(chain["teacher"])
    assert main(["teacher", *COMMON, "--run-dir", str(tmp_path), "--base", str(base)]) == 2
    assert "needs a 'wbc' one" in capsys.readouterr().err


def test_resume_with_other_history_names_the_mismatch(chain, tmp_path, capsys):
    args = ["wbc", *COMMON, "--history", "5", "--run-dir", str(tmp_path), "--resume", str(latest(chain["wbc"]))]
    assert main(args) == 2
    assert "history" in capsys.readouterr().err


def _resume_widened(args, old: Path, note: str, steps: int, capsys):
    """A run of `args` resumed from `old`, whose loader says `note` (its inputs widened), and `old`'s own actor, which
    has driven the run's env `steps` steps: (runner, env, that actor)."""
    from cola_warp.train.runner import build
    from cola_warp.viz.policy import load_actor

    runner, env = build(args, None)
    runner.load_resume(str(old))
    assert note in capsys.readouterr().out
    before = load_actor(old, env, args.stage)
    with torch.inference_mode():
        for _ in range(steps):
            env.step(before(env.obs))
    return runner, env, before


def test_teacher_reads_critic_resumes_unchanged_then_trains_exports_and_distils(chain, tmp_path, capsys):
    """--teacher-reads-critic resumed from a teacher that did not read the critic group: the new inputs start at
    zero weight, so the actions are the checkpoint's on the same observations (the critic group nonzero), and those
    columns' normalizer is the critic's. The run then trains, its export runs in the teacher env, and its student is
    distilled on the critic group too. Resumed without the flag, its checkpoint is refused by name."""
    from cola_warp.train.stages import TrainArgs
    from cola_warp.viz.policy import load_policy

    old, wbc = latest(chain["teacher"]), str(latest(chain["wbc"]))
    args = TrainArgs(stage="teacher", num_envs=4, device="cpu", base=wbc, teacher_reads_critic=True)
    runner, env, before = _resume_widened(args, old, "did not read the critic group", 5, capsys)
    assert env.obs["critic"].abs().max() > 0
    actor = runner.alg.get_policy().eval()
    with torch.no_grad():
        torch.testing.assert_close(actor(env.obs), before(env.obs))
    width = env.observation_dims["critic"]
    weights, saved = actor.state_dict(), torch.load(old, weights_only=False)
    assert weights["mlp.0.weight"].shape[1] == saved["actor_state_dict"]["mlp.0.weight"].shape[1] + width
    assert weights["mlp.0.weight"][:, -width:].abs().max() == 0
    torch.testing.assert_close(weights["obs_normalizer._mean"][:, -width:],
                               saved["critic_state_dict"]["obs_normalizer._mean"][:, -width:])  # fmt: skip

    teacher, student = tmp_path / "teacher", tmp_path / "student"
    args = [*COMMON, "--max-iterations", "3", "--base", wbc, "--run-dir", str(teacher), "--resume", str(old)]
    assert main(["teacher", *args, "--teacher-reads-critic"]) == 0
    ckpt = torch.load(latest(teacher), weights_only=False)
    assert ckpt["infos"]["actor_obs_groups"] == ["policy", "privileged", "critic"] and ckpt["iter"] == 2
    assert main(["export", str(latest(teacher)), "--out", str(tmp_path), "--name", "t"]) == 0
    policy, _ = load_policy(tmp_path / "t.onnx", env, "teacher")
    assert tuple(policy(env.obs).shape) == (4, 29)
    assert main(["student", *COMMON, "--run-dir", str(student), "--base", str(latest(teacher))]) == 0
    config = json.loads((student / "config.json").read_text())
    assert config["runner"]["obs_groups"]["teacher"] == ["teacher_policy", "teacher_privileged", "critic"]

    again = [*COMMON, "--max-iterations", "4", "--base", wbc, "--run-dir", str(tmp_path / "again")]
    assert main(["teacher", *again, "--resume", str(latest(teacher))]) == 2
    assert "pass --teacher-reads-critic" in capsys.readouterr().err


def test_gait_clock_resumes_stage1_unchanged_then_trains_exports_and_evaluates(chain, tmp_path, capsys):
    """--gait-period resumed from a stage 1 without a clock: the clock's inputs start at zero weight in the actor
    and the critic, so the actions and values are the checkpoint's on the same observations (the clock nonzero),
    and their normalizer is that of sin and cos of a uniform phase. The run trains under gait_contact and records
    its period; its ONNX export carries it, gives the checkpoint's actions on [policy, gait], and `eval wbc` and `viz`
    build the clock from it. Resumed without the clock, it is refused by name."""
    from rsl_rl.models import MLPModel

    from cola_warp.eval.__main__ import main as eval_main
    from cola_warp.train.stages import HIDDEN, TrainArgs
    from cola_warp.viz.cli import main as viz_main
    from cola_warp.viz.policy import checkpoint_layout, load_policy

    old = latest(chain["wbc"])
    args = TrainArgs(stage="wbc", num_envs=4, device="cpu", gait_period=0.8)
    runner, env, before = _resume_widened(args, old, "had no gait clock", 7, capsys)
    assert env.obs["gait"].abs().min() > 0
    saved = torch.load(old, weights_only=False)
    actor, critic = runner.alg.get_policy().eval(), runner.alg.critic.eval()
    old_critic = MLPModel(env.obs, {"critic": ["policy", "critic"]}, "critic", 1, HIDDEN, obs_normalization=True)
    old_critic.load_state_dict(saved["critic_state_dict"])
    with torch.no_grad():
        torch.testing.assert_close(actor(env.obs), before(env.obs))
        torch.testing.assert_close(critic(env.obs), old_critic.eval()(env.obs))
    for part in ("actor_state_dict", "critic_state_dict"):
        weights = (actor if part == "actor_state_dict" else critic).state_dict()
        assert weights["mlp.0.weight"].shape[1] == saved[part]["mlp.0.weight"].shape[1] + 2
        assert weights["mlp.0.weight"][:, -2:].abs().max() == 0
        torch.testing.assert_close(weights["obs_normalizer._var"][:, -2:], torch.full((1, 2), 0.5))

    run = tmp_path / "gait"
    args = [*COMMON, "--max-iterations", "3", "--gait-period", "0.8", "--reward", "gait_contact=1.0"]
    assert main(["wbc", *args, "--run-dir", str(run), "--resume", str(old)]) == 0
    ckpt = torch.load(latest(run), weights_only=False)
    assert ckpt["infos"]["actor_obs_groups"] == ["policy", "gait"] and ckpt["infos"]["layout"]["gait_period"] == 0.8
    assert main(["export", str(latest(run)), "--out", str(tmp_path), "--name", "g"]) == 0
    assert checkpoint_layout(tmp_path / "g.onnx")["gait_period"] == 0.8
    assert main(["replay", "--onnx", str(tmp_path / "g.onnx")]) == 2
    assert "reads a gait clock" in capsys.readouterr().err
    onnx_policy, _ = load_policy(tmp_path / "g.onnx", env, "wbc")
    pt_policy, _ = load_policy(latest(run), env, "wbc")
    np.testing.assert_allclose(onnx_policy(env.obs).numpy(), pt_policy(env.obs).numpy(), atol=1e-5)
    capsys.readouterr()
    assert eval_main(["wbc", "--checkpoint", str(tmp_path / "g.onnx"), "--num-envs", "2", "--seconds", "0.1"]) == 0
    rrd = tmp_path / "g.rrd"
    assert viz_main(["--checkpoint", str(tmp_path / "g.onnx"), "--seconds", "0.04", "--save", str(rrd)]) == 0
    assert rrd.stat().st_size > 0

    assert main(["wbc", *COMMON, "--max-iterations", "4", "--run-dir", str(tmp_path / "x"),
                 "--resume", str(latest(run))]) == 2  # fmt: skip
    assert "gait period is 0.8 s, this run has 0 s" in capsys.readouterr().err


@pytest.fixture(scope="module")
def gait_chain(chain, tmp_path_factory) -> dict[str, Path]:
    """Stage 1 on a gait clock (resumed from the chain's), its teacher and its student, 2 iterations each."""
    root = tmp_path_factory.mktemp("gait")
    runs = {s: root / s for s in ("wbc", "teacher", "student")}
    wbc = [*COMMON, "--max-iterations", "3", "--gait-period", "0.8", "--reward", "gait_contact=1.0"]
    assert main(["wbc", *wbc, "--run-dir", str(runs["wbc"]), "--resume", str(latest(chain["wbc"]))]) == 0
    assert main(["teacher", *COMMON, "--run-dir", str(runs["teacher"]), "--base", str(latest(runs["wbc"]))]) == 0
    assert main(["student", *COMMON, "--run-dir", str(runs["student"]), "--base", str(latest(runs["teacher"]))]) == 0
    return runs


def test_carry_stages_read_their_bases_gait_clock(gait_chain, tmp_path, capsys):
    """A teacher on a stage 1 with a clock reads it, and so does its frozen base, which is that stage-1 actor (its
    weights, and its actions on the same observations); the residual critic's base is the stage-1 critic on the
    clock too. The student reads [policy, gait] and starts as the stage-1 actor. Both export with the period, and
    `eval carry` builds the clock for each. The baselines that slice the policy group refuse such a base."""
    from rsl_rl.models import MLPModel

    from cola_warp.eval import sweeps
    from cola_warp.eval.__main__ import main as eval_main
    from cola_warp.train.models import load_actor_state
    from cola_warp.train.runner import build
    from cola_warp.train.stages import HIDDEN, TrainArgs
    from cola_warp.viz.policy import checkpoint_layout

    wbc, teacher = latest(gait_chain["wbc"]), latest(gait_chain["teacher"])
    for stage, run in gait_chain.items():
        assert torch.load(latest(run), weights_only=False)["infos"]["layout"]["gait_period"] == 0.8, stage
    runner, env = build(TrainArgs(stage="teacher", mode="leader", num_envs=3, device="cpu", base=str(wbc)), None)
    actor = runner.alg.get_policy().eval()
    assert actor.obs_groups == ["policy", "privileged", "gait"] and actor.base.obs_groups == ["policy", "gait"]
    assert runner.alg.critic.base.obs_groups == ["policy", "critic", "gait"]
    for part, model in (("actor", actor.base), ("critic", runner.alg.critic.base)):
        for key, value in load_actor_state(str(wbc), part).items():
            torch.testing.assert_close(model.state_dict()[key], value)
    stage1 = MLPModel(env.obs, {"actor": ["policy", "gait"]}, "actor", 29, HIDDEN, obs_normalization=True)
    stage1.load_state_dict(load_actor_state(str(wbc)), strict=False)
    with torch.no_grad():
        torch.testing.assert_close(actor.base(env.obs), stage1.eval()(env.obs))

    student, env = build(TrainArgs(stage="student", mode="leader", num_envs=3, device="cpu", base=str(teacher)), None)
    policy = student.alg.get_policy().eval()
    assert policy.obs_groups == ["policy", "gait"]
    assert student.alg.teacher.obs_groups == ["teacher_policy", "teacher_privileged", "gait"]
    for _ in range(3):
        env.step(torch.zeros(3, 29))
    with torch.no_grad():
        torch.testing.assert_close(policy(env.obs), student.alg.teacher.base(env.obs), atol=1e-5, rtol=1e-5)

    for stage in ("teacher", "student"):
        assert main(["export", str(latest(gait_chain[stage])), "--out", str(tmp_path), "--name", stage]) == 0
        assert checkpoint_layout(tmp_path / f"{stage}.onnx")["gait_period"] == 0.8
    args = ["carry", "--objects", "box", "--modes", "leader", "--terrains", "flat", "--masses", "nominal", "--seeds",
            "1", "--num-envs", "2", "--seconds", "0.2"]  # fmt: skip
    capsys.readouterr()
    assert eval_main([*args, "--policy", f"t={tmp_path / 'teacher.onnx'}", "--policy",
                      f"s={tmp_path / 'student.onnx'}", "--policy", f"l={wbc}"]) == 0  # fmt: skip
    assert "| s |" in capsys.readouterr().out
    swept = sweeps.sweep_env(1, "cpu", 1, 25, "box", "student", "leader", ("policy", "gait"), 0.8)
    assert swept.observation_dims["gait"] == 2
    for baseline in ("explicit_goal", "transformer"):
        stage, base = ("teacher", wbc) if baseline == "explicit_goal" else ("student", teacher)
        with pytest.raises(ValueError, match=f"the {baseline} baseline does not read a gait clock"):
            build(TrainArgs(stage=stage, num_envs=2, device="cpu", base=str(base), baseline=baseline), None)
    with pytest.raises(ValueError, match="not the base's"):
        build(TrainArgs(stage="teacher", num_envs=2, device="cpu", base=str(wbc), gait_period=0.5), None)


def test_export_includes_the_residual_base(chain, tmp_path):
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    ckpt = latest(chain["teacher"])
    assert main(["export", str(ckpt), "--out", str(tmp_path)]) == 0
    meta = json.loads((tmp_path / "policy.json").read_text())
    assert len(meta["joint_names"]) == 29 and meta["history"] == 10
    args = TrainArgs(stage="teacher", num_envs=1, device="cpu", base=str(latest(chain["wbc"])))
    runner, env = build(args, None)
    runner.load(str(ckpt), {"actor": True}, strict=True, map_location="cpu")
    policy = runner.alg.get_policy().eval()
    obs = env.obs
    with torch.no_grad():
        expected = policy(obs)
        x = torch.cat([obs[g] for g in runner.cfg["obs_groups"]["actor"]], dim=-1)
        jit = torch.jit.load(str(tmp_path / "policy.pt"))
        torch.testing.assert_close(jit(x), expected)
        base_only = policy.base(obs)
    assert not torch.allclose(base_only, torch.zeros_like(base_only))


def test_teacher_env_serves_the_base_actions(chain):
    from cola_warp.train.models import BASE_ACTION
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs
    from cola_warp.train.vecenv import ColaVecEnv

    runner, env = build(TrainArgs(stage="teacher", num_envs=3, device="cpu", base=str(latest(chain["wbc"]))), None)
    vec, policy = runner.vec, runner.alg.get_policy().eval()
    assert BASE_ACTION in runner.alg.storage.observations.keys()  # stored with each transition for the update
    obs = vec.get_observations()
    g = torch.Generator().manual_seed(0)
    for _ in range(4):  # both of the env's buffer sets, twice
        assert obs["policy"].data_ptr() == env.obs["policy"].data_ptr()  # the env's own tensors, no copies
        with torch.no_grad():
            torch.testing.assert_close(obs[BASE_ACTION], policy.base(env.obs))
            torch.testing.assert_close(policy(obs), policy(env.obs))  # the group only saves the base's work
        obs = vec.step(0.1 * torch.randn(3, 29, generator=g))[0]
    env.step(torch.zeros(3, 29))  # stepped directly (as the rollout logger does): the group goes stale
    vec.refresh_base_actions()
    with torch.no_grad():
        for td in env.obs_buffers:
            torch.testing.assert_close(vec._served[id(td)][BASE_ACTION], policy.base(td))
    unattached = ColaVecEnv(env, base_actions=True)
    with pytest.raises(RuntimeError, match="attach_base"):
        unattached.step(torch.zeros(3, 29))
    with pytest.raises(ValueError, match="base_actions=True"):
        ColaVecEnv(env).attach_base(policy.base)


def test_teacher_critic_starts_as_the_frozen_wbc_critic(chain):
    """A fresh teacher's value equals the stage-1 critic's on the same observations (the residual's last layer is
    zero), the base critic is frozen, and only the residual learns."""
    from rsl_rl.models import MLPModel

    from cola_warp.train.models import ResidualCriticModel, load_actor_state
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    wbc = str(latest(chain["wbc"]))
    runner, env = build(TrainArgs(stage="teacher", num_envs=3, device="cpu", base=wbc), None)
    critic = runner.alg.critic
    assert isinstance(critic, ResidualCriticModel)
    reference = MLPModel(env.obs, {"critic": ["policy", "critic"]}, "critic", 1, [512, 256, 128], "elu",
                         obs_normalization=True)  # fmt: skip
    reference.load_state_dict(load_actor_state(wbc, "critic"))
    obs = runner.vec.get_observations()
    with torch.no_grad():
        torch.testing.assert_close(critic(obs), reference(obs))
    assert not any(p.requires_grad for p in critic.base.parameters())
    critic.train()
    critic(obs).sum().backward()
    assert all(p.grad is None for p in critic.base.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in critic.mlp.parameters())


def test_training_logs_rollouts_to_rrd(tmp_path):
    from rerun.chunk import RrdReader  # noqa: F401 - the viz tests read them back; here: files exist and are non-empty

    args = ["wbc", *COMMON, "--run-dir", str(tmp_path), "--rrd-every", "1", "--rrd-seconds", "0.1"]
    assert main(args) == 0
    files = sorted(p.name for p in tmp_path.glob("rollout_*.rrd"))
    assert files == ["rollout_1.rrd", "rollout_2.rrd"]
    assert all((tmp_path / f).stat().st_size > 0 for f in files)


def test_replay_tracks_the_mjwarp_rollout(chain, tmp_path, capsys):
    """Native MuJoCo with its own observations follows the MJWarp rollout of the same exported policy."""
    from cola_warp.train.replay import replay

    assert main(["export", str(latest(chain["wbc"])), "--out", str(tmp_path)]) == 0
    result = replay(tmp_path / "policy.onnx", seconds=0.5)
    s = result["summary"]
    assert s["steps"] == 25
    assert s["joint_rmse"] < 0.05 and s["final_base_pos_err"] < 0.05
    assert main(["replay", "--onnx", str(tmp_path / "policy.onnx"), "--seconds", "0.2"]) == 0
    assert "sim-to-sim over 10 policy steps" in capsys.readouterr().out
    assert main(["replay", "--onnx", str(tmp_path / "policy.onnx"), "--seconds", "0.005"]) == 2
    assert "shorter than one control step (0.02 s)" in capsys.readouterr().err


def test_replay_refuses_privileged_policies(chain, tmp_path, capsys):
    assert main(["export", str(latest(chain["teacher"])), "--out", str(tmp_path)]) == 0
    assert main(["replay", "--onnx", str(tmp_path / "policy.onnx")]) == 2
    assert "only proprioceptive policies" in capsys.readouterr().err


def _exported_matches_model(ckpt: Path, args, out: Path) -> None:
    """The TorchScript export gives the model's deterministic actions on the env's observations."""
    from cola_warp.train.runner import build

    assert main(["export", str(ckpt), "--out", str(out)]) == 0
    runner, env = build(args, None)
    key = "student" if args.stage == "student" else "actor"
    runner.load(str(ckpt), {key: True, "teacher": args.stage == "student"}, strict=True, map_location="cpu")
    policy = runner.alg.get_policy().eval()
    with torch.no_grad():
        x = torch.cat([env.obs[g] for g in runner.cfg["obs_groups"][key]], dim=-1)
        torch.testing.assert_close(torch.jit.load(str(out / "policy.pt"))(x), policy(env.obs))


def test_baselines_train_and_export(chain, tmp_path):
    from cola_warp.train.stages import TrainArgs

    wbc = str(latest(chain["wbc"]))
    goal_run, tr_run = tmp_path / "goal", tmp_path / "transformer"
    assert main(["teacher", *COMMON, "--run-dir", str(goal_run), "--base", wbc, "--baseline", "explicit_goal"]) == 0
    goal = latest(goal_run)
    _exported_matches_model(goal, TrainArgs(stage="teacher", num_envs=1, device="cpu", base=wbc,
                                            baseline="explicit_goal"), tmp_path / "goal_export")  # fmt: skip
    args = ["student", *COMMON, "--run-dir", str(tr_run), "--base", str(goal), "--baseline", "transformer"]
    assert main(args) == 0
    student = TrainArgs(stage="student", num_envs=1, device="cpu", base=str(goal), baseline="transformer",
                        teacher_model="cola_warp.train.models.GoalEstimationModel")  # fmt: skip
    _exported_matches_model(latest(tr_run), student, tmp_path / "tr_export")


def test_explicit_goal_starts_as_its_base_on_the_given_command(chain):
    """A fresh explicit-goal teacher estimates the command its policy group shows (an offset near zero) and so acts
    as its frozen stage-1 base; with the offset's last layer zeroed the two agree exactly, and a known offset moves
    only the goal columns the base reads."""
    from cola_warp.train.models import GOAL_DIM, estimated_goal, last_linear
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    wbc = str(latest(chain["wbc"]))
    runner, _ = build(TrainArgs(stage="teacher", num_envs=3, device="cpu", base=wbc, baseline="explicit_goal"), None)
    model = runner.alg.get_policy().eval()
    obs = runner.vec.get_observations()
    proprio = obs[model.base.obs_groups[0]]
    with torch.no_grad():
        offset = model.mlp(model.get_latent(obs))
        base = model.base(obs)
        assert float(offset.abs().max()) < 0.05
        last = last_linear(model.mlp)
        last.weight.zero_()
        torch.testing.assert_close(model(obs), base, atol=1e-6, rtol=1e-6)
        shift = torch.tensor([0.3, -0.2, 0.5, -0.1])
        last.bias.copy_(shift)
        goal = estimated_goal(proprio, model.mlp(model.get_latent(obs)), model.command_at)
    at = model.command_at
    torch.testing.assert_close(goal, proprio[:, at : at + GOAL_DIM] + shift)


def test_vanilla_mlp_starts_from_the_wbc_weights(chain, tmp_path):
    from cola_warp.train.models import load_actor_state
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    wbc = str(latest(chain["wbc"]))
    runner, _ = build(TrainArgs(stage="teacher", num_envs=1, device="cpu", base=wbc, baseline="vanilla_mlp"), None)
    expected = load_actor_state(wbc)
    for key, value in runner.alg.get_policy().state_dict().items():
        torch.testing.assert_close(value, expected[key])


def test_widened_history_is_the_actor_on_the_newest_frames():
    """An MLP actor on 2 frames + command, widened to a student on 5 frames: on random observations (and random
    normalizer statistics) the student's output is the actor's on the student's newest 2 frames and command."""
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    from cola_warp.kernels.observations import COMMAND_DIM, POLICY_FRAME
    from cola_warp.train.models import widened_history

    g = torch.Generator().manual_seed(3)
    F, C = POLICY_FRAME, COMMAND_DIM

    def mlp(frames: int, hidden=(32, 16)) -> MLPModel:
        obs = TensorDict({"policy": torch.zeros(1, frames * F + C)}, batch_size=[1])
        return MLPModel(obs, {"actor": ["policy"]}, "actor", 29, list(hidden), "elu", obs_normalization=True)

    actor, student = mlp(2), mlp(5)
    state = actor.state_dict()
    state["obs_normalizer._mean"] = torch.randn(1, 2 * F + C, generator=g)
    state["obs_normalizer._std"] = 0.5 + torch.rand(1, 2 * F + C, generator=g)
    state["obs_normalizer._var"] = state["obs_normalizer._std"] ** 2
    actor.load_state_dict(state)
    student.load_state_dict(widened_history(actor.state_dict(), student.state_dict()))
    actor.eval(), student.eval()
    x = torch.randn(8, 5 * F + C, generator=g)
    with torch.no_grad():
        wide = student(TensorDict({"policy": x}, batch_size=[8]))
        narrow = actor(TensorDict({"policy": x[:, 3 * F :]}, batch_size=[8]))
    torch.testing.assert_close(wide, narrow, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="the two MLPs differ"):
        widened_history(actor.state_dict(), mlp(5, hidden=(32, 8)).state_dict())


@pytest.mark.parametrize("init", ["wbc", "random"])
def test_student_starts_as_the_teachers_stage1_actor(chain, init):
    """With --student-init wbc (the default) a fresh student acts as the teacher's frozen stage-1 base does on the
    same env state; from random weights it does not."""
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    teacher = str(latest(chain["teacher"]))
    runner, env = build(TrainArgs(stage="student", num_envs=3, device="cpu", base=teacher, student_init=init), None)
    obs = runner.vec.get_observations()
    with torch.no_grad():
        student = runner.alg.get_policy().eval()(obs)
        base = runner.alg.teacher.base(obs)
    close = torch.allclose(student, base, atol=1e-4, rtol=1e-4)
    assert close == (init == "wbc"), float((student - base).abs().max())


def test_baseline_of_another_stage_is_refused(capsys):
    assert main(["wbc", *COMMON, "--baseline", "transformer"]) == 2
    assert "belongs to the student stage" in capsys.readouterr().err


@pytest.fixture(scope="module")
def bad_files(chain, tmp_path_factory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("bad")
    files = {"missing": root / "missing.pt", "empty": root / "empty.pt", "text": root / "text.pt",
             "truncated": root / "truncated.pt", "empty_dict": root / "empty_dict.pt"}  # fmt: skip
    files["empty"].write_bytes(b"")
    files["text"].write_text("this is not a checkpoint\n")
    data = latest(chain["wbc"]).read_bytes()
    files["truncated"].write_bytes(data[: len(data) // 2])
    torch.save({}, files["empty_dict"])
    return {k: str(v) for k, v in files.items()}


BAD_FILES = ("missing", "empty", "text", "truncated", "empty_dict")


def _bad_cases():
    cases = [
        ("train", ["wbc", "--save-interval", "0"]),
        ("train", ["wbc", "--max-iterations", "-5"]),
        ("train", ["wbc", "--max-iterations", "0"]),
        ("train", ["wbc", "--history", "0"]),
        ("train", ["wbc", "--history", "-3"]),
        ("train", ["wbc", "--num-envs", "0"]),
        ("train", ["wbc", "--max-seconds", "0"]),
        ("train", ["wbc", "--max-seconds", "-10"]),
        ("train", ["wbc", "--learning-rate", "0"]),
        ("train", ["wbc", "--learning-rate", "-1e-3"]),
        ("train", ["wbc", "--device", "tpu"]),
        ("train", ["wbc", "--mode", "sideways"]),
        ("train", ["wbc", "--gait-period", "-0.8"]),
        ("train", ["wbc", "--reward", "gait_contact=1.0"]),  # no clock to pay
        ("train", ["teacher", "--object", "piano", "--base", "{wbc}"]),
        ("train", ["teacher"]),  # no --base
        ("train", ["teacher", "--base", "{teacher}"]),  # wrong stage
        ("train", ["student", "--base", "{wbc}"]),  # wrong stage
        ("train", ["teacher", "--base", "{wbc}", "--baseline", "vanilla_mlp", "--teacher-reads-critic"]),
        ("train", ["wbc", "--resume", "{teacher}"]),  # wrong stage
        ("train", ["wbc", "--resume", "{wbc}", "--max-iterations", "1"]),  # already past the total
        ("train", ["replay", "--onnx", "{text}"]),
        ("train", ["replay", "--onnx", "{missing}"]),
        ("train", ["replay", "--onnx", "{empty}"]),
        ("train", ["slim", "{missing}", "--out", "{missing}.slim"]),
        ("train", ["bogus"]),
        ("viz", ["--checkpoint", "{wbc}", "--stage", "teacher"]),
        ("viz", ["--object", "piano"]),
        ("viz", ["--num-worlds", "0"]),
        ("eval", ["wbc", "--checkpoint", "{text}"]),
        ("eval", ["wbc", "--checkpoint", "{wbc}", "--num-envs", "0"]),
        ("eval", ["curves", "--run", "wbc={text}"]),
        ("eval", ["curves", "--run", "{wbc}"]),
        ("eval", ["curves", "--run", "wbc={missing}", "--smooth", "0"]),
    ]
    for bad in BAD_FILES:
        cases += [("train", ["export", f"{{{bad}}}"]), ("train", ["wbc", "--resume", f"{{{bad}}}"]),
                  ("train", ["teacher", "--base", f"{{{bad}}}"]), ("train", ["student", "--base", f"{{{bad}}}"]),
                  ("viz", ["--checkpoint", f"{{{bad}}}"]), ("eval", ["wbc", "--checkpoint", f"{{{bad}}}"])]  # fmt: skip
    return cases


@pytest.mark.parametrize(("tool", "argv"), _bad_cases(), ids=lambda x: x if isinstance(x, str) else " ".join(x))
def test_bad_input_is_one_line_and_exit_2(tool, argv, chain, bad_files, tmp_path, capsys):
    from cola_warp.eval.__main__ import main as eval_main
    from cola_warp.viz.cli import main as viz_main

    names = {"wbc": str(latest(chain["wbc"])), "teacher": str(latest(chain["teacher"])), **bad_files}
    argv = [a.format(**names) for a in argv]
    # safe defaults first, the case's own arguments after them (argparse keeps the last value)
    stage = tool == "train" and argv[0] in ("wbc", "teacher", "student")
    train = ["--num-envs", "2", "--device", "cpu", "--max-iterations", "1", "--run-dir", str(tmp_path / "run")]
    common = {"train": train if stage else [], "viz": ["--save", str(tmp_path / "x.rrd"), "--seconds", "0.1"],
              "eval": ["--seconds", "0.1"]}[tool]  # fmt: skip
    entry = {"train": main, "viz": viz_main, "eval": eval_main}[tool]
    split = 0 if tool == "viz" else 1  # after the subcommand
    try:
        code = entry(argv[:split] + common + argv[split:])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert "Traceback" not in err


def test_reset_action_std_on_resume(chain, tmp_path, capsys):
    """--reset-action-std sets every joint's std of the resumed policy (its mean untouched: the first iteration's
    rollout explores around the same actions); it needs --resume and a positive value."""
    run = tmp_path / "wbc"
    base = torch.load(latest(chain["wbc"]), weights_only=False)["actor_state_dict"]
    args = [*COMMON, "--max-iterations", "3", "--save-interval", "100", "--max-seconds", "1e-6"]
    assert main(["wbc", *args, "--run-dir", str(run), "--resume", str(latest(chain["wbc"])),
                 "--reset-action-std", "0.37"]) == 0  # fmt: skip
    assert "action std reset to 0.37 on every joint" in capsys.readouterr().out
    saved = torch.load(latest(run), weights_only=False)["actor_state_dict"]
    # one PPO update moved the std from 0.37 by at most a few Adam steps of the (restarted, floor) rate
    assert torch.allclose(saved["distribution.std_param"], torch.full((29,), 0.37), atol=1e-3)
    assert not torch.allclose(base["distribution.std_param"], torch.full((29,), 0.37), atol=1e-2)
    assert main(["wbc", *COMMON, "--run-dir", str(tmp_path / "x"), "--reset-action-std", "0.3"]) == 2
    assert "needs --resume" in capsys.readouterr().err
    assert main(["wbc", *COMMON, "--run-dir", str(tmp_path / "y"), "--reset-action-std", "0"]) == 2
    assert "must be positive" in capsys.readouterr().err


def test_action_std_is_capped(chain, tmp_path, capsys):
    """--max-action-std is the ceiling rsl-rl clamps every joint's std to: a resumed policy whose std grew to 5
    samples with the ceiling, and logs it."""
    from rsl_rl.modules import GaussianDistribution

    grown = torch.load(latest(chain["wbc"]), weights_only=False)
    grown["actor_state_dict"]["distribution.std_param"][:] = 5.0
    torch.save(grown, tmp_path / "grown.pt")
    args = [*COMMON, "--max-iterations", "3", "--save-interval", "100", "--max-seconds", "1e-6"]
    assert main(["wbc", *args, "--run-dir", str(tmp_path / "run"), "--resume", str(tmp_path / "grown.pt"),
                 "--max-action-std", "0.8"]) == 0  # fmt: skip
    logged = capsys.readouterr().out
    saved = torch.load(latest(tmp_path / "run"), weights_only=False)
    cfg = dict(saved["infos"]["actor_cfg"]["distribution_cfg"])
    del cfg["class_name"]
    assert tuple(cfg["std_range"]) == (1e-6, 0.8)
    dist = GaussianDistribution(29, **cfg)
    dist.std_param.data.copy_(saved["actor_state_dict"]["distribution.std_param"])
    dist.update(torch.zeros(3, 29))
    assert torch.equal(dist.std, torch.full((3, 29), 0.8))
    assert "std 0.80" in logged
    assert main(["wbc", *COMMON, "--run-dir", str(tmp_path / "x"), "--max-action-std", "0"]) == 2
    assert "must be positive" in capsys.readouterr().err
    assert main(["wbc", *COMMON, "--run-dir", str(tmp_path / "y"), "--resume", str(tmp_path / "grown.pt"),
                 "--reset-action-std", "0.9", "--max-action-std", "0.8"]) == 2  # fmt: skip
    assert "above max-action-std" in capsys.readouterr().err


def test_export_of_a_slim_stage1_checkpoint_reads_its_recorded_layout(chain, tmp_path, capsys):
    """A slim stage-1 checkpoint away from its run folder (the form kept in git) exports from the layout recorded
    in it, and its ONNX gives the actor's actions; a carry stage's still needs the run folder, and a base that
    is still where its config.json says; a name must be a file stem."""
    import onnxruntime as ort

    from cola_warp.eval.wbc import wbc_env
    from cola_warp.viz.policy import load_pt

    slim = tmp_path / "git" / "latest.pt"
    slim.parent.mkdir()
    assert main(["slim", str(latest(chain["wbc"])), "--out", str(slim)]) == 0
    assert main(["export", str(slim), "--out", str(tmp_path / "out"), "--name", "wbc"]) == 0
    meta = json.loads((tmp_path / "out" / "wbc.json").read_text())
    assert (meta["stage"], meta["history"], meta["iteration"]) == ("wbc", 10, 1)
    env = wbc_env(3, "cpu", 0)
    expected = load_pt(slim, env, "wbc")(env.obs)
    sess = ort.InferenceSession(str(tmp_path / "out" / "wbc.onnx"), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"obs": env.obs["policy"].numpy()})[0]
    np.testing.assert_allclose(got, expected.numpy(), atol=1e-5)
    teacher = tmp_path / "git" / "teacher.pt"
    assert main(["slim", str(latest(chain["teacher"])), "--out", str(teacher)]) == 0
    capsys.readouterr()
    assert main(["export", str(teacher), "--out", str(tmp_path / "out")]) == 2
    assert "run folder" in capsys.readouterr().err
    config = json.loads((latest(chain["teacher"]).parent / "config.json").read_text())
    config["args"]["base"] = str(tmp_path / "moved" / "wbc.pt")
    (teacher.parent / "config.json").write_text(json.dumps(config))
    assert main(["export", str(teacher), "--out", str(tmp_path / "out")]) == 2
    assert "set args.base" in capsys.readouterr().err
    assert main(["export", str(slim), "--out", str(tmp_path / "out"), "--name", "a/b"]) == 2
    assert "file stem" in capsys.readouterr().err


def test_reward_override_scales_only_its_term(chain, tmp_path, capsys):
    """--reward NAME=WEIGHT replaces one term's weight: the same rollout under action_rate ×10 has its
    action_rate term ×10 and every other term unchanged; the run records it, and bad terms are refused."""
    from cola_warp.kernels.rewards import ACTION_RATE
    from cola_warp.tasks.env import ColaEnv
    from cola_warp.train.stages import TrainArgs, task_config

    base = TrainArgs(stage="teacher", base="x", num_envs=3, device="cpu")
    terms = []
    for args in (base, replace(base, rewards=(("action_rate", -0.1),))):
        env = ColaEnv(task_config(args))
        gen = torch.Generator().manual_seed(3)
        env.reset()
        for _ in range(3):
            env.step(torch.rand((3, 29), generator=gen) - 0.5)
        terms.append(env.t_terms.clone())
    assert terms[0][:, ACTION_RATE].abs().min() > 0
    torch.testing.assert_close(terms[1][:, ACTION_RATE], 10 * terms[0][:, ACTION_RATE])
    others = [k for k in range(terms[0].shape[1]) if k != ACTION_RATE]
    torch.testing.assert_close(terms[1][:, others], terms[0][:, others], rtol=0, atol=0)

    run = tmp_path / "run"
    assert main(["wbc", *COMMON, "--max-iterations", "1", "--run-dir", str(run), "--reward", "action_rate=-0.1"]) == 0
    assert json.loads((run / "config.json").read_text())["args"]["rewards"] == [["action_rate", -0.1]]
    for bad, says in (("action_rate", "NAME=WEIGHT"), ("bogus=1", "unknown reward term"),
                      ("obj_lin_vel=2", "off in stage 1"), ("action_rate=nan", "must be finite")):  # fmt: skip
        try:
            code = main(["wbc", *COMMON, "--run-dir", str(tmp_path / "x"), "--reward", bad])
        except SystemExit as exit_:  # argparse's own refusal
            code = exit_.code
        assert code == 2
        assert says in capsys.readouterr().err
    assert main(["student", *COMMON, "--run-dir", str(tmp_path / "y"), "--base", str(latest(chain["teacher"])),
                 "--reward", "action_rate=-0.1"]) == 2  # fmt: skip
    assert "PPO stages" in capsys.readouterr().err
