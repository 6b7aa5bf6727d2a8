"""Policies to roll out: zero actions (hold the default pose), an rsl-rl .pt checkpoint or an exported .onnx."""

import re
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from tensordict import TensorDict

from cola_warp.tasks import ColaEnv
from cola_warp.tasks.env import NUM_JOINTS

Policy = Callable[[TensorDict], torch.Tensor]
"""Observations (the env's TensorDict) -> actions (num_envs, 29)."""
POLICY_DIR = Path(__file__).resolve().parent.parent / "policies"
"""Where shipped policies live (`cola_warp/policies/*.onnx` or `*.pt`)."""
OBS_GROUPS: dict[str, tuple[tuple[str, ...], ...]] = {
    "wbc": (("policy",),),
    "teacher": (("policy", "privileged"), ("privileged", "policy"), ("policy",), ("privileged",)),
    "student": (("policy",), ("policy", "privileged")),
}
"""Per stage, the observation groups an actor may read, in order of preference (matched on input width)."""


class PolicyError(Exception):
    """A checkpoint that cannot be found, read or run against this env (the message is one line)."""


def _first_line(err: BaseException) -> str:
    """`Type: first line of the message` of an exception."""
    lines = str(err).strip().splitlines()
    return f"{type(err).__name__}: {lines[0]}" if lines else type(err).__name__


def zero_policy(env: ColaEnv) -> Policy:
    """Zero actions: every joint holds the default pose."""
    actions = torch.zeros(env.num_envs, NUM_JOINTS, device=env.torch_device)
    return lambda obs: actions


def shipped_policy(stage: str, directory: Path = POLICY_DIR) -> Path | None:
    """The package's policy for `stage` (a file whose name mentions it, else any), or None when none ships."""
    if not directory.is_dir():
        return None
    files = sorted([*directory.glob("*.onnx"), *directory.glob("*.pt")])
    staged = [f for f in files if stage in f.stem]
    return (staged or files or [None])[0]


def _select_groups(obs: TensorDict, width: int, stage: str) -> tuple[str, ...]:
    """The observation groups whose concatenation is `width` wide."""
    for groups in OBS_GROUPS.get(stage, OBS_GROUPS["teacher"]):
        if all(g in obs.keys() for g in groups) and sum(int(obs[g].shape[1]) for g in groups) == width:
            return groups
    dims = {k: int(v.shape[1]) for k, v in obs.items()}
    raise PolicyError(f"policy input width {width} matches no observation groups of the {stage} env {dims}")


def _concat(obs: TensorDict, groups: Sequence[str]) -> torch.Tensor:
    return torch.cat([obs[g] for g in groups], dim=1) if len(groups) > 1 else obs[groups[0]]


def _mlp_from_state_dict(state: dict[str, torch.Tensor]) -> tuple[torch.nn.Sequential, str]:
    """An ELU MLP from the `actor.N.weight` (or `student.N.weight`) entries of an rsl-rl state dict."""
    for prefix in ("actor", "student"):
        idx = sorted(int(m.group(1)) for k in state if (m := re.fullmatch(rf"{prefix}\.(\d+)\.weight", k)))
        if idx:
            break
    else:
        raise PolicyError("checkpoint has no actor.N.weight (or student.N.weight) layers")
    layers: list[torch.nn.Module] = []
    for j, i in enumerate(idx):
        w, b = state[f"{prefix}.{i}.weight"], state.get(f"{prefix}.{i}.bias")
        if w.ndim != 2:
            raise PolicyError(f"checkpoint layer {prefix}.{i}.weight is not a matrix (shape {tuple(w.shape)})")
        lin = torch.nn.Linear(w.shape[1], w.shape[0], bias=b is not None)
        with torch.no_grad():
            lin.weight.copy_(w)
            if b is not None:
                lin.bias.copy_(b)
        layers.append(lin)
        if j < len(idx) - 1:
            layers.append(torch.nn.ELU())
    return torch.nn.Sequential(*layers), prefix


