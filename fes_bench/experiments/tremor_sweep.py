"""The tremor frequency sweep: suppression against tremor frequency, per controller.

``fes-bench tremor-sweep`` runs a tremor protocol's variants over a grid of tremor frequencies
and writes ``sweep.csv``, ``sweep_summary.csv`` (where each controller stays above the postural
bar, and where it stops helping) and ``sweep.png``.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from fes_bench.errors import UsageError
from fes_bench.protocol.spec import apply_sets, read_yaml, select_variant
from fes_bench.run.load import protocol_from_tree
from fes_bench.run.protocol_run import run_protocol

if TYPE_CHECKING:
    import pandas as pd

def parse_frequencies(spec: str) -> np.ndarray:
    """``START:STOP:STEP`` (inclusive) or a comma list, in Hz."""
    try:
        if ":" in spec:
            a, b, c = (float(x) for x in spec.split(":"))
            if c <= 0 or b < a:
                raise ValueError
            return np.round(np.arange(a, b + c / 2, c), 10)
        return np.array([float(x) for x in spec.split(",") if x.strip()])
    except ValueError:
        raise UsageError(f"--frequencies {spec!r}: expected START:STOP:STEP (Hz) or a comma-separated list") from None


def tremor_sweep(protocol_path: str, frequencies: str, controllers: str | None, out: str,
                 sets: Sequence[str], quiet: bool = False) -> int:
    """Suppression against tremor frequency for each controller: ``sweep.csv`` + ``sweep.png``."""
    import pandas as pd


    freqs = parse_frequencies(frequencies)
    tree = apply_sets(read_yaml(protocol_path), list(sets), protocol_path)
    base = protocol_from_tree(copy.deepcopy(tree), source=protocol_path, base=Path(protocol_path).parent)
    if base.tremor is None or not hasattr(base.tremor, "frequency_hz"):
        raise UsageError(f"{protocol_path}: the sweep needs a tremor block with a frequency_hz")
    variants = dict(base.variants)
    names = [c.strip() for c in controllers.split(",")] if controllers else [v for v in variants if v != "none"]
    if not names:
        names = [base.controller.name]
    rows = []
    for name in names:
        for f in freqs:
            sub = copy.deepcopy(tree)
            sub = select_variant(sub, name, protocol_path)  # ConfigError (exit 2) naming the variants
            (tag, body), = sub["tremor"].items()
            body = dict(body or {})
            body["frequency_hz"] = float(f)
            sub["tremor"] = {tag: body}
            p = protocol_from_tree(sub, source=protocol_path, base=Path(protocol_path).parent)
            res = run_protocol(p)
            for j in p.free_joints:
                blk = res.metrics.get("tremor", {}).get(j)
                if not blk:
                    continue
                rows.append({"controller": name, "frequency_hz": float(f), "joint": j,
                             "band_power_deg2": blk["band_power_deg2"],
                             "no_fes_band_power_deg2": blk.get("no_fes_band_power_deg2"),
                             "reduction_percent": blk.get("reduction_percent"),
                             "reduction_db": blk.get("reduction_db"),
                             "peak_to_peak_deg": blk["peak_to_peak_deg"]})
            if not quiet:
                last = rows[-1] if rows else {}
                print(f"{name:>10s} {f:5.2f} Hz: reduction {last.get('reduction_percent', float('nan')):6.1f} %")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(rows)
    table.to_csv(folder / "sweep.csv", index=False)
    summary = sweep_summary(table)
    summary.to_csv(folder / "sweep_summary.csv", index=False)
    _plot_sweep(table, summary, folder / "sweep.png")
    if not quiet:
        for row in summary.itertuples():
            print(f"{row.controller:>10s} ({row.joint}): "
                  f"{_describe_limit(row.meets_bar_up_to_hz, row.bar_percent, row.sweep_max_hz)}; "
                  f"{_describe_limit(row.helps_up_to_hz, 0.0, row.sweep_max_hz)}")
        print(f"wrote {folder / 'sweep.csv'}, {folder / 'sweep_summary.csv'} and {folder / 'sweep.png'}")
    return 0


SWEEP_BAR_PERCENT = 60.0
"""Reduction the postural bar asks for (issue 6, bar 1); the sweep reports where each controller
stays above it, and where it stops helping at all (reduction 0 %)."""


def last_frequency_above(frequency_hz: np.ndarray, reduction_percent: np.ndarray, level: float) -> float:
    """Highest frequency (Hz) up to which ``reduction_percent`` stays at or above ``level``.

    Scans upwards from the lowest frequency and returns the first downward crossing, linearly
    interpolated between the two sweep points that straddle it; the top of the sweep if the
    reduction never falls below ``level``, NaN if it is below ``level`` from the start.
    """
    f = np.asarray(frequency_hz, dtype=float)
    r = np.asarray(reduction_percent, dtype=float)
    order = np.argsort(f)
    f, r = f[order], r[order]
    if f.size == 0 or not r[0] >= level:
        return float("nan")
    below = np.flatnonzero(~(r >= level))
    if below.size == 0:
        return float(f[-1])
    i = int(below[0])
    return float(f[i - 1] + (level - r[i - 1]) * (f[i] - f[i - 1]) / (r[i] - r[i - 1]))


def sweep_summary(table: pd.DataFrame, bar_percent: float = SWEEP_BAR_PERCENT) -> pd.DataFrame:
    """Per controller and joint: where the reduction stays >= ``bar_percent`` and >= 0 %.

    Columns ``meets_bar_up_to_hz`` and ``helps_up_to_hz`` (see :func:`last_frequency_above`),
    plus the sweep's range, so "up to the top of the sweep" reads as such.
    """
    import pandas as pd

    out = []
    if not table.empty:
        for (name, joint), g in table.groupby(["controller", "joint"], sort=False):
            f, r = g["frequency_hz"].to_numpy(), g["reduction_percent"].to_numpy(dtype=float)
            out.append({"controller": name, "joint": joint, "bar_percent": bar_percent,
                        "meets_bar_up_to_hz": last_frequency_above(f, r, bar_percent),
                        "helps_up_to_hz": last_frequency_above(f, r, 0.0),
                        "sweep_min_hz": float(f.min()), "sweep_max_hz": float(f.max()),
                        "min_reduction_percent": float(np.nanmin(r))})
    return pd.DataFrame(out, columns=["controller", "joint", "bar_percent", "meets_bar_up_to_hz",
                                      "helps_up_to_hz", "sweep_min_hz", "sweep_max_hz",
                                      "min_reduction_percent"])


def _describe_limit(up_to_hz: float, level: float, sweep_max_hz: float) -> str:
    what = "helps (reduction > 0 %)" if level == 0.0 else f"reduction >= {level:g} %"
    if np.isnan(up_to_hz):
        return f"{what} nowhere in the sweep"
    if up_to_hz >= sweep_max_hz:
        return f"{what} over the whole sweep (to {sweep_max_hz:.2f} Hz)"
    return f"{what} up to {up_to_hz:.2f} Hz"


def _plot_sweep(table: pd.DataFrame, summary: pd.DataFrame, path: Path) -> None:
    """Reduction against frequency per controller; a marker where each one stops helping."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    limits = {(row.controller, row.joint): row for row in summary.itertuples()}
    if not table.empty:
        for (name, joint), g in table.groupby(["controller", "joint"]):
            (line,) = ax.plot(g["frequency_hz"], g["reduction_percent"], "o-", label=f"{name} ({joint})")
            row = limits[(name, joint)]
            if row.helps_up_to_hz < row.sweep_max_hz:
                ax.axvline(row.helps_up_to_hz, color=line.get_color(), lw=0.8, ls=":")
                ax.annotate(f"{name} stops helping\nabove {row.helps_up_to_hz:.1f} Hz",
                            (row.helps_up_to_hz, 0.0), xytext=(-8, -30), textcoords="offset points",
                            ha="right", fontsize=8, color=line.get_color())
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(SWEEP_BAR_PERCENT, color="0.5", lw=0.8, ls="--", label=f"{SWEEP_BAR_PERCENT:g} % (postural bar)")
    ax.set_xlabel("tremor frequency (Hz)")
    ax.set_ylabel("tremor band power reduction (%)")
    ax.set_title("FES tremor suppression against frequency (below 0: FES amplifies tremor)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
