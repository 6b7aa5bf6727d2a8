"""Command line of `python -m cola_warp.viz`: parse, build the env and policy, stream or save a rollout."""

import argparse
import sys
import time

import rerun as rr
import warp as wp

from cola_warp.assets.objects import OBJECTS
from cola_warp.assets.scene import TERRAINS
from cola_warp.cli import OneLineParser, nonnegative_float, positive_int
from cola_warp.tasks import ColaEnv
from cola_warp.tasks.config import STAGES
from cola_warp.viz.policy import PolicyError, checkpoint_layout, load_policy
from cola_warp.viz.rollout import APPLICATION_ID, make_config, record_rollout
from cola_warp.viz.viewer import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, open_sink

FLUSH_TIMEOUT = 30.0
"""Seconds to wait for the logged data to reach its sink (a viewer that went away must not hang the CLI)."""
OBJECT_CHOICES = (*OBJECTS, "mixed")


def parser() -> argparse.ArgumentParser:
    """The CLI's arguments."""
    about = "Stream rollouts of the carry env to Rerun (native viewer with a display, else the web viewer)."
    p = OneLineParser(prog="python -m cola_warp.viz", description=about)
    p.add_argument("--checkpoint", help="rsl-rl .pt or exported .onnx (default: the shipped policy, else zeros)")
    p.add_argument("--stage", choices=STAGES, default=None,
                   help="wbc: robot alone; teacher/student: carry (default teacher, or the checkpoint's)")  # fmt: skip
    p.add_argument("--object", choices=OBJECT_CHOICES, default="box", help="carried object (carry stages)")
    p.add_argument("--mode", choices=("follower", "leader"), default=None,
                   help="goal hidden or given (default leader, or the checkpoint's)")  # fmt: skip
    p.add_argument("--terrain", choices=TERRAINS, default="flat",
                   help="flat, slope (carry eval), or tiled: tiles, pyramid, rough, waves")  # fmt: skip
    p.add_argument("--num-worlds", type=positive_int, default=2, help="worlds simulated and logged")
    p.add_argument("--seconds", type=nonnegative_float, default=5.0, help="simulated seconds to roll out")
    p.add_argument("--device", default="cpu", help='warp device: "cpu", "cuda" or "cuda:N"')
    p.add_argument("--seed", type=int, default=0, help="seed of the worlds' draws")
    p.add_argument("--save", metavar="RUN.rrd", help="write a recording instead of streaming to a viewer")
    p.add_argument("--web", action="store_true", help="serve the web viewer even when a display exists")
    p.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT, help="web viewer's HTTP port")
    p.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT, help="Rerun's data port for the web viewer")
    p.add_argument("--realtime", action="store_true", help="pace the rollout to simulated time")
    p.add_argument("--serve-seconds", type=nonnegative_float, default=None,
                   help="web viewer: keep serving this long after the rollout (default: until Ctrl-C)")  # fmt: skip
    return p


def _quiet_warp() -> None:
    """Silences warp's start-up banner and module-load timings (they would bury the viewer URL)."""
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _keep_serving(seconds: float | None) -> None:
    """Keeps the process (and so the web/gRPC servers) alive after the rollout."""
    print("rollout done; serving until Ctrl-C" if seconds is None else f"rollout done; serving {seconds:g} s more",
          flush=True)  # fmt: skip
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass


def main(argv: list[str] | None = None) -> int:
    """Runs the CLI; returns the exit code (2 with a one-line error for bad arguments or checkpoints)."""
    args = parser().parse_args(argv)
    _quiet_warp()
    try:
        # a training checkpoint knows its stage, mode and history: the env is built to match it
        layout = checkpoint_layout(args.checkpoint) if args.checkpoint else None
        for key in ("stage", "mode"):
            asked = getattr(args, key)
            if layout and asked is not None and asked != layout[key]:
                return _fail(f"--{key} {asked} conflicts with the checkpoint's {key} {layout[key]!r}; drop --{key}")
        stage = layout["stage"] if layout else args.stage or "teacher"
        mode = layout["mode"] if layout else args.mode or "leader"
        history = layout["history"] if layout else None
        gait_period = layout["gait_period"] if layout else 0.0
        cfg = make_config(stage, args.object, args.terrain, mode, args.num_worlds, args.device, args.seed, history,
                          gait_period)  # fmt: skip
        env = ColaEnv(cfg)
        policy, what = load_policy(args.checkpoint, env, stage)
    except (PolicyError, ValueError, RuntimeError) as err:
        return _fail(str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__)
    rec = rr.RecordingStream(APPLICATION_ID, make_default=False)
    try:
        where = open_sink(rec, args.save, args.web, args.web_port, args.grpc_port)
    except Exception as err:  # noqa: BLE001 - a busy port or unwritable path: one line, not a traceback
        return _fail(f"cannot open the rerun sink: {type(err).__name__}: {err}".splitlines()[0])
    print(f"{stage} env, {args.object if cfg.is_carry else 'no object'}, {args.terrain}, {args.num_worlds} "
          f"world(s), {args.seconds:g} s; {what}; {where}", flush=True)  # fmt: skip
    frames = record_rollout(env, policy, args.seconds, range(args.num_worlds), rec, realtime=args.realtime)
    rec.flush(timeout_sec=FLUSH_TIMEOUT)
    print(f"logged {frames} frames", flush=True)
    if args.save is None and "web viewer" in where:
        _keep_serving(args.serve_seconds)
    rec.disconnect()
    return 0
