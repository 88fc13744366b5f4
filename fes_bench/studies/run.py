"""Running a study: every (sample, controller) on an executor, rows written as runs finish.

``run_study`` runs the tasks of a ``fes_bench.studies.spec.Study`` not yet in ``DIR/runs.parquet``
(``fes_bench.studies.store``) on an executor (``fes_bench.studies.execute``) and writes
``DIR/summary.md`` (``fes_bench.studies.summary``); ``run_study_cli`` is ``fes-bench study``.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from fes_bench.studies.execute import make_executor, parse_executor
from fes_bench.studies.spec import Study, load_study
from fes_bench.studies.store import RunStore, StudyMismatch

# ----------------------------------------------------------------------------- running
@dataclass
class StudyOutcome:
    """What ``run_study`` did: the runs table, counts and the summary text."""

    folder: Path
    table: Any
    ran: int
    skipped: int
    summary: str
    wall_time_s: float
    interrupted: bool = False


def code_fingerprint() -> str:
    """A hash of the simulation packages' sources (``muscles``, ``arm_models``, ``fes_bench``)."""
    import arm_models
    import muscles

    h = hashlib.sha256()
    fes_bench_root = Path(__file__).resolve().parents[1]  # this package's parent, the whole fes_bench
    for root in (Path(muscles.__file__).parent, Path(arm_models.__file__).parent, fes_bench_root):
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def run_study(study: Study, out: str | Path, executor: Any = "local", workers: int | None = None,
              resume: bool = False, progress: bool = False, should_stop: Callable[[], bool] | None = None,
              summarize: bool = True) -> StudyOutcome:
    """Run every (sample, controller) of ``study`` not yet in ``out/runs.parquet``.

    ``executor`` is ``local``, ``serial``, ``dask``, ``dask=tcp://HOST:8786`` or an executor
    object (``fes_bench.studies.execute``). Rows are appended as runs finish; a run that raises
    or diverges is recorded as failed with its message. Without ``resume`` the folder must
    not hold runs yet; with it, finished run ids are skipped (the study must be the same).
    ``should_stop`` is polled while waiting: when true, the study stops, keeping every
    finished run (``interrupted`` is then set).
    """
    t0 = time.perf_counter()
    folder = Path(out)
    with _FolderLock(folder):
        return _run_study_locked(study, folder, executor, workers, resume, progress, should_stop, summarize, t0)


