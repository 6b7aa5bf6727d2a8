"""Builds a stage's env and rsl-rl runner; saves layout-checked, atomic, resumable checkpoints."""

import contextlib
import io
import json
import statistics
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
import warp as wp
from rsl_rl.runners import DistillationRunner, OnPolicyRunner

from cola_warp.tasks.env import ColaEnv
from cola_warp.train import checkpoints as ck
from cola_warp.train.episodes import DeferredEpisodeBook
from cola_warp.train.models import load_actor_state, stage1_weights, widened_history
from cola_warp.train.stages import TrainArgs, runner_config, task_config
from cola_warp.train.vecenv import ColaVecEnv

ADAPTIVE_FLOOR = 1e-5
"""rsl-rl's lowest adaptive PPO learning rate: where a resume without optimizer moments restarts it."""


class RateFloorWatch:
    """Notices when PPO's KL-adaptive rate sits at its floor: every update then overshoots twice the desired KL, so
    the policy hardly moves (low-noise teachers resumed on 64 CPU worlds stayed there for all of their 186-569
    iterations)."""

    def __init__(self, patience: int = 50, floor: float = ADAPTIVE_FLOOR) -> None:
        self.patience, self.floor, self.iterations = patience, floor, 0

    def update(self, rate: float) -> str | None:
        """The warning, on the `patience`-th iteration in a row at the floor (once per stay there), else None."""
        self.iterations = self.iterations + 1 if rate <= self.floor * (1 + 1e-6) else 0
        if self.iterations != self.patience:
            return None
        return (f"the KL-adaptive learning rate has sat at its {self.floor:g} floor for {self.patience} iterations: "
                "each update overshoots the desired KL and the policy barely changes; train on more worlds, or "
                "set --lr-schedule fixed with a --learning-rate")  # fmt: skip


class _OutOfTime(Exception):
    """Raised after the iteration that passes `TrainArgs.max_seconds`."""


