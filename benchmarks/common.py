"""What every benchmark ends with: one JSON result and one summary line."""

from __future__ import annotations

import json
from pathlib import Path


def write_result(out: Path, result: dict, summary: str) -> None:
    """Write ``result`` as JSON to ``out`` (making its folder) and print ``summary -> out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"{summary} -> {out}")
