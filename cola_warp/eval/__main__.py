"""`python -m cola_warp.eval wbc --checkpoint CKPT`: stage-1 tracking from a deterministic rollout."""

import json
import sys
from dataclasses import asdict

import warp as wp

from cola_warp.cli import OneLineParser
from cola_warp.eval.wbc import evaluate_tracking, reference, wbc_env
from cola_warp.viz.policy import PolicyError, checkpoint_layout, load_policy


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m cola_warp.eval", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("wbc", help="stage-1 command tracking and survival, against a robot that stands still")
    w.add_argument("--checkpoint", required=True, help="WBC rsl-rl checkpoint (.pt) or its ONNX export")
    w.add_argument("--num-envs", type=int, default=1024)
    w.add_argument("--seconds", type=float, default=None, help="default: one episode (20 s)")
    w.add_argument("--device", default="cpu")
    w.add_argument("--seed", type=int, default=1)
    w.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    if args.num_envs < 1:
        print("error: --num-envs must be at least 1", file=sys.stderr)
        return 2
    try:
        layout = checkpoint_layout(args.checkpoint)
        env = wbc_env(args.num_envs, args.device, args.seed, layout["history"] if layout else None)
        policy, _ = load_policy(args.checkpoint, env, "wbc")
    except (PolicyError, ValueError, RuntimeError) as err:
        print(f"error: {str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__}", file=sys.stderr)
        return 2
    result = evaluate_tracking(env, policy, args.seconds)
    still = reference(env.cfg.commands, env.nominal_height)
    rows = {"policy": asdict(result), "standing still": asdict(still)}
    print("| | lin vel err (m/s) | yaw rate err (rad/s) | height err (m) | survival |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        cells = " | ".join(f"{r[k]:.3f}" for k in ("lin_vel_err", "ang_vel_err", "height_err", "survival"))
        print(f"| {name} | {cells} |")
    print(f"{result.worlds} worlds, {result.seconds:g} s, seed {args.seed}, deterministic (actor mean), no pushes")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
