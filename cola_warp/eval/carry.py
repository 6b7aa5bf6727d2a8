"""The paper's carry table from deterministic rollouts: every policy in the same fixed scenarios and seeds.

Per step of every alive world: Lin. Vel. |v_robot - v_human| (horizontal), Ang. Vel. |w_robot - w_human| (yaw),
Height Err. |h_human end - h_robot end|, Avg E.F. |F_support-object| (horizontal); means over alive steps, then
mean and spread (standard deviation) over seeds. Beside the paper's four, Human lag |v_applied - v_human|
(horizontal): how far the human falls short of the velocity it means to walk at. Lin. Vel. is relative to the
human's actual motion, so a robot that stands its ground and holds the human back reads well there; here it does
not. And Intent made: over the steps where the human means to walk (|v_applied| >= 0.2 m/s), the human's speed
along the way it means to go as a share of the speed it means (sum of v_human . u_applied over sum of
|v_applied|): 1 when the pair goes where and as fast as the human means, 0 when the robot holds it in place.
And Ang. Vel. over 0.5 s: |mean w_robot - mean w_human| over the trailing 0.5 s, on the steps that close a window
a world lived through: a rapid gait's yaw-rate chatter (a 5 Hz tapping turns the pelvis back and forth two and a
half times a window) leaves it, a turn the robot does not follow stays; its gap to Ang. Vel. is the chatter's share.
Also the share of worlds whose episode ended in a fall or a dropped object, and the seconds a world lived
(the rollout's length for one that never failed): the per-step means cover only the steps before a failure, so a
policy that fails early is read beside how long it lived.
Physics nominal (no domain randomization), object length nominal.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from cola_warp.assets.objects import OBJECTS
from cola_warp.assets.scene import Scene
from cola_warp.tasks.config import RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import ColaEnv
from cola_warp.viz.policy import Policy

METRICS = ("lin_vel_err", "ang_vel_err", "ang_vel_err_slow", "height_err", "interaction_force", "human_lag",
           "intent_made", "fell", "dropped", "lived_s")  # fmt: skip
WALKING_INTENT = 0.2
"""|v_applied| (m/s) from which a step counts towards Intent made: the human means to walk."""
SLOW_WINDOW = 0.5
"""Seconds over which Ang. Vel. over 0.5 s averages both yaw rates."""
MASSES = {"nominal": (1.0, 1.0), "heavy": (1.5, 1.5)}
"""Object mass factors: the training range's centre, and half again heavier than its default (outside every
object's training range)."""


@dataclass(frozen=True)
class Scenario:
    """One evaluation condition."""

    object: str
    mode: str
    terrain: str
    mass: str

    @property
    def name(self) -> str:
        return f"{self.object}/{self.mode}/{self.terrain}/{self.mass}"


def scenarios(objects=tuple(OBJECTS), modes=("follower", "leader"), terrains=("flat", "slope"),
              masses=tuple(MASSES)) -> list[Scenario]:  # fmt: skip
    """The fixed scenario set: every combination, in this order."""
    return [Scenario(o, m, t, w) for o in objects for m in modes for t in terrains for w in masses]


def env_stage(stage: str) -> str:
    """The carry env a policy of `stage` runs in: the teacher's (privileged groups), else the student's
    (proprioception; a stage-1 policy there is the Locomotion baseline)."""
    return "teacher" if stage == "teacher" else "student"


def carry_env(s: Scenario, stage: str, num_envs: int, device: str, seed: int, history: int | None,
              scene: Scene | None = None, **overrides) -> ColaEnv:  # fmt: skip
    """The scenario's env at nominal physics (`overrides`: further TaskConfig fields; `scene`: the scene already
    built for it)."""
    resets = ResetConfig(joint_noise=0.0, randomize_object=False, object_mass_range=MASSES[s.mass])
    return ColaEnv(stage_config(stage, s.object, s.terrain, s.mode, history, num_envs=num_envs, device=device,
                                seed=seed, resets=resets, randomization=RandomizationConfig.off(), **overrides),
                   scene=scene)  # fmt: skip


