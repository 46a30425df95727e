"""The cross-play matrix as a picture: P1 of A, A's win rate and A's collision rate for every pairing, as heatmaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from jaxpursuit.report.figures import save


def heatmap(record: dict, out: Path) -> Path:
    names, n = record["players"], len(record["players"])
    panels = [("P1_A", "P1 of A (row) against B (column)", "RdBu"),
              ("win_A", "A's win rate (P1, and A did not collide)", "RdBu"),
              ("collision_A", "A's collision rate", "Reds")]
    panels = [p for p in panels if p[0] in record]  # matrices made before the win rate have two
    fig = Figure(figsize=(len(panels) * (0.55 * n + 1.6), 0.55 * n + 1.4))
    axes = fig.subplots(1, len(panels))
    for ax, (key, title, cmap) in zip(axes, panels, strict=True):
        m = np.asarray(record[key])
        im = ax.imshow(m, vmin=0, vmax=1, cmap=cmap)
        for i in range(n):
            for j in range(n):
                dark = abs(m[i, j] - 0.5) > 0.3 if cmap == "RdBu" else m[i, j] > 0.6
                ax.text(j, i, f"{m[i, j]:.0%}", ha="center", va="center", fontsize=7,
                        color="white" if dark else "black")
        ax.set_xticks(range(n), names, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(n), names, fontsize=8)
        ax.set_xlabel("B")
        ax.set_ylabel("A")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    return save(fig, out)
