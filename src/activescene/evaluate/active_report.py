"""The files of an ``evaluate-active`` result (``evaluate.active``): ``active.json`` and ``episodes.json`` (the
per-episode arrays, apart), a CSV, a Markdown summary, the curves (``active.png``) and a few episodes from above
(``episodes.png``, ``paths.png``)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from activescene.data.shards import atomic_write_bytes, atomic_write_text

EPISODE_KEYS = ("episodes_success", "episodes_views", "episodes_spl", "episodes_moves")
"""Per-episode arrays of a policy's result: written apart (``episodes.json``, compact), read back by
``load_active_result``."""


def split_episodes(result: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The result without its per-episode arrays, and those arrays by policy."""
    summary = {
        **result,
        "policies": {n: {k: v for k, v in s.items() if k not in EPISODE_KEYS} for n, s in result["policies"].items()},
    }
    episodes = {n: {k: s[k] for k in EPISODE_KEYS if k in s} for n, s in result["policies"].items()}
    return summary, episodes


def load_active_result(folder: Path | str) -> dict[str, Any]:
    """A result written by ``write_active_report``, per-episode arrays included (to redraw or compare it)."""
    folder = Path(folder)
    result = json.loads((folder / "active.json").read_text())
    episodes_path = folder / "episodes.json"
    if episodes_path.exists():
        for name, arrays in json.loads(episodes_path.read_text()).items():
            result["policies"][name].update(arrays)
    return result


def commonest(moves: dict[str, float], top: int = 2) -> str:
    """The ``top`` most frequent moves and their shares, e.g. ``+5 (81%), -5 (12%)``."""
    ranked = sorted(moves.items(), key=lambda kv: -kv[1])[:top]
    return ", ".join(f"{move} ({share:.0%})" for move, share in ranked if share > 0) or "-"


def _cell(s: dict[str, Any], f: int) -> str:
    return f"{s['mean'][f]:.3f} [{s['low'][f]:.3f}, {s['high'][f]:.3f}]"


def report_table(result: dict[str, Any], at: tuple[int, ...] = (2, 5, 8, 14)) -> list[str]:
    """Markdown rows: each policy's success at the frames ``at`` (1-based), its paired difference to the
    reference at frame 5, different views seen, commonest moves."""
    frames = result["frames"]
    at = tuple(f for f in at if f <= frames) or (frames,)
    ref = result.get("reference")
    f5 = min(5, frames)
    head = "| policy | " + " | ".join(f"frame {f}" for f in at) + " |"
    sep = "|---|" + "---|" * len(at)
    if ref:
        head += f" {ref} minus it, frame {f5} |"
        sep += "---|"
    lines = [head + " different views seen | commonest moves |", sep + "---|---|"]
    for name, s in result["policies"].items():
        label = f"{name} (uses the truth)" if s.get("uses_truth") else name
        row = f"| {label} | " + " | ".join(_cell(s, f - 1) for f in at) + " |"
        if ref:
            d = s.get("reference_minus")
            k = f5 - 1
            row += f" {d['value'][k]:+.3f} [{d['low'][k]:+.3f}, {d['high'][k]:+.3f}] |" if d else " - |"
        row += f" {s['distinct_views']:.1f} | {commonest(s['moves'])} |"
        lines.append(row)
    return lines


REPORT_FILES = ("active.json", "active.csv", "active.png", "active.md", "episodes.json", "episodes.png", "paths.png")
"""The files ``write_active_report`` (and a lattice report, ``paths.png``) writes into its folder."""


