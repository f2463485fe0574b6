"""Which look a model misreads on another renderer: the shapes it confuses, and how the renderings shade objects.

    .venv/bin/python scripts/renderer_looks_probe.py confusion runs/cpu-small-looks \
        data/renderers/opengl/occluded/val data/renderers/cycles/occluded/val
    .venv/bin/python scripts/renderer_looks_probe.py contrast \
        data/renderers/opengl/occluded/val data/looks/occluded/val data/renderers/cycles/occluded/val
    .venv/bin/python scripts/renderer_looks_probe.py fit data/renderers/cycles-denoised/occluded/val

``confusion`` scores pixel -> class on the evaluation's clips (the 18-frame clips of ``activescene evaluate``,
last frame) and prints the shape confusion (rows: the true shape), the colour and shape accuracy apart, and the
accuracy by how far the queried pixel lies from a depth edge (the largest step of encoded depth among its
3 x 3 neighbours), so an error at silhouettes can be told from one inside an object. ``contrast`` prints, per
shape, the mean, and the median and 90th percentile of the standard deviation ("spread") of each object's
luminance (0..255) over its pixels, in every
third view of the first ``--scenes`` scenes (objects of at least 30 pixels): how bright and how evenly each
rendering shades the object. ``fit`` explains another renderer's images of a part by the OpenGL look's light
terms: it renders each scene once per term alone (the ambient, the sun, the sky's and the floor's light,
highlights of three exponents and the sky's reflection; ``render.appearance`` with every other term 0) and fits
the part's linear colour as a non-negative sum of them (pixels that see a surface, and the objects' pixels
apart), printing each term's gain over the scenes: where a randomisation's ranges should lie to cover that
renderer. All three are val-only probes (docs/experiments.md, section 8), a minute each on 2 cores.
"""

from __future__ import annotations

import argparse
import sys
from itertools import islice

import numpy as np
import torch
from torch.utils.data import DataLoader

from activescene.data.clips import collate, evaluation_dataset, evaluation_items
from activescene.data.read import check_part, read_scenes
from activescene.errors import ActivesceneError
from activescene.models.io import load
from activescene.models.model import last_step
from activescene.render.appearance import AppearanceConfig, dress
from activescene.render.base import RenderConfig, make_renderer
from activescene.scene.types import Scene
from activescene.scene.world import COLORS, SHAPES

EDGE_BINS = ((0.0, 0.02, "inside (step < 0.02)"), (0.02, 0.1, "near an edge"), (0.1, np.inf, "on an edge (> 0.1)"))


