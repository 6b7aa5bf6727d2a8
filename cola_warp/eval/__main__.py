"""`python -m cola_warp.eval {wbc,carry,merge,sweep,curves}`: deterministic evaluation of trained policies.

- wbc: stage-1 tracking errors and survival, beside a robot that stands still;
- carry: the paper's table (Lin. Vel., Ang. Vel., Height Err., Avg E.F., falls, drops) over a fixed scenario set;
- merge: the carry table over several carry --json results pooled (seeds or scenarios run apart);
- sweep: the compliance sweeps (palm force ramp, upward palm forces), carrying an object or alone, as PNG plots;
- curves: learning curves of training runs from their progress.jsonl, as one PNG.
Policies are `NAME=PATH` (an rsl-rl checkpoint or its ONNX export; the layout recorded in it picks the env).
"""

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import warp as wp

from cola_warp.assets.objects import OBJECTS
from cola_warp.cli import OneLineParser, positive_float, positive_int
from cola_warp.eval import carry, curves, sweeps
from cola_warp.eval.wbc import (
    PROBE_COMMANDS,
    PROBE_HEIGHT,
    evaluate_tracking,
    gait_probe,
    probe_commands,
    reference,
    wbc_env,
)
from cola_warp.viz.policy import Policy, PolicyError, checkpoint_layout, load_policy, shipped_policy


def _parser() -> OneLineParser:
    p = OneLineParser(prog="python -m cola_warp.eval", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("wbc", help="stage-1 command tracking and survival, against a robot that stands still")
    w.add_argument("--checkpoint", default=None,
                   help="WBC rsl-rl checkpoint (.pt) or its ONNX export (default: the shipped policy)")  # fmt: skip
    w.add_argument("--seconds", type=positive_float, default=None, help="default: one episode (20 s)")
    w.add_argument("--probe", action="store_true",
                   help="also hold a few fixed commands for 5 s each: velocity, single stance, foot lift")  # fmt: skip
    c = sub.add_parser("carry", help="the paper's carry table over the fixed scenario set")
    c.add_argument("--policy", action="append", required=True, metavar="NAME=PATH", help="repeat for every policy")
    c.add_argument("--objects", nargs="+", choices=list(OBJECTS), default=list(OBJECTS), help="objects carried")
    c.add_argument("--modes", nargs="+", choices=["follower", "leader"], default=["follower", "leader"],
                   help="goal hidden (follower) or given (leader)")  # fmt: skip
    c.add_argument("--terrains", nargs="+", choices=["flat", "slope"], default=["flat", "slope"], help="ground")
    c.add_argument("--masses", nargs="+", choices=list(carry.MASSES), default=list(carry.MASSES),
                   help="object mass: nominal (inside the training range) or heavy (outside it)")  # fmt: skip
    c.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3], help="one run of every scenario per seed")
    c.add_argument("--seconds", type=positive_float, default=20.0, help="episode length, s")
    c.add_argument("--by-scenario", action="store_true", help="also a row per scenario")
    mg = sub.add_parser("merge", help="the carry table over several carry --json results pooled (seeds split)")
    mg.add_argument("results", nargs="+", help="carry --json files of the same policies")
    mg.add_argument("--by-scenario", action="store_true", help="also a row per scenario")
    mg.add_argument("--json", default=None, help="also write the pooled result here")
    s = sub.add_parser("sweep", help="force-ramp and vertical compliance sweeps, as PNG plots")
    s.add_argument("--policy", action="append", required=True, metavar="NAME=PATH", help="repeat for every policy")
    s.add_argument("--out", default="sweeps", help="folder for force_ramp.png and vertical.png")
    s.add_argument("--max-force", type=positive_float, default=40.0, help="force at the end of the 10 s ramp, N")
    s.add_argument("--rrd", default=None, help="also write both sweeps as Rerun time series to this .rrd")
    s.add_argument("--object", choices=[*OBJECTS, "none"], default="box",
                   help="what the robot carries, its far end held by a passive human (none: alone)")  # fmt: skip
    lc = sub.add_parser("curves", help="learning curves of training runs (progress.jsonl) as one PNG")
    lc.add_argument("--run", action="append", required=True, metavar="NAME=PATH",
                    help="a run folder or its progress.jsonl; repeat for every run")  # fmt: skip
    lc.add_argument("--out", default="curves.png", help="the PNG to write")
    lc.add_argument("--smooth", type=positive_int, default=20, help="trailing mean over this many iterations")
    for sp in (w, c, s):
        sp.add_argument("--num-envs", type=positive_int, default=1024 if sp is not s else 16,
                        help="worlds" + (" per scenario and seed" if sp is c else ""))  # fmt: skip
        sp.add_argument("--device", default="cpu", help='warp device: "cpu", "cuda" or "cuda:N"')
        if sp is not c:  # carry has --seeds
            sp.add_argument("--seed", type=int, default=1, help="seed of the worlds' draws")
        sp.add_argument("--json", default=None, help="also write the result here")
    return p


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _progress(line: str) -> None:
    """How far a long evaluation has come, on stderr (the results go to stdout)."""
    print(line, file=sys.stderr, flush=True)


