"""Checkpoints: atomic writes, the run's layout recorded, mismatches named on load."""

import hashlib
import os
from pathlib import Path

import numpy as np
import torch


def layout(stage: str, mode: str, history: int, obs_dims: dict[str, int], num_actions: int,
           gait_period: float = 0.0) -> dict:  # fmt: skip
    """What a checkpoint must agree on with the run that loads it (a layout without `gait_period`, from before the
    gait clock, has none: 0)."""
    return {"stage": stage, "mode": mode, "history": history, "obs_dims": dict(obs_dims), "num_actions": num_actions,
            "gait_period": gait_period}  # fmt: skip


def atomic_save(obj: dict, path: str | Path) -> None:
    """Writes to a temporary file in the same folder, then renames: a kill never leaves half a file."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def first_line(err: BaseException) -> str:
    """`Type: first line of the message` of an exception."""
    lines = str(err).strip().splitlines()
    return f"{type(err).__name__}: {lines[0]}" if lines else type(err).__name__


def read(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """A checkpoint's dict; a missing, empty, truncated, text or otherwise unreadable file is a one-line ValueError."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} not found")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as err:  # noqa: BLE001 - whatever torch raises for a bad file, the user gets one line
        raise ValueError(f"cannot read checkpoint {path}: {first_line(err)}") from None
    if not isinstance(ckpt, dict):
        raise ValueError(f"checkpoint {path} holds a {type(ckpt).__name__}, not a training checkpoint")
    return ckpt


OPTIMIZER_KEYS = ("optimizer_state_dict", "rnd_optimizer_state_dict")
TEACHER_KEY = "teacher_state_dict"
"""A student checkpoint's copy of its frozen teacher: the `--base` checkpoint holds it, a student run loads it from
there at build, so the slim form leaves it out and keeps its fingerprint."""


NORMALIZER_STATS = ("_mean", "_var", "_std")


def _append_inputs(state: dict, stats: dict[str, torch.Tensor]) -> None:
    """Appends input columns to an MLP state, in place: zero weights in its first layer (its outputs are unchanged)
    and `stats` (normalizer statistic -> (1, width) values) after its normalizer's."""
    first = state["mlp.0.weight"]
    state["mlp.0.weight"] = torch.cat([first, first.new_zeros(first.shape[0], stats["_mean"].shape[1])], dim=1)
    for stat in NORMALIZER_STATS:
        key = f"obs_normalizer.{stat}"
        state[key] = torch.cat([state[key], stats[stat].to(state[key])], dim=1)


def widen_actor_inputs(ckpt: dict, width: int) -> None:
    """Appends the critic group's `width` columns to a teacher's actor inputs, in place: zero weights in the first
    layer, and those columns' normalizer statistics taken from the critic's (whose observation groups end with it).
    The optimizer moments, of the narrower layer, are dropped: Adam restarts as on a slim resume."""
    critic = ckpt["critic_state_dict"]
    _append_inputs(ckpt["actor_state_dict"], {s: critic[f"obs_normalizer.{s}"][:, -width:] for s in NORMALIZER_STATS})
    ckpt["infos"]["actor_obs_groups"] = [*ckpt["infos"]["actor_obs_groups"], "critic"]
    for key in OPTIMIZER_KEYS:
        ckpt.pop(key, None)


GAIT_NORMALIZER = (0.0, 0.5)
"""Mean and variance of sin and cos of a uniform phase: the gait columns' normalizer statistics when they are added."""


def add_gait_inputs(ckpt: dict, width: int, gait_period: float) -> None:
    """Appends the gait clock's `width` columns to a stage-1 checkpoint's actor and critic inputs, in place: zero
    weights in both first layers (the actions and values are the checkpoint's) and the normalizer statistics of sin
    and cos of a uniform phase. The optimizer moments, of the narrower layers, are dropped."""
    mean, var = GAIT_NORMALIZER
    values = dict(zip(NORMALIZER_STATS, (mean, var, var**0.5), strict=True))
    for part in ("actor_state_dict", "critic_state_dict"):
        _append_inputs(ckpt[part], {s: torch.full((1, width), v) for s, v in values.items()})
    infos = ckpt["infos"]
    infos["actor_obs_groups"] = [*infos["actor_obs_groups"], "gait"]
    infos["layout"] = {**infos["layout"], "obs_dims": {**infos["layout"]["obs_dims"], "gait": width},
                       "gait_period": gait_period}  # fmt: skip
    for key in OPTIMIZER_KEYS:
        ckpt.pop(key, None)


