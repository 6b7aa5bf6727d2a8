"""Rerun visualization of rollouts: `python -m cola_warp.viz` (`cli`), `rollout.save_rollout_rrd` for training,
`policy.load_policy` for checkpoints and exports. Nothing is imported here, so loading a policy does not
import rerun (the GPU machines have no rerun-sdk)."""
