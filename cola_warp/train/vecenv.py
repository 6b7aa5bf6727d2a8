"""The rsl-rl VecEnv over a ColaEnv: observations are the env's own device tensors (no copies; the env
alternates between two buffer sets so the observations rsl-rl stores are never overwritten early)."""

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from cola_warp.kernels import observations as K_obs
from cola_warp.tasks.env import NUM_JOINTS, ColaEnv


class ColaVecEnv(VecEnv):
    """Adapts `ColaEnv` to rsl-rl 5.5: TensorDict observations, `time_outs` and `log` extras."""

    def __init__(self, env: ColaEnv, teacher_history: int | None = None):
        """`teacher_history`: also expose the teacher's shorter-history views ("teacher_policy",
        "teacher_privileged": the newest frames of the env's own buffers, no copies) for distillation."""
        self.env = env
        if teacher_history is not None:
            if teacher_history > env.cfg.history:
                raise ValueError(f"teacher history {teacher_history} exceeds the env's {env.cfg.history}")
            skip = env.cfg.history - teacher_history
            env.add_obs_group("teacher_policy", lambda td: td["policy"][:, skip * K_obs.POLICY_FRAME :])
            env.add_obs_group("teacher_privileged", lambda td: td["privileged"][:, skip * K_obs.PRIV_FRAME :])
        self.num_envs = env.num_envs
        self.num_actions = NUM_JOINTS
        self.max_episode_length = env.max_episode_length
        self.device = env.torch_device
        self.cfg = env.cfg
        self.log = {f"/episode/{k}": v for k, v in env.extras()["episode"].items()}
        """Views of the env's episode statistics (updated in place by every step, read when rsl-rl logs)."""

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps into the current episode per world (the env's counter)."""
        return self.env.t_step

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.t_step.copy_(value)  # in place: the captured graph reads this memory

    def get_observations(self) -> TensorDict:
        return self.env.obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, reward, done, extras = self.env.step(actions)
        return obs, reward, done.clone(), {"time_outs": extras["time_outs"], "log": self.log}
