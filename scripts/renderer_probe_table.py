"""The renderer probe's table: each variant's renderings.json (``evaluate MODEL --data CYCLES --against OPENGL``)
as one row of the model's figure on it and its gap to the OpenGL rendering of the same scenes.

    python scripts/renderer_probe_table.py results/renderers/val-*
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from activescene.evaluate.report import LABELS

STREAMS = ("position_to_class", "enumerate", "pixel_to_class", "class_to_position")


def main(folders: list[str]) -> int:
    if not folders:
        sys.exit(__doc__)
    head = "| Cycles variant | " + " | ".join(LABELS.get(s, s) for s in STREAMS) + " |"
    lines = [head, "|---|" + "---|" * len(STREAMS)]
    reference = None
    for folder in folders:
        (record,) = json.loads((Path(folder) / "renderings.json").read_text())
        rows = {r["stream"]: r for r in record["rows"]}
        reference = reference or rows
        cells = [
            f"{rows[s]['on_data']:.3f} ({rows[s]['value']:+.3f} [{rows[s]['low']:+.3f}, {rows[s]['high']:+.3f}])"
            for s in STREAMS
        ]
        lines.append(f"| {Path(folder).name.removeprefix('val-')} | " + " | ".join(cells) + " |")
    lines.append(
        "| OpenGL, the same scenes | " + " | ".join(f"{reference[s]['on_against']:.3f}" for s in STREAMS) + " |"
    )
    print(
        f"{record['run']} on {len(folders)} Cycles renderings of {reference[STREAMS[0]]['scenes']} val scenes: "
        "its figure and, in brackets, minus its figure on the OpenGL rendering (paired 95% interval)\n"
    )
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
