"""Sim-to-sim: the exported policy in native MuJoCo (CPU, one world, the same scene MJCF) against
the MJWarp rollout of the same policy, over the first second.

Both start from world 0's reset state and see the same goal command (taken from the MJWarp env,
which samples it). Native MuJoCo gets its own observations (computed here from its own state, as on
the robot); in carry scenes it also gets the support body's wrench of the MJWarp rollout, replayed
per policy step (the simulated human is the same human in both). Only policies that read the
proprioceptive `policy` group alone (WBC, student) can be replayed: that is what gets deployed.
"""

import json
from pathlib import Path

import mujoco
import numpy as np
import onnx
import onnxruntime as ort
import torch

from cola_warp.kernels import observations as K_obs
from cola_warp.tasks.config import RandomizationConfig, ResetConfig, stage_config
from cola_warp.tasks.env import NUM_JOINTS, ColaEnv
from cola_warp.train.checkpoints import first_line


def read_metadata(path: str | Path) -> dict:
    """The metadata `export` wrote into the ONNX file (a missing or unreadable file is a one-line ValueError)."""
    if not Path(path).is_file():
        raise ValueError(f"ONNX file {path} not found")
    try:
        model = onnx.load(str(path))
        return {p.key: json.loads(p.value) for p in model.metadata_props}
    except Exception as err:  # noqa: BLE001 - protobuf and json errors alike: one line
        raise ValueError(f"cannot read ONNX file {path}: {first_line(err)}") from None


class NativeObserver:
    """The `policy` observation group computed from a native MjData, exactly as the kernels do."""

    def __init__(self, default_pose: np.ndarray, history: int):
        self.default, self.history = default_pose, history
        self.ring: np.ndarray | None = None

    def frame(self, d: mujoco.MjData, last_action: np.ndarray) -> np.ndarray:
        q, qd = d.qpos, d.qvel
        grav = np.zeros(3)
        quat_inv = np.zeros(4)
        mujoco.mju_negQuat(quat_inv, q[3:7])
        mujoco.mju_rotVecQuat(grav, np.array([0.0, 0.0, -1.0]), quat_inv)
        return np.concatenate([q[7:36] - self.default, qd[6:35] * 0.05, qd[3:6] * 0.25, grav, last_action])

    def __call__(self, d: mujoco.MjData, last_action: np.ndarray, command: np.ndarray) -> np.ndarray:
        f = self.frame(d, last_action)
        self.ring = np.tile(f, (self.history, 1)) if self.ring is None else np.vstack([self.ring[1:], f])
        return np.concatenate([self.ring.ravel(), command]).astype(np.float32)


def replay(onnx_path: str | Path, seconds: float = 1.0, seed: int = 0, device: str = "cpu") -> dict:
    """Runs both rollouts; returns per-step errors and their summary."""
    meta = read_metadata(onnx_path)
    if "stage" not in meta:
        raise ValueError(f"{onnx_path} carries no cola_warp metadata (`python -m cola_warp.train export` writes it)")
    if meta.get("gait_period", 0.0) > 0:
        raise ValueError(f"{onnx_path} reads a gait clock, which the native replay does not build yet")
    if meta.get("obs_groups") != ["policy"]:
        raise ValueError(f"{onnx_path} reads {meta.get('obs_groups')}; only proprioceptive policies (WBC, student) "
                         "can be replayed in native MuJoCo")  # fmt: skip
    cfg = stage_config(meta["stage"], meta["object"], "flat", meta["mode"], meta["history"], num_envs=1, device=device,
                       seed=seed, resets=ResetConfig(joint_noise=0.05, randomize_object=False),
                       randomization=RandomizationConfig.off())  # fmt: skip
    env = ColaEnv(cfg)
    steps = env.rollout_steps(seconds)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    act = lambda x: sess.run(None, {"obs": x[None]})[0][0]  # noqa: E731
    m = mujoco.MjModel.from_xml_string(env.scene.xml)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = env.world.qpos[0].cpu().numpy(), env.world.qvel[0].cpu().numpy()
    mujoco.mj_forward(m, d)
    observer = NativeObserver(env.default_pose, cfg.history)
    scale, clip = env.action_scale, cfg.action_clip
    last_native = np.zeros(NUM_JOINTS)
    tail = cfg.history * K_obs.POLICY_FRAME
    rows = []
    for _ in range(steps):
        command = env.obs["policy"][0, tail:].cpu().numpy()
        a_native = act(observer(d, last_native, command))
        a_warp = act(env.obs["policy"][0].cpu().numpy())
        support = env.world.xfrc_applied[0, env.support_body].cpu().numpy() if env.has_object else None
        env.step(torch.as_tensor(a_warp[None], device=env.torch_device))
        last_native = np.clip(a_native, -clip, clip)
        d.ctrl[:] = env.default_pose + scale * last_native
        for _ in range(cfg.decimation):
            if support is not None:
                d.xfrc_applied[env.support_body] = support
            mujoco.mj_step(m, d)
        qw = env.world.qpos[0].cpu().numpy()
        rows.append({
            "joint_rmse": float(np.sqrt(np.mean((d.qpos[7:36] - qw[7:36]) ** 2))),
            "base_pos_err": float(np.linalg.norm(d.qpos[:3] - qw[:3])),
            "action_rmse": float(np.sqrt(np.mean((a_native - a_warp) ** 2))),
        })  # fmt: skip
        if bool(env.world.reset_mask_t[0]):
            break  # the MJWarp world ended its episode (and was reset): nothing left to compare
    summary = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    summary.update(final_base_pos_err=rows[-1]["base_pos_err"], steps=len(rows))
    return {"summary": summary, "steps": rows, "metadata": meta}
