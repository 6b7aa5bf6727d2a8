"""`python -m cola_warp.viz`: a saved rollout reads back with the expected entities and frames, the web
viewer answers on its printed URL, bad checkpoints give a one-line error (CPU, small)."""

import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import torch
from rerun.chunk import RrdReader

from cola_warp.viz.cli import main
from cola_warp.viz.geometry import mat_to_quat_xyzw
from cola_warp.viz.policy import POLICY_DIR
from cola_warp.viz.rollout import save_rollout_rrd

SECONDS, DT = 0.2, 0.02
FRAMES = round(SECONDS / DT) + 1  # the frame after the reset, then one per policy step


def entity_rows(path: Path) -> dict[str, int]:
    """Temporal rows logged per entity of an .rrd file (summed over chunks); static entities count -1."""
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.is_static:
            rows.setdefault(chunk.entity_path, -1)
        else:
            rows[chunk.entity_path] = max(rows.get(chunk.entity_path, 0), 0) + chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, int]:
    path = tmp_path_factory.mktemp("viz") / "run.rrd"
    code = main(["--save", str(path), "--seconds", str(SECONDS), "--num-worlds", "1"])
    assert code == 0 and path.is_file()
    return entity_rows(path)


def test_saved_run_has_scene_entities(saved_run: dict[str, int]) -> None:
    for entity in ("/world_0/robot/capsules", "/world_0/robot/spheres", "/world_0/object/boxes",
                   "/world_0/support/spheres", "/world_0/arrows/goal_velocity", "/world_0/arrows/object_velocity",
                   "/world_0/arrows/support_force", "/world_0/metrics/lin_vel_err", "/world_0/metrics/ang_vel_err",
                   "/world_0/metrics/height_err", "/world_0/metrics/interaction_force",
                   "/world_0/rewards/obj_lin_vel", "/world_0/rewards/end_height"):  # fmt: skip
        assert saved_run.get(entity) == FRAMES, (entity, saved_run.get(entity))
    assert saved_run["/world_0/terrain/floor"] == -1  # static
    assert not any(e.startswith("/world_1") for e in saved_run)


def test_tiled_terrain_is_drawn_once_as_a_mesh(tmp_path: Path) -> None:
    path = tmp_path / "rough.rrd"
    assert main(["--stage", "wbc", "--terrain", "rough", "--save", str(path), "--seconds", "0.1"]) == 0
    rows = entity_rows(path)
    assert rows["/terrain"] == -1  # static, shared by the worlds
    assert not any("/terrain/" in e and e.startswith("/world_") for e in rows)
    assert rows["/world_0/robot/capsules"] > 0


def test_save_rollout_rrd_for_training(tmp_path: Path) -> None:
    from cola_warp.tasks import carry_config

    cfg = carry_config("rod", terrain="slope", num_envs=2, device="cpu")
    path = save_rollout_rrd(cfg, lambda obs: torch.zeros(2, 29), tmp_path / "it_100.rrd", seconds=0.1, world_ids=[1])
    rows = entity_rows(path)
    assert rows["/world_1/robot/capsules"] == round(0.1 / DT) + 1
    assert rows["/world_1/terrain/slope"] == -1
    assert not any(e.startswith("/world_0/") for e in rows)


