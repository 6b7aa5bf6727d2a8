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
