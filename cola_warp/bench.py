"""`python -m cola_warp.bench`: raw captured physics vs the full env step, in the same run; `--fuzz`: random and
extreme actions, counting resets and non-finite values.

Physics steps/s counts world-steps (worlds x physics steps per second). Env steps/s counts
world-policy-steps; `ratio` = env steps/s x decimation / physics steps/s of the same scene. The raw physics
robot tips over and lies still, which MJWarp's early-exit solver makes cheap, so the `same states`
columns also time physics alone from snapshots of the running env: their ratio is the task kernels' cost.
"""

import itertools
import json
import time
from collections.abc import Callable
from dataclasses import replace

import mujoco_warp as mjw
import torch
import warp as wp

from cola_warp.assets.objects import OBJECTS
from cola_warp.assets.scene import FOOT_COLLIDERS, SOLE_CONTACTS, TERRAINS, SceneConfig, build_scene
from cola_warp.cli import OneLineParser, positive_int
from cola_warp.tasks import ColaEnv, carry_config, wbc_config
from cola_warp.tasks.config import RandomizationConfig
from cola_warp.viz.policy import Policy, load_policy
from cola_warp.world import World, WorldConfig


def _timed(fn: Callable[[], object], calls: int, device: str) -> float:
    """Seconds for `calls` calls of `fn`, the device synchronized before and after."""
    wp.synchronize_device(device)
    t = time.perf_counter()
    for _ in range(calls):
        fn()
    wp.synchronize_device(device)
    return time.perf_counter() - t


def _worst_solver_iterations(fn: Callable[[], object], data, calls: int = 20) -> float:
    """Mean over `calls` calls of the most Newton iterations any world took in the last physics step. On CUDA
    the solver loop runs until the slowest world has converged, so this number sets its cost."""
    worst = 0
    for _ in range(calls):
        fn()
        worst += int(data.solver_niter.numpy().max())
    return worst / calls


def time_physics(scene: SceneConfig, num_worlds: int, device: str, steps: int, buffers: dict | None = None
                 ) -> tuple[float, float]:  # fmt: skip
    """(world-steps/s, worst solver iterations) of the captured physics step (decimation 1), robot holding the
    keyframe targets; `buffers` may set nconmax and njmax."""
    cfg = WorldConfig(num_worlds=num_worlds, device=device, decimation=1, **(buffers or {}))
    world = World(build_scene(scene), cfg)
    world.reset()
    for _ in range(10):
        world.step()
    rate = num_worlds * steps / _timed(world.step, steps, device)
    return rate, _worst_solver_iterations(world.step, world.data)


def _stepped(env: ColaEnv, steps: int, policy: Policy | None) -> float:
    """Seconds of `steps` env steps: zero actions in one timed batch, or `policy`'s actions computed before each
    step, outside the timed part, so that both ways time the env step alone."""
    if policy is None:
        actions = torch.zeros(env.num_envs, 29, device=env.torch_device)
        return _timed(lambda: env.step(actions), steps, env.device)
    seconds = 0.0
    for _ in range(steps):
        actions = policy(env.obs)
        seconds += _timed(lambda a=actions: env.step(a), 1, env.device)
    return seconds


def time_env(env: ColaEnv, steps: int, policy: Policy | None = None) -> tuple[float, float]:
    """(env-steps/s, worst solver iterations) of the captured env step, zero actions or `policy`'s."""
    _stepped(env, 5, policy)
    rate = env.num_envs * steps / _stepped(env, steps, policy)
    return rate, _worst_solver_iterations(lambda: _stepped(env, 1, policy), env.world.data)


def time_same_states(env: ColaEnv, steps: int, repeats: int = 4, policy: Policy | None = None
                     ) -> tuple[float, float]:  # fmt: skip
    """(env-steps/s, physics world-steps/s) from the same env states, zero actions or `policy`'s.

    MJWarp's solver iterates until every world has converged, so a physics step costs what the worlds are
    doing: robots lying still are cheap, robots being steadied and reset are not. Here the physics-only
    graph (the support wrench and `decimation` physics steps, no task kernels) and the full env step both
    start from the same snapshot of a running env, `repeats` times from successive states, so their
    ratio is the cost of the task kernels alone."""
    world, device = env.world, env.device
    physics = world.capture(world.physics)
    t_env = t_phys = 0.0
    for _ in range(repeats):
        _stepped(env, steps, policy)
        saved = env.snapshot()
        t_phys += _timed(lambda: world.replay(physics, world.physics), steps, device)
        env.restore(saved)
        t_env += _stepped(env, steps, policy)
    n = env.num_envs * steps * repeats
    return n / t_env, n * world.decimation / t_phys


