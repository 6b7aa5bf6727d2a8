"""Export a checkpoint's policy to TorchScript and ONNX, with the metadata a deployment needs."""

import json
from dataclasses import fields
from pathlib import Path

import onnx
import torch

from cola_warp.train.checkpoints import read
from cola_warp.train.runner import build
from cola_warp.train.stages import TrainArgs


def _args_of(checkpoint: Path, ckpt: dict) -> TrainArgs:
    """The run's arguments from the run folder's config.json; for a stage-1 checkpoint without one (a slim copy
    kept in git), from the layout recorded in it (the carry stages also need their base checkpoints)."""
    cfg = checkpoint.parent / "config.json"
    one_cpu_world = {"num_envs": 1, "device": "cpu"}
    if cfg.exists():
        saved = json.loads(cfg.read_text())["args"]
        if saved.get("base") and not Path(saved["base"]).exists():
            raise FileNotFoundError(f"{cfg} names the base checkpoint {saved['base']}, which is gone: the network is "
                                    "built from it before the checkpoint's own weights replace its, so any copy of "
                                    "that stage's checkpoint will do; set args.base there to one")  # fmt: skip
        known = {f.name for f in fields(TrainArgs)}
        return TrainArgs(**{k: v for k, v in saved.items() if k in known} | one_cpu_world)
    layout = ckpt["infos"]["layout"]
    if layout["stage"] != "wbc":
        raise FileNotFoundError(f"{cfg} not found: exporting a {layout['stage']} checkpoint needs the run folder it "
                                "was written in")  # fmt: skip
    return TrainArgs(stage="wbc", history=layout["history"], gait_period=layout.get("gait_period", 0.0),
                     **one_cpu_world)  # fmt: skip


def metadata(env, args: TrainArgs, obs_groups: list[str], iteration: int | None = None) -> dict:
    """Joint names, default pose, gains, action scale, observation layout, history, mode, training iteration."""
    m = env.scene.model
    return {
        "stage": args.stage, "mode": args.mode, "history": args.history_len, "gait_period": args.gait_period,
        "object": args.object,
        "iteration": iteration,
        "joint_names": env.joint_names, "default_pose": env.default_pose.tolist(),
        "kp": m.actuator_gainprm[:, 0].tolist(), "kd": (-m.actuator_biasprm[:, 2]).tolist(),
        "action_scale": env.action_scale.tolist(), "policy_dt": env.dt,
        "obs_groups": obs_groups, "obs_dims": {g: env.observation_dims[g] for g in obs_groups if g in env.obs.keys()},
    }  # fmt: skip


def export_checkpoint(checkpoint: str | Path, out: str | Path | None = None, name: str = "policy") -> list[Path]:
    """Writes <name>.pt (TorchScript), <name>.onnx and <name>.json next to the checkpoint (or into `out`)."""
    if not name or Path(name).name != name or name in (".", ".."):
        raise ValueError(f"export name {name!r} must be a plain file stem, not a path")
    checkpoint = Path(checkpoint)
    ckpt = read(checkpoint)
    if "infos" not in ckpt or "layout" not in (ckpt["infos"] or {}):
        raise ValueError(f"{checkpoint} is not a cola_warp checkpoint (no layout recorded)")
    args = _args_of(checkpoint, ckpt)
    runner, env = build(args, None)
    runner.alg.load(ckpt, {"student": True} if args.stage == "student" else {"actor": True}, True)
    policy = runner.alg.get_policy()
    group_key = "student" if args.stage == "student" else "actor"
    groups = runner.cfg["obs_groups"][group_key]
    meta = metadata(env, args, groups, ckpt.get("iter"))
    out = Path(out) if out else checkpoint.parent
    out.mkdir(parents=True, exist_ok=True)
    jit = torch.jit.script(policy.as_jit().to("cpu").eval())
    jit_path, onnx_path, meta_path = out / f"{name}.pt", out / f"{name}.onnx", out / f"{name}.json"
    jit.save(str(jit_path), _extra_files={"metadata.json": json.dumps(meta)})
    onnx_model = policy.as_onnx(verbose=False).to("cpu").eval()
    torch.onnx.export(onnx_model, onnx_model.get_dummy_inputs(), str(onnx_path), input_names=["obs"],
                      output_names=["actions"], opset_version=18, dynamo=False,
                      dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}})  # fmt: skip
    model = onnx.load(str(onnx_path))
    for key, value in meta.items():
        model.metadata_props.add(key=key, value=json.dumps(value))
    onnx.save(model, str(onnx_path))
    meta_path.write_text(json.dumps(meta, indent=1))
    return [jit_path, onnx_path, meta_path]
