"""`python -m cola_warp.viz.snapshot --out docs/`: a PNG of each object held in the carry keyframe (side and front
views) and one of the tiled terrain; with `--rollout`, a filmstrip of a carry policy's rollout instead. Rendered
headless by MuJoCo (MUJOCO_GL=egl without a display), every geom group shown."""

import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # read once, when mujoco is first imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from cola_warp.assets.objects import OBJECTS  # noqa: E402
from cola_warp.assets.scene import SceneConfig, build_scene  # noqa: E402
from cola_warp.cli import OneLineParser, positive_float  # noqa: E402
from cola_warp.viz.geometry import quat_yaw  # noqa: E402


def every_geom_group() -> mujoco.MjvOption:
    """Scene options that show every geom group (collision geoms as well as visual ones)."""
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1
    return opt


def render_keyframe(obj: str, width: int = 480, height: int = 360) -> np.ndarray:
    """(height, 2 * width, 3) RGB: the scene at its keyframe from the side and from the front-left."""
    scene = build_scene(SceneConfig(object=obj))
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    opt = every_geom_group()
    views = []
    with mujoco.Renderer(m, height, width) as r:
        for azimuth in (90.0, 145.0):
            cam = mujoco.MjvCamera()
            cam.lookat[:] = [0.2 + scene.objects[0].length / 3, 0.0, 0.55]
            cam.distance, cam.azimuth, cam.elevation = 1.6 + scene.objects[0].length / 2, azimuth, -12.0
            r.update_scene(d, cam, opt)
            views.append(r.render())
    return np.hstack(views)


def render_terrain(levels: int = 6, width: int = 640, height: int = 480) -> np.ndarray:
    """(height, width, 3) RGB: the tiled terrain (columns flat, pyramid, rough, waves; levels as rows), the G1 on
    the hardest pyramid's platform."""
    scene = build_scene(SceneConfig(object=None, terrain="tiles", terrain_levels=levels))
    m, grid = scene.model, scene.grid
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[0:2] = grid.tile_center(levels - 1, grid.types.index("pyramid"))
    d.qpos[2] += grid.height_at(*d.qpos[:2])
    mujoco.mj_forward(m, d)
    opt = every_geom_group()
    with mujoco.Renderer(m, height, width) as r:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [grid.tile_size * 1.5, grid.tile_size * levels / 2, 0.0]
        cam.distance, cam.azimuth, cam.elevation = 6 * grid.tile_size, 225.0, -35.0
        r.update_scene(d, cam, opt)
        return r.render()


def render_rollout(policy: str | Path | None, obj: str = "box", mode: str = "leader", seed: int = 1,
                   times: Sequence[float] = (1, 2, 3, 4, 5, 6), width: int = 360,
                   height: int = 360) -> np.ndarray:  # fmt: skip
    """(height, len(times) * width, 3) RGB: world 0 of `eval carry`'s flat nominal scenario of `obj` under a
    teacher-stage `policy` (None: the shipped one) at each of `times` (s), seen from the robot's left, the camera
    turning with its heading."""
    from cola_warp.eval.carry import Scenario, carry_env
    from cola_warp.viz.policy import load_policy

    if not times or min(times) <= 0:
        raise ValueError(f"frame times {list(times)} must be positive seconds")
    env = carry_env(Scenario(obj, mode, "flat", "nominal"), "teacher", 1, "cpu", seed, None)
    act, _ = load_policy(policy, env, "teacher")
    frame_at = {max(1, round(t / env.dt)) for t in times}
    m = env.scene.model
    d = mujoco.MjData(m)
    opt = every_geom_group()
    length = env.scene.objects[0].length  # frame the robot and the object up to the human's hands
    cam = mujoco.MjvCamera()
    cam.distance, cam.elevation = 2.3 + length / 2, -10.0
    frames, obs = [], env.reset()
    with torch.inference_mode(), mujoco.Renderer(m, height, width) as r:
        for k in range(1, max(frame_at) + 1):
            obs = env.step(act(obs))[0]
            if k not in frame_at:
                continue
            d.qpos[:] = env.world.qpos[0].cpu().numpy()
            mujoco.mj_forward(m, d)
            yaw = float(quat_yaw(d.qpos[3:7]))
            ahead = np.array([math.cos(yaw), math.sin(yaw)])
            cam.lookat[:] = [*(d.qpos[:2] + (0.2 + length / 2) * ahead), 0.5]
            cam.azimuth = math.degrees(yaw) + 90.0
            r.update_scene(d, cam, opt)
            frames.append(r.render())
    return np.hstack(frames)


def main(argv: list[str] | None = None) -> None:
    p = OneLineParser(prog="python -m cola_warp.viz.snapshot", description=__doc__)
    p.add_argument("--out", default="docs", help="folder for the PNGs")
    p.add_argument("--rollout", nargs="?", const="shipped", default=None, metavar="POLICY",
                   help="a filmstrip of a teacher-stage policy's rollout (.onnx or .pt; bare: the shipped teacher) "
                        "to <out>/<policy stem>_<object>.png, instead of the keyframes")  # fmt: skip
    p.add_argument("--object", default="box", choices=list(OBJECTS), help="--rollout's object")
    p.add_argument("--mode", default="leader", choices=["leader", "follower"], help="--rollout's mode")
    p.add_argument("--seed", type=int, default=1, help="--rollout's seed (as in eval carry)")
    p.add_argument(
        "--times", type=positive_float, nargs="+", default=[1, 2, 3, 4, 5, 6], help="--rollout's frame times, s"
    )
    args = p.parse_args(argv)
    import warp as wp
    from PIL import Image

    from cola_warp.viz.policy import PolicyError

    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.rollout is not None:
        policy = None if args.rollout == "shipped" else Path(args.rollout)
        stem = f"teacher_{args.mode}" if policy is None else policy.stem
        path = out / f"{stem}_{args.object}.png"
        try:
            strip = render_rollout(policy, args.object, args.mode, args.seed, args.times)
        except PolicyError as err:
            p.error(str(err))
        Image.fromarray(strip).save(path, optimize=True)
        print(path)
        return
    for obj in OBJECTS:
        path = out / f"keyframe_{obj}.png"
        Image.fromarray(render_keyframe(obj)).save(path, optimize=True)
        print(path)
    path = out / "terrain_tiles.png"
    Image.fromarray(render_terrain()).save(path, optimize=True)
    print(path)


if __name__ == "__main__":
    main()
