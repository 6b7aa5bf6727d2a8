"""The deferred episode book against rsl-rl's own per-step bookkeeping, on random rewards and dones."""

import torch
from rsl_rl.utils.logger import Logger

from cola_warp.train.episodes import DeferredEpisodeBook

N, STEPS = 6, 5


def _logger() -> Logger:
    lg = Logger(None, {"algorithm": {}}, {}, N, False, 1, 0, "cpu")
    lg.writer = object()  # as after init_logging_writer: bookkeeping only runs with a writer
    return lg


def _logged_means(lg: Logger) -> dict[str, float]:
    """What `Logger.log` writes for each extras key: the mean over the entries kept this iteration."""
    keys = dict.fromkeys(k for info in lg.ep_extras for k in info)
    return {k: float(torch.cat([info[k].reshape(-1) for info in lg.ep_extras if k in info]).mean()) for k in keys}


def test_same_buffers_as_rsl_rl_across_iterations_and_overflow():
    stock, ours = _logger(), _logger()
    book = DeferredEpisodeBook(ours, STEPS)
    g = torch.Generator().manual_seed(3)
    extras = {"log": {"/episode/x": torch.tensor(1.0), "/episode/y": torch.tensor(0.0)}}
    for it in range(4):
        steps = STEPS + 2 if it == 2 else STEPS  # more steps than rows: flushes early, order kept
        for _ in range(steps):
            extras["log"]["/episode/y"].fill_(float(it))  # a view the env updates in place
            rew = torch.randn(N, generator=g)
            done = (torch.rand(N, generator=g) < 0.3).to(torch.int32)
            stock.process_env_step(rew, done, extras)
            book.process_env_step(rew, done, extras)
        book.flush()
        assert list(ours.rewbuffer) == list(stock.rewbuffer)
        assert list(ours.lenbuffer) == list(stock.lenbuffer)
        assert torch.equal(ours.cur_reward_sum, stock.cur_reward_sum)
        assert torch.equal(ours.cur_episode_length, stock.cur_episode_length)
        assert _logged_means(ours) == _logged_means(stock)
        assert len(ours.ep_extras) == 1 and len(stock.ep_extras) == steps  # the same dict, kept once
        ours.ep_extras.clear()  # as the logger does after each iteration
        stock.ep_extras.clear()
    assert len(stock.rewbuffer) > 10  # episodes did end


def test_without_a_writer_nothing_is_kept():
    lg = Logger(None, {"algorithm": {}}, {}, N, False, 1, 0, "cpu")
    book = DeferredEpisodeBook(lg, STEPS)
    book.process_env_step(torch.ones(N), torch.ones(N, dtype=torch.int32), {})
    book.flush()
    assert len(lg.rewbuffer) == 0 and book.rows == 0 and lg.cur_episode_length.sum() == 0


def test_a_new_extras_dict_each_step_is_kept_each_step():
    lg = _logger()
    book = DeferredEpisodeBook(lg, STEPS)
    for i in range(3):
        book.process_env_step(
            torch.zeros(N), torch.zeros(N, dtype=torch.int32), {"log": {"/x": torch.tensor(float(i))}}
        )
    assert _logged_means(lg) == {"/x": 1.0} and len(lg.ep_extras) == 3
