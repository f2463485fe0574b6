"""Pictures several commands share: one curve per policy over the frames of an episode, with its 95% band.

``activescene gate`` (``evaluate.gate.write_gate``) and ``evaluate-active``
(``evaluate.active_report.write_active_report``) both draw their results this way; the figure is rendered to
PNG bytes so each caller writes it as it writes its other files (whole, then renamed, for the gate).
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np


def curves_png(
    policies: dict[str, dict[str, Any]],
    frames: int,
    ylabel: str,
    title: str,
    reference: str | None = None,
    ylim: tuple[float, float] | None = None,
    size: tuple[float, float] = (8.0, 5.0),
    dpi: int = 120,
) -> bytes:
    """PNG of each policy's ``mean`` per frame with its ``low``-``high`` band; a policy that ``uses_truth`` is
    dashed grey and labelled so, ``reference`` drawn thicker."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size)
    x = np.arange(1, frames + 1)
    for name, s in policies.items():
        truth = bool(s.get("uses_truth"))
        style = {"ls": "--", "color": "0.4"} if truth else {}
        (line,) = ax.plot(
            x,
            s["mean"],
            marker="o",
            ms=3,
            lw=2.2 if name == reference else 1.3,
            label=name + (" (reads the truth)" if truth else ""),
            **style,
        )
        ax.fill_between(x, s["low"], s["high"], alpha=0.14, color=line.get_color())
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    ax.set_xticks(x)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()
