"""Contact sheets: every view of a scene (RGB, depth, mask) and a top-down map.

Rendered with Matplotlib's Agg backend, no display needed. Object ids are
written at each visible object's projected centre; the map lists which id is
which class, and shows the camera ring with view 0 marked.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from activescene.data.codec import SceneRecord
from activescene.data.shards import atomic_write_bytes
from activescene.errors import ConfigError
from activescene.locks import make_folder
from activescene.render.geometry import wall_rgb
from activescene.scene.world import COLOR_RGB, ROOM_HALF_EXTENT

MARKERS = {
    "cube": "s",
    "hollow_cube": "D",
    "diamond": "h",
    "cone": "^",
    "cylinder": "o",
    "sphere": "8",
    "torus": "d",
    "pyramid": "p",
}
"""The top-down map's marker of each built-in shape (``marker``: a mesh shape's is a star)."""


def marker(shape: str) -> str:
    return MARKERS.get(shape, "*")


def mosaic(images: np.ndarray, cols: int, pad: int = 2, fill: float | int = 255) -> np.ndarray:
    V, H, W = images.shape[:3]
    rows = math.ceil(V / cols)
    shape = (rows * (H + pad) - pad, cols * (W + pad) - pad, *images.shape[3:])
    out = np.full(shape, fill, dtype=images.dtype)
    for v in range(V):
        r, c = divmod(v, cols)
        out[r * (H + pad) : r * (H + pad) + H, c * (W + pad) : c * (W + pad) + W] = images[v]
    return out


def contact_sheet(record: SceneRecord, out: Path | str, max_views: int | None = None) -> Path:
    """Write a PNG contact sheet of ``record`` to ``out``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm

    meta = record.meta
    V = record.rgb.shape[0] if max_views is None else min(max_views, record.rgb.shape[0])
    H, W = record.rgb.shape[1:3]
    cols = math.ceil(math.sqrt(V))
    pad = max(1, W // 32)
    rgb = mosaic(record.rgb[:V], cols, pad)
    depth = record.depth[:V]
    top = float(depth.max()) or 1.0
    coloured = cm.viridis(np.clip(depth / top, 0, 1))[..., :3]
    coloured[depth == 0] = 0.0
    depth_img = mosaic((coloured * 255).astype(np.uint8), cols, pad)
    palette = (cm.tab20(np.arange(20))[:, :3] * 255).astype(np.uint8)
    lut = np.zeros((256, 3), np.uint8)
    lut[1:255] = palette[np.arange(254) % 20]
    lut[255] = 235
    lut[0] = 40
    mask_img = mosaic(lut[record.mask[:V]], cols, pad)

    fig = plt.figure(figsize=(22, 6.4), dpi=100)
    grid = fig.add_gridspec(1, 4, width_ratios=[1.1, 1, 1, 1], wspace=0.04)
    ax_map = fig.add_subplot(grid[0])
    top_down(ax_map, meta)
    for k, (img, title) in enumerate(
        ((rgb, "RGB (ids at object centres)"), (depth_img, f"depth, 0 to {top:.2f} m"), (mask_img, "instance mask"))
    ):
        ax = fig.add_subplot(grid[k + 1])
        ax.imshow(img, interpolation="nearest")
        ax.set_title(title)
        ax.axis("off")
        if k in (0, 2):
            for v, view in enumerate(meta.get("views", [])[:V]):
                r, c = divmod(v, cols)
                for obj in view["objects"]:
                    if obj["pixels"] == 0:
                        continue
                    u, y = obj["uv"]
                    ax.text(
                        c * (W + pad) + min(max(u, 3), W - 3),
                        r * (H + pad) + min(max(y, 3), H - 3),
                        str(obj["id"]),
                        fontsize=6,
                        color="white",
                        ha="center",
                        va="center",
                        bbox={"boxstyle": "round,pad=0.1", "fc": "black", "alpha": 0.5, "lw": 0},
                    )
    cam = meta["camera"]
    if cam.get("rig", "ring") == "ring":
        where = f"tilt {cam['tilt_deg']:+.1f} deg, view 0 at {cam['phi0_deg']:.1f} deg"
    else:
        where = f"{cam['rig']} rig, view 0 at {meta['views'][0]['azimuth_deg']:.1f} deg"
    fig.suptitle(f"{meta['id']}  |  {len(meta['objects'])} objects, {where}  |  seed {meta['seed']}", fontsize=12)
    out = png_path(out)
    save_figure(fig, out, bbox_inches="tight")
    return out


def save_figure(fig, out: Path, what: str = "--out", **options) -> None:
    """Write ``fig`` to ``out`` whole (``atomic_write_bytes``: beside it, then renamed onto it), so a link at
    ``out`` is replaced, never written through, and a failed write leaves what was there. An output that cannot
    be written is a ``ConfigError`` naming it (after ``what``, the argument it came from; "" for a file a
    command names itself). Closes the figure."""
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", **options)
    finally:
        plt.close(fig)
    make_folder(out.parent)
    try:
        atomic_write_bytes(out, buffer.getvalue())
    except OSError as exc:
        raise ConfigError(f"{what} {out}: cannot write there ({exc.strerror or exc})".strip()) from exc


def png_path(out: Path | str) -> Path:
    """``out`` with a ``.png`` suffix (what Matplotlib would write anyway), refused if it is a folder."""
    out = Path(out)
    if out.is_dir():
        raise ConfigError(f"--out {out}: is a folder; name a .png file")
    if out.suffix.lower() != ".png":
        out = out.with_name(out.name + ".png")
    if out.is_dir():
        raise ConfigError(f"--out {out}: is a folder; name a .png file")
    return out


def top_down(ax, meta: dict, faint: bool = False, highlight: int | None = 0) -> None:
    """The room from above on a Matplotlib axis: walls (drawn along the border), camera ring (view ``highlight``
    in yellow; None: none), obstacle, each object's marker (shape) in its colour with its id, and a legend of
    ids. ``faint``: the objects pale, as a background for something drawn on top."""
    # The walls stand at 3 m, outside the map of the thesis's splits; drawn along its border to show which is
    # where (a cluttered room fills the floor: the map is the whole room).
    e = ROOM_HALF_EXTENT if meta.get("occluders") else 1.6
    walls = {"x-": ([-e, -e], [-e, e]), "x+": ([e, e], [-e, e]), "y-": ([-e, e], [-e, -e]), "y+": ([-e, e], [e, e])}
    colours = wall_rgb(meta.get("walls", "coloured"))
    for name, (xs, ys) in walls.items():
        ax.plot(xs, ys, color=colours[name], lw=6, solid_capstyle="butt")
    ax.set_facecolor((0.3, 0.3, 0.3))
    cam = meta["camera"]
    if cam.get("rig", "ring") == "ring":  # free rigs have no ring; their views' places are drawn below
        ring = np.linspace(0, 2 * np.pi, 200)
        ax.plot(cam["radius"] * np.cos(ring), cam["radius"] * np.sin(ring), color="0.8", lw=0.8, ls="--")
    for view in meta.get("views", []):
        x, y = np.asarray(view["cam_to_world"])[:2, 3]
        marked = view["index"] == highlight
        ax.plot(x, y, ".", color="yellow" if marked else "0.9", ms=10 if marked else 4)
    from matplotlib.patches import Polygon

    from activescene.scene.types import rectangle_corners

    for box in ([meta["obstacle"]] if meta.get("obstacle") else []) + list(meta.get("occluders", [])):
        corners = rectangle_corners(box["center"], box["size"][0], box["size"][1], box["yaw"])
        ax.add_patch(Polygon(corners, closed=True, fc="white", ec="black"))
    for obj in meta["objects"]:
        x, y, z = obj["position"]
        offset = 0.07 if z > 0 else 0.0
        ax.plot(
            x + offset,
            y + offset,
            marker(obj["shape"]),
            color=COLOR_RGB[obj["color"]],
            mec="black",
            ms=9,
            alpha=0.35 if faint else 1.0,
        )
        ax.annotate(
            str(obj["id"]),
            (x + offset, y + offset),
            xytext=(6, 4),
            textcoords="offset points",
            color="white",
            fontsize=8,
        )
    lines = [
        f"{o['id']}: {o['color']} {o['shape']}" + (f" on {o['below']}" if o["below"] else "") for o in meta["objects"]
    ]
    if not faint:
        ax.text(-e + 0.08, e - 0.08, "\n".join(lines), va="top", fontsize=8, color="white", family="monospace")
    ax.set_xlim(-e, e)
    ax.set_ylim(-e, e)
    ax.set_aspect("equal")
    ax.set_title("top-down (x right, y up); yellow: view 0")
    ax.tick_params(labelsize=7)