class _Checkpointing:
    """Mixed into the rsl-rl runners: atomic saves carrying the layout and RNG, one-line progress."""

    layout: dict
    vec: ColaVecEnv
    deadline: float | None = None
    """time.time() past which training stops at the end of an iteration."""
    rate_watch: RateFloorWatch | None = None
    """Set under the adaptive PPO schedule."""
    base_path: str | None = None
    """The previous stage's checkpoint the run was built with (`--base`)."""

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        env_rng = self.vec.env.rng.numpy().copy()
        key = "student" if "student" in self.cfg else "actor"
        saved["infos"] = {
            "layout": self.layout, "rng": ck.rng_state(env_rng), "actor_cfg": self.cfg[key],
            "actor_obs_groups": self.cfg["obs_groups"][key], "actor_key": f"{key}_state_dict", **(infos or {}),
        }  # fmt: skip
        if self.vec.env.tiles is not None:
            saved["infos"]["terrain_levels"] = self.vec.env.t_level.cpu().numpy().copy()
        ck.atomic_save(saved, path)

    def load_resume(self, path: str) -> None:
        ckpt = ck.read(path, map_location=self.device)
        self._add_gait_clock(ckpt, path)
        ck.check_layout(ckpt, self.layout, path)
        self._widen_for_critic(ckpt, path)
        parts = ck.resume_parts(ckpt)
        if self.layout["stage"] == "teacher" and hasattr(self.alg.actor, "base"):  # a residual teacher
            note = ck.base_note(ckpt, self.alg.actor.base.state_dict(), path, self.base_path)
            if note:
                print(f"[teacher] {note}", flush=True)
        if parts is not None:
            print(f"[{self.layout['stage']}] {path} holds no optimizer moments: Adam restarts from zero", flush=True)
        self.alg.load(ckpt, parts, True)
        if "student_state_dict" in ckpt and ck.TEACHER_KEY not in ckpt:
            note = ck.teacher_note(ckpt, self.alg.save()[ck.TEACHER_KEY], path)
            if note:
                print(f"[{self.layout['stage']}] {note}", flush=True)
        if self.cfg["algorithm"].get("schedule") != "adaptive":
            self._keep_fixed_rate(path)
        elif parts is not None:
            self._restart_adaptive_rate()
        self.current_learning_iteration = ckpt["iter"] + 1
        env_rng = ck.restore_rng(ckpt["infos"]["rng"])
        env = self.vec.env
        if len(env_rng) == env.num_envs:
            env.rng.assign(wp.array(env_rng, dtype=wp.uint32, device=env.device))
        else:  # the worlds' random streams belong to a run of another size: keep this run's seeds
            print(f"[{self.layout['stage']}] {path} was saved with {len(env_rng)} worlds, this run has "
                  f"{env.num_envs}: the worlds' random streams start from this run's seed", flush=True)  # fmt: skip
        self._restore_terrain_levels(ckpt["infos"].get("terrain_levels"), path)

    def _add_gait_clock(self, ckpt: dict, path: str) -> None:
        """A stage 1 without a gait clock, resumed by one with: the clock's inputs start at zero weight in the actor
        and the critic, so the policy goes on unchanged until the schedule's reward teaches it the clock."""
        got = (ckpt.get("infos") or {}).get("layout")
        width = self.layout["obs_dims"].get("gait")
        if self.layout["stage"] != "wbc" or width is None or got is None or got["stage"] != "wbc":
            return
        if "gait" not in got["obs_dims"]:
            ck.add_gait_inputs(ckpt, width, self.layout["gait_period"])
            print(f"[wbc] {path} had no gait clock: its inputs start at zero weight", flush=True)

    def _widen_for_critic(self, ckpt: dict, path: str) -> None:
        """A teacher that did not read the critic group, resumed by one that does: the new inputs start at zero
        weight (the actions are the checkpoint's) and at the critic's own normalizer statistics of that group."""
        old, new = ckpt["infos"].get("actor_obs_groups"), self.cfg["obs_groups"].get("actor")
        if self.layout["stage"] != "teacher" or old is None or list(old) == list(new):
            return
        if list(old) + ["critic"] != list(new):
            hint = " (pass --teacher-reads-critic)" if list(new) + ["critic"] == list(old) else ""
            raise ValueError(f"{path}'s actor reads {list(old)}, this run's reads {list(new)}{hint}")
        ck.widen_actor_inputs(ckpt, self.layout["obs_dims"]["critic"])
        print(f"[teacher] {path} did not read the critic group: its inputs start at zero weight", flush=True)

    def _restore_terrain_levels(self, saved: np.ndarray | None, path: str) -> None:
        """The curriculum goes on where it was: each world back on its saved level (a run of another size draws
        its worlds' levels from the saved ones, so the mix of levels is kept; levels past this terrain's last
        row are clipped to it)."""
        env = self.vec.env
        if env.tiles is None or saved is None:
            return
        levels = np.asarray(saved)
        if len(levels) != env.num_envs:
            print(f"[{self.layout['stage']}] {path}: {env.num_envs} worlds draw their terrain levels from the "
                  f"{len(levels)} saved", flush=True)  # fmt: skip
            levels = np.random.choice(levels, env.num_envs)
        env.set_terrain_levels(np.clip(levels, 0, env.tiles.levels - 1))

    def reset_action_std(self, std: float) -> None:
        """Every joint's action std set to `std` (the policy's mean untouched)."""
        dist = self.alg.actor.distribution
        with torch.no_grad():
            if dist.std_type == "scalar":
                dist.std_param.fill_(std)
            else:
                dist.log_std_param.fill_(float(np.log(std)))
        print(f"[{self.layout['stage']}] action std reset to {std:g} on every joint", flush=True)

    def _restart_adaptive_rate(self) -> None:
        """Fresh Adam moments make the first steps sign steps of the full rate (at 1e-3 they moved a trained
        policy by a KL of 11 in one iteration); from the floor the KL-driven rate climbs back (x1.5 a mini-batch)
        as far as the desired KL allows."""
        self._set_rate(ADAPTIVE_FLOOR)

    def _keep_fixed_rate(self, path: str) -> None:
        """A fixed rate is this run's --learning-rate: loading Adam's state would otherwise bring back the rate the
        checkpoint was trained at."""
        rate, saved = self.cfg["algorithm"]["learning_rate"], self.alg.optimizer.param_groups[0]["lr"]
        if saved != rate:
            print(f"[{self.layout['stage']}] {path} trained at a rate of {saved:g}: this run's is {rate:g}", flush=True)
        self._set_rate(rate)

    def _set_rate(self, rate: float) -> None:
        """The algorithm's rate and every optimizer group's, which rsl-rl reads and updates separately."""
        self.alg.learning_rate = rate
        for group in self.alg.optimizer.param_groups:
            group["lr"] = rate

    def _one_line_log(self, original, **kw) -> None:
        self._log_iteration(original, **kw)
        if self.deadline is not None and self._time_is_up():
            raise _OutOfTime

    def _time_is_up(self) -> bool:
        """Rank 0's clock decides for every rank, so that all ranks stop after the same iteration."""
        if not self.is_distributed:
            return time.time() > self.deadline
        up = torch.tensor(float(time.time() > self.deadline), device=self.device)
        torch.distributed.broadcast(up, src=0)
        return bool(up.item())

    def _log_iteration(self, original, **kw) -> None:
        lg = self.logger
        self.episode_book.flush()
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl's own multi-line report
            original(**kw)
        if lg.writer is None:  # not rank 0 of a torchrun job, or no run folder: rsl-rl logs nothing either
            return
        it, total = kw["it"], kw["total_it"]
        n = self.cfg["num_steps_per_env"] * self.env.num_envs
        fps = n / (kw["collect_time"] + kw["learn_time"])
        reward = statistics.mean(lg.rewbuffer) if len(lg.rewbuffer) else float("nan")
        done = it + 1 - kw["start_it"]
        eta = lg.tot_time / max(done, 1) * (total - it - 1)
        log = {k.split("/")[-1]: float(v) for k, v in self.vec.log.items()}
        log["action_std"] = float(kw["action_std"].detach().mean())
        log["learning_rate"] = float(kw["learning_rate"])
        log["episode_length"] = statistics.mean(lg.lenbuffer) if len(lg.lenbuffer) else float("nan")
        losses = {f"loss_{k}": float(v) for k, v in (kw.get("loss_dict") or {}).items()}
        log.update(losses)
        track = "  ".join(f"{k}={log[k]:.3f}" for k in ("rew_track_lin_vel", "rew_obj_lin_vel", "metric_lin_vel_err",
                          "metric_ang_vel_err", "metric_height_err") if k in log)  # fmt: skip
        failed = "  ".join(f"{k}={log[k]:.3f}" for k in ("term_diverged", "term_overflow") if log.get(k, 0.0) > 0)
        if "terrain_level" in log:
            failed = f"terrain_level={log['terrain_level']:.2f}  {failed}"
        track = f"{track}  {failed}" if failed else track
        if "loss_behavior" in losses:  # distillation's one loss says how far the student is from its teacher
            track = f"{track}  loss_behavior={losses['loss_behavior']:.4f}"
        print(f"[{self.layout['stage']}] it {it + 1}/{total}  {fps:,.0f} steps/s  collect {kw['collect_time']:.2f}s  "
              f"learn {kw['learn_time']:.2f}s  reward {reward:.3f}  ep_len {log['episode_length']:.0f}  {track}  "
              f"std {log['action_std']:.2f}  lr {log['learning_rate']:.1e}  eta {eta:.0f}s", flush=True)  # fmt: skip
        if self.rate_watch is not None and (note := self.rate_watch.update(log["learning_rate"])):
            print(f"[{self.layout['stage']}] {note}", flush=True)
        if self.rrd_every and (it + 1) % self.rrd_every == 0:
            self._log_rollout(it + 1)
        if self.progress_file:
            with open(self.progress_file, "a") as f:
                row = {"it": it + 1, "time": time.time(), "steps_per_s": fps, "reward": reward,
                       "collect_s": kw["collect_time"], "learn_s": kw["learn_time"], **log}  # fmt: skip
                f.write(json.dumps(row) + "\n")

    def _log_rollout(self, it: int) -> None:
        """World 0's next seconds under the current deterministic policy, to rollout_<it>.rrd in the run folder.

        It steps the training env itself (no second env on the device); those steps are not stored for
        learning, so at most one transition of the next rollout straddles them."""
        from cola_warp.viz.rollout import save_rollout_rrd

        policy = self.alg.get_policy()
        path = Path(self.logger.log_dir) / f"rollout_{it}.rrd"
        with torch.inference_mode():
            save_rollout_rrd(self.vec.env, policy, path, seconds=self.rrd_seconds, world_ids=(0,), reset=False)
        self.vec.refresh_base_actions()  # the env stepped past the observations rsl-rl holds