@torch.no_grad()
def pixel_answers(model, part: str) -> np.ndarray:
    """One row per scored pixel query: (depth step, true shape, said shape, true colour, said colour)."""
    mc = model.config
    dataset = evaluation_dataset(part, mc.max_objects, mc.input_spec())
    items = evaluation_items(len(dataset), 0)
    loader = DataLoader(
        dataset, batch_sampler=[items[i : i + 32] for i in range(0, len(items), 32)], collate_fn=collate
    )
    stream = model.streams["pixel_to_class"]
    rows = []
    for batch in loader:
        last = last_step(batch)
        pred = stream(model.read(model.embed_batch(batch)[:, -1:]), last)
        valid = stream.mask(last)[:, -1]
        depth = batch["frames"][:, -1, 3]  # the last frame's encoded depth, (B, H, W)
        B, H, W = depth.shape
        pixel = last["pixel"][:, -1]
        cols = (pixel[..., 0] * W).long().clamp(0, W - 1)
        rows_ = (pixel[..., 1] * H).long().clamp(0, H - 1)
        padded = torch.nn.functional.pad(depth[:, None], (1, 1, 1, 1), mode="replicate")[:, 0]
        b = torch.arange(B)[:, None]
        around = torch.stack([padded[b, rows_ + 1 + dy, cols + 1 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], -1)
        step = around.max(-1).values - around.min(-1).values
        table = torch.stack(
            [
                step,
                last["shape"].float(),
                pred["shape"][:, -1].argmax(-1).float(),
                last["color"].float(),
                pred["color"][:, -1].argmax(-1).float(),
            ],
            -1,
        )
        rows.append(table[valid].numpy())
    return np.concatenate(rows)


def confusion(args: argparse.Namespace) -> None:
    model = load(args.model, "cpu").model.eval()
    for part in args.parts:
        a = pixel_answers(model, part)
        shape_ok, colour_ok = a[:, 1] == a[:, 2], a[:, 3] == a[:, 4]
        print(
            f"\n## {part}: {len(a)} pixel queries; class {np.mean(shape_ok & colour_ok):.3f}, "
            f"shape {shape_ok.mean():.3f}, colour {colour_ok.mean():.3f}\n"
        )
        print("| depth step at the pixel | queries | class | shape | colour |\n|---|---|---|---|---|")
        for lo, hi, label in EDGE_BINS:
            s = (a[:, 0] >= lo) & (a[:, 0] < hi)
            print(
                f"| {label} | {s.sum()} | {np.mean(shape_ok[s] & colour_ok[s]):.3f} | {shape_ok[s].mean():.3f} | "
                f"{colour_ok[s].mean():.3f} |"
            )
        matrix = np.zeros((len(SHAPES), len(SHAPES)), int)
        np.add.at(matrix, (a[:, 1].astype(int), a[:, 2].astype(int)), 1)
        print("\n| true \\ said | " + " | ".join(SHAPES) + " |\n|---|" + "---|" * len(SHAPES))
        for shape, row in zip(SHAPES, matrix, strict=True):
            print(f"| {shape} | " + " | ".join(str(n) for n in row) + " |")
        wrong = np.zeros(len(COLORS), int)
        np.add.at(wrong, a[~colour_ok, 3].astype(int), 1)
        print("\ncolour errors by true colour: " + ", ".join(f"{c} {n}" for c, n in zip(COLORS, wrong, strict=True)))


def contrast(args: argparse.Namespace) -> None:
    print(
        "| rendering | " + " | ".join(f"{s} mean / spread / p90" for s in SHAPES) + " |\n|---|" + "---|" * len(SHAPES)
    )
    for part in args.parts:
        found: dict[str, list[tuple[float, float]]] = {s: [] for s in SHAPES}
        for record in islice(read_scenes(part), args.scenes):
            luminance = record.rgb.astype(np.float32).mean(-1)
            for obj in record.meta["objects"]:
                for v in range(0, len(luminance), 3):
                    pixels = luminance[v][record.mask[v] == obj["id"]]
                    if pixels.size >= 30:
                        found[SHAPES[obj["class"] // len(COLORS)]].append((pixels.mean(), pixels.std()))
        cells = [
            f"{np.mean([m for m, _ in v]):.1f} / {np.median([s for _, s in v]):.1f} / "
            f"{np.percentile([s for _, s in v], 90):.1f}"
            if v
            else "-"
            for v in found.values()
        ]
        print(f"| {part} | " + " | ".join(cells) + " |")


def linear(srgb: np.ndarray) -> np.ndarray:
    c = srgb.astype(np.float64) / 255
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def term(**gains: float) -> AppearanceConfig:
    """The OpenGL look with only ``gains`` lit (every other light term 0; no exposure, gamma or albedo change)."""
    off = {name: (0.0, 0.0) for name in ("sun", "ambient", "sky", "bounce", "specular", "reflection")}
    return AppearanceConfig(**{**off, **{k: (v, v) for k, v in gains.items()}}, shadow_blur=(2.5, 2.5))


def fit(args: argparse.Namespace) -> None:
    from scipy.optimize import nnls

    terms = {"ambient": term(ambient=1.0), "sun": term(sun=1.0), "sky": term(sky=1.0), "bounce": term(bounce=1.0)}
    terms.update({f"highlight x{g}": term(specular=1.0, shininess=g) for g in (0.15, 0.5, 2.0)})
    terms["sky's reflection"] = term(reflection=1.0)
    renderers = {name: make_renderer(RenderConfig(appearance=look)) for name, look in terms.items()}
    rng = np.random.default_rng(0)
    gains: dict[str, list[np.ndarray]] = {"surfaces": [], "objects": []}
    explained: dict[str, list[float]] = {"surfaces": [], "objects": []}
    for record in islice(read_scenes(args.part), args.scenes):
        scene = Scene.from_dict({k: v for k, v in record.meta.items() if k != "appearance"})
        parts = [linear(renderers[n].render(dress(scene, look)).rgb).reshape(-1, 3) for n, look in terms.items()]
        hit = (record.depth > 0).ravel()
        objects = hit & (record.mask.ravel() > 0) & (record.mask.ravel() < 255)
        for name, where in (("surfaces", hit), ("objects", objects)):
            pixels = rng.choice(np.flatnonzero(where), min(int(where.sum()), 8000), replace=False)
            y = linear(record.rgb).reshape(-1, 3)[pixels].ravel()
            x = np.stack([p[pixels].ravel() for p in parts], 1)
            coef, residual = nnls(x, y)
            gains[name].append(coef)
            explained[name].append(1 - residual**2 / ((y - y.mean()) ** 2).sum())
    for name in gains:
        g = np.array(gains[name])
        print(f"\n{args.part}, {name}: {len(g)} scenes, variance explained (median) {np.median(explained[name]):.3f}\n")
        print("| term | median gain | 10th percentile | 90th percentile |\n|---|---|---|---|")
        for j, t in enumerate(terms):
            q = np.percentile(g[:, j], [50, 10, 90])
            print(f"| {t} | {q[0]:.2f} | {q[1]:.2f} | {q[2]:.2f} |")
    for r in renderers.values():
        r.close()


def positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of scenes, at least 1, got {text!r}")
    return int(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    verbs = parser.add_subparsers(dest="verb", required=True)
    p = verbs.add_parser("confusion", help="pixel -> class confusion of a model on parts")
    p.add_argument("model")
    p.add_argument("parts", nargs="+")
    p.set_defaults(run=confusion)
    p = verbs.add_parser("contrast", help="how each part's rendering shades the objects")
    p.add_argument("parts", nargs="+")
    p.add_argument("--scenes", type=positive, default=60)
    p.set_defaults(run=contrast)
    p = verbs.add_parser("fit", help="another renderer's images as a sum of the OpenGL look's light terms")
    p.add_argument("part")
    p.add_argument("--scenes", type=positive, default=40)
    p.set_defaults(run=fit)
    args = parser.parse_args()
    torch.set_num_threads(2)
    try:
        for part in getattr(args, "parts", None) or [args.part]:
            check_part(part, ("train", "val", "test"), "part")
        args.run(args)
    except ActivesceneError as exc:
        sys.exit(f"renderer_looks_probe: {exc}")


if __name__ == "__main__":
    main()
