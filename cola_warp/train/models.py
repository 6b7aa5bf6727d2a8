"""The residual teacher model: the frozen stage-1 actor plus a trainable residual MLP.

actions = base(policy obs) + residual(all actor obs). rsl-rl builds it by `class_name`; its JIT and
ONNX exports include the base (rsl-rl's default export would keep only the residual MLP).
"""

import copy

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from tensordict import TensorDict
from torch import nn

from cola_warp.kernels.observations import COMMAND_DIM, POLICY_FRAME
from cola_warp.train.checkpoints import folded_base, read

BASE_ACTION = "base_action"
"""Observation group holding the frozen base's actions, when the VecEnv serves them (residual teacher)."""
GOAL_DIM = 4
"""The lower-body goal command the explicit-goal baseline estimates: vx, vy, wz, height."""


def load_actor_state(path: str, part: str = "actor") -> dict:
    """The actor (or critic) weights of an rsl-rl checkpoint."""
    state = read(path)
    if f"{part}_state_dict" not in state:
        raise ValueError(f"{path} holds no {part} weights (expected an rsl-rl PPO checkpoint)")
    return state[f"{part}_state_dict"]


class ResidualMLPModel(MLPModel):
    """A frozen base MLP on the first observation group (and the gait clock, where its stage 1 read one) plus a
    residual MLP (last layer near zero) on all groups."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 base_checkpoint: str | None = None, base_hidden_dims: tuple[int, ...] = (512, 256, 128),
                 residual_init_scale: float = 0.01, base_reads_gait: bool = False, **kwargs) -> None:  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        # the first group is the proprioceptive one the base was trained on ("policy", or its
        # shorter-history view "teacher_policy" during distillation)
        base_groups = [obs_groups[obs_set][0], *(["gait"] if base_reads_gait else [])]
        self.base = MLPModel(obs, {"base": base_groups}, "base", output_dim, base_hidden_dims,
                             kwargs.get("activation", "elu"), obs_normalization=True,
                             distribution_cfg={"class_name": "rsl_rl.modules.GaussianDistribution"})  # fmt: skip
        if base_checkpoint:
            self.base.load_state_dict(load_actor_state(base_checkpoint))
        self.base.requires_grad_(False)
        self.base.eval()
        self.residual_init_scale = residual_init_scale
        shrink_last_layer(self.mlp, residual_init_scale)

    def train(self, mode: bool = True) -> "ResidualMLPModel":
        super().train(mode)
        self.base.eval()  # the base stays frozen (normalizer statistics included)
        return self

    def _mean(self, obs: TensorDict) -> torch.Tensor:
        base = obs.get(BASE_ACTION)  # served once per env step and stored with the transition
        if base is None:
            with torch.no_grad():
                base = self.base(obs)
        return base + self.mlp(self.get_latent(obs))

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        mean = self._mean(obs)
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


class ResidualCriticModel(MLPModel):
    """The residual teacher's critic, as in the public COLA release: the frozen stage-1 critic on the groups it was
    trained on plus a residual MLP on all critic groups whose last layer starts at zero, so the teacher's value
    starts as the WBC's."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 base_checkpoint: str | None = None, base_groups: tuple[str, ...] = ("policy", "critic"),
                 base_hidden_dims: tuple[int, ...] = (512, 256, 128), **kwargs) -> None:  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        self.base = MLPModel(obs, {"base": list(base_groups)}, "base", output_dim, base_hidden_dims,
                             kwargs.get("activation", "elu"), obs_normalization=True)  # fmt: skip
        if base_checkpoint:
            self.base.load_state_dict(load_actor_state(base_checkpoint, "critic"))
        self.base.requires_grad_(False)
        self.base.eval()
        shrink_last_layer(self.mlp, 0.0)

    def train(self, mode: bool = True) -> "ResidualCriticModel":
        super().train(mode)
        self.base.eval()
        return self

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False):
        with torch.no_grad():
            base = self.base(obs)
        return base + self.mlp(self.get_latent(obs))