@torch.inference_mode()
def rollout_metrics(env: ColaEnv, policy: Policy, seconds: float) -> dict[str, float]:
    """One rollout of every world from a fresh reset; see the module docstring."""
    steps = env.rollout_steps(seconds)
    obs = env.reset()
    dev = env.torch_device
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=dev)
    fell = torch.zeros_like(alive)
    dropped = torch.zeros_like(alive)
    sums, count = torch.zeros(5, device=dev), torch.zeros((), device=dev)
    made, meant = torch.zeros((), device=dev), torch.zeros((), device=dev)
    lived = torch.zeros(env.num_envs, device=dev)
    window = max(1, int(round(SLOW_WINDOW / env.dt)))
    yaw_gap = torch.zeros(window, env.num_envs, device=dev)  # w_robot - w_human, the last `window` steps
    run = torch.zeros(env.num_envs, dtype=torch.long, device=dev)  # live steps in a row
    slow_sum, slow_count = torch.zeros((), device=dev), torch.zeros((), device=dev)
    for i in range(steps):
        obs, _, done, _ = env.step(policy(obs))
        lived += alive  # a world lives the step it fails in
        ended = done.bool() & ~env.t_truncated.bool() & alive
        fell |= ended & (env.t_failures[:, 0] == 1)
        dropped |= ended & (env.t_failures[:, 1] == 1)
        alive &= ~ended
        v, sv, intent = env.t_robot_lin_vel[:, :2], env.t_carry_support_vel[:, :2], env.t_applied[:, :2]
        gap = env.t_robot_ang_vel[:, 2] - env.t_carry_support_yaw_rate
        errs = torch.stack([(v - sv).norm(dim=1), gap.abs(),
                            (env.t_carry_human_end[:, 2] - env.t_carry_robot_end[:, 2]).abs(),
                            env.t_carry_force[:, :2].norm(dim=1),
                            (intent - sv).norm(dim=1)])  # fmt: skip
        live = alive & ~done.bool()
        sums += (errs * live).sum(dim=1)
        count += live.sum()
        yaw_gap[i % window] = gap
        run = torch.where(live, run + 1, 0)
        closes = run >= window
        slow_sum += (yaw_gap.mean(dim=0).abs() * closes).sum()
        slow_count += closes.sum()
        speed = intent.norm(dim=1)
        walking = live & (speed >= WALKING_INTENT)
        made += ((sv * intent).sum(dim=1) / speed.clamp(min=1e-6) * walking).sum()
        meant += (speed * walking).sum()
    means = (sums / count.clamp(min=1)).tolist()
    means.insert(2, float(slow_sum / slow_count) if slow_count > 0 else float("nan"))
    means.append(float(made / meant) if meant > 0 else float("nan"))
    per_world = [float(fell.float().mean()), float(dropped.float().mean()), float(lived.mean()) * env.dt]
    return dict(zip(METRICS, [*means, *per_world], strict=True))


def evaluate(policies: dict[str, Callable[[ColaEnv], Policy]], stage: dict[str, str], cases: list[Scenario],
             seeds: list[int], num_envs: int, seconds: float, device: str,
             history: dict[str, int | None] | None = None, gait_period: dict[str, float] | None = None,
             progress: Callable[[str], None] | None = None) -> dict[str, dict]:  # fmt: skip
    """{policy: `summarize` of its runs}; `policies` maps a name to a loader that builds the policy for an env (the
    env is built per scenario and seed, with the policy's `history` and gait clock, `gait_period`); `stage` is the
    env stage each policy runs in (teacher: privileged groups; student/wbc: proprioception). `progress`, if given,
    gets a line after each rollout."""
    out = {}
    total, done, start = len(policies) * len(cases) * len(seeds), 0, time.perf_counter()
    for name, load in policies.items():
        runs = {}  # scenario -> {seed: metrics}
        for case in cases:
            runs[case.name] = {}
            for seed in seeds:
                env = carry_env(case, stage[name], num_envs, device, seed, (history or {}).get(name),
                                gait_period=(gait_period or {}).get(name, 0.0))  # fmt: skip
                r = runs[case.name][seed] = rollout_metrics(env, load(env), seconds)
                done += 1
                if progress is not None:
                    spent = time.perf_counter() - start
                    progress(f"[{done}/{total}] {name} {case.name} seed {seed}: Lin. Vel. {r['lin_vel_err']:.3f}, "
                             f"Avg E.F. {r['interaction_force']:.2f} N ({spent:.0f} s)")  # fmt: skip
        out[name] = summarize(runs)
    return out