def _paths(specs: list[str], option: str) -> dict[str, str]:
    """NAME=PATH specs -> {name: path}, each name once (a table or plot has one row or line a name)."""
    out = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"{option} {spec!r} is not NAME=PATH")
        if name in out:
            raise ValueError(f"{option} {name} is given twice: name each once")
        out[name] = path
    return out


def _named(specs: list[str]) -> dict[str, tuple[str, dict]]:
    """NAME=PATH specs -> {name: (path, the layout recorded in it)}, each file read once."""
    out = {}
    for name, path in _paths(specs, "--policy").items():
        if not Path(path).is_file():
            raise ValueError(f"--policy {name}: no file at {path}")
        layout = checkpoint_layout(path)
        if layout is None:
            raise ValueError(f"{path} is not a readable cola_warp checkpoint or export (no layout recorded)")
        out[name] = (path, layout)
    return out


def _loader(path: str, stage: str):
    def load(env):
        return load_policy(path, env, stage)[0]

    return load


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    try:
        if args.command == "curves":
            return _curves(args)
        if args.command == "wbc":
            return _wbc(args)
        if args.command == "carry":
            return _carry(args)
        if args.command == "merge":
            return _merge(args)
        return _sweep(args)
    except (PolicyError, ValueError, RuntimeError) as err:
        return _fail(str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__)