class GoalEstimationModel(ResidualMLPModel):
    """Baseline "explicit goal estimation": the MLP estimates the WBC command (vx, vy, wz, height) that the
    frozen base then follows; no residual on the actions. The estimate is the command the policy group shows
    plus the MLP's output, whose last layer starts near zero, so a fresh model is its base on the given command
    (the Locomotion baseline) rather than the base under a random command."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 **kwargs) -> None:  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        hidden = kwargs.get("hidden_dims", (512, 256, 128))
        self.mlp = MLP(self._get_latent_dim(), GOAL_DIM, hidden, kwargs.get("activation", "elu"))
        shrink_last_layer(self.mlp, self.residual_init_scale)
        self.command_at = int(obs[obs_groups[obs_set][0]].shape[1]) - COMMAND_DIM

    def _mean(self, obs: TensorDict) -> torch.Tensor:
        proprio = obs[self.base.obs_groups[0]]
        goal = estimated_goal(proprio, self.mlp(self.get_latent(obs)), self.command_at)
        return self.base.mlp(self.base.obs_normalizer(with_goal(proprio, goal, self.command_at)))

    def as_jit(self) -> nn.Module:
        return _ExportGoal(self)

    def as_onnx(self, verbose: bool) -> nn.Module:
        return _ExportGoal(self)


def last_linear(mlp: nn.Module) -> nn.Linear:
    """The MLP's output layer."""
    return [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]


def shrink_last_layer(mlp: nn.Module, scale: float) -> None:
    """Scale the last linear layer's weights by `scale` and zero its bias: the MLP's output starts near zero."""
    last = last_linear(mlp)
    with torch.no_grad():
        last.weight.mul_(scale)
        last.bias.zero_()


def estimated_goal(proprio: torch.Tensor, offset: torch.Tensor, at: int) -> torch.Tensor:
    """The explicit-goal baseline's command: the observation's goal columns from `at` on plus `offset`."""
    return proprio[:, at : at + offset.shape[1]] + offset


def with_goal(proprio: torch.Tensor, goal: torch.Tensor, at: int) -> torch.Tensor:
    """The proprioceptive observation with its goal command columns [at, at + 4) replaced."""
    return torch.cat([proprio[:, :at], goal, proprio[:, at + goal.shape[1] :]], dim=1)


def stage1_weights(teacher_actor: dict) -> dict:
    """The stage-1 actor's weights held in a teacher's actor state: the residual (or goal-estimating) teacher's
    frozen base (`base.*`), or a plain MLP teacher's own (the vanilla-MLP baseline)."""
    return folded_base(teacher_actor) or teacher_actor


def widened_history(actor: dict, student: dict, frame: int = POLICY_FRAME, command: int = COMMAND_DIM) -> dict:
    """`student`'s state (an MLP actor on [L frames, newest last][command]) with `actor`'s weights on its newest
    frames and command, zero first-layer weights on the older frames, and the normalizer's statistics of the oldest
    frame `actor` reads copied to each older frame: the student's output is then `actor`'s on the newest frames."""
    w_in, w_out = actor["mlp.0.weight"].shape[1], student["mlp.0.weight"].shape[1]
    old = (w_out - w_in) // frame
    mismatch = [k for k in student if k.startswith("mlp.") and k != "mlp.0.weight" and k in actor
                and actor[k].shape != student[k].shape]  # fmt: skip
    if (w_out - w_in) % frame or old < 0 or mismatch or set(student) - set(actor) - {"distribution.std_param"}:
        raise ValueError(f"cannot start a student of input width {w_out} from an actor of width {w_in} "
                         f"(layers {mismatch or 'unmatched'}): the two MLPs differ")  # fmt: skip
    out = dict(student)
    for key, value in actor.items():
        if key.startswith("mlp.") and key != "mlp.0.weight":
            out[key] = value.clone()
    weight = actor["mlp.0.weight"]
    out["mlp.0.weight"] = torch.cat([weight.new_zeros(weight.shape[0], old * frame), weight], dim=1)
    for stat in ("_mean", "_var", "_std"):
        x = actor[f"obs_normalizer.{stat}"]
        out[f"obs_normalizer.{stat}"] = torch.cat([x[:, :frame].repeat(1, old), x], dim=1)
    out["obs_normalizer.count"] = actor["obs_normalizer.count"].clone()
    return out