def summarize(runs: dict[str, dict[int, dict[str, float]]]) -> dict:
    """One policy's results from its runs {scenario: {seed: metrics}}, every scenario run on the same seeds:
    {"scenarios": {name: {metric: (mean, std over seeds)}}, "overall": {metric: (mean, std over seeds of the mean
    over scenarios)}, "seeds": [...], "runs": {name: {seed: metrics}}} (the runs, so that `merge` can pool them)."""
    seeds = sorted(next(iter(runs.values())))
    for case, by_seed in runs.items():
        if sorted(by_seed) != seeds:
            raise ValueError(f"{case} was run on seeds {sorted(by_seed)} and other scenarios on {seeds}: the "
                             "overall spread needs every scenario on every seed")  # fmt: skip
    per_case = {case: {m: _spread([r[s][m] for s in seeds]) for m in METRICS} for case, r in runs.items()}
    per_seed = {m: [_spread([r[s][m] for r in runs.values()])[0] for s in seeds] for m in METRICS}
    return {"scenarios": per_case, "overall": {m: _spread(v) for m, v in per_seed.items()}, "seeds": seeds,
            "runs": {case: {str(s): r[s] for s in seeds} for case, r in runs.items()}}  # fmt: skip


def merge(results: list[dict]) -> dict:
    """Pools `evaluate` results read back from `--json` (seeds, or scenarios, split over several runs) into the
    results of one evaluation over all of them; a policy's run of one scenario and seed found twice is refused."""
    runs: dict[str, dict[str, dict[int, dict[str, float]]]] = {}
    for result in results:
        for name, res in result.items():
            if "runs" not in res:
                raise ValueError(f"{name}'s results hold no per-seed runs (written before they were kept): rerun it")
            for case, by_seed in res["runs"].items():
                pooled = runs.setdefault(name, {}).setdefault(case, {})
                for seed, metrics in by_seed.items():
                    if int(seed) in pooled:
                        raise ValueError(f"{name} {case} seed {seed} is in two of the results: pool distinct runs")
                    pooled[int(seed)] = metrics
    return {name: summarize(r) for name, r in runs.items()}


def _spread(values: list[float]) -> tuple[float, float]:
    """Mean and standard deviation over the values that are defined (Intent made is not where the human never
    meant to walk); NaN if none is."""
    defined = [v for v in values if np.isfinite(v)]
    if not defined:
        return float("nan"), float("nan")
    return float(np.mean(defined)), float(np.std(defined))


def markdown(results: dict[str, dict], by_scenario: bool = False) -> str:
    """The paper's table: one row per policy (means over scenarios ± the spread over seeds), optionally per scenario."""
    head = (
        "| policy | Lin. Vel. (m/s) | Ang. Vel. (rad/s) | Ang. Vel. over 0.5 s | Height Err. (m) | Avg E.F. (N) "
        "| Human lag (m/s) | Intent made | fell | dropped | lived (s) |"
    )
    lines = [head, "|" + "---|" * 11]

    def row(label: str, r: dict) -> str:
        cells = ["–" if not np.isfinite(r[m][0])
                 else f"{r[m][0]:.2f} ± {r[m][1]:.2f}" if m in ("interaction_force", "intent_made", "lived_s")
                 else f"{r[m][0]:.3f} ± {r[m][1]:.3f}" for m in METRICS]  # fmt: skip
        return f"| {label} | " + " | ".join(cells) + " |"

    for name, res in results.items():
        lines.append(row(name, res["overall"]))
        if by_scenario:
            lines += [row(f"{name} · {case}", r) for case, r in res["scenarios"].items()]
    return "\n".join(lines)
