"""`python -m cola_warp.viz.snapshot --out docs/`: a PNG of each object held in the carry keyframe (side and front
views) and one of the tiled terrain, rendered headless by MuJoCo (MUJOCO_GL=egl without a display), every geom
group shown."""

import os
from pathlib import Path

import mujoco
import numpy as np

from cola_warp.assets.objects import OBJECTS
from cola_warp.assets.scene import SceneConfig, build_scene
from cola_warp.cli import OneLineParser


def render_keyframe(obj: str, width: int = 480, height: int = 360) -> np.ndarray:
    """(height, 2 * width, 3) RGB: the scene at its keyframe from the side and from the front-left."""
    scene = build_scene(SceneConfig(object=obj))
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1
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
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1
    with mujoco.Renderer(m, height, width) as r:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [grid.tile_size * 1.5, grid.tile_size * levels / 2, 0.0]
        cam.distance, cam.azimuth, cam.elevation = 6 * grid.tile_size, 225.0, -35.0
        r.update_scene(d, cam, opt)
        return r.render()


def main(argv: list[str] | None = None) -> None:
    p = OneLineParser(prog="python -m cola_warp.viz.snapshot", description=__doc__)
    p.add_argument("--out", default="docs", help="folder for keyframe_<object>.png")
    args = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from PIL import Image

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for obj in OBJECTS:
        path = out / f"keyframe_{obj}.png"
        Image.fromarray(render_keyframe(obj)).save(path, optimize=True)
        print(path)
    path = out / "terrain_tiles.png"
    Image.fromarray(render_terrain()).save(path, optimize=True)
    print(path)


if __name__ == "__main__":
    main()