class _FolderLock:
    """An exclusive lock on a study folder for the study's lifetime (``DIR/.study.lock``): a second
    study writing to the same folder is refused with the holder named, so no run is lost to two
    writers. POSIX ``flock``: released by the system if the holder dies."""

    def __init__(self, folder: Path):
        self.path = folder / ".study.lock"
        self.fh: Any = None

    def __enter__(self) -> "_FolderLock":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        except OSError as exc:
            raise StudyMismatch(f"{self.path.parent}: cannot write the study folder: {exc.strerror or exc}") from None
        try:
            self.fh = open(self.path, "a+")
        except OSError as exc:
            raise StudyMismatch(f"{self.path.parent}: cannot write the study folder: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.seek(0)
            holder = self.fh.read().strip() or "another process"
            self.fh.close()
            self.fh = None
            raise StudyMismatch(f"{self.path.parent} is in use by another study ({holder[:200]}); wait for it to "
                                "finish or choose another --out") from None
        import os
        import socket

        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        self.fh.flush()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.fh is not None:
            self.fh.close()  # releases the lock


def _run_study_locked(study: Study, folder: Path, executor: Any, workers: int | None, resume: bool, progress: bool,
                      should_stop: Callable[[], bool] | None, summarize: bool, t0: float) -> StudyOutcome:
    tasks = study.tasks()
    fingerprint = study.fingerprint(tasks)
    store = RunStore(folder, param_types={d.name: ("string" if d.categorical else "float64") for d in study.dimensions})
    meta_path = folder / "study.json"
    existing = store.run_ids()
    if existing and not resume:
        raise StudyMismatch(f"{store.path} already holds {len(existing)} runs; pass --resume to continue "
                            "that study or choose another --out")
    code = code_fingerprint()
    if resume and meta_path.is_file():
        old_meta = json.loads(meta_path.read_text())
        if old_meta.get("fingerprint") != fingerprint:
            raise StudyMismatch(f"{folder} holds runs of a different study (the study file, its --set values or "
                                "the base protocol changed); choose another --out")
        if existing and old_meta.get("code") != code:
            print(f"warning: the simulation code changed since the runs in {folder} were recorded; resumed runs "
                  "may not be comparable with them", file=sys.stderr)
    elif resume and existing:
        raise StudyMismatch(f"{folder} has runs but no study.json; cannot check they belong to this study")
    folder.mkdir(parents=True, exist_ok=True)
    meta = study.describe() | {"fingerprint": fingerprint, "code": code, "tasks": len(tasks)}
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    pending = [t for t in tasks if t.run_id not in existing]
    skipped = len(tasks) - len(pending)
    interrupted = False
    bar = None
    if progress and pending:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=skipped, desc=study.name, unit="run", file=sys.stderr,
                   dynamic_ncols=True)
    ran = 0
    ex = make_executor(executor, workers) if isinstance(executor, str) else executor
    try:
        if pending:
            for rows in ex.run(pending, should_stop=should_stop):
                store.append(rows)
                ran += len(rows)
                if bar is not None:
                    bar.update(len(rows))
                    failed = store.failed_count()
                    if failed:
                        bar.set_postfix(failed=failed, refresh=False)
            interrupted = ran < len(pending)
    finally:
        if isinstance(executor, str):
            ex.close()
        if bar is not None:
            bar.close()
    if not interrupted:
        store.compact()
    table = store.read()
    text = ""
    if summarize and not interrupted:
        from fes_bench.studies.summary import write_summary

        text = write_summary(study, table, folder)
    return StudyOutcome(folder=folder, table=table, ran=ran, skipped=skipped, summary=text,
                        wall_time_s=time.perf_counter() - t0, interrupted=interrupted)


def run_study_cli(args: Any) -> int:
    """``fes-bench study S.yaml --out DIR [--executor ...] [--workers N] [--resume] ...``."""
    import signal
    import threading

    from fes_bench.errors import UsageError

    try:
        parse_executor(args.executor)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if args.record_worst < 0:
        raise UsageError(f"--record-worst {args.record_worst}: must be >= 0")
    # Start the workers first: they import the simulation stack while the study is checked.
    ex = make_executor(args.executor, args.workers)
    stop = threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():
        def on_sigint(signum: int, frame: Any) -> None:
            if stop.is_set():
                raise KeyboardInterrupt
            stop.set()

        previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        study = load_study(args.study, args.set)
        show = sys.stderr.isatty() and not args.quiet
        outcome = run_study(study, args.out, executor=ex, resume=args.resume, progress=show,
                            should_stop=stop.is_set)
    except StudyMismatch as exc:
        raise UsageError(str(exc)) from None
    finally:
        ex.close()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if outcome.interrupted:
        n = len(outcome.table)
        print(f"{study.name}: stopped; {n} of {len(study.tasks())} runs are recorded in "
              f"{outcome.folder / 'runs.parquet'} (fes-bench study ... --resume continues)", file=sys.stderr)
        raise KeyboardInterrupt
    if not args.quiet:
        print(outcome.summary)
        print(f"{study.name}: {outcome.ran} runs in {outcome.wall_time_s:.1f} s ({outcome.skipped} already done) "
              f"-> {outcome.folder}")
    if args.record_worst:
        from fes_bench.studies.summary import record_worst

        for line in record_worst(study, outcome.table, outcome.folder, args.record_worst):
            print(line)
    return 0
