"""torchrun: each rank owns its worlds on its own GPU, seeds differ per rank, only rank 0 writes.

rsl-rl's own distributed mode (WORLD_SIZE > 1) averages the gradients across ranks and broadcasts
rank 0's initial weights; this module only places each rank and decides who writes files.
"""

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from cola_warp.train.stages import TrainArgs

SEED_STRIDE = 1000
"""Rank r uses seed + r * SEED_STRIDE, so per-world RNG streams never coincide across ranks."""


@dataclass(frozen=True)
class Rank:
    """This process's place in a torchrun job (rank 0 of 1 outside torchrun)."""

    rank: int = 0
    """Global rank."""
    local_rank: int = 0
    """Rank on this host: the GPU index."""
    world_size: int = 1
    """Processes in the job."""

    @property
    def is_main(self) -> bool:
        """Rank 0 logs, saves checkpoints and writes the run folder."""
        return self.rank == 0


def current_rank(environ: Mapping[str, str] = os.environ) -> Rank:
    """The rank torchrun set in the environment (RANK, LOCAL_RANK, WORLD_SIZE)."""
    r = Rank(int(environ.get("RANK", 0)), int(environ.get("LOCAL_RANK", 0)), int(environ.get("WORLD_SIZE", 1)))
    if not 0 <= r.rank < r.world_size or not 0 <= r.local_rank < r.world_size:
        raise ValueError(f"inconsistent torchrun ranks: {r}")
    return r


def place(args: TrainArgs, run_dir: Path | None, rank: Rank) -> tuple[TrainArgs, Path | None]:
    """This rank's device (cuda:LOCAL_RANK), seed and run folder (None: this rank writes nothing).

    `--num-envs` stays per rank: a job of N ranks simulates N x num_envs worlds.
    """
    if rank.world_size == 1:
        return args, run_dir
    if not args.device.startswith("cuda"):
        raise ValueError(f"torchrun training runs one rank per GPU: pass --device cuda, not {args.device!r}")
    placed = replace(args, device=f"cuda:{rank.local_rank}", seed=args.seed + rank.rank * SEED_STRIDE)
    return placed, run_dir if rank.is_main else None
