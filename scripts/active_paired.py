"""Paired differences between the policies of written evaluate-active results, against any reference.

    python scripts/active_paired.py results/cluttered/cpu-small-seek/test-seek --reference query
    python scripts/active_paired.py RESULT [RESULT ...] --reference info-gain   # results of the same episodes
    python scripts/active_paired.py RESULT --reference greedy --out results/.../paired.md  # also as a file

``evaluate-active`` compares every policy with one ``--reference``; this reads the per-episode curves it wrote
(``episodes.json``) and compares each policy with another one, frame by frame, with the same paired bootstrap
(``evaluate.metrics.paired_difference``), reading no data; seek results that keep each episode's SPL get its
paired differences too. Several results are pooled by policy name when they
scored the same episodes (the same part, episode count, frames and seed); a policy in more than one must have
the same curves in each (the policies are deterministic), or it is refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from activescene.evaluate.active_report import load_active_result
from activescene.evaluate.metrics import paired_difference


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="evaluate-active output folders (active.json and episodes.json)")
    ap.add_argument("--reference", required=True, help="the policy every other is compared with")
    ap.add_argument("--bootstrap", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="also write the tables to this Markdown file")
    a = ap.parse_args()
    if a.out is not None and a.out.is_dir():
        sys.exit(f"--out {a.out}: is a folder; name a .md file")
    missing = [r for r in a.results if not Path(r).is_dir()]
    if missing:
        sys.exit(f"no such result folder: {', '.join(missing)}")
    curves: dict[str, np.ndarray] = {}
    spls: dict[str, np.ndarray] = {}  # per-episode SPL (seek results written since evaluate-active keeps it)
    key = None
    for folder in a.results:
        result = load_active_result(folder)
        here = (result["data"], result["episodes"], result["frames"], result["seed"], result.get("task"))
        if key is not None and here != key:
            sys.exit(f"{folder}: other episodes ({here}) than {a.results[0]} ({key}); pool only results of the same")
        key = here
        for name, p in result["policies"].items():
            c = np.asarray(p["episodes_success"], dtype=np.float64)
            if name in curves and not np.allclose(curves[name], c):
                sys.exit(f"{folder}: policy {name} has other curves than in an earlier result")
            curves[name] = c
            if "episodes_spl" in p:
                spls[name] = np.asarray(p["episodes_spl"], dtype=np.float64)
    if a.reference not in curves:
        sys.exit(f"--reference {a.reference}: not among {', '.join(curves)}")
    ref = curves[a.reference]
    ones = np.ones(len(ref))
    frames = ref.shape[1]
    lines: list[str] = []
    print = lines.append  # noqa: A001 - the tables go to stdout and, with --out, to a file
    print(f"{key[4]} on {key[0]}, {key[1]} episodes: each policy minus {a.reference}, paired 95% intervals")
    print("| policy | " + " | ".join(f"frame {f + 1}" for f in range(frames)) + " |")
    print("|---|" + "---|" * frames)
    for name, c in curves.items():
        if name == a.reference:
            continue
        cells = []
        for f in range(frames):
            d = paired_difference((c[:, f], ones), (ref[:, f], ones), a.bootstrap, a.seed)
            cells.append(f"{d['value']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}]")
        print(f"| {name} | " + " | ".join(cells) + " |")
    if a.reference in spls and len(spls) > 1:
        print(f"\nSPL: each policy minus {a.reference}, paired 95% intervals")
        print("| policy | SPL | minus the reference |\n|---|---|---|")
        for name, value in spls.items():
            if name != a.reference:
                d = paired_difference((value, ones), (spls[a.reference], ones), a.bootstrap, a.seed)
                print(f"| {name} | {value.mean():.3f} | {d['value']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}] |")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        command = (
            f"python scripts/active_paired.py {' '.join(a.results)} --reference {a.reference} "
            f"--bootstrap {a.bootstrap} --seed {a.seed}"
        )
        a.out.write_text(f"<!-- {command} -->\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
