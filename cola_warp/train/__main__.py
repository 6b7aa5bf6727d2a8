"""`python -m cola_warp.train {wbc,teacher,student,replay,slim,export}`: the three COLA stages on rsl-rl, sim-to-sim
replay of an export, slim checkpoints for git, and export.

Multi-GPU: `torchrun --nproc_per_node=N -m cola_warp.train <stage> ...` runs one rank per GPU, each
with --num-envs worlds of its own; rsl-rl averages the gradients and only rank 0 writes the run folder.
"""

import argparse
import sys
from pathlib import Path

import warp as wp

from cola_warp.assets.scene import TERRAINS
from cola_warp.cli import OneLineParser, nonnegative_int, positive_float
from cola_warp.train.stages import BASELINES, LR_SCHEDULES, STAGES, STUDENT_INITS, TrainArgs


def _reward(text: str) -> tuple[str, float]:
    """NAME=WEIGHT of one reward term."""
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=WEIGHT (e.g. action_rate=-0.1), got {text!r}") from None


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m cola_warp.train", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    for stage in STAGES:
        s = sub.add_parser(stage, help=f"train the {stage} stage")
        s.add_argument("--mode", choices=["follower", "leader"], default="leader",
                       help="carry stages: goal command hidden (follower) or given (leader)")  # fmt: skip
        s.add_argument("--object", default="box", help="box, rod, stretcher, desk or mixed")
        s.add_argument("--terrain", choices=TERRAINS, default="flat", help="tiled: terrain curriculum (any stage)")
        s.add_argument("--num-envs", type=int, default=4096, help="worlds per rank (per GPU under torchrun)")
        s.add_argument("--device", default="cuda", help='warp and torch device: "cuda", "cuda:N" or "cpu"')
        s.add_argument("--max-iterations", type=int, default=1500,
                       help="total iterations of the run (a resumed run stops at the same count)")  # fmt: skip
        s.add_argument("--history", type=int, default=None, help="default 10 (25 for the student)")
        s.add_argument("--seed", type=int, default=0, help="seed of the worlds' draws and of torch")
        s.add_argument("--base", default=None, help="previous stage checkpoint (teacher: WBC; student: teacher)")
        s.add_argument("--baseline", choices=BASELINES, default="none",
                       help="paper baseline: vanilla_mlp, explicit_goal (teacher), transformer (student)")  # fmt: skip
        s.add_argument("--resume", default=None, help="checkpoint of this stage to go on from")
        s.add_argument("--run-dir", default=None, help="default runs/<stage>")
        s.add_argument("--save-interval", type=int, default=50, help="iterations between checkpoints")
        s.add_argument(
            "--max-seconds",
            type=float,
            default=None,
            help="stop after the iteration that passes this many seconds of training, saving it",
        )
        s.add_argument("--reset-action-std", type=float, default=None,
                       help="PPO, with --resume: set the policy's action std to this on every joint")  # fmt: skip
        s.add_argument("--student-init", choices=STUDENT_INITS, default=TrainArgs.student_init,
                       help="student: start as the teacher's stage-1 actor (wbc) or from random weights")  # fmt: skip
        s.add_argument("--max-action-std", type=float, default=TrainArgs.max_action_std,
                       help="PPO: ceiling of every joint's action std")  # fmt: skip
        s.add_argument("--reward", type=_reward, action="append", default=[], metavar="NAME=WEIGHT",
                       help="PPO: replace a reward term's weight (repeatable; RewardWeights names)")  # fmt: skip
        if stage == "wbc":
            s.add_argument("--gait-period", type=float, default=TrainArgs.gait_period, metavar="SECONDS",
                           help="a gait clock of this period in the observations (0: none); --reward "
                                "gait_contact=W pays its schedule; a resume from a stage 1 without one starts it "
                                "at zero weight")  # fmt: skip
        if stage == "teacher":
            s.add_argument("--teacher-reads-critic", action="store_true",
                           help="the teacher also reads the critic group (the human's force among it); a resume "
                                "from a teacher without it starts those inputs at zero weight")  # fmt: skip
        s.add_argument("--learning-rate", type=float, default=1e-3, help="PPO's initial (or fixed) rate")
        s.add_argument(
            "--lr-schedule",
            choices=LR_SCHEDULES,
            default="adaptive",
            help="PPO: rsl-rl's KL-adaptive rate, or the fixed --learning-rate",
        )
        s.add_argument("--torch-compile", default=None, help="rsl-rl torch_compile_mode")
        s.add_argument("--no-tf32", dest="tf32", action="store_false", help="full-precision float32 matmuls on CUDA")
        s.add_argument("--rrd-every", type=nonnegative_int, default=0,
                       help="log world 0's rollout to an .rrd every N iterations (0: never)")  # fmt: skip
        s.add_argument("--rrd-seconds", type=positive_float, default=4.0, help="length of those rollouts, s")
    r = sub.add_parser("replay", help="sim-to-sim: the exported policy in native MuJoCo vs the MJWarp rollout")
    r.add_argument("--onnx", required=True, help="exported policy.onnx (WBC or student)")
    r.add_argument("--seconds", type=positive_float, default=1.0, help="simulated seconds to replay")
    r.add_argument("--seed", type=int, default=0, help="seed of the start state")
    sl = sub.add_parser("slim", help="copy a checkpoint without its optimizer moments (the form kept in git)")
    sl.add_argument("checkpoint", help="a run's model_<it>.pt")
    sl.add_argument("--out", required=True, help="where to write it")
    e = sub.add_parser("export", help="export a checkpoint to ONNX and TorchScript with metadata")
    e.add_argument("checkpoint", help="a run's model_<it>.pt or a slim checkpoint")
    e.add_argument("--out", default=None, help="folder (default: next to the checkpoint)")
    e.add_argument("--name", default="policy", help="file stem of the three files (e.g. wbc, to ship as the stage's)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    try:
        if args.command == "export":
            from cola_warp.train.export import export_checkpoint

            for path in export_checkpoint(args.checkpoint, args.out, args.name):
                print(path)
            return 0
        if args.command == "slim":
            from cola_warp.train.checkpoints import slim

            print(slim(args.checkpoint, args.out))
            return 0
        if args.command == "replay":
            from cola_warp.train.replay import replay

            result = replay(args.onnx, args.seconds, args.seed)["summary"]
            print(f"sim-to-sim over {result['steps']} policy steps: joint RMSE {result['joint_rmse']:.4f} rad, "
                  f"base position error {result['base_pos_err']:.4f} m (final {result['final_base_pos_err']:.4f} m), "
                  f"action RMSE {result['action_rmse']:.4f}")  # fmt: skip
            return 0
        from cola_warp.train.distributed import current_rank, place
        from cola_warp.train.runner import train

        a = TrainArgs(stage=args.command, mode=args.mode, object=args.object, terrain=args.terrain,
                      num_envs=args.num_envs, device=args.device, max_iterations=args.max_iterations,
                      history=args.history, seed=args.seed, base=args.base, baseline=args.baseline,
                      save_interval=args.save_interval, torch_compile=args.torch_compile, tf32=args.tf32,
                      learning_rate=args.learning_rate, lr_schedule=args.lr_schedule,
                      max_seconds=args.max_seconds, reset_action_std=args.reset_action_std,
                      max_action_std=args.max_action_std, student_init=args.student_init,
                      rewards=tuple(args.reward), gait_period=getattr(args, "gait_period", 0.0),
                      teacher_reads_critic=getattr(args, "teacher_reads_critic", False))  # fmt: skip
        rank = current_rank()
        a, run_dir = place(a, Path(args.run_dir or f"runs/{args.command}"), rank)
        final = train(a, run_dir, resume=args.resume, rrd_every=args.rrd_every, rrd_seconds=args.rrd_seconds)
        if rank.is_main:
            print(f"checkpoint: {final}")
        return 0
    except (ValueError, RuntimeError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