class ColaPPORunner(_Checkpointing, OnPolicyRunner):
    """rsl-rl's OnPolicyRunner with cola_warp checkpoints."""


class ColaDistillationRunner(_Checkpointing, DistillationRunner):
    """rsl-rl's DistillationRunner with cola_warp checkpoints."""


def build(a: TrainArgs, run_dir: str | Path | None, rrd_every: int = 0,
          rrd_seconds: float = 4.0) -> tuple[_Checkpointing, ColaEnv]:  # fmt: skip
    """The env, its VecEnv and the runner of a stage; the previous stage's checkpoint is checked and loaded."""
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    if a.tf32 and a.device.startswith("cuda"):
        torch.set_float32_matmul_precision("high")
    teacher_hist = None
    if a.stage == "student":
        base = ck.read(a.base)
        ck.check_layout(base, {}, a.base, stage_from="teacher")
        teacher_hist = base["infos"]["layout"]["history"]
        a = replace(a, teacher_model=base["infos"]["actor_cfg"]["class_name"],
                    teacher_reads_critic="critic" in base["infos"]["actor_obs_groups"])  # fmt: skip
        a = _with_base_clock(a, base)
    elif a.stage == "teacher":
        wbc = ck.read(a.base)
        ck.check_layout(wbc, {}, a.base, stage_from="wbc")
        a = _with_base_clock(a, wbc)
    env = ColaEnv(task_config(a))
    residual = a.stage == "teacher" and a.baseline == "none"
    vec = ColaVecEnv(env, teacher_history=teacher_hist, base_actions=residual)
    cfg = runner_config(a)
    cls = ColaDistillationRunner if a.stage == "student" else ColaPPORunner
    device = str(env.torch_device)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the full model summaries
        runner = cls(vec, cfg, log_dir=str(run_dir) if run_dir else None, device=device)
    if device.startswith("cuda"):
        _fuse_adam(runner.alg)
    runner.vec = vec
    runner.base_path = a.base
    if residual:
        vec.attach_base(runner.alg.actor.base)
    runner.progress_file = Path(run_dir) / "progress.jsonl" if run_dir else None
    runner.rrd_every, runner.rrd_seconds = (rrd_every if run_dir else 0), rrd_seconds
    runner.layout = ck.layout(a.stage, a.mode, a.history_len, env.observation_dims, 29, a.gait_period)
    runner.rate_watch = RateFloorWatch() if cfg["algorithm"].get("schedule") == "adaptive" else None
    runner.episode_book = DeferredEpisodeBook(runner.logger, cfg["num_steps_per_env"])
    runner.logger.process_env_step = runner.episode_book.process_env_step
    original = runner.logger.log
    runner.logger.log = lambda **kw: runner._one_line_log(original, **kw)
    if a.stage == "student":
        runner.alg.load(base, {"teacher": True}, True)
        if a.student_init == "wbc" and a.baseline != "transformer":
            student = runner.alg.get_policy()
            student.load_state_dict(widened_history(stage1_weights(base["actor_state_dict"]), student.state_dict()))
    elif a.stage == "teacher" and a.baseline == "vanilla_mlp":
        runner.alg.get_policy().load_state_dict(load_actor_state(a.base))  # PPO end-to-end from the WBC weights
    if run_dir:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        (Path(run_dir) / "config.json").write_text(json.dumps({"args": asdict(a), "runner": cfg, "env": repr(env.cfg)},
                                                              indent=1, default=str))  # fmt: skip
    return runner, env


