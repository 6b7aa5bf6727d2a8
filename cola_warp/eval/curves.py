"""Learning curves from runs' `progress.jsonl`: reward, episode length, the paper's four metrics and (on tiles) the
terrain level against iterations, one panel each, one line per run."""

import json
import math
from pathlib import Path

import numpy as np

from cola_warp.eval.sweeps import pyplot

PANELS = (
    ("reward", "mean episode reward"),
    ("episode_length", "mean episode length (steps)"),
    ("metric_lin_vel_err", "lin vel err (m/s)"),
    ("metric_ang_vel_err", "yaw rate err (rad/s)"),
    ("metric_height_err", "height err (m)"),
    ("metric_interaction_force", "interaction force (N)"),
    ("terrain_level", "mean terrain level"),
    ("loss_behavior", "distillation loss (MSE to the teacher)"),
)
"""progress.jsonl keys plotted, with their axis labels (a key no run logged is left out)."""


def read_progress(path: str | Path) -> dict[str, np.ndarray]:
    """A run's progress rows as columns (a run folder or the file itself); NaN where a row lacks a key, and for the
    episode statistics of iterations in which no episode ended."""
    path = Path(path)
    if path.is_dir():
        path = path / "progress.jsonl"
    if not path.is_file():
        raise ValueError(f"{path} not found (a run folder holds progress.jsonl)")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            raise ValueError(f"{path}:{number} is not a JSON row") from None
    if not rows:
        raise ValueError(f"{path} has no rows")
    if any("it" not in r for r in rows):
        raise ValueError(f"{path} has rows without an iteration ('it'): not a cola_warp progress log")
    keys = dict.fromkeys(k for r in rows for k in r)
    out = {k: np.array([_number(r.get(k)) for r in rows], dtype=float) for k in keys}
    if "episode_length" in out:  # an iteration in which no episode ended logs zeros for the episode metrics
        none_ended = ~np.isfinite(out["episode_length"])
        for k in out:
            if k.startswith(("metric_", "rew_", "term_")) or k == "terrain_level":
                out[k][none_ended] = math.nan
    return out


def _number(value) -> float:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def plot_curves(runs: dict[str, dict[str, np.ndarray]], path: str, smooth: int = 20) -> list[str]:
    """One PNG of every panel some run logged; each line is the trailing mean over `smooth` iterations. Returns
    the keys plotted."""
    keys = [(k, label) for k, label in PANELS if any(np.isfinite(r.get(k, [math.nan])).any() for r in runs.values())]
    if not keys:
        raise ValueError("none of the runs logged a reward, episode length or metric")
    plt = pyplot()
    cols = min(len(keys), 3)
    rows = math.ceil(len(keys) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.2 * rows), squeeze=False)
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    color = {name: cycle[i % len(cycle)] for i, name in enumerate(runs)}  # a run keeps its colour in every panel
    for ax, (key, label) in zip(axes.flat, keys, strict=False):
        for name, run in runs.items():
            if key in run:
                ax.plot(run["it"], trailing_mean(run[key], smooth), label=name, color=color[name])
        ax.set(xlabel="iteration", title=label)
        ax.grid(alpha=0.3)
    free = list(axes.flat)[len(keys) :]
    for ax in free:
        ax.axis("off")
    handles = [plt.Line2D([], [], color=color[name]) for name in runs]
    labels = list(runs)
    if free:
        free[0].legend(handles, labels, loc="center", fontsize="small")
        fig.tight_layout()
    else:  # every panel is used: the legend goes above them
        fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 4), fontsize="small")
        fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [k for k, _ in keys]


STAGE1_GOALS = {"metric_lin_vel_err": 0.15, "metric_ang_vel_err": 0.20, "metric_height_err": 0.05}
"""Stage 1's tracking goals (issue #14): linear velocity, yaw rate and height errors at or below these."""


def first_meeting(run: dict[str, np.ndarray], goals: dict[str, float], smooth: int = 20) -> tuple[int, float] | None:
    """(iteration, seconds since the run's first row) at which the trailing means of every goal's metric, over a full
    window of `smooth` iterations in which episodes ended, first sit at or below it; None if they never do (or the
    run did not log them). With `episode_length` logged, each iteration counts by the steps its episodes lasted: the
    metrics are means over steps, and the short episodes that end just after a start or a resume (worlds begin at
    random steps of their episodes) would otherwise pass for tracking."""
    if any(k not in run for k in goals) or "time" not in run:
        return None
    steps = run.get("episode_length", np.ones(len(run["it"])))
    met = np.ones(len(run["it"]), dtype=bool)
    for key, bound in goals.items():
        rows = np.isfinite(run[key]) & np.isfinite(steps)
        weight = np.where(rows, steps, 0.0)
        full = _trailing_sum(rows.astype(float), smooth) >= smooth
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = _trailing_sum(np.where(rows, run[key], 0.0) * weight, smooth) / _trailing_sum(weight, smooth)
        met &= full & (mean <= bound)  # NaN compares False
    hits = np.flatnonzero(met)
    if hits.size == 0:
        return None
    i = int(hits[0])
    return int(run["it"][i]), float(run["time"][i] - np.nanmin(run["time"]))


def _trailing_sum(x: np.ndarray, window: int) -> np.ndarray:
    """Sum of the last `window` entries up to each index."""
    return np.convolve(x, np.ones(window))[: len(x)]


def trailing_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last `window` finite values up to each index (NaN before the first finite one)."""
    finite = np.isfinite(x)
    n = _trailing_sum(finite.astype(float), window)
    return np.where(n > 0, _trailing_sum(np.where(finite, x, 0.0), window) / np.maximum(n, 1), math.nan)
