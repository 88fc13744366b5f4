"""What a study found: ``DIR/summary.md``, the terminal summary, plots and the worst runs.

Per controller: how many runs succeeded, the median and worst of each summarised metric, the
worst runs with their parameters (their resolved protocols are written to ``DIR/worst/``, so
``fes-bench run DIR/worst/<run id>.yaml`` replays one), the failed runs with their messages.
Sensitivity of each metric to each parameter: Spearman's rank correlation over the
successful runs (``scipy.stats.spearmanr``; a list of names counts by its order) and, for a
``sobol`` design whose runs all succeeded, first-order and total Sobol indices
(``scipy.stats.sobol_indices``, Saltelli 2010 estimators). Plots (matplotlib, Agg): each
metric against each parameter, and the distribution of each metric per controller.
"""

from __future__ import annotations

import fnmatch
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pandas as pd

from fes_bench.studies.spec import run_sample
from fes_bench.studies.execute import STATUS_DIVERGED, STATUS_OK

if TYPE_CHECKING:
    from fes_bench.studies.spec import Study

#: Summarised by default, those present (flattened ``metrics.json`` names).
DEFAULT_METRICS = ("*.all.rms_error_deg", "*.settled.rms_error_deg", "*.all.max_abs_error_deg", "*.settling_time_s",
                   "smoothness.*", "tremor.*.reduction_percent", "tremor.*.band_power_deg2",
                   "stimulation.muscles.*.min_capacity", "stimulation.channels.*.mean_pulse_width_us")
#: Sobol indices need at least this many base points N (runs = N (d + 2)) to be reported.
SOBOL_MIN_BASE_POINTS = 8
#: |rho| at or above this is marked as a strong rank correlation in the tables.
STRONG_RHO = 0.5


def metric_columns(table: pd.DataFrame) -> list[str]:
    return [c[len("metric."):] for c in table.columns if c.startswith("metric.")]


def key_metrics(study: "Study", table: pd.DataFrame) -> list[str]:
    """The summarised metrics: the study's ``summary.metrics`` or the defaults, those present."""
    present = [m for m in metric_columns(table) if pd.api.types.is_numeric_dtype(table[f"metric.{m}"])]
    wanted = study.summary.metrics or DEFAULT_METRICS
    out: list[str] = []
    for pattern in wanted:
        out += [m for m in present if fnmatch.fnmatchcase(m, pattern) and m not in out]
    return out


def higher_is_worse(metric: str, study: "Study") -> bool:
    """Error, time, power and effort metrics are worse when higher; reductions and the force
    capacity left under fatigue when lower."""
    if metric == rank_metric(study, None):
        return study.summary.worse == "higher"
    return "reduction" not in metric and "capacity" not in metric


def rank_metric(study: "Study", table: pd.DataFrame | None) -> str | None:
    if study.summary.rank_by:
        return study.summary.rank_by
    if table is None:
        return None
    keys = key_metrics(study, table)
    settled = [k for k in keys if k.endswith(".settled.rms_error_deg")]
    return (settled or keys or [None])[0]


def format_param(study: "Study", name: str, value: Any) -> str:
    dim = next(d for d in study.dimensions if d.name == name)
    if isinstance(value, str):
        return value
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value * 100:+.1f} %" if dim.kind == "relative" else f"{value:.4g}"


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a" if v is None or math.isnan(v) else str(v)
    return f"{v:.4g}"


def _param_codes(study: "Study", table: pd.DataFrame, name: str) -> np.ndarray:
    dim = next(d for d in study.dimensions if d.name == name)
    col = table[f"param.{name}"]
    if dim.categorical:
        return col.map({v: i for i, v in enumerate(dim.values)}).to_numpy(dtype=float)
    return col.to_numpy(dtype=float)


