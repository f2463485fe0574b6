"""Two diagnoses of a map model: the stacking confusion, and pixel -> class against position -> class.

    .venv/bin/python scripts/stacking_and_rays.py runs/x1-map --data data/cpu-small/occluded/val --scenes 100

At the last frame of the evaluation clips (docs/evaluation.md): the confusion
of the stacking answers (rows the truth: alone, has one below, has one above;
columns the answer), and, for the objects in the last view, the colour, shape
and class accuracy of pixel -> class beside position -> class on the same
objects. A ray that reads a neighbour shows as a colour gap between the two.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from activescene.data.clips import collate, evaluation_dataset, evaluation_items
from activescene.models.io import load
from activescene.models.model import last_step


@torch.no_grad()
def diagnose(run: Path, data: Path, scenes: int) -> tuple[np.ndarray, dict[str, dict[str, float]]]:
    model = load(run).model
    c = model.config
    dataset = evaluation_dataset(data, c.max_objects, c.input_spec())
    items = evaluation_items(scenes)
    confusion = np.zeros((3, 3), np.int64)
    counts = {s: np.zeros(4) for s in ("pixel_to_class", "position_to_class")}
    for i in range(0, scenes, 20):
        batch = collate([dataset[it] for it in items[i : i + 20]])
        last = last_step(batch)
        view = model.read(model.embed(batch["frames"])[:, -1:])
        answer = model.streams["stacking"](view, last)["stack"][:, -1].argmax(-1)
        for truth, said in zip(batch["stack"][batch["valid"]], answer[batch["valid"]], strict=True):
            confusion[truth, said] += 1
        seen = last["pixel_valid"][:, -1] & batch["valid"]
        for stream in counts:
            pred = model.streams[stream](view, last)
            color = pred["color"][:, -1].argmax(-1) == batch["color"]
            shape = pred["shape"][:, -1].argmax(-1) == batch["shape"]
            counts[stream] += [
                int(seen.sum()),
                int((color & seen).sum()),
                int((shape & seen).sum()),
                int((color & shape & seen).sum()),
            ]
    rates = {
        s: {"colour": n[1] / n[0], "shape": n[2] / n[0], "class": n[3] / n[0], "objects": n[0]}
        for s, n in counts.items()
    }
    return confusion, rates


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--data", required=True, type=Path, help="one val or test part")
    parser.add_argument("--scenes", type=int, default=100)
    args = parser.parse_args()
    confusion, rates = diagnose(args.run, args.data, args.scenes)
    print(f"{args.run}, {args.data}, {args.scenes} scenes\n\nstacking (rows: truth; columns: answer)\n")
    print("| truth | alone | has one below | has one above |\n|---|---|---|---|")
    for name, row in zip(("alone", "has one below", "has one above"), confusion, strict=True):
        print(f"| {name} | " + " | ".join(str(v) for v in row) + " |")
    print(f"\naccuracy {np.trace(confusion) / confusion.sum():.3f}\n\nobjects in the last view\n")
    print("| stream | colour | shape | class | objects |\n|---|---|---|---|---|")
    for stream, r in rates.items():
        print(f"| {stream} | {r['colour']:.3f} | {r['shape']:.3f} | {r['class']:.3f} | {r['objects']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