class TransformerStudentModel(MLPModel):
    """Baseline student: a transformer encoder over the history frames (one token each, plus the command),
    mean-pooled, then the MLP head."""

    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 d_model: int = 64, num_layers: int = 2, num_heads: int = 4, **kwargs) -> None:  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        width = int(self.obs_dim)
        self.frames = (width - COMMAND_DIM) // POLICY_FRAME
        if self.frames * POLICY_FRAME + COMMAND_DIM != width:
            raise ValueError(
                f"the transformer student reads the policy group only (width {width} is not "
                f"L x {POLICY_FRAME} + {COMMAND_DIM})"
            )
        self.encoder = _HistoryEncoder(self.frames, d_model, num_layers, num_heads)
        hidden = kwargs.get("hidden_dims", (512, 256, 128))
        out = self.distribution.input_dim if self.distribution is not None else output_dim
        self.mlp = MLP(d_model, out, hidden, kwargs.get("activation", "elu"))
        if self.distribution is not None:
            self.distribution.init_mlp_weights(self.mlp)

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        return self.encoder(super().get_latent(obs, masks, hidden_state))

    def as_jit(self) -> nn.Module:
        return _ExportTransformer(self)

    def as_onnx(self, verbose: bool) -> nn.Module:
        return _ExportTransformer(self)


class _HistoryEncoder(nn.Module):
    """(batch, L x POLICY_FRAME + COMMAND_DIM) → tokens (L frames + 1 command) → transformer → mean pool
    (batch, d_model)."""

    def __init__(self, frames: int, d_model: int, num_layers: int, num_heads: int) -> None:
        super().__init__()
        self.frames, self.frame_dim = frames, POLICY_FRAME
        self.frame_in = nn.Linear(POLICY_FRAME, d_model)
        self.command_in = nn.Linear(COMMAND_DIM, d_model)
        self.position = nn.Parameter(torch.zeros(frames + 1, d_model))
        layer = nn.TransformerEncoderLayer(d_model, num_heads, 2 * d_model, dropout=0.0, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, num_layers, enable_nested_tensor=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n = x.shape[0]
        split = self.frames * self.frame_dim
        frames = self.frame_in(x[:, :split].reshape(n, self.frames, self.frame_dim))
        command = self.command_in(x[:, split:]).unsqueeze(1)
        tokens = torch.cat([frames, command], dim=1) + self.position
        return self.encoder(tokens).mean(dim=1)


class _ExportModule(nn.Module):
    """What rsl-rl's exporters expect of a model: deterministic forward on the concatenated observations."""

    is_recurrent: bool = False
    input_size: int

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


class _ExportTransformer(_ExportModule):
    """mlp(encoder(normalized obs))."""

    def __init__(self, model: TransformerStudentModel) -> None:
        super().__init__()
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.encoder = copy.deepcopy(model.encoder)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = (model.distribution.as_deterministic_output_module()
                                     if model.distribution is not None else nn.Identity())  # fmt: skip
        self.input_size = int(model.obs_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.deterministic_output(self.mlp(self.encoder(self.obs_normalizer(x))))


class _ExportResidual(_ExportModule):
    """base(x[:, :policy_dim]) + residual(x): deterministic, on the concatenated actor observations."""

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


class _ExportGoal(_ExportResidual):
    """base(proprio with the estimated goal) on the concatenated actor observations."""

    def __init__(self, model: GoalEstimationModel) -> None:
        super().__init__(model)
        self.command_at = model.command_at

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        proprio = x[:, : self.base_dim]
        goal = estimated_goal(proprio, self.mlp(self.obs_normalizer(x)), self.command_at)
        return self.base_mlp(self.base_normalizer(with_goal(proprio, goal, self.command_at)))
