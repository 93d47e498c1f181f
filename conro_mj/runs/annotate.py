"""Text drawn onto rendered frames (Pillow): a caption in a corner and tags pinned to points
of the scene, which `project` maps to pixels through the renderer's camera. Pure functions
on numpy images; nothing here renders or simulates."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["Tag", "draw", "project"]

_INK = (20, 20, 20)
_PAPER = (255, 255, 255, 190)  # the caption's and tags' backing, partly transparent


@dataclass(frozen=True)
class Tag:
    """A short text pinned at pixel (x, y) of the frame."""

    x: float
    y: float
    text: str


def project(scene, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (k x 2, x right, y down) of world `points` (k x 3) in a frame of
    `scene` (a mujoco.MjvScene after update_scene) rendered at width x height; points
    behind the camera come back as NaN. A mono frame is seen from the average of the
    scene's two eyes, and the frustum's half-width follows the frame's aspect ratio, as
    MuJoCo's renderer does."""
    import mujoco

    camera = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    pos, forward, up = (np.asarray(v, dtype=float) for v in (camera.pos, camera.forward,
                                                            camera.up))
    right = np.cross(forward, up)
    rel = np.atleast_2d(points) - pos
    z = rel @ forward
    top, bottom = camera.frustum_top, camera.frustum_bottom
    half_w = (top - bottom) / 2 * width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        sx = (rel @ right) * camera.frustum_near / z - camera.frustum_center
        sy = (rel @ up) * camera.frustum_near / z
    px = (sx / half_w + 1) / 2 * width
    py = (top - sy) / (top - bottom) * height
    out = np.stack([px, py], axis=1)
    out[z <= camera.frustum_near] = np.nan
    return out


@cache
def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def draw(frame: np.ndarray, caption: list[str] = (), tags: list[Tag] = (),
         size: int = 14) -> np.ndarray:
    """A copy of the RGB `frame` (h x w x 3, uint8) with the `caption` lines top left and
    each tag centred on its point (tags off the frame are left out; one that would cover an
    earlier tag is cut to its first word, or left out)."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame).convert("RGBA")
    layer = Image.new("RGBA", image.size, (0, 0, 0, 0))
    pen = ImageDraw.Draw(layer)
    font, small = _font(size), _font(max(8, size - 3))
    pad = 4
    if caption:
        text = "\n".join(caption)
        box = pen.multiline_textbbox((pad * 2, pad * 2), text, font=font, spacing=3)
        pen.rectangle((box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad), fill=_PAPER)
        pen.multiline_text((pad * 2, pad * 2), text, font=font, fill=_INK, spacing=3)
    w, h = image.size
    placed: list[tuple[float, float, float, float]] = []
    for tag in tags:
        if not (np.isfinite(tag.x) and np.isfinite(tag.y) and 0 <= tag.x < w and 0 <= tag.y < h):
            continue
        # a tag that would cover one already drawn shortens to its first word (a module's
        # ID), or is left out
        for text in dict.fromkeys((tag.text, tag.text.split(":")[0].split()[0])):
            box = pen.textbbox((tag.x, tag.y), text, font=small, anchor="mm")
            box = (box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1)
            if not any(_overlap(box, other) for other in placed):
                placed.append(box)
                pen.rectangle(box, fill=_PAPER)
                pen.text((tag.x, tag.y), text, font=small, fill=_INK, anchor="mm")
                break
    return np.asarray(Image.alpha_composite(image, layer).convert("RGB"))


def _overlap(a, b) -> bool:
    """Whether two boxes (left, top, right, bottom) share any pixel."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
