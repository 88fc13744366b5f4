"""``fes-bench stimulate --plot``: force of a pulse train against time (PNG).

Draws from the columns ``muscles.stimulation.simulate_train`` returns; with fatigue, a second
panel shows the fatigue states relative to their rested values. Same conventions as
``fes_bench.analysis.plots`` (Agg backend, 9-inch width, dpi 110, light grid).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

#: Fatigue states of each model family, as ``simulate_train`` names them.
FATIGUE_STATES = {"ding": ("a", "tau1", "km"), "veltink1992": ("mu",)}


def fatigue_states(columns: Sequence[str]) -> tuple[str, ...]:
    """The fatigue-state columns among ``columns`` (Ding family: a, tau1, Km; Veltink: mu)."""
    if "cn" in columns:
        return tuple(c for c in FATIGUE_STATES["ding"] if c in columns)
    return tuple(c for c in FATIGUE_STATES["veltink1992"] if c in columns)


def plot_stimulation(data: Mapping[str, np.ndarray], path: str | Path, *, title: str = "",
                     fatigue: bool = False) -> Path:
    """Write a PNG of ``force`` (N) against ``time`` (s); with ``fatigue``, the fatigue states too.

    Raises ``ImportError`` when matplotlib is not installed (the caller words the message).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    t = np.asarray(data["time"])
    states = fatigue_states(list(data)) if fatigue else ()
    rows = 2 if states else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.6 * rows), squeeze=False, sharex=True)
    ax = axes[0, 0]
    ax.plot(t, data["force"], "C0", lw=1.0, label="force")
    ax.set_ylabel("force (N)")
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if states:
        ax2 = axes[1, 0]
        for i, name in enumerate(states):
            v = np.asarray(data[name], dtype=float)
            ref = v[0] if v[0] != 0 else 1.0
            ax2.plot(t, v / ref, f"C{i + 1}", lw=1.2, label=f"{name} / rested")
        ax2.set_ylabel("fatigue state (rel. to rested)")
        ax2.legend(fontsize=8, loc="best")
        ax2.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
