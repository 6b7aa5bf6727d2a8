"""The bench runs on CPU and reports every column it promises (no timing assertions)."""

from cola_warp import bench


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