def _with_base_clock(a: TrainArgs, base: dict) -> TrainArgs:
    """A carry stage reads its base's gait clock, if it has one (the baselines that slice the policy group do not)."""
    period = base["infos"]["layout"].get("gait_period", 0.0)
    if a.gait_period not in (0.0, period):
        raise ValueError(f"gait period {a.gait_period:g} s is not the base's ({period:g} s): a carry stage reads its "
                         "base's clock")  # fmt: skip
    if period > 0 and a.baseline in ("explicit_goal", "transformer"):
        raise ValueError(f"the {a.baseline} baseline does not read a gait clock, and {a.base} has one")
    return replace(a, gait_period=period)


def _drop_rows_after(progress: Path, iteration: int) -> None:
    """Keeps the rows of iterations 1..`iteration` (those the resumed checkpoint had done), atomically."""
    rows = [line for line in progress.read_text().splitlines() if line.strip()]
    kept = [line for line in rows if json.loads(line)["it"] <= iteration]
    tmp = progress.with_suffix(".tmp")
    tmp.write_text("".join(line + "\n" for line in kept))
    tmp.replace(progress)


def _fuse_adam(alg) -> None:
    """rsl-rl's Adam as CUDA's fused kernel: the same update in one launch per step instead of a dozen."""
    opt = alg.optimizer
    if type(opt) is torch.optim.Adam:
        params = [p for group in opt.param_groups for p in group["params"]]
        alg.optimizer = torch.optim.Adam(params, lr=opt.param_groups[0]["lr"], fused=True)