def kernel_times(env: ColaEnv, steps: int, policy: Policy | None = None, top: int = 14) -> dict[str, float]:
    """GPU milliseconds per env step of the `top` costliest kernels (and the rest, and the total), from CUDA
    activity timing of `steps` uncaptured steps of an env built with `capture=False`."""
    if not env.device.startswith("cuda") or env.cfg.capture:
        raise ValueError("kernel timing needs a CUDA env built with capture=False")
    _stepped(env, 2, policy)
    with wp.ScopedTimer("env step", print=False, cuda_filter=wp.TIMING_KERNEL, synchronize=True) as timer:
        _stepped(env, steps, policy)
    totals: dict[str, float] = {}
    for r in timer.timing_results:
        totals[r.name] = totals.get(r.name, 0.0) + r.elapsed / steps
    ranked = sorted(totals.items(), key=lambda kv: -kv[1])
    out = dict(ranked[:top])
    out["(other kernels)"] = sum(ms for _, ms in ranked[top:])
    out["(all kernels)"] = sum(totals.values())
    return out


def _env(scene: SceneConfig, num_worlds: int, device: str, randomized: bool = True, buffers: dict | None = None,
         capture: bool = True) -> ColaEnv:  # fmt: skip
    """The bench's env (one per scene, shared by the env measurements), as trained (domain randomization on) or
    with nominal physics, stepped twice so that both alternating step graphs are captured before timing."""
    common = dict(num_envs=num_worlds, device=device, **(buffers or {}))
    cfg = replace(carry_config(scene.object, **common) if scene.object else wbc_config(**common), scene=scene)
    if not randomized:
        cfg = replace(cfg, randomization=RandomizationConfig.off())
    env = ColaEnv(replace(cfg, capture=capture))
    env.step(torch.zeros(num_worlds, 29, device=env.torch_device))
    env.step(torch.zeros(num_worlds, 29, device=env.torch_device))
    return env


def time_breakdown(env: ColaEnv, steps: int) -> dict[str, float]:
    """Milliseconds per call of each stage of the env step, each captured as its own graph and replayed."""
    world, views, device = env.world, env._obs_views[0], env.device
    stages = {
        "physics step": lambda: mjw.step(world.model, world.data),
        "support wrench": env._launch_support,
        "post-physics (state, rewards, terminations, metrics, stats)": env._post_physics,
        "masked reset (mjw.reset_data + randomization)": lambda: world.reset_masked(refresh=False),
        "commands + observations + histories": lambda: env._begin_episodes(views),
    }
    out = {}
    for name, fn in stages.items():
        graph = world.capture(fn)
        world.replay(graph, fn)
        out[name] = _timed(lambda g=graph, f=fn: world.replay(g, f), steps, device) / steps * 1e3
    return out


def fuzz(env: ColaEnv, steps: int, seed: int = 0, burst_every: int = 50, burst_share: float = 0.1) -> dict:
    """`steps` env steps of random actions N(0, 1), and every `burst_every` steps a burst of extreme ones (±1000,
    inf, NaN) in `burst_share` of the worlds. Counted on the device, read once at the end: world-steps, worlds reset
    for diverging or for overflowing a contact/constraint buffer, and non-finite values seen in any observation
    group or reward (the env must never return one)."""
    n, dev = env.num_envs, env.torch_device
    g = torch.Generator(device=dev).manual_seed(seed)
    extreme = torch.tensor([1e3, -1e3, float("inf"), float("nan")], device=dev)
    counts = torch.zeros(3, dtype=torch.int64, device=dev)  # diverged, overflow, non-finite
    data = env.world.data
    nefc, nacon = wp.to_torch(data.nefc), wp.to_torch(data.nacon)
    peak = torch.zeros(2, dtype=torch.int64, device=dev)  # most rows in one world, most contacts in all worlds
    env.reset()
    start = time.perf_counter()
    for k in range(steps):
        actions = torch.randn(n, 29, generator=g, device=dev)
        if k % burst_every == 0:
            hit = torch.rand(n, 1, generator=g, device=dev) < burst_share
            pick = extreme[torch.randint(0, 4, (n, 29), generator=g, device=dev)]
            actions = torch.where(hit, pick, actions)
        obs, reward, done, _ = env.step(actions)
        ended = done.bool()
        counts[0] += (ended & (env.t_failures[:, 2] == 1)).sum()
        counts[1] += (ended & (env.t_failures[:, 3] == 1)).sum()
        counts[2] += (~torch.isfinite(reward)).sum() + sum((~torch.isfinite(v)).sum() for v in obs.values())
        torch.maximum(peak, torch.stack([nefc.max(), nacon[0]]).to(torch.int64), out=peak)
    wp.synchronize_device(env.device)
    seconds = time.perf_counter() - start
    diverged, overflow, nonfinite = counts.tolist()
    rows, contacts = peak.tolist()
    return {"world_steps": n * steps, "diverged_resets": diverged, "overflow_resets": overflow,
            "non_finite_values": nonfinite, "seconds": seconds, "njmax": env.world.njmax, "peak_rows": rows,
            "naconmax": data.naconmax, "peak_contacts": contacts}  # fmt: skip


