"""Rerun visualization of rollouts: `python -m cola_warp.viz`, and `save_rollout_rrd` for training."""

from cola_warp.viz.cli import main
from cola_warp.viz.policy import PolicyError, load_policy, zero_policy
from cola_warp.viz.rollout import make_config, record_rollout, save_rollout_rrd

__all__ = ["PolicyError", "load_policy", "main", "make_config", "record_rollout", "save_rollout_rrd", "zero_policy"]