def train(a: TrainArgs, run_dir: str | Path | None, resume: str | None = None, rrd_every: int = 0,
          rrd_seconds: float = 4.0) -> Path | None:  # fmt: skip
    """Runs the stage until `a.max_iterations` iterations in all (a resumed run continues its count; rows of
    `progress.jsonl` after the resumed checkpoint are dropped); returns the final checkpoint path.

    `rrd_every` > 0 logs world 0's rollout to `rollout_<it>.rrd` in the run folder every that many iterations."""
    if a.reset_action_std is not None and not resume:
        raise ValueError("--reset-action-std resets a resumed policy's std: it needs --resume")
    runner, _ = build(a, run_dir, rrd_every, rrd_seconds)
    if resume:
        runner.load_resume(resume)
    if a.reset_action_std is not None:
        runner.reset_action_std(a.reset_action_std)
    done = runner.current_learning_iteration
    remaining = a.max_iterations - done
    if remaining < 1:
        raise ValueError(f"{resume} is at iteration {done}; --max-iterations {a.max_iterations} is the run's total "
                         "and is already reached")  # fmt: skip
    if resume and runner.progress_file and runner.progress_file.exists():
        _drop_rows_after(runner.progress_file, done)
    start = time.time()
    runner.deadline = start + a.max_seconds if a.max_seconds is not None else None
    try:
        # as the release trains: every world starts at a random step of its episode, so episodes (and the
        # timeouts that end them) do not all end together in every run and after every resume
        runner.learn(remaining, init_at_random_ep_len=True)
    except _OutOfTime:
        it = runner.current_learning_iteration
        if runner.logger.writer is not None:
            runner.save(str(Path(runner.logger.log_dir) / f"model_{it}.pt"))
            runner.logger.stop_logging_writer()
        print(f"[{a.stage}] stopped at iteration {it + 1} of {a.max_iterations}: --max-seconds {a.max_seconds:g} "
              f"reached ({it + 1 - done} iterations in {time.time() - start:.1f}s)", flush=True)  # fmt: skip
    else:
        print(f"[{a.stage}] {remaining} iterations in {time.time() - start:.1f}s ({a.max_iterations} in all)",
              flush=True)  # fmt: skip
    return ck.latest(run_dir) if run_dir else None
