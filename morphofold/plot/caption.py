"""The small line on every picture of ``morphofold plot`` that says what computed the run: engine,
linear solver, MPI ranks and versions (``morphofold.io.provenance.provenance_caption``).

On matplotlib figures it is figure text in the bottom-right corner; on the 3D sheets (pyvista
images, whose size the tests and the docs fix) it is drawn into the bottom-right corner on a
white box, so the picture keeps its size.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CAPTION_COLOUR", "caption_figure", "caption_image"]

CAPTION_COLOUR = (0.35, 0.35, 0.35)
_FONT_PT = 6.0  # matplotlib figures
_FONT_PX = 11  # 3D sheets (pixels)


def caption_figure(fig, text: str):
    """``fig`` with ``text`` in its bottom-right corner (nothing for an empty text)."""
    if text:
        fig.text(0.997, 0.003, text, ha="right", va="bottom", fontsize=_FONT_PT, color=CAPTION_COLOUR)
    return fig


def caption_image(image: np.ndarray, text: str) -> np.ndarray:
    """A copy of the (H, W, 3) uint8 ``image`` with ``text`` in its bottom-right corner, on two
    lines (split at its first "; ") so that it stays clear of the views' own captions at the
    bottom left."""
    if not text:
        return image
    from PIL import Image, ImageDraw, ImageFont

    picture = Image.fromarray(np.ascontiguousarray(image))
    draw = ImageDraw.Draw(picture)
    try:
        font = ImageFont.load_default(size=_FONT_PX)  # Pillow >= 10.1: a scalable font
    except TypeError:  # older Pillow (pyproject allows >= 9): its fixed bitmap font
        font = ImageFont.load_default()
    lines = "\n".join(part.strip() for part in text.split("; ", 1))
    left, top, right, bottom = draw.multiline_textbbox((0, 0), lines, font=font, align="right")
    w, h = right - left, bottom - top
    x, y = picture.width - w - 6, picture.height - h - 5
    draw.rectangle((x - 3, y - 2, x + w + 3, y + h + 3), fill="white")
    draw.multiline_text((x - left, y - top), lines, fill=tuple(int(255 * c) for c in CAPTION_COLOUR), font=font,
                        align="right")
    return np.asarray(picture)