def _wbc(args) -> int:
    if args.checkpoint is None:
        args.checkpoint = shipped_policy("wbc")
        if args.checkpoint is None:
            return _fail("no stage-1 policy ships with this package: pass --checkpoint")
        print(f"policy: the shipped {args.checkpoint}")
    layout = checkpoint_layout(args.checkpoint)
    history = layout["history"] if layout else None
    gait_period = layout["gait_period"] if layout else 0.0
    env = wbc_env(args.num_envs, args.device, args.seed, history, gait_period=gait_period)
    policy, _ = load_policy(args.checkpoint, env, "wbc")
    result = evaluate_tracking(env, policy, args.seconds)
    still = reference(env.cfg.commands, env.nominal_height)
    rows = {"policy": asdict(result), "standing still": asdict(still)}
    print("| | lin vel err (m/s) | yaw rate err (rad/s) | height err (m) | survival |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        cells = " | ".join(f"{r[k]:.3f}" for k in ("lin_vel_err", "ang_vel_err", "height_err", "survival"))
        print(f"| {name} | {cells} |")
    print("\n| command | share of steps | lin vel err | yaw rate err | height err |\n|---|---|---|---|---|")
    for kind, r in result.by_command.items():
        cells = " | ".join(f"{r[k]:.3f}" for k in ("lin_vel_err", "ang_vel_err", "height_err"))
        print(f"| {kind} | {r['share']:.2f} | {cells} |")
    print(f"{result.worlds} worlds, {result.seconds:g} s, seed {args.seed}, deterministic (actor mean), no pushes")
    if args.probe:
        rows["probe"] = _probe(args, history, gait_period, policy)
    _write(args.json, rows)
    return 0


def _probe(args, history: int | None, gait_period: float, policy: Policy) -> dict:
    """The gait probe of `policy` (loaded once: every probe env has the tracking env's layout and device)."""
    print("\n| fixed command | vx (m/s) | vy (m/s) | yaw rate (rad/s) | single stance | foot lift (m) | steps/s "
          "| swing (s) | falls |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    out = {}
    for name, command in PROBE_COMMANDS.items():
        env = wbc_env(args.num_envs, args.device, args.seed, history, probe_commands(command), gait_period)
        r = gait_probe(env, policy)
        print(f"| {name} | {r.vx:+.3f} | {r.vy:+.3f} | {r.wz:+.3f} | {r.single_stance:.1%} | {r.foot_lift:.3f} | "
              f"{r.cadence:.2f} | {r.swing:.3f} | {r.falls} |")  # fmt: skip
        out[name] = asdict(r)
    print(f"{args.num_envs} worlds per command, 5 s each (the first second not counted), height {PROBE_HEIGHT} m")
    return out


def _carry(args) -> int:
    if len(set(args.seeds)) < len(args.seeds):
        return _fail(f"--seeds {' '.join(map(str, args.seeds))} repeats a seed: the spread is over distinct seeds")
    named = _named(args.policy)
    stage = {n: carry.env_stage(lay["stage"]) for n, (_, lay) in named.items()}
    cases = carry.scenarios(tuple(args.objects), tuple(args.modes), tuple(args.terrains), tuple(args.masses))
    results = carry.evaluate({n: _loader(p, stage[n]) for n, (p, _) in named.items()}, stage, cases, args.seeds,
                             args.num_envs, args.seconds, args.device,
                             history={n: lay["history"] for n, (_, lay) in named.items()},
                             gait_period={n: lay["gait_period"] for n, (_, lay) in named.items()},
                             progress=_progress)  # fmt: skip
    print(carry.markdown(results, args.by_scenario))
    print(f"{len(cases)} scenarios x {len(args.seeds)} seeds, {args.num_envs} worlds, {args.seconds:g} s, actor mean")
    _write(args.json, results)
    return 0


def _merge(args) -> int:
    results = []
    for path in args.results:
        try:
            results.append(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as err:
            return _fail(f"{path} is not a readable carry --json result ({type(err).__name__})")
    merged = carry.merge(results)
    print(carry.markdown(merged, args.by_scenario))
    shape = {len(r["scenarios"]): len(r["seeds"]) for r in merged.values()}
    print(", ".join(f"{n} scenarios x {k} seeds" for n, k in shape.items()) + f", pooled from {len(results)} results")
    _write(args.json, merged)
    return 0


def _sweep(args) -> int:
    named = _named(args.policy)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ramps, verticals, summary = {}, {}, {}
    start = time.perf_counter()
    for k, (name, (path, layout)) in enumerate(named.items()):
        env = sweeps.sweep_env(args.num_envs, args.device, args.seed, layout["history"], args.object,
                               layout["stage"], layout["mode"], tuple(layout.get("obs_groups") or ()),
                               layout["gait_period"])  # fmt: skip
        policy, _ = load_policy(path, env, "wbc" if args.object == "none" else carry.env_stage(layout["stage"]))
        ramps[name] = sweeps.force_ramp(env, policy, max_force=args.max_force)
        verticals[name] = sweeps.vertical(env, policy)
        last_2s = int(round(2.0 / env.dt))
        heights = {f: float(tr.height[-last_2s:].mean()) for f, tr in verticals[name].items()}
        summary[name] = {"onset_force": sweeps.onset_force(ramps[name]), "height_under_force": heights,
                         "speed_under_held_force": sweeps.held_force(env, policy)}  # fmt: skip
        _progress(f"[{k + 1}/{len(named)}] {name} swept ({time.perf_counter() - start:.0f} s)")
    sweeps.plot_force_ramp(ramps, str(out / "force_ramp.png"))
    sweeps.plot_vertical(verticals, str(out / "vertical.png"))
    if args.rrd:
        sweeps.save_rrd(ramps, verticals, args.rrd)
    for name, s in summary.items():
        onset = "does not follow" if s["onset_force"] is None else f"follows from {s['onset_force']:.1f} N"
        heights = ", ".join(f"{f:g} N up on each palm: {h:.3f} m" for f, h in s["height_under_force"].items())
        held = " / ".join(f"{v:.2f}" for v in s["speed_under_held_force"].values())
        forces = " / ".join(f"{f:g}" for f in s["speed_under_held_force"])
        print(f"{name}: {onset}; pelvis {heights}; forward {held} m/s under {forces} N held")
    print(f"plots: {out / 'force_ramp.png'}, {out / 'vertical.png'}" + (f"; Rerun: {args.rrd}" if args.rrd else ""))
    _write(args.json, summary)
    return 0


def _curves(args) -> int:
    runs = {name: curves.read_progress(path) for name, path in _paths(args.run, "--run").items()}
    plotted = curves.plot_curves(runs, args.out, args.smooth)
    for name, run in runs.items():
        last = {k: run[k][np.isfinite(run[k])][-1] for k in plotted if k in run and np.isfinite(run[k]).any()}
        cells = ", ".join(f"{k} {v:.4g}" for k, v in last.items())
        line = f"{name}: {int(np.nanmax(run['it']))} iterations; last: {cells}"
        if "metric_interaction_force" not in run:  # stage 1 (the carry stages log the interaction force)
            met = curves.first_meeting(run, curves.STAGE1_GOALS, args.smooth)
            when = "never" if met is None else f"at iteration {met[0]} ({met[1] / 60:.1f} min in)"
            line += f"; stage-1 tracking goals met: {when}"
        print(line)
    print(f"plot: {args.out}")
    return 0


def _write(path: str | None, data) -> None:
    if path:
        Path(path).write_text(json.dumps(data, indent=1))


if __name__ == "__main__":
    sys.exit(main())