def test_mat_to_quat_round_trip() -> None:
    import mujoco

    q = np.random.default_rng(0).normal(size=(64, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    mats = np.zeros((64, 9))
    for i in range(64):
        mujoco.mju_quat2Mat(mats[i], q[i])
    out = mat_to_quat_xyzw(mats.reshape(64, 3, 3))
    ref = np.concatenate([q[:, 1:], q[:, :1]], axis=1)
    assert np.allclose(np.abs((out * ref).sum(1)), 1.0, atol=1e-9)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_viewer_answers_on_printed_url() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    cmd = [sys.executable, "-m", "cola_warp.viz", "--seconds", "0.1", "--num-worlds", "1", "--serve-seconds", "60",
           "--web-port", str(_free_port()), "--grpc-port", str(_free_port())]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        deadline = time.monotonic() + 120
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            m = re.search(r"web viewer: (http://localhost:\d+/\S*)", line)
            url = m.group(1) if m else None
        assert url is not None, "no web viewer URL printed"
        body = b""
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(url, timeout=5) as resp:
                    assert resp.status == 200
                    body = resp.read()
                break
            except OSError:
                time.sleep(0.5)
        assert b"<html" in body.lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.parametrize("content", [None, b"not a checkpoint", "empty_dict"])
def test_bad_checkpoint_is_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture, content) -> None:
    path = tmp_path / "policy.pt"
    if content == "empty_dict":
        torch.save({"model_state_dict": {"actor.0.weight": torch.zeros(29, 7)}}, path)  # not a cola_warp checkpoint
    elif content is not None:
        path.write_bytes(content)
    code = main(["--checkpoint", str(path), "--seconds", "0.1", "--num-worlds", "1", "--save", str(tmp_path / "x.rrd")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("error: ") and "\n" not in err, err
    assert "Traceback" not in err


def test_training_checkpoint_runs(tmp_path: Path) -> None:
    """A cola_warp WBC checkpoint (untrained, saved by the runner) drives the robot-alone env."""
    from cola_warp.train.runner import build
    from cola_warp.train.stages import TrainArgs

    runner, _ = build(TrainArgs(stage="wbc", num_envs=1, device="cpu", history=4), None)
    path = tmp_path / "model_0.pt"
    runner.save(str(path))
    rrd = tmp_path / "r.rrd"
    code = main(["--checkpoint", str(path), "--seconds", "0.04", "--num-worlds", "1", "--save", str(rrd)])
    assert code == 0
    assert entity_rows(tmp_path / "r.rrd")["/world_0/robot/capsules"] == 3
    # its ONNX export carries the same layout (history 4) in its metadata and runs as well
    (tmp_path / "config.json").write_text(json.dumps({"args": {"stage": "wbc", "history": 4}}))
    from cola_warp.train.export import export_checkpoint

    onnx_path = export_checkpoint(path, tmp_path / "export")[1]
    code = main(["--checkpoint", str(onnx_path), "--seconds", "0.04", "--num-worlds", "1", "--save", str(rrd)])
    assert code == 0


def test_every_shipped_onnx_has_its_metadata_and_acts() -> None:
    """Each ONNX in the package has its .json beside it, reads as many inputs as the json's observation groups hold,
    and returns 29 finite actions for a zero observation; a mode in its name is the json's."""
    import onnxruntime as ort

    shipped = sorted(POLICY_DIR.glob("*.onnx"))
    assert {"wbc.onnx", "teacher_leader.onnx", "student_follower.onnx"} <= {p.name for p in shipped}
    for path in shipped:
        meta = json.loads(path.with_suffix(".json").read_text())
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        width = sess.get_inputs()[0].shape[-1]
        assert width == sum(meta["obs_dims"].values()), path.name
        (actions,) = sess.run(None, {sess.get_inputs()[0].name: np.zeros((1, width), np.float32)})
        assert actions.shape == (1, 29) and np.isfinite(actions).all(), path.name
        assert len(meta["joint_names"]) == len(meta["default_pose"]) == len(meta["kp"]) == 29, path.name
        named = [m for m in ("leader", "follower") if m in path.stem]
        assert named in ([], [meta.get("mode")]), path.name


def test_shipped_policy_is_the_stages_own_onnx(tmp_path: Path) -> None:
    """viz and eval default to the ONNX export named after the stage (and the carry stages' mode); a policy of
    another stage or mode is never taken."""
    from cola_warp.viz.policy import shipped_policy

    assert shipped_policy("wbc", directory=tmp_path / "missing") is None
    for name in ("wbc.onnx", "wbc.pt", "wbc.json", "teacher_leader.onnx", "student_follower.pt"):
        (tmp_path / name).write_bytes(b"")
    assert shipped_policy("wbc", "follower", tmp_path) == tmp_path / "wbc.onnx"
    assert shipped_policy("teacher", "leader", tmp_path) == tmp_path / "teacher_leader.onnx"
    assert shipped_policy("teacher", "follower", tmp_path) is None
    assert shipped_policy("student", "follower", tmp_path) is None


SHIPPED_CARRY = sorted(p.stem for p in POLICY_DIR.glob("*.json") if p.stem != "wbc")


def test_every_carry_stage_and_mode_ships_a_policy() -> None:
    assert {"teacher_follower", "teacher_leader", "student_follower", "student_leader"} <= set(SHIPPED_CARRY)


@pytest.mark.parametrize("name", SHIPPED_CARRY)
def test_the_shipped_carry_policies_fit_todays_env(name: str) -> None:
    """Each shipped carry export is found for its stage and mode (a baseline or variant, such as a History-10
    student, is run by path only and never taken as its stage's default), and was made for this robot and env:
    joints, default pose, gains, action scale, control period and observation widths are the env's; it acts
    finitely."""
    from cola_warp.tasks import ColaEnv
    from cola_warp.viz.policy import load_policy, shipped_policy
    from cola_warp.viz.rollout import make_config

    meta = json.loads((POLICY_DIR / f"{name}.json").read_text())
    stage, mode, path = meta["stage"], meta["mode"], POLICY_DIR / f"{name}.onnx"
    if name == f"{stage}_{mode}":
        assert shipped_policy(stage, mode) == path
    else:
        assert shipped_policy(stage, mode) != path
    env = ColaEnv(make_config(stage, "box", "flat", mode, 2, "cpu", 0, meta["history"]))
    m = env.scene.model
    assert meta["joint_names"] == env.joint_names
    np.testing.assert_allclose(meta["default_pose"], env.default_pose, atol=1e-12)
    np.testing.assert_allclose(meta["kp"], m.actuator_gainprm[:, 0], atol=1e-9)
    np.testing.assert_allclose(meta["action_scale"], env.action_scale, atol=1e-9)
    assert meta["policy_dt"] == pytest.approx(env.dt)
    assert all(meta["obs_dims"][g] == env.obs[g].shape[1] for g in meta["obs_groups"])
    policy, description = load_policy(path, env, stage)
    assert str(path) in description
    actions = policy(env.obs)
    assert actions.shape == (2, 29) and torch.isfinite(actions).all() and actions.abs().max() > 0.01


def test_the_shipped_stage1_policy_fits_todays_model() -> None:
    """The package's stage-1 export was made for this robot and env: its metadata's joints, default pose, gains,
    action scale, control period and observation width are the env's, and its ONNX and TorchScript files give the
    same actions."""
    from cola_warp.eval.wbc import wbc_env
    from cola_warp.viz.policy import load_policy, shipped_policy

    path = shipped_policy("wbc")
    assert path == POLICY_DIR / "wbc.onnx"
    meta = json.loads(path.with_suffix(".json").read_text())
    env = wbc_env(2, "cpu", 0, meta["history"])
    m = env.scene.model
    assert meta["stage"] == "wbc" and meta["joint_names"] == env.joint_names
    np.testing.assert_allclose(meta["default_pose"], env.default_pose, atol=1e-12)
    np.testing.assert_allclose(meta["kp"], m.actuator_gainprm[:, 0], atol=1e-9)
    np.testing.assert_allclose(meta["kd"], -m.actuator_biasprm[:, 2], atol=1e-9)
    np.testing.assert_allclose(meta["action_scale"], env.action_scale, atol=1e-9)
    assert meta["policy_dt"] == pytest.approx(env.dt) and meta["obs_dims"]["policy"] == env.obs["policy"].shape[1]
    policy, description = load_policy(None, env, "wbc")
    assert str(path) in description
    actions = policy(env.obs)
    jit = torch.jit.load(str(path.with_suffix(".pt")))
    torch.testing.assert_close(actions, jit(env.obs["policy"]), atol=1e-5, rtol=1e-5)
    assert torch.isfinite(actions).all() and actions.abs().max() > 0.01


def test_quat_yaw_is_the_yaw_of_mujocos_rotation_matrix() -> None:
    """quat_yaw of random unit quaternions (the filmstrip camera's heading) equals atan2 of the rotated x axis, read
    from MuJoCo's own matrix, one at a time and batched."""
    import mujoco

    from cola_warp.viz.geometry import quat_yaw

    rng = np.random.default_rng(2)
    quats = rng.normal(size=(20, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    expected = []
    for q in quats:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        expected.append(np.arctan2(mat[3], mat[0]))
        assert float(quat_yaw(q)) == pytest.approx(expected[-1], abs=1e-9)
    np.testing.assert_allclose(quat_yaw(quats), expected, atol=1e-9)


def test_rollout_filmstrip_renders_frames_that_move(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """--rollout writes one frame per time, side by side, and the frames differ (the carry moves); it renders
    headless without MUJOCO_GL set; a bad policy path or frame time is a one-line error."""
    from PIL import Image

    from cola_warp.viz import snapshot

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    cmd = [sys.executable, "-m", "cola_warp.viz.snapshot", "--out", str(tmp_path), "--rollout", "--times", "0.1", "0.6"]
    subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=600)  # mujoco picks its GL at import
    strip = np.asarray(Image.open(tmp_path / "teacher_leader_box.png"))
    assert strip.shape == (360, 720, 3)
    first, second = strip[:, :360].astype(int), strip[:, 360:].astype(int)
    assert first.std() > 10 and np.abs(first - second).mean() > 0.5
    for bad, says in ((["--rollout", str(tmp_path / "none.onnx")], "does not exist"), (["--times", "0"], "above 0")):
        with pytest.raises(SystemExit) as exit_:
            snapshot.main(["--out", str(tmp_path), *bad])
        assert exit_.value.code == 2
        assert says in capsys.readouterr().err