def spearman_table(study: "Study", ok: pd.DataFrame, metrics: Sequence[str]) -> pd.DataFrame:
    """Spearman's rho of each metric (columns) against each parameter (rows), NaN if undefined."""
    from scipy.stats import spearmanr

    out = pd.DataFrame(index=[d.name for d in study.dimensions], columns=list(metrics), dtype=float)
    for d in study.dimensions:
        x = _param_codes(study, ok, d.name)
        for m in metrics:
            y = ok[f"metric.{m}"].to_numpy(dtype=float)
            sel = np.isfinite(x) & np.isfinite(y)
            if sel.sum() < 3 or np.ptp(x[sel]) == 0 or np.ptp(y[sel]) == 0:
                continue
            out.loc[d.name, m] = float(spearmanr(x[sel], y[sel]).statistic)
    return out


def sobol_table(study: "Study", rows: pd.DataFrame, metric: str) -> tuple[pd.DataFrame | None, str]:
    """(S1/ST per parameter, note) for a Sobol design of one controller; ``None`` when not computable."""
    from scipy.stats import sobol_indices

    n = study.sobol_base_points
    d = len(study.dimensions)
    if n is None:
        return None, "not a sobol design"
    if n < SOBOL_MIN_BASE_POINTS:
        return None, f"N = {n} base points (< {SOBOL_MIN_BASE_POINTS}): too few for Sobol indices"
    by_sample = rows.set_index("sample")
    f = np.full(study.runs, np.nan)
    ok = by_sample[by_sample["status"] == STATUS_OK]
    f[ok.index.to_numpy(dtype=int)] = ok[f"metric.{metric}"].to_numpy(dtype=float)
    if not np.all(np.isfinite(f)):
        return None, f"{int((~np.isfinite(f)).sum())} runs of the design failed or have no value: no Sobol indices"
    f_a, f_b = f[:n], f[n:2 * n]
    f_ab = f[2 * n:].reshape(d, 1, n)
    if np.ptp(f) == 0:
        return None, "the metric does not vary"
    res = sobol_indices(func={"f_A": f_a[None, :], "f_B": f_b[None, :], "f_AB": f_ab}, n=n)
    return pd.DataFrame({"S1": np.ravel(res.first_order), "ST": np.ravel(res.total_order)},
                        index=[dim.name for dim in study.dimensions]), f"N = {n} base points, {study.runs} runs"


