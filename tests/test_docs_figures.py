"""Every figure with an interval in README.md and docs/ is one a command wrote under results/ or benchmarks/results/.

A figure is typed by hand once, into the prose, and this test links it to what the command wrote: a
``value [low, high]`` in the docs must be a (value, low, high) of some result file, rounded to the three
decimals the docs print (a JSON object with ``value``/``mean``, ``low`` and ``high``, numbers or per-frame lists,
or a table a command wrote as Markdown; the results' README.md indexes are hand-written and not sources), or, for
a signed figure (a difference), its negation (the difference read the other way round). A figure
that changes in a rerun and is not retyped fails here, and so does one typed from a run whose results were not
kept. The few that come from runs no longer kept are listed below with the reason. What it cannot tell is
which result a figure came from: a figure of one model typed in another's cell passes if both exist.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURE = re.compile(r"([+-]?\d+\.\d{3})\s+\[([+-]?\d+\.\d{3}),\s*([+-]?\d+\.\d{3})\]")
"""A figure as the docs print it, also where a line break falls inside it."""
CENTRES = ("value", "mean")

NOT_KEPT = {
    "0.940 [0.929, 0.950]": "docs/active.md: the seek oracle at a 30-degree hollow-cube rule, the run that chose 45",
    "+0.000 [-0.018, +0.018]": "docs/active.md, ring item 12: the soft_success targets' probe on 200 val episodes",
    "0.194 [0.184, 0.203]": "docs/experiments.md: the thesis encoders' earlier 6,000-update tuning rounds",
}


def triple(values) -> tuple[float, float, float]:
    return tuple(round(float(v), 3) for v in values)


def result_figures() -> set[tuple[float, float, float]]:
    found: set[tuple[float, float, float]] = set()

    def walk(x) -> None:
        if isinstance(x, dict):
            for centre in CENTRES:
                parts = [x.get(centre), x.get("low"), x.get("high")]
                if all(isinstance(p, (int, float)) and not isinstance(p, bool) for p in parts):
                    found.add(triple(parts))
                elif all(isinstance(p, list) for p in parts) and len({len(p) for p in parts}) == 1:
                    found.update(
                        triple(t) for t in zip(*parts, strict=True) if all(isinstance(v, (int, float)) for v in t)
                    )
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    for folder in (ROOT / "results", ROOT / "benchmarks" / "results"):
        for path in folder.rglob("*.json"):
            walk(json.loads(path.read_text(encoding="utf-8")))
        for path in folder.rglob("*.md"):
            if path.name == "README.md":
                continue
            found.update(triple(m.groups()) for m in FIGURE.finditer(path.read_text(encoding="utf-8")))
    return found


def test_every_interval_in_the_docs_is_a_written_result():
    found = result_figures()
    unlinked = []
    docs = {doc: doc.read_text(encoding="utf-8") for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]}
    flat = [" ".join(text.split()) for text in docs.values()]
    stale = [figure for figure in NOT_KEPT if not any(figure in text for text in flat)]
    assert not stale, f"NOT_KEPT lists figures no doc has any more: {stale}"
    for doc, text in docs.items():
        for m in FIGURE.finditer(text):
            value, low, high = triple(m.groups())
            signed = m.group(1)[0] in "+-"
            typed = " ".join(m.group(0).split())
            if (value, low, high) in found or (signed and triple((-value, -high, -low)) in found) or typed in NOT_KEPT:
                continue
            unlinked.append(f"{doc.relative_to(ROOT)}: {typed}")
    assert not unlinked, "figures no result file holds (retype them from the results, or rerun):\n" + "\n".join(
        unlinked
    )


def test_the_figure_check_finds_a_figure_typed_wrong():
    found = result_figures()
    assert (0.970, 0.964, 0.975) in found  # the README's position -> class, from results/cpu-small/metrics.json
    assert (0.971, 0.964, 0.975) not in found
    wrapped = FIGURE.search("position -> class 0.970\n[0.964,\n0.975] on test")
    assert wrapped is not None and triple(wrapped.groups()) == (0.970, 0.964, 0.975)