def _normalizer(state: dict[str, torch.Tensor], prefix: str) -> Callable[[torch.Tensor], torch.Tensor]:
    """rsl-rl's empirical observation normalizer when the checkpoint carries one, else the identity."""
    key = f"{prefix}_obs_normalizer"
    mean, std = state.get(f"{key}._mean"), state.get(f"{key}._std")
    if mean is None or std is None:
        return lambda x: x
    return lambda x: (x - mean.to(x.device)) / (std.to(x.device) + 1e-2)


def load_pt(path: Path, env: ColaEnv, stage: str) -> Policy:
    """An rsl-rl checkpoint (`model_state_dict`): its actor MLP, run on the env's device."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is a one-line error
        raise PolicyError(f"cannot read checkpoint {path}: {_first_line(err)}") from None
    state = ckpt.get("model_state_dict") if isinstance(ckpt, dict) else None
    if not isinstance(state, dict):
        raise PolicyError(f"checkpoint {path} has no 'model_state_dict'")
    net, prefix = _mlp_from_state_dict(state)
    net = net.to(env.torch_device).eval()
    groups = _select_groups(env.obs, net[0].in_features, stage)
    norm = _normalizer(state, prefix)
    if net[-1].out_features != NUM_JOINTS:
        raise PolicyError(f"checkpoint actor outputs {net[-1].out_features} actions, the env takes {NUM_JOINTS}")

    def policy(obs: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            return net(norm(_concat(obs, groups)))

    return policy


def load_onnx(path: Path, env: ColaEnv, stage: str) -> Policy:
    """An exported ONNX actor, run with onnxruntime on the host (row by row when its batch size is fixed at 1)."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise PolicyError("onnxruntime is not installed; `pip install onnxruntime` to run .onnx policies") from None
    try:
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as err:  # noqa: BLE001
        raise PolicyError(f"cannot load ONNX policy {path}: {_first_line(err)}") from None
    inp = sess.get_inputs()[0]
    width, batch = inp.shape[-1], inp.shape[0]
    if not isinstance(width, int):
        raise PolicyError(f"ONNX policy {path} has a dynamic input width")
    groups = _select_groups(env.obs, width, stage)
    fixed_one = batch == 1

    def policy(obs: TensorDict) -> torch.Tensor:
        x = _concat(obs, groups).detach().cpu().numpy()
        rows = [x[i : i + 1] for i in range(len(x))] if fixed_one else [x]
        out = torch.cat([torch.as_tensor(sess.run(None, {inp.name: r})[0]) for r in rows])
        return out.to(env.torch_device)

    return policy


def load_policy(checkpoint: str | Path | None, env: ColaEnv, stage: str) -> tuple[Policy, str]:
    """The policy to roll out and a one-line description; None picks the shipped policy or zero actions."""
    path = Path(checkpoint) if checkpoint is not None else shipped_policy(stage)
    if path is None:
        return zero_policy(env), "zero actions (no shipped policy): holding the default pose"
    if not path.is_file():
        raise PolicyError(f"checkpoint {path} does not exist")
    if path.suffix == ".onnx":
        policy = load_onnx(path, env, stage)
    elif path.suffix == ".pt":
        policy = load_pt(path, env, stage)
    else:
        raise PolicyError(f"checkpoint {path} is neither an rsl-rl .pt nor an exported .onnx")
    _check_output(policy, env, path)
    return policy, f"policy {path}"


def _check_output(policy: Policy, env: ColaEnv, path: Path) -> None:
    """Runs the policy once on the current observations and checks the action shape."""
    try:
        actions = policy(env.obs)
    except PolicyError:
        raise
    except Exception as err:  # noqa: BLE001
        raise PolicyError(f"policy {path} failed on the env's observations: {_first_line(err)}") from None
    if tuple(actions.shape) != (env.num_envs, NUM_JOINTS):
        raise PolicyError(f"policy {path} returned actions of shape {tuple(actions.shape)}, "
                          f"expected ({env.num_envs}, {NUM_JOINTS})")  # fmt: skip