def _worst(rows: pd.DataFrame, metric: str, higher_worse: bool, k: int) -> pd.DataFrame:
    col = f"metric.{metric}"
    ok = rows[(rows["status"] == STATUS_OK)]
    if col not in ok:
        return ok.iloc[:0]
    values = ok[col].astype(float)
    # a missing value (never settled) ranks as the worst
    key = values.fillna(math.inf if higher_worse else -math.inf)
    return ok.loc[key.sort_values(ascending=not higher_worse, kind="stable").index[:k]]


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_summary(study: "Study", table: pd.DataFrame, folder: str | Path) -> str:
    """Write ``summary.md``, the plots and the worst runs' protocols; return the terminal summary."""
    folder = Path(folder)
    table = table.sort_values("run_id", kind="stable").reset_index(drop=True)
    metrics = key_metrics(study, table)
    rank = rank_metric(study, table)
    if rank is not None and f"metric.{rank}" not in table:
        rank_note = f"rank metric {rank} is not among the recorded metrics"
        rank = None
    else:
        rank_note = ""
    if rank is not None and rank not in metrics:
        metrics = [rank] + metrics
    md: list[str] = [f"# Study {study.name}", ""]
    if study.description:
        md += [study.description.strip(), ""]
    s = study.sampling
    md += [f"- base protocol: `{study.base_path}`",
           f"- sampling: {s.method}, {study.runs} patients, seed {s.seed}"
           + (f" (Sobol design, N = {study.sobol_base_points})" if study.sobol_base_points else ""),
           f"- controllers: {', '.join(c.label for c in study.controllers)}",
           f"- runs recorded: {len(table)} of {study.runs * len(study.controllers)}", ""]
    md += ["## Parameters", "", "| parameter | perturbation |", "|---|---|"]
    md += [f"| `{d.name}` | {d.kind}: {d.describe()} |" for d in study.dimensions]
    md += ["", "## Outcome per controller", "",
           "| controller | runs | ok | diverged | errors | success rate |", "|---|---|---|---|---|---|"]
    terminal: list[str] = [f"study {study.name}: {len(table)} runs"]
    for c in study.controllers:
        rows = table[table["controller"] == c.label]
        n = len(rows)
        n_ok = int((rows["status"] == STATUS_OK).sum())
        n_div = int((rows["status"] == STATUS_DIVERGED).sum())
        n_err = n - n_ok - n_div
        rate = 100.0 * n_ok / n if n else math.nan
        md.append(f"| {c.label} | {n} | {n_ok} | {n_div} | {n_err} | {rate:.1f} % |")
        line = f"  {c.label}: {n_ok}/{n} ok ({rate:.1f} %)"
        if n_div or n_err:
            line += f", {n_div} diverged, {n_err} errors"
        if rank is not None and n_ok:
            v = rows.loc[rows["status"] == STATUS_OK, f"metric.{rank}"].astype(float)
            worst = v.max() if higher_is_worse(rank, study) else v.min()
            line += f"; {rank}: median {_fmt(float(v.median()))}, worst {_fmt(float(worst))}"
        terminal.append(line)
    md.append("")
    if rank_note:
        md += [f"Note: {rank_note}.", ""]
    worst_dir = folder / "worst"
    for c in study.controllers:
        rows = table[table["controller"] == c.label]
        ok = rows[rows["status"] == STATUS_OK]
        md += [f"## {c.label}", ""]
        if len(ok) and metrics:
            md += ["| metric | median | worst | worst run | n/a |", "|---|---|---|---|---|"]
            for m in metrics:
                v = ok[f"metric.{m}"].astype(float)
                hw = higher_is_worse(m, study)
                finite = v[np.isfinite(v)]
                if len(finite):
                    idx = finite.idxmax() if hw else finite.idxmin()
                    md.append(f"| `{m}` | {_fmt(float(finite.median()))} | {_fmt(float(finite[idx]))} "
                              f"| {ok.loc[idx, 'run_id']} | {int(v.isna().sum())} |")
                else:
                    md.append(f"| `{m}` | n/a | n/a | - | {len(v)} |")
            md.append("")
        if rank is not None and study.summary.worst and len(ok):
            hw = higher_is_worse(rank, study)
            worst = _worst(rows, rank, hw, study.summary.worst)
            md += [f"Worst runs by `{rank}` ({'higher' if hw else 'lower'} is worse; relative changes in %):", "",
                   "| | " + " | ".join(f"[{r}](worst/{r}.yaml)" for r in worst["run_id"]) + " |",
                   "|---|" + "---|" * len(worst),
                   f"| `{rank}` | " + " | ".join(_fmt(float(v)) for v in worst[f"metric.{rank}"]) + " |"]
            md += [f"| `{d.name}` | " + " | ".join(format_param(study, d.name, v) for v in worst[f"param.{d.name}"])
                   + " |" for d in study.dimensions]
            md.append("")
            _write_worst_protocols(study, list(worst["run_id"]), worst_dir)
        failed = rows[rows["status"] != STATUS_OK]
        if len(failed):
            md += [f"Failed runs ({len(failed)}):", "", "| run | status | message | parameters |", "|---|---|---|---|"]
            for _, r in failed.head(20).iterrows():
                msg = str(r["error"]).replace("|", "/").replace("\n", " ")
                params = ", ".join(f"{d.name} {format_param(study, d.name, r[f'param.{d.name}'])}"
                                   for d in study.dimensions)
                md.append(f"| {r['run_id']} | {r['status']} | {msg[:160]} | {params} |")
            if len(failed) > 20:
                md.append(f"| ... | | {len(failed) - 20} more in runs.parquet | |")
            md.append("")
        if len(ok) >= 3 and metrics:
            rho = spearman_table(study, ok, metrics)
            md += ["Sensitivity: Spearman rank correlation of each metric with each parameter "
                   f"(successful runs; **bold**: |rho| >= {STRONG_RHO}).", "",
                   "| parameter | " + " | ".join(f"`{m}`" for m in metrics) + " |",
                   "|---|" + "---|" * len(metrics)]
            for p, r in rho.iterrows():
                cells = ["" if not np.isfinite(x) else (f"**{x:+.2f}**" if abs(x) >= STRONG_RHO else f"{x:+.2f}")
                         for x in r.to_numpy(dtype=float)]
                md.append(f"| `{p}` | " + " | ".join(cells) + " |")
            md.append("")
            if rank is not None and rank in rho.columns:
                col = rho[rank].dropna()
                top = col.reindex(col.abs().sort_values(ascending=False).index)[:3]
                if len(top):
                    terminal.append(f"    most sensitive ({rank}): "
                                    + ", ".join(f"{p} (rho {x:+.2f})" for p, x in top.items()))
        if study.sampling.method == "sobol" and metrics:
            md += ["Sobol indices (first order S1, total ST):", ""]
            for m in metrics:
                tab, note = sobol_table(study, rows, m)
                if tab is None:
                    md += [f"- `{m}`: {note}"]
                    continue
                md += [f"`{m}` ({note}):", "", "| parameter | S1 | ST |", "|---|---|---|"]
                md += [f"| `{p}` | {r.S1:.3f} | {r.ST:.3f} |" for p, r in tab.iterrows()]
                md.append("")
            md.append("")
    scatter = [m for m in (study.summary.scatter or ((rank,) if rank else ())) if f"metric.{m}" in table]
    plots = write_plots(study, table, metrics, folder / "plots", scatter)
    if plots:
        md += ["## Plots", ""] + [f"- [{p.name}](plots/{p.name})" for p in plots] + [""]
    (folder / "summary.md").write_text("\n".join(md))
    terminal.append(f"  summary: {folder / 'summary.md'}")
    return "\n".join(terminal)