def _parser() -> OneLineParser:
    p = OneLineParser(prog="python -m cola_warp.bench", description=__doc__)
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    p.add_argument("--num-worlds", type=positive_int, nargs="+", default=[4], help="one or more world counts")
    p.add_argument("--objects", nargs="+", default=["none", *OBJECTS], choices=["none", *OBJECTS],
                   help="'none' is the G1 alone")  # fmt: skip
    p.add_argument("--steps", type=positive_int, default=None, help="timed steps (default: 200 on CUDA, 20 on CPU)")
    p.add_argument("--physics-only", action="store_true", help="skip the env measurement")
    p.add_argument("--breakdown", action="store_true", help="also time each stage of the env step (uncaptured)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--fuzz", action="store_true",
                   help="instead: random and extreme actions in the WBC and the mixed-object teacher envs")  # fmt: skip
    p.add_argument("--fuzz-steps", type=positive_int, default=None,
                   help="env steps per fuzzed env (default: 10^7 world-steps on CUDA, 200 steps on CPU)")  # fmt: skip
    p.add_argument("--terrain", default="flat", choices=list(TERRAINS), help="ground of every scene")
    p.add_argument("--foot-colliders", nargs="+", default=[SceneConfig().foot_collider], choices=FOOT_COLLIDERS,
                   help="foot collision geometry; several: each scene once per collider")  # fmt: skip
    p.add_argument("--sole-contacts", nargs="+", default=[SceneConfig().sole_contact], choices=SOLE_CONTACTS,
                   help="how sphere feet meet a tiled terrain; several: each tiled scene once per way")  # fmt: skip
    p.add_argument("--solver-iterations", type=positive_int, nargs="+", default=[SceneConfig().solver_iterations],
                   help="cap on Newton iterations a physics step; several: each scene once per cap")  # fmt: skip
    p.add_argument("--compare-randomization", action="store_true",
                   help="also time each scene with nominal physics on flat ground (and, off flat ground, randomized on "
                        "flat ground)")  # fmt: skip
    p.add_argument("--nconmax", type=positive_int, default=None,
                   help="contacts per world (default: sized from the scene)")  # fmt: skip
    p.add_argument("--njmax", type=positive_int, default=None,
                   help="constraint rows per world (default: sized from the scene)")  # fmt: skip
    p.add_argument("--compare-object-collision", action="store_true",
                   help="also time each carry scene with the object colliding with the floor only")  # fmt: skip
    p.add_argument("--policy", default=None,
                   help="a stage-1 checkpoint (.pt or .onnx) whose actions drive the env (only with --objects none); "
                        "default: zero actions")  # fmt: skip
    p.add_argument(
        "--kernels",
        action="store_true",
        help="also time every kernel of the env step on the GPU (uncaptured; CUDA only)",
    )
    return p


