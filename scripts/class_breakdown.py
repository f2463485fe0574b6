"""Where a class accuracy comes from: colour and shape, for objects in view and hidden at the last frame.

    .venv/bin/python scripts/class_breakdown.py runs/cpu-small-cnn runs/cpu-small-cnn_lstm \
        --data data/cpu-small/occluded/test --scenes 300

A position->class answer counts only when both colour and shape are right
(docs/evaluation.md). This splits the evaluation's last-frame answers (the same 18-frame
clips as ``activescene evaluate``) by whether the queried object has a pixel
in the last view, and scores colour and shape on their own. Objects hidden at
the last frame can only be answered from memory, so this is where an encoder
with memory should pull ahead of the per-frame ``cnn``. Chance is 1/7 for
colour and one over the world's shapes for shape (1/5 in the thesis's). Prints one Markdown row per run and
group, then for each run the shapes' recall and what each is most often taken for (its world's names):

    .venv/bin/python scripts/class_breakdown.py runs/cpu-small-extended-long \
        --data data/extended/occluded/val --scenes 300
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from activescene.data.clips import collate, evaluation_dataset, evaluation_items
from activescene.models.io import load
from activescene.models.model import last_step


@torch.no_grad()
def breakdown(run: Path, data: Path, scenes: int, stream: str) -> dict[str, dict[str, float]]:
    """{group: {"share", "color", "shape", "class"}} for the groups visible, hidden and all."""
    model = load(run).model.eval()
    c = model.config
    if stream not in model.streams:
        raise SystemExit(f"{run}: the model has no {stream} stream (it has {sorted(model.streams)})")
    dataset = evaluation_dataset(data, c.max_objects, c.input_spec())
    items = evaluation_items(scenes)
    loader = DataLoader(
        dataset, batch_sampler=[items[i : i + 50] for i in range(0, len(items), 50)], collate_fn=collate
    )
    counts = {g: torch.zeros(4) for g in ("visible", "hidden", "all")}
    shapes = c.world.num_shapes
    confusion = torch.zeros(shapes, shapes)  # true shape x answered shape, every asked object
    head = model.streams[stream]
    for batch in loader:
        last = last_step(batch)
        pred = head(model.read(model.embed(batch["frames"])[:, -1:]), last)
        asked = head.mask(last)[:, -1]
        seen = last["pixel_valid"][:, -1]
        color = pred["color"][:, -1].argmax(-1) == batch["color"]
        shape = pred["shape"][:, -1].argmax(-1) == batch["shape"]
        said = pred["shape"][:, -1].argmax(-1)
        confusion.index_put_((batch["shape"][asked], said[asked]), torch.ones(int(asked.sum())), accumulate=True)
        for group, mask in (("visible", asked & seen), ("hidden", asked & ~seen), ("all", asked)):
            counts[group] += torch.stack(
                [mask.sum(), (color & mask).sum(), (shape & mask).sum(), (color & shape & mask).sum()]
            ).float()
    total = counts["all"][0].clamp_min(1)
    groups = {
        g: {
            "share": float(n[0] / total),
            "color": float(n[1] / n[0].clamp_min(1)),
            "shape": float(n[2] / n[0].clamp_min(1)),
            "class": float(n[3] / n[0].clamp_min(1)),
        }
        for g, n in counts.items()
    }
    return groups, confusion, c.world.shape_names


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--data", required=True, type=Path, help="one test split folder")
    parser.add_argument("--scenes", type=int, default=300, help="the first N evaluation scenes")
    parser.add_argument("--stream", default="position_to_class", choices=["position_to_class", "pixel_to_class"])
    args = parser.parse_args()
    print(f"{args.stream}, {args.data}, {args.scenes} scenes, last frame of the 18-frame evaluation clip")
    print("| run | objects | share | colour | shape | class |")
    print("|---|---|---|---|---|---|")
    confusions = []
    for run in args.runs:
        groups, confusion, names = breakdown(run, args.data, args.scenes, args.stream)
        confusions.append((run, confusion, names))
        for group, r in groups.items():
            cells = [f"{r['share']:.2f}"] + [f"{r[k]:.3f}" for k in ("color", "shape", "class")]
            print(f"| {run.name} | {group} | " + " | ".join(cells) + " |")
    for run, confusion, names in confusions:
        print(f"\n{run.name}: each shape's recall and what it is most often taken for")
        print("| shape | objects | recall | most often taken for (share) |")
        print("|---|---|---|---|")
        for k, name in enumerate(names):
            row = confusion[k]
            others = row.clone()
            others[k] = 0
            j = int(others.argmax())
            wrong = f"{names[j]} ({float(others[j] / row.sum().clamp_min(1)):.3f})" if others[j] > 0 else "-"
            print(f"| {name} | {int(row.sum())} | {float(row[k] / row.sum().clamp_min(1)):.3f} | {wrong} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
