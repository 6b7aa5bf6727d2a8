"""What torchrun placement can be tested without GPUs: ranks, devices, seeds, rank-0-only I/O."""

import pytest

from cola_warp.train.distributed import SEED_STRIDE, Rank, current_rank, place
from cola_warp.train.stages import TrainArgs


def test_current_rank_reads_torchrun_variables():
    assert current_rank({}) == Rank(0, 0, 1)
    assert current_rank({"RANK": "3", "LOCAL_RANK": "1", "WORLD_SIZE": "4"}) == Rank(3, 1, 4)
    with pytest.raises(ValueError, match="inconsistent torchrun ranks"):
        current_rank({"RANK": "2", "WORLD_SIZE": "2"})


def test_single_process_is_left_alone(tmp_path):
    args = TrainArgs(device="cpu", seed=7)
    assert place(args, tmp_path, Rank()) == (args, tmp_path)


def test_each_rank_gets_its_gpu_seed_and_only_rank0_writes(tmp_path):
    args = TrainArgs(device="cuda", seed=7, num_envs=4096)
    placed = [place(args, tmp_path, Rank(r, r, 2)) for r in range(2)]
    assert [a.device for a, _ in placed] == ["cuda:0", "cuda:1"]
    assert [a.seed for a, _ in placed] == [7, 7 + SEED_STRIDE]
    assert [d for _, d in placed] == [tmp_path, None]
    assert all(a.num_envs == 4096 for a, _ in placed)  # --num-envs is per rank


def test_torchrun_needs_cuda(tmp_path):
    with pytest.raises(ValueError, match="one rank per GPU"):
        place(TrainArgs(device="cpu"), tmp_path, Rank(0, 0, 2))


def test_rank_without_run_dir_writes_nothing(tmp_path, monkeypatch):
    """A non-zero rank trains with no run folder: no checkpoints, logs or config appear anywhere."""
    from cola_warp.train.runner import train

    monkeypatch.chdir(tmp_path)
    args = TrainArgs(stage="wbc", num_envs=2, device="cpu", max_iterations=1, history=4, save_interval=1)
    assert train(args, None) is None
    assert list(tmp_path.iterdir()) == []


def test_rank_without_run_dir_stops_at_max_seconds_too(tmp_path, monkeypatch, capsys):
    """Every rank checks the deadline (rank 0's clock decides), also one that saves nothing."""
    from cola_warp.train.runner import train

    monkeypatch.chdir(tmp_path)
    args = TrainArgs(stage="wbc", num_envs=2, device="cpu", max_iterations=5, history=4, max_seconds=1e-6)
    assert train(args, None) is None
    assert "stopped at iteration 1 of 5" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