def main(argv: list[str] | None = None) -> list[dict]:
    p = _parser()
    args = p.parse_args(argv)
    if args.policy is not None and args.objects != ["none"]:
        p.error("--policy drives the stage-1 env: pass --objects none with it")
    if args.kernels and not args.device.startswith("cuda"):
        p.error("--kernels times kernels with CUDA activity timing: pass --device cuda with it")
    args.buffers = {k: v for k, v in (("nconmax", args.nconmax), ("njmax", args.njmax)) if v is not None}
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    if args.fuzz:
        return _fuzz_main(args)
    steps = args.steps or (200 if args.device.startswith("cuda") else 20)
    decimation = 4
    rows = []
    for n in args.num_worlds:
        for name, scene, randomized in _bench_scenes(args):
            phys, phys_iters = time_physics(scene, n, args.device, steps * decimation, args.buffers)
            row = {"scene": name, "worlds": n, "physics_steps_per_s": phys, "physics_solver_iterations": phys_iters}
            needs_env = not args.physics_only or args.breakdown
            env = _env(scene, n, args.device, randomized, args.buffers) if needs_env else None
            policy = _policy(args.policy, env) if env is not None else None
            if not args.physics_only:
                rate, env_iters = time_env(env, steps, policy)
                row.update(env_steps_per_s=rate, ratio=rate * decimation / phys, env_solver_iterations=env_iters)
                env_same, phys_same = time_same_states(env, max(steps // 4, 5), policy=policy)
                row.update(
                    same_state_env_steps_per_s=env_same,
                    same_state_physics_steps_per_s=phys_same,
                    same_state_ratio=env_same * decimation / phys_same,
                )
            if args.breakdown:
                row["breakdown_ms"] = time_breakdown(env, steps)
            if args.kernels:
                uncaptured = _env(scene, n, args.device, randomized, args.buffers, capture=False)
                row["kernel_ms"] = kernel_times(uncaptured, max(steps // 10, 5), _policy(args.policy, uncaptured))
            rows.append(row)
            if not args.json:
                extra = ""
                if "ratio" in row:
                    extra = (
                        f"  env {row['env_steps_per_s']:>10,.0f}/s  ratio {row['ratio']:.3f}  |  same states: "
                        f"physics {row['same_state_physics_steps_per_s']:>11,.0f}/s  env "
                        f"{row['same_state_env_steps_per_s']:>10,.0f}/s  ratio {row['same_state_ratio']:.3f}"
                    )
                print(f"{name:>16} {n:>7} worlds  physics {phys:>12,.0f}/s{extra}", flush=True)
                iters = f"physics {phys_iters:.1f}" + (f", env {row['env_solver_iterations']:.1f}" if extra else "")
                print(f"{'':>19}worst-world solver iterations per physics step: {iters}", flush=True)
                for stage, ms in row.get("breakdown_ms", {}).items():
                    print(f"{'':>19}{stage:<62} {ms:8.3f} ms", flush=True)
                for kernel, ms in row.get("kernel_ms", {}).items():
                    print(f"{'':>19}{kernel[:62]:<62} {ms:8.3f} ms per env step", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))
    return rows


def _policy(path: str | None, env: ColaEnv) -> Policy | None:
    """The checkpoint's deterministic actor on `env`, or None (zero actions)."""
    return None if path is None else load_policy(path, env, "wbc")[0]


def _bench_scenes(args) -> list[tuple[str, SceneConfig, bool]]:
    """(row name, scene, randomized) for every object, foot collider, solver cap and (on a tiled terrain) sole
    contact asked for, with the comparisons asked for."""
    out = []
    contacts = args.sole_contacts if args.terrain not in ("flat", "slope") else args.sole_contacts[:1]
    for feet, iterations in itertools.product(args.foot_colliders, args.solver_iterations):
        tag = f"/{feet}" if len(args.foot_colliders) > 1 else ""
        tag += f"/it{iterations}" if len(args.solver_iterations) > 1 else ""
        common = dict(foot_collider=feet, solver_iterations=iterations)
        for name in args.objects:
            obj = None if name == "none" else name
            for contact in contacts:
                scene = SceneConfig(object=obj, terrain=args.terrain, sole_contact=contact, **common)
                out.append((name + (f"/{contact}" if len(contacts) > 1 else "") + tag, scene, True))
            if args.compare_object_collision and obj is not None:
                scene = SceneConfig(object=obj, terrain=args.terrain, object_meets_robot=False, **common)
                out.append((f"{name}/floor-only{tag}", scene, True))
            if args.compare_randomization:
                flat = SceneConfig(object=obj, **common)
                if args.terrain != "flat":  # splits the cost: terrain (this row against the first), randomization
                    out.append((f"{name}/flat{tag}", flat, True))
                out.append((f"{name}/nominal{tag}", flat, False))
    return out


def _fuzz_main(args) -> list[dict]:
    rows = []
    for n in args.num_worlds:
        steps = args.fuzz_steps or (max(10**7 // n, 1) if args.device.startswith("cuda") else 200)
        common = dict(num_envs=n, device=args.device, **args.buffers)
        envs = (("wbc", wbc_config(args.terrain, **common)),
                ("teacher/mixed", carry_config("mixed", args.terrain, **common)))  # fmt: skip
        for stage, cfg in envs:
            row = {"env": stage, "worlds": n, **fuzz(ColaEnv(cfg), steps)}
            rows.append(row)
            if not args.json:
                print(f"fuzz {stage:>13} {n:>6} worlds  {row['world_steps']:>12,} world-steps  {row['seconds']:.0f} s  "
                      f"diverged resets {row['diverged_resets']}  overflow resets {row['overflow_resets']}  "
                      f"non-finite values {row['non_finite_values']}  peak rows {row['peak_rows']}/{row['njmax']} "
                      f"in one world  peak contacts {row['peak_contacts']:,}/{row['naconmax']:,} in all",
                      flush=True)  # fmt: skip
    if args.json:
        print(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
