"""``fes-bench plot``: the standard figures of a run, drawn from its recorded time series.

Reads only ``timeseries.parquet`` (and ``metrics.json`` for titles); knows nothing of the
engine or the controllers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _columns(df: pd.DataFrame, prefix: str) -> list[str]:
    return [c for c in df.columns if c.startswith(prefix + ".")]


def plot_run(run: str | Path, out: str | Path | None = None) -> list[Path]:
    """Write joints.png, excitations.png, activations.png, forces.png; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    src = run / "timeseries.parquet" if run.is_dir() else run
    if not src.exists():
        from fes_bench.errors import UsageError

        raise UsageError(f"{run}: no timeseries.parquet (is it a run folder?)")
    df = pd.read_parquet(src)
    folder = Path(out) if out else (run if run.is_dir() else run.parent)
    folder.mkdir(parents=True, exist_ok=True)
    t = df["time"].to_numpy()
    paths = []

    joints = [c.split(".", 1)[1] for c in _columns(df, "q") if np.ptp(df[c].to_numpy()) > 0]
    if joints:
        fig, axes = plt.subplots(len(joints), 1, figsize=(9, 2.8 * len(joints)), squeeze=False, sharex=True)
        for ax, j in zip(axes[:, 0], joints):
            ax.plot(t, np.degrees(df[f"q.{j}"]), "C0", lw=1.4, label="angle")
            for name, style in (("reference", "k--"), ("reference_model", "C2:"), ("prediction", "C3-.")):
                if f"{name}.{j}" in df:
                    ax.plot(t, np.degrees(df[f"{name}.{j}"]), style, lw=1.0, label=name.replace("_", " "))
            ax.set_ylabel(f"{j} (deg)")
            ax.legend(fontsize=8, loc="best")
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        paths.append(folder / "joints.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    for prefix, name, unit in (("excitation", "excitations", ""), ("activation", "activations", ""),
                               ("tendon_force", "forces", "N")):
        cols = _columns(df, prefix)
        if not cols:
            continue
        fig, ax = plt.subplots(figsize=(9, 3.6))
        for c in cols:
            ax.plot(t, df[c], lw=1.0, label=c.split(".", 1)[1])
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{prefix.replace('_', ' ')}" + (f" ({unit})" if unit else ""))
        ax.legend(fontsize=8, ncol=3)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(folder / f"{name}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