def _write_worst_protocols(study: "Study", run_ids: Sequence[str], folder: Path) -> None:
    """The resolved protocol of each listed run (``fes-bench run`` replays it)."""
    from fes_bench.protocol.spec import dump_protocol
    from fes_bench.run.load import protocol_from_tree

    wanted = set(run_ids)
    if not wanted:
        return
    folder.mkdir(parents=True, exist_ok=True)
    for t in study.tasks(samples=(run_sample(r) for r in wanted)):
        if t.run_id in wanted:
            p = protocol_from_tree(dict(t.tree), source=t.source, base=Path(t.base_dir))
            (folder / f"{t.run_id}.yaml").write_text(
                f"# Study {study.name}, run {t.run_id}: the base protocol with this run's parameters and seed.\n"
                + dump_protocol(p))


def write_plots(study: "Study", table: pd.DataFrame, metrics: Sequence[str], folder: Path,
                scatter: Sequence[str] = ()) -> list[Path]:
    """Per-controller distributions of ``metrics`` and ``scatter`` metrics against each parameter (PNG).

    Drawing costs about 30 ms per panel, so by default only the rank metric is drawn against
    every parameter (``summary.scatter`` adds others).
    """
    ok = table[table["status"] == STATUS_OK]
    if not len(ok) or not metrics:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    folder.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    labels = [c.label for c in study.controllers]
    colors = {lab: f"C{i % 10}" for i, lab in enumerate(labels)}
    dims = study.dimensions
    ncols = min(4, len(dims))
    nrows = math.ceil(len(dims) / ncols)
    for m in scatter:
        fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols, 2.0 * nrows), squeeze=False, sharey=True)
        for ax, d in zip(axes.flat, dims):
            for lab in labels:
                rows = ok[ok["controller"] == lab]
                x = _param_codes(study, rows, d.name)
                if d.kind == "relative":
                    x = 100.0 * x
                ax.plot(x, rows[f"metric.{m}"].to_numpy(dtype=float), ".", ms=2.5, alpha=0.6, color=colors[lab],
                        label=lab)
            ax.set_title(d.name + (" (%)" if d.kind == "relative" else ""), fontsize=6, pad=2)
            if d.categorical:
                ax.set_xticks(range(len(d.values)), [str(v) for v in d.values])
                ax.set_xlim(-0.5, len(d.values) - 0.5)
            else:
                ax.xaxis.set_major_locator(MaxNLocator(3))
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.tick_params(labelsize=6, pad=1, length=2)
        for ax in list(axes.flat)[len(dims):]:
            ax.set_visible(False)
        if len(labels) > 1:
            axes.flat[0].legend(fontsize=5)
        fig.suptitle(f"{study.name}: {m} against each parameter", fontsize=8)
        fig.subplots_adjust(left=0.06, right=0.99, bottom=0.04, top=1 - 0.3 / nrows, hspace=0.45, wspace=0.08)
        path = folder / f"{_slug(m)}_vs_parameters.png"
        fig.savefig(path, dpi=72)
        plt.close(fig)
        out.append(path)
    n = len(metrics)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows), squeeze=False)
    for ax, m in zip(axes.flat, metrics):
        data = [ok.loc[ok["controller"] == lab, f"metric.{m}"].to_numpy(dtype=float) for lab in labels]
        data = [v[np.isfinite(v)] for v in data]
        ax.boxplot(data, showfliers=False)
        for i, v in enumerate(data):
            jitter = np.random.default_rng(i).uniform(-0.15, 0.15, v.size)  # fixed jitter: plots reproduce
            ax.plot(np.full(v.size, i + 1.0) + jitter, v, ".", ms=2.5, alpha=0.5, color=colors[labels[i]])
        ax.set_xticks(range(1, len(labels) + 1), labels)
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.set_title(m, fontsize=7, pad=2)
        ax.tick_params(labelsize=6, pad=1, length=2)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{study.name}: distribution per controller (successful runs)", fontsize=8)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=1 - 0.35 / nrows, hspace=0.5, wspace=0.25)
    path = folder / "distributions.png"
    fig.savefig(path, dpi=72)
    plt.close(fig)
    out.append(path)
    return out


