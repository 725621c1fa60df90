"""Render a picture of each novel object (docs/objects/<name>.png) with PyBullet, headless.

PyBullet in DIRECT mode renders with its CPU TinyRenderer (no display, no GPU). Each object
stands at its link origin on a table-coloured slab and is seen from the front-left and above,
the camera's distance scaled to the object's size, so every picture frames its object alike.

    .venv/bin/python scripts/render_objects.py [--out docs/objects] [--names mug,jar]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ar601m_grasp.sim.objects import NOVEL_OBJECT_NAMES, load_object, object_info

ROOT = Path(__file__).resolve().parent.parent
IMAGE_SIZE = (320, 240)  # [px] width, height: small pictures (< 60 KB as PNG)
FIELD_OF_VIEW_DEG = 40.0
# The object's bounding box diagonal fills about this fraction of the vertical view.
FILL = 0.7
VIEW_YAW_DEG = 20.0  # PyBullet camera yaw: seen from -y and a little -x, so +x points right
VIEW_PITCH_DEG = -30.0  # looking down
SLAB_HALF = (0.5, 0.5, 0.01)  # [m] the table slab under the object
TABLE_RGBA = (0.78, 0.72, 0.62, 1.0)
BACKGROUND_RGB = (235, 235, 235)
LIGHT_DIRECTION = (-0.4, -0.6, 1.0)


def _camera(low: np.ndarray, high: np.ndarray) -> tuple[list[float], list[float]]:
    """(view matrix, projection matrix) that frame the box [low, high] [m] from above-front."""
    import pybullet

    centre = (low + high) / 2.0
    radius = float(np.linalg.norm(high - low)) / 2.0
    distance = radius / math.tan(math.radians(FIELD_OF_VIEW_DEG * FILL) / 2.0)
    view = pybullet.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=centre.tolist(), distance=distance, yaw=VIEW_YAW_DEG,
        pitch=VIEW_PITCH_DEG, roll=0.0, upAxisIndex=2)
    width, height = IMAGE_SIZE
    projection = pybullet.computeProjectionMatrixFOV(
        fov=FIELD_OF_VIEW_DEG, aspect=width / height, nearVal=distance / 20.0,
        farVal=distance * 20.0)
    return view, projection


def render(name: str) -> np.ndarray:
    """The picture of one object (H, W, 3) uint8."""
    import pybullet

    client = pybullet.connect(pybullet.DIRECT)
    try:
        shape = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=SLAB_HALF,
                                           rgbaColor=TABLE_RGBA, physicsClientId=client)
        pybullet.createMultiBody(0.0, baseVisualShapeIndex=shape,
                                 basePosition=(0.0, 0.0, -SLAB_HALF[2]),
                                 physicsClientId=client)
        load_object(client, name, position=(0.0, 0.0, 0.0))
        info = object_info(name)
        view, projection = _camera(np.asarray(info.bbox_min), np.asarray(info.bbox_max))
        width, height = IMAGE_SIZE
        _, _, rgba, _, segmentation = pybullet.getCameraImage(
            width, height, viewMatrix=view, projectionMatrix=projection,
            renderer=pybullet.ER_TINY_RENDERER, lightDirection=LIGHT_DIRECTION, shadow=1,
            physicsClientId=client)
    finally:
        pybullet.disconnect(physicsClientId=client)
    image = np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()
    empty = np.reshape(np.asarray(segmentation), (height, width)) < 0
    image[empty] = BACKGROUND_RGB
    return image


def main(argv: Sequence[str] | None = None) -> int:
    from PIL import Image

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'objects',
                        help='folder of the pictures [docs/objects]')
    parser.add_argument('--names', default=','.join(NOVEL_OBJECT_NAMES),
                        help='comma-separated object names [the novel set]')
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in (part.strip() for part in args.names.split(',') if part.strip()):
        path = args.out / f'{name}.png'
        Image.fromarray(render(name)).save(path, optimize=True)
        print(f'{path} ({path.stat().st_size / 1024:.0f} KB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
