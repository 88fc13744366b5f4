"""``fes-bench compare``: two runs, or a run and an OpenSim reference CSV, signal by signal."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

_OPENSIM = [
    (re.compile(r"^(r_[a-z_]+)\.value$"), r"q.\1"),
    (re.compile(r"^(r_[a-z_]+)\.speed$"), r"qdot.\1"),
    (re.compile(r"^(\w+)\.(activation|fiber_length|tendon_force)$"), r"\2.\1"),
]


def to_fes_bench_names(df: pd.DataFrame) -> pd.DataFrame:
    """Rename OpenSim reference columns (``r_elbow_flex.value``, ``BRA.activation``) to ours."""
    names = {}
    for c in df.columns:
        for pattern, repl in _OPENSIM:
            if pattern.match(c):
                names[c] = pattern.sub(repl, c)
                break
    return df.rename(columns=names)


def load_series(path: str | Path) -> pd.DataFrame:
    """A run folder (its ``timeseries.parquet``), a Parquet file or a CSV, with our column names."""
    p = Path(path)
    if p.is_dir():
        p = p / "timeseries.parquet"
    if not p.exists():
        from fes_bench.errors import UsageError

        raise UsageError(f"{path}: no such run folder or file")
    df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
    if "time" not in df:
        from fes_bench.errors import UsageError

        raise UsageError(f"{p}: no 'time' column")
    return to_fes_bench_names(df)


def differences(a: pd.DataFrame, b: pd.DataFrame, patterns: Sequence[str] | None = None) -> pd.DataFrame:
    """RMS and max |a - b| of every shared signal, ``b`` interpolated onto ``a``'s times."""
    shared = [c for c in a.columns if c in b.columns and c != "time"]
    if patterns:
        shared = [c for c in shared if any(fnmatch.fnmatchcase(c, p) for p in patterns)]
    t = a["time"].to_numpy()
    tb = b["time"].to_numpy()
    inside = (t >= tb[0] - 1e-12) & (t <= tb[-1] + 1e-12)
    rows = []
    for c in shared:
        if not (np.issubdtype(a[c].dtype, np.number) and np.issubdtype(b[c].dtype, np.number)):
            continue
        xa = a[c].to_numpy(float)[inside]
        xb = np.interp(t[inside], tb, b[c].to_numpy(float))
        d = xa - xb
        unit, scale = _unit(c)
        rows.append({"signal": c, "unit": unit, "rms": float(np.sqrt(np.mean(d * d))) * scale,
                     "max": float(np.max(np.abs(d))) * scale})
    return pd.DataFrame(rows, columns=["signal", "unit", "rms", "max"])


def _unit(column: str) -> tuple[str, float]:
    head = column.split(".")[0]
    if head in ("q", "reference", "measured", "reference_model", "prediction"):
        return "deg", 180.0 / np.pi
    if head == "qdot":
        return "deg/s", 180.0 / np.pi
    if head in ("fiber_length", "mtu_length"):
        return "mm", 1000.0
    if head == "tendon_force":
        return "N", 1.0
    return "", 1.0


def compare_runs(run: str, other: str, plot: str | None = None, signals: Sequence[str] | None = None) -> int:
    a, b = load_series(run), load_series(other)
    table = differences(a, b, signals)
    if table.empty:
        from fes_bench.errors import UsageError

        raise UsageError(f"no shared signals between {run} and {other}")
    with pd.option_context("display.max_rows", 500, "display.width", 140, "display.float_format", "{:.4g}".format):
        print(table.to_string(index=False))
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        cols = list(table["signal"])[:24]
        n = len(cols)
        ncol = 3 if n > 4 else 1
        nrow = int(np.ceil(n / ncol))
        fig, axes = plt.subplots(nrow, ncol, figsize=(5 * ncol, 2.2 * nrow), squeeze=False, sharex=True)
        for ax, c in zip(axes.ravel(), cols):
            unit, scale = _unit(c)
            ax.plot(b["time"], b[c] * scale, "k-", lw=2.0, alpha=0.35, label=Path(other).name)
            ax.plot(a["time"], a[c] * scale, "C0-", lw=1.0, label=Path(run).name)
            ax.set_title(c, fontsize=9)
            ax.set_ylabel(unit)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        axes.ravel()[0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        fig.tight_layout()
        fig.savefig(plot, dpi=110)
        print(f"wrote {plot}")
    return 0