def record_worst(study: "Study", table: pd.DataFrame, folder: str | Path, k: int) -> list[str]:
    """Re-run the worst ``k`` successful runs of each controller and record them to Rerun.

    Each goes to ``DIR/worst/<run id>/`` (the usual run folder, plus ``run.rrd``). Needs
    ``fes_bench.sinks.rerun.record_result``; without it nothing is recorded and the message
    says so.
    """
    try:
        from fes_bench.sinks.rerun import record_result
    except (ImportError, AttributeError) as exc:
        return [f"--record-worst: skipped, the Rerun sink is not available ({exc})"]
    from fes_bench.run.load import protocol_from_tree
    from fes_bench.run.results import write_run
    from fes_bench.run.protocol_run import run_protocol

    folder = Path(folder)
    rank = rank_metric(study, table)
    if rank is None or f"metric.{rank}" not in table:
        return [f"--record-worst: skipped, no rank metric ({rank}) in the runs"]
    wanted: list[str] = []
    for c in study.controllers:
        rows = table[table["controller"] == c.label]
        wanted += list(_worst(rows, rank, higher_is_worse(rank, study), k)["run_id"])
    tasks = {t.run_id: t for t in study.tasks(samples=(run_sample(r) for r in wanted))}
    lines = []
    for rid in wanted:
        t = tasks[rid]
        result = run_protocol(protocol_from_tree(dict(t.tree), source=t.source, base=Path(t.base_dir)))
        run_dir = write_run(result, folder / "worst" / rid)
        record_result(result, run_dir / "run.rrd")
        lines.append(f"recorded {rid} -> {run_dir / 'run.rrd'}")
    return lines
