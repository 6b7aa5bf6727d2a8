"""Task configs and the envs: stage-1 WBC and the closed-loop carry env (stages 2-3)."""

from cola_warp.tasks.config import TaskConfig, carry_config, wbc_config
from cola_warp.tasks.env import ColaEnv

__all__ = ["ColaEnv", "TaskConfig", "carry_config", "wbc_config"]
