"""The residual teacher model: the frozen stage-1 actor plus a trainable residual MLP.

actions = base(policy obs) + residual(all actor obs). rsl-rl builds it by `class_name`; its JIT and
ONNX exports include the base (rsl-rl's default export would keep only the residual MLP).
"""

import copy

import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict
from torch import nn


def load_actor_state(path: str) -> dict:
    """The actor weights of an rsl-rl checkpoint."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    if "actor_state_dict" not in state:
        raise ValueError(f"{path} holds no actor weights (expected an rsl-rl PPO checkpoint)")
    return state["actor_state_dict"]


class ResidualMLPModel(MLPModel):
    """A frozen base MLP on the first observation group plus a residual MLP (last layer near zero) on all groups."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 base_checkpoint: str | None = None, base_hidden_dims: tuple[int, ...] = (512, 256, 128),
                 residual_init_scale: float = 0.01, **kwargs) -> None:  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        # the first group is the proprioceptive one the base was trained on ("policy", or its
        # shorter-history view "teacher_policy" during distillation)
        self.base = MLPModel(obs, {"base": [obs_groups[obs_set][0]]}, "base", output_dim, base_hidden_dims,
                             kwargs.get("activation", "elu"), obs_normalization=True,
                             distribution_cfg={"class_name": "rsl_rl.modules.GaussianDistribution"})  # fmt: skip
        if base_checkpoint:
            self.base.load_state_dict(load_actor_state(base_checkpoint))
        self.base.requires_grad_(False)
        self.base.eval()
        last = [m for m in self.mlp.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(residual_init_scale)
            last.bias.zero_()

    def train(self, mode: bool = True) -> "ResidualMLPModel":
        super().train(mode)
        self.base.eval()  # the base stays frozen (normalizer statistics included)
        return self

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        with torch.no_grad():
            base = self.base(obs)
        residual = self.mlp(self.get_latent(obs, masks, hidden_state))
        mean = base + residual
        if self.distribution is not None:
            if stochastic_output:
                self.distribution.update(mean)
                return self.distribution.sample()
            return self.distribution.deterministic_output(mean)
        return mean

    def as_jit(self) -> nn.Module:
        return _ExportResidual(self)

    def as_onnx(self, verbose: bool) -> nn.Module:
        return _ExportResidual(self)


class _ExportResidual(nn.Module):
    """base(x[:, :policy_dim]) + residual(x): deterministic, on the concatenated actor observations."""

    is_recurrent: bool = False

    def __init__(self, model: ResidualMLPModel) -> None:
        super().__init__()
        self.base_normalizer = copy.deepcopy(model.base.obs_normalizer)
        self.base_mlp = copy.deepcopy(model.base.mlp)
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.mlp = copy.deepcopy(model.mlp)
        self.base_dim = int(model.base.obs_dim)
        self.input_size = int(model.obs_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        base = self.base_mlp(self.base_normalizer(x[:, : self.base_dim]))
        return base + self.mlp(self.obs_normalizer(x))

    @torch.jit.export
    def reset(self) -> None:
        pass

    def get_dummy_inputs(self) -> tuple[torch.Tensor]:
        return (torch.zeros(1, self.input_size),)

    @property
    def input_names(self) -> list[str]:
        return ["obs"]

    @property
    def output_names(self) -> list[str]:
        return ["actions"]
