"""Policies to roll out: zero actions (hold the default pose), an rsl-rl .pt checkpoint or an exported .onnx."""

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from cola_warp.tasks import ColaEnv
from cola_warp.tasks.env import NUM_JOINTS
from cola_warp.train.checkpoints import first_line, read

Policy = Callable[[TensorDict], torch.Tensor]
"""Observations (the env's TensorDict) -> actions (num_envs, 29)."""
POLICY_DIR = Path(__file__).resolve().parent.parent / "policies"
"""Where shipped policies live: `<stage>.onnx` (run by viz and eval), its TorchScript `<stage>.pt` and metadata
`<stage>.json` (`python -m cola_warp.train export CKPT --out cola_warp/policies --name <stage>`)."""
OBS_GROUPS: dict[str, tuple[tuple[str, ...], ...]] = {
    "wbc": (("policy",), ("policy", "gait")),
    "teacher": (
        ("policy", "privileged"),
        ("policy", "privileged", "critic"),
        ("policy", "privileged", "gait"),
        ("policy", "privileged", "critic", "gait"),
        ("privileged", "policy"),
        ("policy",),
        ("policy", "gait"),
        ("privileged",),
    ),
    "student": (("policy",), ("policy", "gait"), ("policy", "privileged")),
}
"""Per stage, the observation groups an actor may read, in order of preference (matched on input width)."""


class PolicyError(Exception):
    """A checkpoint that cannot be found, read or run against this env (the message is one line)."""


def zero_policy(env: ColaEnv) -> Policy:
    """Zero actions: every joint's PD target is the default pose (a limp G1 cannot stand on it)."""
    actions = torch.zeros(env.num_envs, NUM_JOINTS, device=env.torch_device)
    return lambda obs: actions


def shipped_policy(stage: str, mode: str = "leader", directory: Path = POLICY_DIR) -> Path | None:
    """The package's ONNX export for `stage`: `wbc.onnx`, or `<stage>_<mode>.onnx` for the carry stages; None when
    none ships (a policy of another stage or mode is never taken: it reads other observations)."""
    path = directory / ("wbc.onnx" if stage == "wbc" else f"{stage}_{mode}.onnx")
    return path if path.is_file() else None


def _select_groups(obs: TensorDict, width: int, stage: str) -> tuple[str, ...]:
    """The observation groups whose concatenation is `width` wide."""
    for groups in OBS_GROUPS.get(stage, OBS_GROUPS["teacher"]):
        if all(g in obs.keys() for g in groups) and sum(int(obs[g].shape[1]) for g in groups) == width:
            return groups
    dims = {k: int(v.shape[1]) for k, v in obs.items()}
    raise PolicyError(f"policy input width {width} matches no observation groups of the {stage} env {dims}")


def _concat(obs: TensorDict, groups: Sequence[str]) -> torch.Tensor:
    return torch.cat([obs[g] for g in groups], dim=1) if len(groups) > 1 else obs[groups[0]]


def checkpoint_layout(path: str | Path) -> dict | None:
    """The layout (stage, mode, history, gait_period: 0 where none is recorded) a cola_warp checkpoint or export was
    trained with, if it records one, and the observation groups its actor reads (`obs_groups`, where recorded)."""
    if Path(path).suffix == ".onnx":
        try:
            import onnx

            meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
        except Exception:  # noqa: BLE001 - load_onnx reports unreadable files
            return None
        keys = ("stage", "mode", "history")
        if not all(k in meta for k in keys):
            return None
        return {k: json.loads(meta[k]) for k in keys} | {
            "gait_period": json.loads(meta.get("gait_period", "0.0")),
            "obs_groups": json.loads(meta.get("obs_groups", "null")),
        }
    try:
        ckpt = read(path)
    except ValueError:  # load_pt reports unreadable files
        return None
    infos = ckpt.get("infos")
    if not isinstance(infos, dict) or "layout" not in infos:
        return None
    return {"gait_period": 0.0} | infos["layout"] | {"obs_groups": infos.get("actor_obs_groups")}


def load_actor(path: str | Path, env: ColaEnv, stage: str) -> torch.nn.Module:
    """A cola_warp training checkpoint's actor (or student) rebuilt from the recorded config, in eval mode."""
    try:
        ckpt = read(path)
    except ValueError as err:
        raise PolicyError(str(err)) from None
    infos = ckpt.get("infos")
    if not isinstance(infos, dict) or "actor_cfg" not in infos:
        raise PolicyError(f"checkpoint {path} is not a cola_warp training checkpoint (no actor config recorded)")
    groups = list(infos["actor_obs_groups"])
    missing = [g for g in groups if g not in env.obs.keys()]
    if missing:
        raise PolicyError(f"checkpoint {path} reads observation groups {missing} that the {stage} env does not have")
    cls, kwargs = resolve_class(infos["actor_cfg"])
    kwargs.pop("base_checkpoint", None)  # the base's weights are part of the saved state
    try:
        model = cls(env.obs, {"actor": groups}, "actor", NUM_JOINTS, **kwargs)
        model.load_state_dict(ckpt[infos["actor_key"]])
    except (RuntimeError, KeyError, ValueError) as err:
        raise PolicyError(f"checkpoint {path} does not fit this env: {first_line(err)}") from None
    return model.to(env.torch_device).eval()


def load_pt(path: Path, env: ColaEnv, stage: str) -> Policy:
    """A cola_warp training checkpoint's actor, deterministic (its mean)."""
    model = load_actor(path, env, stage)

    def policy(obs: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            return model(obs)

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
        raise PolicyError(f"cannot load ONNX policy {path}: {first_line(err)}") from None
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
    path = Path(checkpoint) if checkpoint is not None else shipped_policy(stage, env.cfg.mode)
    if path is None:
        return zero_policy(env), "zero actions (no shipped policy): PD targets at the keyframe, so the robot falls"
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
        raise PolicyError(f"policy {path} failed on the env's observations: {first_line(err)}") from None
    if tuple(actions.shape) != (env.num_envs, NUM_JOINTS):
        raise PolicyError(f"policy {path} returned actions of shape {tuple(actions.shape)}, "
                          f"expected ({env.num_envs}, {NUM_JOINTS})")  # fmt: skip
