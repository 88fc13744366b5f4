"""The ``fes-bench`` command line.

Commands: ``run``, ``validate``, ``list``, ``schema``, ``geometry``, ``equilibrium``, ``compare``,
``plot``, ``tremor-sweep``, ``study``. Bad input (a broken protocol, a missing file, an
invalid option) prints a message naming the file, the key and what is allowed, and exits
with code 2 -- never a traceback. ``--debug`` shows tracebacks of unexpected errors.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path
from typing import Sequence

from fes_bench.errors import ConfigError, SimulationDiverged, UsageError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


def _quiet_imports() -> None:
    # dm_control imports glfw, which warns when there is no display; rendering is not used.
    os.environ.setdefault("MUJOCO_GL", "egl")
    warnings.filterwarnings("ignore", message=".*DISPLAY environment variable.*")
    warnings.filterwarnings("ignore", category=UserWarning, module="glfw")


def _progress_bar(enabled: bool, label: str):
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=1000, desc=label, unit="‰", leave=False, bar_format="{l_bar}{bar}| {elapsed}<{remaining}")

    def update(frac: float) -> None:
        bar.n = int(frac * 1000)
        bar.refresh()

    return update, bar.close


def cmd_run(args: argparse.Namespace) -> int:
    from fes_bench.run.load import load_protocol
    from fes_bench.run.results import prepare_folder, run_folder, write_run
    from fes_bench.run.protocol_run import run_protocol

    proto = load_protocol(args.protocol, args.set, args.variant)
    folder = prepare_folder(run_folder(proto, args.out), overwrite=args.overwrite)
    sink = None
    rerun_mode = args.rerun or ("save" if proto.outputs.rerun else "off")
    if rerun_mode.strip().lower() != "off":
        from fes_bench.sinks.rerun import make_sink

        try:
            sink = make_sink(rerun_mode, folder)  # streams during the run (live modes: to the viewer)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    show = sys.stderr.isatty() and not args.quiet and proto.simulation.duration > 2.0
    update, close = _progress_bar(show, proto.name)
    import time

    wall0 = time.perf_counter()
    try:
        result = run_protocol(proto, progress=update, observer=sink)
    finally:
        close()
        if sink is not None:
            sink.close()
    wall = time.perf_counter() - wall0
    write_run(result, folder)
    if not args.quiet:
        _print_summary(result, folder, wall)
    return EXIT_OK


def _print_summary(result, folder: Path, wall: float) -> None:
    """The run's line: the simulation loop's real-time factor, and apart from it the set-up
    (model build, equilibrium, numba kernels loaded or compiled) and the companion runs."""
    from fes_bench.analysis.metrics import summary_rows

    info = result.info
    setup = sum(r.info.get("setup_time_s", 0.0) for r in (result, *result.companions.values()))
    companions = sum(r.info.get("simulation_wall_time_s", 0.0) for r in result.companions.values())
    extra = f", no-FES twin {companions:.2g} s" if result.companions else ""
    print(f"{result.protocol.name}: {info['simulated_time_s']:.3g} s simulated at {info['real_time_factor']:.0f}x "
          f"real time (loop {info['simulation_wall_time_s']:.3g} s); set-up and compile {setup:.3g} s{extra}; "
          f"{wall:.3g} s in all -> {folder}")
    rows = summary_rows(result.metrics, result.protocol.controlled_joints)
    if "tremor" in result.metrics:
        for j, block in result.metrics["tremor"].items():
            if isinstance(block, dict) and "band_power_deg2" in block:
                rows.append((j, "tremor band power (deg^2)", f"{block['band_power_deg2']:.4g}"))
                if block.get("reduction_percent") is not None:
                    rows.append((j, "tremor reduction (%, dB)",
                                 f"{block['reduction_percent']:.1f}, {block['reduction_db']:.1f}"))
    if rows:
        w0 = max(len(r[0]) for r in rows)
        w1 = max(len(r[1]) for r in rows)
        for j, name, value in rows:
            print(f"  {j:<{w0}}  {name:<{w1}}  {value}")


def cmd_validate(args: argparse.Namespace) -> int:
    from fes_bench.run.load import load_protocol

    status = EXIT_OK
    for f in args.files:
        try:
            if _is_study(f):
                from fes_bench.studies.spec import load_study

                load_study(f, args.set)
            else:
                load_protocol(f, args.set)
            print(f"{f}: ok")
        except ConfigError as exc:
            print(str(exc), file=sys.stderr)
            status = EXIT_USAGE
    return status


def _is_study(path: str) -> bool:
    """Whether ``path`` holds a study (``base`` and ``perturb``); a file that cannot be read is
    left to the protocol loader, which names the problem (the parsed tree is kept: no file is
    parsed twice)."""
    from fes_bench.protocol.spec import read_yaml

    try:
        tree = read_yaml(path, copy=False)  # looked at only
    except ConfigError:
        return False
    return isinstance(tree, dict) and "base" in tree and "perturb" in tree


def cmd_schema(args: argparse.Namespace) -> int:
    import json

    from fes_bench.protocol.json_schema import dataclass_schema, protocol_schema

    if args.kind == "protocol":
        import fes_bench.run.load  # noqa: F401  (registers the built-in plug-ins)
        from fes_bench.controllers import CONTROLLERS

        schema = protocol_schema(dict(CONTROLLERS.items()))
    else:
        from fes_bench.studies.spec import StudyFile

        schema = dataclass_schema(StudyFile, "fes-bench study")
    text = json.dumps(schema, indent=1) + "\n"
    if args.out:
        try:
            Path(args.out).write_text(text)
        except OSError as exc:
            raise UsageError(f"--out {args.out}: cannot write: {exc.strerror or exc}") from None
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_list(args: argparse.Namespace) -> int:
    from muscles import muscle_models

    from fes_bench.controllers import CONTROLLERS
    from fes_bench.protocol.signals import SIGNALS

    def section(title: str, items: list[tuple[str, str]]) -> None:
        print(f"{title}:")
        width = max((len(n) for n, _ in items), default=0)
        for n, d in items:
            print(f"  {n:<{width}}  {d}")

    section("muscle models", [(n, c.description) for n, c in sorted(muscle_models().items())])
    from muscles.stimulation import stimulation_models

    section("stimulation models", [(n, f"{c.description} (reads the {c.modulation.replace('_', ' ')})")
                                   for n, c in sorted(stimulation_models().items())])
    section("arm models", [("arm26", "OpenSim Arm26: 2 DOF, 6 muscles over MuJoCo spatial tendons")])
    section("controllers", [(n, c.description) for n, c in CONTROLLERS.items()])
    section("reference signals", [(n, c.description) for n, c in SIGNALS.items()])
    try:
        from fes_bench.protocol.tremor import TREMOR_MODELS

        section("tremor models", [(n, c.description) for n, c in TREMOR_MODELS.items()])
    except ImportError:
        pass
    root = _protocols_dir()
    protos = []
    if root is not None:
        from fes_bench.protocol.spec import read_yaml

        for f in sorted(root.rglob("*.yaml")):
            try:
                tree = read_yaml(f)
                desc = (tree.get("description") or "").strip().split(". ")[0] if isinstance(tree, dict) else ""
            except Exception:
                desc = "(unreadable)"
            protos.append((str(f.relative_to(root.parent)), desc[:100]))
    section("shipped protocols", protos)
    return EXIT_OK


def _protocols_dir() -> Path | None:
    for base in (Path.cwd(), Path(__file__).resolve().parent.parent):
        if (base / "protocols").is_dir():
            return base / "protocols"
    return None


def _read_postures(path: str):
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{path}: cannot read postures CSV: {exc}") from None
    missing = [c for c in ("shoulder_rad", "elbow_rad") if c not in df]
    if missing:
        raise UsageError(f"{path}: missing column(s) {', '.join(missing)}; expected shoulder_rad, elbow_rad")
    # one row per posture (a reference table such as OpenSim's lists each posture once per muscle)
    return df[["shoulder_rad", "elbow_rad"]].drop_duplicates().to_numpy(dtype=float)


def cmd_geometry(args: argparse.Namespace) -> int:
    import pandas as pd

    from arm_models.arm26 import compile_arm, default_spec

    from fes_bench.plant.geometry import compare_geometry, geometry_table, plot_geometry

    postures = _read_postures(args.postures)
    arm = compile_arm(default_spec())
    table = geometry_table(arm, postures)
    table.to_csv(args.out, index=False)
    print(f"wrote {len(table)} rows to {args.out}")
    ref = None
    if args.compare:
        try:
            ref = pd.read_csv(args.compare)
        except (OSError, ValueError) as exc:
            raise UsageError(f"{args.compare}: cannot read reference CSV: {exc}") from None
        cmp = compare_geometry(table, ref)
        with pd.option_context("display.width", 160, "display.max_rows", 100, "display.float_format", "{:.3f}".format):
            print(cmp.to_string(index=False))
    if args.plot:
        plot_geometry(table, ref, args.plot)
        print(f"wrote {args.plot}")
    return EXIT_OK


def cmd_equilibrium(args: argparse.Namespace) -> int:
    from fes_bench.plant.equilibrium import equilibrium_table

    postures = _read_postures(args.postures)
    try:
        acts = [float(a) for a in args.activations.split(",") if a.strip()]
    except ValueError:
        raise UsageError(f"--activations {args.activations!r}: expected comma-separated numbers in [0, 1]") from None
    if not acts or any(not 0 <= a <= 1 for a in acts):
        raise UsageError(f"--activations {args.activations!r}: expected comma-separated numbers in [0, 1]")
    table = equilibrium_table(args.muscle_model, postures, acts)
    table.to_csv(args.out, index=False)
    print(f"wrote {len(table)} rows to {args.out}")
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from fes_bench.analysis.compare import compare_runs

    return compare_runs(args.run, args.other, plot=args.plot, signals=args.signals)


def cmd_plot(args: argparse.Namespace) -> int:
    from fes_bench.analysis.plots import plot_run

    for path in plot_run(args.run, args.out):
        print(f"wrote {path}")
    return EXIT_OK


def cmd_tremor_sweep(args: argparse.Namespace) -> int:
    from fes_bench.experiments.tremor_sweep import tremor_sweep

    return tremor_sweep(args.protocol, args.frequencies, args.controllers, args.out, args.set, quiet=args.quiet)


def cmd_study(args: argparse.Namespace) -> int:
    from fes_bench.studies.run import run_study_cli

    return run_study_cli(args)


def cmd_stimulate(args: argparse.Namespace) -> int:
    """``fes-bench stimulate``: a thin wrapper of ``muscles.stimulation.simulate_train`` (docs/stimulation.md).

    Every option is checked, and the output folder probed, before anything is simulated or written.
    """
    import math
    import time

    import numpy as np

    from muscles.stimulation import get_stimulation_model, simulate_train, stimulation_models
    from muscles.stimulation.base import constant_train
    from muscles.stimulation.train import CURRENT_LIMIT, FREQUENCY_LIMIT, PULSE_WIDTH_LIMIT

    start = time.perf_counter()
    max_duration = 3600.0  # s: longer is a typo, not a stimulation session (and a multi-GB CSV)

    def number(option: str, text: str, unit: str, lo: float, hi: float, lo_open: bool = True) -> float:
        try:
            v = float(text)
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
            raise UsageError(f"{option} {text}: must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}")
        return v

    try:
        cls = get_stimulation_model(args.model)
    except KeyError:
        raise UsageError(f"--model {args.model}: unknown stimulation model; allowed: "
                         f"{', '.join(sorted(stimulation_models()))}") from None
    frequency = number("--frequency-hz", args.frequency_hz, "Hz", 0.0, FREQUENCY_LIMIT)
    duration = number("--duration", args.duration, "s", 0.0, max_duration)

    # which option the model reads: pulse width (ding2007), current (hmed2018, veltink1992), neither (ding2003)
    reads = {"pulse_width": "--pulse-width-us", "intensity": "--intensity-ma", "current": "--intensity-ma"}
    wanted = reads.get(cls.modulation)
    if args.pulse_width_us is not None and args.intensity_ma is not None:
        raise UsageError("--pulse-width-us and --intensity-ma are mutually exclusive; "
                         f"{args.model} reads {wanted or 'neither (pulse times only)'}")
    given = "--pulse-width-us" if args.pulse_width_us is not None else (
        "--intensity-ma" if args.intensity_ma is not None else None)
    if given is not None and given != wanted:
        if wanted is None:
            raise UsageError(f"{given}: {args.model} is driven by pulse times only; "
                             "it reads neither --pulse-width-us nor --intensity-ma")
        raise UsageError(f"{given}: {args.model} is {cls.modulation.replace('_', '-')}-modulated and does not "
                         f"read it; use {wanted} ({'us' if wanted == '--pulse-width-us' else 'mA'})")
    pulse_width = current = None
    model_max = float(np.max(cls().max_value))  # the library's default when the option is not given
    if args.pulse_width_us is not None:
        pulse_width = number("--pulse-width-us", args.pulse_width_us, "us", 0.0, PULSE_WIDTH_LIMIT * 1e6) / 1e6
        value = f"pulse width {pulse_width * 1e6:g} us"
    elif args.intensity_ma is not None:
        current = number("--intensity-ma", args.intensity_ma, "mA", 0.0, CURRENT_LIMIT, lo_open=False)
        value = f"{cls.modulation} {current:g} mA"
    elif wanted == "--pulse-width-us":
        value = f"pulse width {model_max * 1e6:g} us (model maximum; set --pulse-width-us)"
    elif wanted is not None:
        value = f"{cls.modulation} {model_max:g} mA (model maximum; set --intensity-ma)"
    else:
        value = "pulse times only"

    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise UsageError(f"--out {out}: must be a file name ending in .csv")
    png = out.with_suffix(".png") if args.plot else None
    for path in (out, png):
        if path is None:
            continue
        if path.is_dir():
            raise UsageError(f"--out {out}: {path} is a folder; give a file name ending in .csv")
        if path.exists() and not args.overwrite:
            raise UsageError(f"--out {out}: {path} exists; use --overwrite to replace it, or another --out")
    plot_stimulation = None
    if args.plot:
        try:
            from fes_bench.analysis.stimulation_plot import plot_stimulation

            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("--plot: needs matplotlib, which is not installed (pip install matplotlib)") from None
    folder = next((q for q in out.parents if q.exists()), None)
    if folder is not None and not folder.is_dir():
        raise UsageError(f"--out {out}: {folder} is a file, not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".fes-bench-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write to {out.parent}: {exc.strerror or exc}") from None

    try:
        data = simulate_train(args.model, frequency_hz=frequency, duration=duration, pulse_width=pulse_width,
                              current=current, fatigue=args.fatigue)
    except ValueError as exc:  # the library's messages start with its argument's name: give the option's
        msg = str(exc)
        for arg, option in (("model_name", "--model"), ("frequency_hz", "--frequency-hz"), ("duration", "--duration"),
                            ("pulse_width", "--pulse-width-us"), ("current", "--intensity-ma"), ("rate_hz", "--duration")):
            if msg.startswith(arg + ":"):
                msg = option + msg[len(arg):]
                break
        raise UsageError(msg) from None

    import pyarrow as pa
    import pyarrow.csv as pacsv

    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # written whole, then renamed: no half CSV is left
    try:
        with open(tmp, "wb") as fh:
            fh.write((",".join(data) + "\n").encode())
            pacsv.write_csv(pa.table(data), fh, write_options=pacsv.WriteOptions(include_header=False))
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    title = f"{args.model}: {frequency:g} Hz, {value}, {duration:g} s" + (", fatigue" if args.fatigue else "")
    if plot_stimulation is not None:
        plot_stimulation(data, png, title=title, fatigue=args.fatigue)
    force = data["force"]
    n_pulses = int(constant_train(frequency, duration).size)
    if not force.max() > 0:
        print(f"fes-bench stimulate: note: no force -- {value} is at or below {args.model}'s recruitment threshold",
              file=sys.stderr)
    print(f"{title}: peak force {float(force.max()):.4g} N, final force {float(force[-1]):.4g} N, "
          f"{n_pulses} pulses, {time.perf_counter() - start:.3g} s wall -> {out}" + (f", {png}" if png else ""))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fes-bench", description="Musculoskeletal simulation workbench for FES control.")
    p.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a protocol")
    r.add_argument("protocol")
    r.add_argument("--out", help="run folder (default: outputs.folder of the protocol)")
    r.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a protocol value, validated like the file (repeatable)")
    r.add_argument("--variant", help="run one of the protocol's variants (e.g. another FES controller)")
    r.add_argument("--rerun", metavar="MODE", help="spawn | connect[=ADDRESS] | save=RUN.rrd | off")
    r.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    r.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in the folder (its files only; without it such a folder is refused)")
    r.set_defaults(fn=cmd_run)

    v = sub.add_parser("validate", help="check protocol or study files without running them")
    v.add_argument("files", nargs="+")
    v.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    v.set_defaults(fn=cmd_validate)

    sc = sub.add_parser("schema", help="JSON Schema of protocol or study files, for an editor's YAML support")
    sc.add_argument("kind", choices=["protocol", "study"])
    sc.add_argument("--out", help="write it to this file (default: print it)")
    sc.set_defaults(fn=cmd_schema)

    ls = sub.add_parser("list", help="registered models, controllers, signals and shipped protocols")
    ls.set_defaults(fn=cmd_list)

    g = sub.add_parser("geometry", help="MTU lengths and moment arms of an arm model on postures")
    g.add_argument("arm", choices=["arm26"])
    g.add_argument("--postures", required=True, help="CSV with shoulder_rad, elbow_rad")
    g.add_argument("--out", required=True)
    g.add_argument("--compare", help="reference CSV (OpenSim columns) to compare with")
    g.add_argument("--plot", help="PNG of moment arms against angle")
    g.set_defaults(fn=cmd_geometry)

    e = sub.add_parser("equilibrium", help="static muscle equilibrium on postures and activations")
    e.add_argument("arm", choices=["arm26"])
    e.add_argument("--muscle-model", required=True, help="thelen | millard")
    e.add_argument("--postures", required=True)
    e.add_argument("--activations", required=True, help="comma-separated, e.g. 0.01,0.1,0.3")
    e.add_argument("--out", required=True)
    e.set_defaults(fn=cmd_equilibrium)

    c = sub.add_parser("compare", help="compare two runs, or a run and an OpenSim reference CSV")
    c.add_argument("run")
    c.add_argument("other")
    c.add_argument("--plot", help="PNG with the signals overlaid")
    c.add_argument("--signals", nargs="*", help="column patterns to compare (default: all shared)")
    c.set_defaults(fn=cmd_compare)

    pl = sub.add_parser("plot", help="standard figures of a run (PNG)")
    pl.add_argument("run")
    pl.add_argument("--out", help="folder for the PNGs (default: the run folder)")
    pl.set_defaults(fn=cmd_plot)

    ts = sub.add_parser("tremor-sweep", help="tremor suppression against tremor frequency and controller")
    ts.add_argument("protocol")
    ts.add_argument("--frequencies", default="3:10:0.5", help="START:STOP:STEP in Hz (inclusive)")
    ts.add_argument("--controllers", help="comma-separated controllers (default: the protocol's variants)")
    ts.add_argument("--out", required=True, help="folder for sweep.csv and sweep.png")
    ts.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    ts.add_argument("--quiet", action="store_true")
    ts.set_defaults(fn=cmd_tremor_sweep)

    st = sub.add_parser("study", help="parameter-perturbation robustness study")
    st.add_argument("study")
    st.add_argument("--out", required=True)
    st.add_argument("--executor", default="local",
                    help="local | serial | dask | dask:dashboard | dask=tcp://HOST:8786 | dask=tls://HOST:8786 "
                    "(TLS certificates from Dask's config; docs/studies.md)")
    st.add_argument("--workers", type=int, default=None, help="processes (local) or workers (dask LocalCluster)")
    st.add_argument("--resume", action="store_true", help="skip runs already in DIR/runs.parquet")
    st.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    st.add_argument("--record-worst", type=int, default=0, metavar="K", help="record the worst K runs to Rerun")
    st.add_argument("--quiet", action="store_true")
    st.set_defaults(fn=cmd_study)

    sm = sub.add_parser(
        "stimulate", help="isometric force of a stimulation model under a constant pulse train (CSV, PNG)",
        usage="%(prog)s --model M --frequency-hz F --duration T [--pulse-width-us W | --intensity-ma I] "
              "[--fatigue] --out F.csv [--overwrite] [--plot]",
        description="Isometric force response of one stimulation model (muscles.stimulation, published default "
                    "parameters) to pulses at t = 0, 1/F, 2/F, ... while t < T. Writes a CSV sampled at 1 kHz: "
                    "time (s), force (N) and the model's states (Ding family: cn (-), f (N), a (N/s), tau1 (s), "
                    "km (-); veltink1992: a (-), mu (-)). Without --pulse-width-us / --intensity-ma a modulated "
                    "model gets its maximum (ding2007: 600 us; hmed2018: 130 mA; veltink1992: 60 mA, its "
                    "saturation current). See docs/stimulation.md.")
    sm.add_argument("--model", required=True, metavar="M", help="ding2003 | ding2007 | hmed2018 | veltink1992")
    sm.add_argument("--frequency-hz", required=True, metavar="F", help="pulse frequency (Hz), in (0, 1000]")
    sm.add_argument("--duration", required=True, metavar="T", help="train and record length (s), in (0, 3600]")
    sm.add_argument("--pulse-width-us", metavar="W",
                    help="pulse width (microseconds, 300 = 300 us), in (0, 1000]; ding2007 only")
    sm.add_argument("--intensity-ma", metavar="I",
                    help="pulse intensity / current (mA), in [0, 200]; hmed2018 and veltink1992 only")
    sm.add_argument("--fatigue", action="store_true", help="evolve the model's fatigue states")
    sm.add_argument("--out", required=True, metavar="F.csv", help="CSV to write (its folder is created)")
    sm.add_argument("--overwrite", action="store_true", help="replace an existing CSV (and PNG); refused without it")
    sm.add_argument("--plot", action="store_true", help="also write F.png: force against time (+ fatigue states)")
    sm.set_defaults(fn=cmd_stimulate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    _quiet_imports()
    parser = build_parser()
    args = parser.parse_args(argv)

    try:
        return int(args.fn(args) or 0)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_USAGE
    except UsageError as exc:
        print(f"fes-bench {args.command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last line of defence: a message, not a traceback
        if args.debug:
            raise
        kind = "simulation diverged" if isinstance(exc, SimulationDiverged) else type(exc).__name__
        print(f"fes-bench {args.command}: {kind}: {exc}\n(run with --debug for a traceback)", file=sys.stderr)
        return EXIT_FAILURE


def console_main() -> None:
    """The ``fes-bench`` console script: ``main``, then exit without the collector's final passes.

    ``gc.freeze()`` moves every live object (the whole imported NumPy/SciPy/numba/pandas stack)
    out of the collector's reach, so interpreter shutdown does not traverse it: about 0.5-1 s
    less per command on this machine. Everything the command wrote is closed by then.
    """
    import gc

    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    console_main()