def fingerprint(state: dict[str, torch.Tensor]) -> str:
    """16 hex digits of a SHA-256 over a state dict's names, shapes, dtypes and values (sorted by name)."""
    digest = hashlib.sha256()
    for name in sorted(state):
        value = state[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tuple(value.shape)}:{value.dtype}".encode())
        digest.update(value.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()[:16]


def slim(path: str | Path, out: str | Path) -> Path:
    """Writes the checkpoint without its optimizer moments (weights, normalizers, iteration, layout, RNG stay): the
    form kept in git for resuming on a later machine. A resume from it restarts Adam's moments at zero. A student's
    frozen teacher is left out too (its `--base` holds it); `infos["teacher_fingerprint"]` names the one it had."""
    ckpt = read(path)
    student = "student_state_dict" in ckpt
    kept = {k: v for k, v in ckpt.items() if k not in OPTIMIZER_KEYS and not (student and k == TEACHER_KEY)}
    if student and TEACHER_KEY in ckpt:
        kept["infos"] = {**ckpt["infos"], "teacher_fingerprint": fingerprint(ckpt[TEACHER_KEY])}
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    atomic_save(kept, out)
    return Path(out)


def resume_parts(ckpt: dict) -> dict | None:
    """What rsl-rl's `alg.load` should read on resume: everything (None) when the optimizer was saved, else the
    networks and the iteration (a student's teacher only where the checkpoint holds one; else it is the `--base`
    teacher the run was built with)."""
    if "optimizer_state_dict" in ckpt:
        return None
    if "student_state_dict" in ckpt:
        return {"student": True, "teacher": TEACHER_KEY in ckpt, "iteration": True}
    return {"actor": True, "critic": True, "iteration": True}


def teacher_note(ckpt: dict, teacher: dict[str, torch.Tensor], path: str | Path) -> str | None:
    """A line when a slim student resumes under a teacher other than the one it was distilled from (a legitimate
    warm start from a newer teacher, but one a user should see); None when it is the same or not recorded."""
    had = (ckpt.get("infos") or {}).get("teacher_fingerprint")
    now = fingerprint(teacher)
    if had is None or had == now:
        return None
    return (
        f"{path} was distilled from teacher {had}; this run's --base teacher is {now}: the student goes on "
        "learning from the new teacher"
    )


def folded_base(actor_state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The frozen stage-1 weights (`base.*`, prefix dropped) in a residual or goal-estimating teacher's actor
    state; empty for any other actor."""
    return {k.removeprefix("base."): v for k, v in actor_state.items() if k.startswith("base.")}


def base_note(ckpt: dict, built: dict[str, torch.Tensor], path: str | Path, base_path: str | Path) -> str | None:
    """A line when a residual teacher resumes with a `--base` other than the stage-1 policy folded into it. The
    checkpoint's base is kept (its residual was trained on it), so `--base` only shapes the network: a user who
    meant to move the teacher onto a new stage 1 should see that it did not. None when they agree."""
    folded = folded_base(ckpt.get("actor_state_dict", {}))
    if not folded:
        return None
    kept, given = fingerprint(folded), fingerprint(built)
    if kept == given:
        return None
    return (
        f"{path} carries its own stage-1 base ({kept}), not {base_path}'s ({given}): the teacher goes on with its "
        "own; a teacher on another stage 1 starts without --resume"
    )


def check_layout(ckpt: dict, expected: dict, path: str, stage_from: str | None = None) -> None:
    """Raises ValueError naming the first mismatch between a checkpoint's layout and the expected one.

    `stage_from` checks only that the checkpoint is of that stage (loading the previous stage).
    """
    got = (ckpt.get("infos") or {}).get("layout")
    if got is None:
        raise ValueError(f"{path} is not a cola_warp checkpoint (no layout recorded)")
    if stage_from is not None:
        if got["stage"] != stage_from:
            raise ValueError(f"{path} is a {got['stage']!r} checkpoint; this stage needs a {stage_from!r} one")
        return
    for key in ("stage", "mode", "history", "num_actions"):
        if got[key] != expected[key]:
            raise ValueError(f"{path}: checkpoint {key} is {got[key]!r}, this run has {expected[key]!r}")
    period, expected_period = got.get("gait_period", 0.0), expected.get("gait_period", 0.0)
    if period != expected_period:
        raise ValueError(f"{path}: checkpoint gait period is {period:g} s, this run has {expected_period:g} s "
                         "(0: no gait clock)")  # fmt: skip
    for group, dim in expected["obs_dims"].items():
        if got["obs_dims"].get(group) != dim:
            raise ValueError(f"{path}: observation group {group!r} is {got['obs_dims'].get(group)} wide in the "
                             f"checkpoint, {dim} in this run")  # fmt: skip


def rng_state(env_rng: np.ndarray) -> dict:
    """Torch, numpy and env RNG states, for an exact resume."""
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "env": env_rng}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict) -> np.ndarray:
    """Restores torch/numpy RNG; returns the env RNG state to write back."""
    torch.set_rng_state(state["torch"].cpu())  # a checkpoint loaded onto a GPU moves these too
    np.random.set_state(state["numpy"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])
    return state["env"]


def latest(run_dir: str | Path) -> Path | None:
    """The newest model_*.pt of a run folder."""
    files = sorted(Path(run_dir).glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    return files[-1] if files else None
