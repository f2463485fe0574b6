"""One scene as the files of a WebDataset sample, and back.

A sample is four files sharing the scene id as key:

- ``KEY.json``: the scene-v1 JSON, with ``views`` and an ``arrays`` entry that
  says how each array is stored;
- ``KEY.rgb.png``: the V views stacked vertically, (V * H, W, 3) 8-bit (a
  randomised look's pixel noise is added when it is read, not stored);
- ``KEY.depth.png``: (V * H, W) 16-bit grey, depth in units of 0.1 mm (the
  convention of RGB-D datasets such as TUM's, finer: quantisation error at
  most 0.05 mm, range up to 6.5535 m, 0 = no hit);
- ``KEY.mask.png``: (V * H, W) 8-bit instance ids.

PNG keeps every file viewable with any image tool and decodable by
WebDataset's own decoders; its row filters compress shaded renders far better
than zlib on raw arrays.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from activescene.errors import ConfigError, DatasetError
from activescene.render.appearance import add_pixel_noise

DEPTH_SCALE = 1e-4
"""Metres per unit of the 16-bit depth PNG."""
MAX_DEPTH = 65535 * DEPTH_SCALE
EXTENSIONS = ("json", "rgb.png", "depth.png", "mask.png")


@dataclass
class SceneRecord:
    """One scene read from a dataset.

    meta: the scene-v1 JSON as a dict.
    rgb: (V, H, W, 3) uint8 sRGB. depth: (V, H, W) float32 metres, 0 = no hit.
    mask: (V, H, W) uint8 instance ids (0 room, 255 obstacle, k object id).
    """

    key: str
    meta: dict[str, Any]
    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    source: str = ""


def array_layout(views: int, height: int, width: int) -> dict[str, Any]:
    return {
        "rgb": {"file": "rgb.png", "shape": [views, height, width, 3], "dtype": "uint8"},
        "depth": {
            "file": "depth.png",
            "shape": [views, height, width],
            "dtype": "float32",
            "stored_as": "uint16",
            "scale_m": DEPTH_SCALE,
        },
        "mask": {"file": "mask.png", "shape": [views, height, width], "dtype": "uint8"},
    }


def _png(array: np.ndarray, level: int) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG", compress_level=level)
    return buffer.getvalue()


def quantize_depth(depth: np.ndarray, where: str = "depth") -> np.ndarray:
    """Metres (float32) to the stored uint16 units."""
    if not np.isfinite(depth).all() or depth.min() < 0:
        raise DatasetError(f"{where}: depth must be finite and non-negative")
    if depth.max() > MAX_DEPTH:
        raise DatasetError(f"{where}: depth {depth.max():.3f} m exceeds the storable {MAX_DEPTH:.4f} m")
    return np.rint(depth / DEPTH_SCALE).astype(np.uint16)


def dequantize_depth(stored: np.ndarray) -> np.ndarray:
    return (stored.astype(np.float64) * DEPTH_SCALE).astype(np.float32)


def encode_sample(
    meta: dict[str, Any], rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, level: int = 6
) -> dict[str, bytes]:
    """Files of one sample, by extension; ``meta`` gains the ``arrays`` entry."""
    V, H, W, _ = rgb.shape
    meta = {**meta, "arrays": array_layout(V, H, W)}
    return {
        "json": json.dumps(meta, separators=(",", ":")).encode(),
        "rgb.png": _png(rgb.reshape(V * H, W, 3), level),
        "depth.png": _png(quantize_depth(depth, meta.get("id", "depth")).reshape(V * H, W), level),
        "mask.png": _png(mask.reshape(V * H, W), level),
    }


def _decode_png(data: bytes, where: str) -> np.ndarray:
    try:
        with Image.open(io.BytesIO(data)) as image:
            image.load()
            return np.asarray(image)
    except Exception as exc:  # noqa: BLE001 - Pillow raises many types for corrupt data
        raise DatasetError(f"{where}: cannot decode PNG ({exc})") from exc


def decode_sample(key: str, files: dict[str, bytes], source: str = "") -> SceneRecord:
    """Arrays and metadata of one sample; ``DatasetError`` names the file at fault."""
    where = f"{source}:{key}" if source else key
    missing = [ext for ext in EXTENSIONS if ext not in files]
    if missing:
        raise DatasetError(f"{where}: sample lacks {', '.join(key + '.' + m for m in missing)}")
    try:
        meta = json.loads(files["json"])
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{where}.json: invalid JSON ({exc})") from exc
    try:
        layout = meta["arrays"]
        V, H, W = layout["mask"]["shape"]
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{where}.json: missing or malformed 'arrays' entry") from exc
    arrays = {}
    for name, dtype, shape in (
        ("rgb", np.uint8, (V, H, W, 3)),
        ("depth", np.uint16, (V, H, W)),
        ("mask", np.uint8, (V, H, W)),
    ):
        image = _decode_png(files[f"{name}.png"], f"{where}.{name}.png")
        if image.dtype != dtype or image.size != int(np.prod(shape)):
            raise DatasetError(
                f"{where}.{name}.png: expected {np.dtype(dtype).name} of {shape}, got {image.dtype} of {image.shape}"
            )
        arrays[name] = image.reshape(shape)
    depth = dequantize_depth(arrays["depth"])
    try:  # a randomised look's pixel noise is drawn here, not stored (render/appearance.py)
        rgb = add_pixel_noise(arrays["rgb"], depth, meta, f"{where}.json")
    except ConfigError as exc:
        raise DatasetError(str(exc)) from exc
    return SceneRecord(
        key=key,
        meta=meta,
        rgb=rgb,
        depth=depth,
        mask=arrays["mask"],
        source=source,
    )