def write_active_report(
    result: dict[str, Any], out: Path | str, pictures: int = 3, table_lines: list[str] | None = None
) -> dict[str, Path]:
    """``active.json`` (and ``episodes.json``), ``.csv``, ``.png`` (the curves) and ``.md`` of a result;
    ``table_lines``: the Markdown lines (default the ring's table), and then no episode pictures."""
    from activescene.locks import make_folder, refuse_folders
    from activescene.plots import curves_png

    out = make_folder(out, what="--out")
    paths = {
        "json": out / "active.json",
        "csv": out / "active.csv",
        "png": out / "active.png",
        "md": out / "active.md",
        "episodes_json": out / "episodes.json",
    }
    refuse_folders(out / name for name in REPORT_FILES)  # before any file is rewritten
    summary, episodes = split_episodes(result)
    atomic_write_text(paths["json"], json.dumps(summary, indent=1) + "\n")
    atomic_write_text(paths["episodes_json"], json.dumps(episodes, separators=(",", ":")) + "\n")
    with io.StringIO(newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["policy", "frame", "mean", "low", "high"])
        for name, s in result["policies"].items():
            for i, (m, lo, hi) in enumerate(zip(s["mean"], s["low"], s["high"], strict=True)):
                writer.writerow([name, i + 1, f"{m:.4f}", f"{lo:.4f}", f"{hi:.4f}"])
        atomic_write_text(paths["csv"], f.getvalue())
    lattice = result.get("rig") == "lattice"  # seek or census on a lattice part (activescene.evaluate.lattice)
    ylabel = {"seek": "seek success", "census": "census recall"}[result["task"]] if lattice else "enumeration success"
    title = f"{result['task'] if lattice else 'where to look next'}: {result['episodes']} episodes (95% bands)"
    png = curves_png(result["policies"], result["frames"], ylabel, title, result.get("reference"))
    atomic_write_bytes(paths["png"], png)
    if table_lines is not None:  # a report of its own (seek and census on a lattice part)
        atomic_write_text(paths["md"], "\n".join(table_lines) + "\n")
        return paths
    lines = [
        f"Enumeration success rate after each frame, {result['episodes']} episodes of {result['frames']} frames on",
        f"`{result['data']}` (the same scenes and start views for every policy; 95% bootstrap intervals"
        + (
            f"; the difference to {result['reference']} with a paired 95% interval)."
            if result.get("reference")
            else ")."
        ),
        "Thesis (figure 4.1): greedy peaked at 0.87 after 5 frames; static +2 reached about 0.81 by frame 14.",
        "",
        *report_table(result),
    ]
    plans = [(n, s["plan"]) for n, s in result["policies"].items() if "plan" in s]
    for name, moves in plans:
        lines += ["", f"{name}: the moves " + ", ".join(f"{m:+d}" for m in moves) + " (searched on a val part)."]
    atomic_write_text(paths["md"], "\n".join(lines) + "\n")
    if pictures:
        paths["episodes"] = write_episode_pictures(result, out / "episodes.png", pictures)
    return paths


PICTURED = ("open-loop", "nbv-entropy", "static+5", "oracle")
"""Beside the reference, the policies ``episodes.png`` shows where the result has them (else the first ones)."""


def write_episode_pictures(result: dict[str, Any], out: Path, count: int = 3, columns: int = 5) -> Path:
    """``count`` episodes (rows) for up to ``columns`` policies (the reference and ``PICTURED``): the room from
    above, the views the policy took numbered in order (1 = the start, a star), and its success after frames
    2, 5 and the last."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from activescene.data.index import SceneIndex
    from activescene.data.show import save_figure, top_down

    index = SceneIndex(result["data"])
    names = [n for n in (result.get("reference"), *PICTURED) if n in result["policies"]]
    names += [n for n in result["policies"] if n not in names]
    names = list(dict.fromkeys(names))[:columns]
    count = min(count, result["episodes"])
    frames = result["frames"]
    shown = sorted({min(2, frames), min(5, frames), frames})
    fig, axes = plt.subplots(count, len(names), figsize=(3.2 * len(names), 3.5 * count), squeeze=False)
    for row in range(count):
        meta = index.read(row % len(index)).meta
        where = {v["index"]: np.asarray(v["cam_to_world"])[:2, 3] for v in meta["views"]}
        for col, name in enumerate(names):
            s = result["policies"][name]
            ax = axes[row, col]
            path, success = s["episodes_views"][row], s["episodes_success"][row]
            top_down(ax, meta, faint=True, highlight=None)
            xy = np.array([where[v] for v in path])
            ax.plot(xy[:, 0], xy[:, 1], "-", color="yellow", lw=0.8, alpha=0.6)
            ax.plot(*where[path[0]], "*", color="yellow", ms=12, mec="black")
            order: dict[int, list[int]] = {}
            for k, v in enumerate(path):
                order.setdefault(v, []).append(k + 1)
            for v, ks in order.items():
                x, y = where[v] * 1.17
                ax.annotate(
                    ",".join(map(str, ks)),
                    (x, y),
                    color="yellow",
                    fontsize=7,
                    fontweight="bold",
                    ha="center",
                    va="center",
                )
            ax.set_xlim(-1.75, 1.75)
            ax.set_ylim(-1.75, 1.75)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            scores = ", ".join(f"f{f} {success[f - 1]:.2f}" for f in shown)
            ax.set_title(f"{name}\nsuccess {scores}", fontsize=8)
            if col == 0:
                ax.set_ylabel(meta["id"], fontsize=8)
    fig.suptitle(
        "views taken in order (1 = the start, a star) and the listing's success after frames "
        + ", ".join(map(str, shown)),
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, out, dpi=90)
    return out
