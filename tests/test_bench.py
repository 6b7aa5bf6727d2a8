"""The bench runs on CPU and reports every column it promises (no timing assertions)."""

from pathlib import Path

import pytest

from cola_warp import bench

WBC = str(Path(__file__).resolve().parent.parent / "checkpoints" / "wbc" / "latest.pt")
"""The committed stage-1 training state."""


def test_bench_rows(capsys):
    rows = bench.main(["--num-worlds", "2", "--objects", "box", "--steps", "4", "--breakdown"])
    (row,) = rows
    for key in ("physics_steps_per_s", "env_steps_per_s", "same_state_physics_steps_per_s",
                "same_state_env_steps_per_s"):  # fmt: skip
        assert row[key] > 0, key
    assert row["ratio"] == row["env_steps_per_s"] * 4 / row["physics_steps_per_s"]
    assert row["physics_solver_iterations"] >= 1 and row["env_solver_iterations"] >= 1
    assert set(row["breakdown_ms"]) >= {"physics step", "support wrench"}
    out = capsys.readouterr().out
    assert "same states" in out and "solver iterations" in out


def test_fuzz_counts_and_never_sees_non_finite_values(capsys):
    """Random and extreme actions (±1000, inf, NaN): the env returns finite observations and rewards throughout."""
    rows = bench.main(["--fuzz", "--num-worlds", "2", "--fuzz-steps", "60"])
    assert [r["env"] for r in rows] == ["wbc", "teacher/mixed"]
    for row in rows:
        assert row["world_steps"] == 120 and row["non_finite_values"] == 0
        assert row["diverged_resets"] >= 0 and row["overflow_resets"] >= 0
    assert "non-finite values 0" in capsys.readouterr().out


def test_bench_compares_randomization_terrain_and_feet():
    rows = bench.main(["--num-worlds", "2", "--objects", "none", "box", "--steps", "2", "--terrain", "rough",
                       "--compare-randomization", "--foot-colliders", "box", "capsules"])  # fmt: skip
    pairs = [(name, feet) for feet in ("box", "capsules") for name in ("none", "box")]
    names = [f"{name}{kind}/{feet}" for name, feet in pairs for kind in ("", "/flat", "/nominal")]
    assert [r["scene"] for r in rows] == names
    assert all(r["env_steps_per_s"] > 0 for r in rows)


def test_bench_times_both_sole_contacts_on_the_tiles():
    rows = bench.main(["--num-worlds", "2", "--objects", "none", "--steps", "2", "--terrain", "tiles",
                       "--sole-contacts", "planes", "heightfield", "--physics-only"])  # fmt: skip
    assert [r["scene"] for r in rows] == ["none/planes", "none/heightfield"]
    assert all(r["physics_steps_per_s"] > 0 for r in rows)
    flat = bench.main(["--num-worlds", "2", "--objects", "none", "--steps", "2", "--sole-contacts", "planes",
                       "heightfield", "--physics-only"])  # fmt: skip
    assert [r["scene"] for r in flat] == ["none"]  # no terrain for the soles to meet


def test_bench_drives_the_env_with_a_policy(tmp_path):
    """A stage-1 checkpoint's actions drive the timed steps, and they reach the robot: its joints move other than
    under zero actions."""
    from cola_warp.tasks import ColaEnv, wbc_config
    from cola_warp.viz.policy import load_policy

    env = ColaEnv(wbc_config(num_envs=2))
    policy, _ = load_policy(WBC, env, "wbc")
    start = env.snapshot()
    bench._stepped(env, 3, policy)
    driven = env.world.data.qpos.numpy().copy()
    env.restore(start)
    bench._stepped(env, 3, None)
    assert abs(driven - env.world.data.qpos.numpy()).max() > 1e-3
    rows = bench.main(["--num-worlds", "2", "--objects", "none", "--steps", "2", "--policy", WBC])
    assert rows[0]["env_steps_per_s"] > 0


def test_bench_refuses_a_policy_for_carry_scenes_and_kernel_timing_on_cpu(capsys):
    for argv in (["--objects", "box", "--policy", WBC], ["--kernels"]):
        try:
            bench.main(argv)
        except SystemExit as stop:
            assert stop.code == 2
        else:
            raise AssertionError(f"{argv} was accepted")
    err = capsys.readouterr().err
    assert "--objects none" in err and "--device cuda" in err


def test_bench_runs_each_scene_once_per_solver_cap(capsys):
    """--solver-iterations caps the Newton solver of every scene row it names: no world ever takes more."""
    rows = bench.main(["--num-worlds", "2", "--objects", "none", "--steps", "3", "--compare-randomization",
                       "--solver-iterations", "20", "1"])  # fmt: skip
    assert [r["scene"] for r in rows] == ["none/it20", "none/nominal/it20", "none/it1", "none/nominal/it1"]
    assert all(r["physics_solver_iterations"] <= 1 and r["env_solver_iterations"] <= 1 for r in rows[2:])
    with pytest.raises(SystemExit):
        bench.main(["--num-worlds", "2", "--solver-iterations", "0"])
    assert "must be at least 1" in capsys.readouterr().err
