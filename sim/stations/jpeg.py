"""JPEG frames for the ``/camera/*/image`` topics (``foxglove.CompressedImage``)."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

__all__ = ["encode_jpeg"]

JPEG_QUALITY = 85


def encode_jpeg(rgb: np.ndarray, *, quality: int = JPEG_QUALITY) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (Pillow's libjpeg; deterministic)."""
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {img.shape}")
    buf = io.BytesIO()
    Image.fromarray(img, "RGB").save(buf, format="JPEG", quality=quality, optimize=False)
    return buf.getvalue()
