"""The rsl-rl VecEnv over a ColaEnv: observations are the env's own device tensors (no copies; the env
alternates between two buffer sets so the observations rsl-rl stores are never overwritten early)."""

from collections.abc import Callable

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from cola_warp.kernels import observations as K_obs
from cola_warp.tasks.env import NUM_JOINTS, ColaEnv
from cola_warp.train.models import BASE_ACTION


class ColaVecEnv(VecEnv):
    """Adapts `ColaEnv` to rsl-rl 5.5: TensorDict observations, `time_outs` and `log` extras."""

    def __init__(self, env: ColaEnv, teacher_history: int | None = None, base_actions: bool = False):
        """`teacher_history`: also expose the teacher's shorter-history groups for distillation: "teacher_policy"
        (written by the env's step, with the command as the teacher was trained on it) and "teacher_privileged" (a
        view of the newest frames of the env's own buffer, no copy).

        `base_actions`: also serve a frozen base policy's actions as the group `BASE_ACTION`, computed once
        per env step (`attach_base` gives the policy). rsl-rl stores every group with the transition, so
        PPO's update reads them from its storage instead of running the base on every mini-batch of every
        epoch; the residual model uses the group when it is there."""
        self.env = env
        self._base: Callable[[TensorDict], torch.Tensor] | None = None
        self._served: dict[int, TensorDict] = {}
        if base_actions:
            # the env's own tensors plus one action buffer per set, kept out of the env's sets: code that
            # steps the env directly (the rollout logger) must not read base actions gone stale
            for td in env.obs_buffers:
                group = torch.zeros(env.num_envs, NUM_JOINTS, device=env.torch_device)
                self._served[id(td)] = TensorDict({**td, BASE_ACTION: group}, batch_size=td.batch_size)
        if teacher_history is not None:
            if teacher_history > env.cfg.history:
                raise ValueError(f"teacher history {teacher_history} exceeds the env's {env.cfg.history}")
            skip = env.cfg.history - teacher_history
            env.add_teacher_policy(teacher_history)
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
        """Moves every world's step counter (rsl-rl starts episodes at random steps); the episode began there, so
        its statistics and curriculum count only the steps it lives from now."""
        self.env.t_step.copy_(value)  # in place: the captured graph reads this memory
        self.env.t_start_step.copy_(value)

    def attach_base(self, base: Callable[[TensorDict], torch.Tensor]) -> None:
        """The frozen policy whose actions fill the `BASE_ACTION` group (needs `base_actions=True`)."""
        if not self._served:
            raise ValueError("attach_base needs a ColaVecEnv made with base_actions=True")
        self._base = base

    def refresh_base_actions(self) -> None:
        """Recomputes the served base actions of both buffer sets, after the env was stepped directly."""
        if self._served:
            for td in self.env.obs_buffers:
                self._serve(td)

    def get_observations(self) -> TensorDict:
        return self._serve(self.env.obs)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if self._served and self._base is None:
            raise RuntimeError("this ColaVecEnv serves base actions: attach_base before stepping")
        obs, reward, done, extras = self.env.step(actions)
        return self._serve(obs), reward, done.clone(), {"time_outs": extras["time_outs"], "log": self.log}

    def _serve(self, obs: TensorDict) -> TensorDict:
        if not self._served:
            return obs
        served = self._served[id(obs)]
        if self._base is not None:  # before attach_base only the shapes are read (rsl-rl's set-up)
            with torch.inference_mode():
                served[BASE_ACTION].copy_(self._base(obs))
        return served
