"""rsl-rl's per-step episode bookkeeping without its host sync per env step.

`Logger.process_env_step` moves the returns and lengths of the episodes that just ended to Python lists
on every env step (`nonzero` and `.cpu()`), which stalls the CPU until the GPU has finished that step, so
the policy and the next step are never queued while the env graph runs. Here each step's done flags,
returns and lengths stay on the device in preallocated rows; `flush` hands them to the logger's buffers
once per iteration, in the same order (step-major, then world index), before the logger reads them.
An extras dict that comes back as the same object every step (cola_warp's views, updated in place) is
kept once, not once per step: the logger averages its entries, so the logged means are the same, and it
no longer concatenates 24 copies of every statistic each iteration.
"""

import torch
from rsl_rl.utils.logger import Logger


class DeferredEpisodeBook:
    """Stands in for `logger.process_env_step`; `flush()` before `logger.log`."""

    def __init__(self, logger: Logger, steps: int) -> None:
        self.logger = logger
        self._stock = logger.process_env_step
        n, dev = logger.num_envs, logger.device
        self.done = torch.zeros(steps, n, dtype=torch.bool, device=dev)
        self.returns = torch.zeros(steps, n, dtype=torch.float, device=dev)
        self.lengths = torch.zeros(steps, n, dtype=torch.float, device=dev)
        self.rows = 0

    def process_env_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict,
                         intrinsic_rewards: torch.Tensor | None = None) -> None:  # fmt: skip
        lg = self.logger
        if lg.writer is None:
            return
        if intrinsic_rewards is not None:  # RND's extra buffers: rsl-rl's own path
            self._stock(rewards, dones, extras, intrinsic_rewards)
            return
        info = extras.get("episode", extras.get("log"))
        if info is not None and not (lg.ep_extras and lg.ep_extras[-1] is info):
            lg.ep_extras.append(info)
        if self.rows == self.done.shape[0]:
            self.flush()
        k = self.rows
        lg.cur_reward_sum += rewards
        lg.cur_episode_length += 1
        torch.gt(dones, 0, out=self.done[k])
        self.returns[k].copy_(lg.cur_reward_sum)
        self.lengths[k].copy_(lg.cur_episode_length)
        lg.cur_reward_sum.masked_fill_(self.done[k], 0.0)
        lg.cur_episode_length.masked_fill_(self.done[k], 0.0)
        self.rows = k + 1

    def flush(self) -> None:
        """Appends the ended episodes' returns and lengths to the logger's buffers (one host sync)."""
        k, self.rows = self.rows, 0
        if k == 0:
            return
        done = self.done[:k]
        self.logger.rewbuffer.extend(self.returns[:k][done].tolist())
        self.logger.lenbuffer.extend(self.lengths[:k][done].tolist())
