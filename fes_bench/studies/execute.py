"""Running a study's protocols: the per-run worker function and the executors.

``run_task`` turns one ``RunTask`` (a plain protocol tree and its identifiers) into one row
of ``runs.parquet``: it builds the protocol (so the perturbed model is compiled from its
spec), runs it and flattens its metrics; a divergence or any other exception becomes a
failed row with its message instead of an exception. It is a pure function of the task, so
results are identical whichever executor ran them.

Executors yield lists of rows as runs finish:

- ``SerialExecutor``: in this process (tests, debugging);
- ``LocalExecutor``: a pool of worker processes on this machine, forked from a fork server
  that has loaded the simulation stack (``fes_bench.studies.preload``; ``spawn`` where there
  is no fork server; never a plain ``fork`` of the parent, whose numba threads would not
  survive it); a worker that dies loses only its runs in flight, which are retried once on a
  fresh worker before being recorded as failed;
- ``DaskExecutor``: a local ``dask.distributed`` cluster (processes, one thread each, on
  127.0.0.1, serving no HTTP unless ``dask:dashboard``) or an existing scheduler
  (``tcp://HOST:8786``, or ``tls://HOST:8786`` with the certificates of Dask's security
  configuration); the workers need fes-bench installed and the protocol's files at the same paths.

This module imports nothing heavy at the top: spawned workers import it first.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping, Sequence

#: Columns of every row, in order (then ``param.*``, then ``metric.*``).
ROW_COLUMNS = ("run_id", "sample", "controller", "controller_name", "status", "error", "seed", "study_seed",
               "wall_time_s", "cpu_time_s", "worker")
#: Columns that depend on where and how fast a run ran (not on its seed and parameters).
VOLATILE_COLUMNS = ("wall_time_s", "cpu_time_s", "worker")
STATUS_OK = "ok"
STATUS_DIVERGED = "diverged"
STATUS_ERROR = "error"


@dataclass(frozen=True)
class RunTask:
    """One run of a study: a complete protocol tree (perturbed, seeded) and its identifiers.

    Attributes:
        run_id: ``<sample>-<controller label>``, unique in the study.
        sample: index of the sampled patient.
        controller: controller label; ``controller_name`` its registered name.
        seed: the run's ``simulation.seed``; ``study_seed`` the study's.
        params: the sampled value of each parameter (relative changes as fractions).
        tree: the protocol as plain data.
        base_dir: folder that relative file paths in the protocol are resolved against.
        source: the base protocol file (for messages).
    """

    run_id: str
    sample: int
    controller: str
    controller_name: str
    seed: int
    study_seed: int
    params: Mapping[str, Any]
    tree: Mapping[str, Any]
    base_dir: str
    source: str


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "metric.") -> dict[str, Any]:
    """Nested metrics -> ``{"metric.a.b.c": value}``: numbers as float (None -> NaN), names as str."""
    out: dict[str, Any] = {}

    def walk(node: Any, name: str) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                walk(v, f"{name}.{k}" if name else str(k))
        elif node is None:
            out[prefix + name] = math.nan
        elif isinstance(node, str):
            out[prefix + name] = node
        elif isinstance(node, (bool, int, float)) or hasattr(node, "__float__") and not hasattr(node, "__len__"):
            out[prefix + name] = float(node)
        # arrays and lists (spectra) are not summary metrics: left out

    walk(metrics, "")
    return out


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _base_row(task: RunTask) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": task.run_id, "sample": task.sample, "controller": task.controller,
        "controller_name": task.controller_name, "status": STATUS_ERROR, "error": None, "seed": task.seed,
        "study_seed": task.study_seed, "wall_time_s": math.nan, "cpu_time_s": math.nan,
        "worker": _worker_name(),
    }
    row.update({f"param.{k}": v for k, v in task.params.items()})
    return row


def failed_row(task: RunTask, message: str, status: str = STATUS_ERROR) -> dict[str, Any]:
    row = _base_row(task)
    row["status"], row["error"] = status, message
    return row


def run_task(task: RunTask) -> dict[str, Any]:
    """Run one study run; never raises for a failing run (the row says why it failed)."""
    from pathlib import Path

    from fes_bench.run.load import protocol_from_tree
    from fes_bench.errors import SimulationDiverged
    from fes_bench.run.protocol_run import run_protocol
    from fes_bench.errors import ConfigError

    t0, c0 = time.perf_counter(), time.process_time()
    row = _base_row(task)
    try:
        protocol = protocol_from_tree(dict(task.tree), source=f"{task.source} [run {task.run_id}]",
                                      base=Path(task.base_dir))
        result = run_protocol(protocol)
        row.update(flatten_metrics(result.metrics))
        row["status"] = STATUS_OK
    except SimulationDiverged as exc:
        row["status"], row["error"] = STATUS_DIVERGED, str(exc)
    except ConfigError as exc:
        row["status"], row["error"] = STATUS_ERROR, f"invalid protocol: {exc}"
    except Exception as exc:  # noqa: BLE001 - a failing run is a result, the study goes on
        row["status"], row["error"] = STATUS_ERROR, f"{type(exc).__name__}: {exc}"
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - c0
    return row


def run_tasks(tasks: Sequence[RunTask]) -> list[dict[str, Any]]:
    """Rows of several tasks, in order (one message to a worker may carry several)."""
    return [run_task(t) for t in tasks]


# ----------------------------------------------------------------------------- executors
#: The ``--executor`` values, for messages.
EXECUTOR_FORMS = "local, serial, dask, dask:dashboard, dask=tcp://HOST:PORT or dask=tls://HOST:PORT"
#: Schemes of an existing Dask scheduler's address.
DASK_SCHEMES = ("tcp", "tls")


def parse_executor(spec: str) -> tuple[str, str | None]:
    """``local`` | ``serial`` | ``dask`` | ``dask:dashboard`` | ``dask=tcp://HOST:PORT`` |
    ``dask=tls://HOST:PORT`` -> (kind, address).

    Raises ``ValueError`` naming the allowed forms; for ``tls://`` (or a local ``dask`` cluster
    while Dask's config sets ``distributed.comm.require-encryption``) also when Dask's security
    configuration lacks the certificates (``dask_tls_problem``), so nothing starts without them.
    """
    if spec in ("local", "serial"):
        return spec, None
    if spec in ("dask", "dask:dashboard"):
        problem = _local_cluster_security_problem()
        if problem:
            raise ValueError(f"--executor {spec}: {problem}")
        return "dask", None
    if spec.startswith("dask="):
        address = spec[len("dask="):]
        scheme, sep, rest = address.partition("://")
        host, colon, port = rest.rpartition(":")
        if not sep or scheme not in DASK_SCHEMES or not colon or not host.strip("[]") or not port.isdigit():
            raise ValueError(f"--executor {spec}: expected dask=tcp://HOST:PORT or dask=tls://HOST:PORT "
                             f"(a Dask scheduler's address; other schemes are not supported)")
        if scheme == "tls":
            problem = dask_tls_problem(("client",))
            if problem:
                raise ValueError(f"--executor {spec}: {problem}")
        return "dask", address
    raise ValueError(f"--executor {spec!r}: expected {EXECUTOR_FORMS}")


def make_executor(spec: str, workers: int | None = None) -> "Executor":
    kind, address = parse_executor(spec)
    if kind == "serial":
        return SerialExecutor()
    if kind == "local":
        return LocalExecutor(workers)
    return DaskExecutor(address, workers, dashboard=spec == "dask:dashboard")


#: Dask config keys of the TLS files of each role (``DASK_DISTRIBUTED__COMM__TLS__CA_FILE`` etc.).
TLS_CONFIG_KEYS = {
    "ca": "distributed.comm.tls.ca-file",
    "client": ("distributed.comm.tls.client.cert", "distributed.comm.tls.client.key"),
    "scheduler": ("distributed.comm.tls.scheduler.cert", "distributed.comm.tls.scheduler.key"),
    "worker": ("distributed.comm.tls.worker.cert", "distributed.comm.tls.worker.key"),
}


def dask_tls_problem(roles: Sequence[str] = ("client",)) -> str | None:
    """Why Dask's security configuration cannot make TLS connections in ``roles``, or None.

    Reads ``distributed.comm.tls.*`` the way ``distributed.security.Security()`` does (Dask's
    YAML config, e.g. ``~/.config/dask/distributed.yaml``, or ``DASK_DISTRIBUTED__COMM__TLS__...``
    environment variables): a CA file and, for each role, a certificate (its key in the
    certificate file or in ``.key``) that exist and load.
    """
    import ssl

    import dask

    missing: list[str] = []
    ca = dask.config.get(TLS_CONFIG_KEYS["ca"], None)
    if not ca:
        missing.append(TLS_CONFIG_KEYS["ca"])
    for role in roles:
        cert_key, key_key = TLS_CONFIG_KEYS[role]
        if not dask.config.get(cert_key, None):
            missing.append(f"{cert_key} (and {key_key} unless the key is in the cert file)")
    if missing:
        return ("TLS needs certificates from Dask's security configuration; set " + ", ".join(missing)
                + " in ~/.config/dask/distributed.yaml or as DASK_DISTRIBUTED__COMM__TLS__... environment "
                "variables (docs/studies.md, Dask security)")
    from distributed.security import Security

    security = Security()
    for role in roles:
        cert_key, key_key = TLS_CONFIG_KEYS[role]
        for key in (TLS_CONFIG_KEYS["ca"], cert_key, key_key):
            value = dask.config.get(key, None)
            if value and "\n" not in str(value) and not os.path.isfile(str(value)):
                return f"{key}: no such file {value}"
        try:
            security.get_connection_args(role)
        except (OSError, ssl.SSLError, ValueError) as exc:
            return (f"the TLS files of {', '.join((TLS_CONFIG_KEYS['ca'], cert_key, key_key))} do not load: "
                    f"{exc}")
    return None


def _local_cluster_security_problem() -> str | None:
    """A local Dask cluster follows ``distributed.comm.require-encryption``: TLS needs every role's files."""
    import dask

    if not dask.config.get("distributed.comm.require-encryption", None):
        return None
    problem = dask_tls_problem(("scheduler", "worker", "client"))
    return problem and f"distributed.comm.require-encryption is set: {problem}"


class Executor:
    """Runs tasks and yields lists of finished rows; ``should_stop`` ends it early."""

    def run(self, tasks: Sequence[RunTask], should_stop: Callable[[], bool] | None = None
            ) -> Iterator[list[dict[str, Any]]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def batches(tasks: Sequence[RunTask], size: int) -> list[list[RunTask]]:
    """Tasks in groups of at most ``size``, in order (one group per message to a worker)."""
    return [list(tasks[i:i + size]) for i in range(0, len(tasks), size)]


class SerialExecutor(Executor):
    """Every run in this process, one after the other."""

    def run(self, tasks: Sequence[RunTask], should_stop: Callable[[], bool] | None = None
            ) -> Iterator[list[dict[str, Any]]]:
        for t in tasks:
            if should_stop is not None and should_stop():
                return
            yield [run_task(t)]


@dataclass
class _Worker:
    process: Any
    conn: Any
    queue: collections.deque = field(default_factory=collections.deque)  # groups sent, oldest running
    ready: bool = False  # imports done: a death from now on is blamed on the running group


_READY = "ready"


def _worker_main(conn: Any) -> None:
    """A worker: receive task groups, send back their rows, until told to stop."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what an interrupt stops
    # The simulation stack and its compiled kernels before the first task (already there in a
    # worker forked from the preloaded fork server; a spawned worker loads them now).
    import fes_bench.studies.preload  # noqa: F401

    try:
        conn.send(_READY)
        while True:
            group = conn.recv()
            if group is None:
                return
            try:
                rows = run_tasks(group)
            except Exception as exc:  # noqa: BLE001 - report, never die silently
                rows = [failed_row(t, f"worker error: {type(exc).__name__}: {exc}") for t in group]
            conn.send(rows)
    except (EOFError, OSError):  # the parent is gone
        return


class WorkerStartError(RuntimeError):
    """Study worker processes keep dying before they are ready."""


class LocalExecutor(Executor):
    """A pool of worker processes on this machine, one run (or group of runs) at a time each.

    Each worker holds at most ``depth`` task groups (one running, the next queued), so a
    crash or an interrupt loses at most ``workers * depth`` groups, never a recorded row. A
    worker that dies is replaced; the group it was running is retried once, then recorded as
    failed. The workers' imports overlap with the parent's preparation: the fork server (or, with
    ``spawn``, the workers themselves) starts at construction.
    """

    #: Consecutive deaths before ``ready`` after which the pool gives up.
    MAX_START_FAILURES = 3

    def __init__(self, workers: int | None = None, depth: int = 2, group_size: int = 1) -> None:
        import multiprocessing

        self.n = max(1, workers or os.cpu_count() or 1)
        self.depth = depth
        self.group_size = group_size
        self._start_failures = 0
        self._workers: list[_Worker] = []
        if "forkserver" in multiprocessing.get_all_start_methods():
            # Workers fork from a server that imports the stack and loads the kernels while the
            # parent prepares the study; they are forked at the first ``run`` (a fork waits for
            # the server to be ready).
            from multiprocessing import forkserver

            self._ctx = multiprocessing.get_context("forkserver")
            self._ctx.set_forkserver_preload(["fes_bench.studies.preload"])
            with self._worker_environment():
                forkserver.ensure_running()
        else:
            self._ctx = multiprocessing.get_context("spawn")
            self._workers = [self._start() for _ in range(self.n)]

    #: Environment of the workers: one run per process, so no numba thread pools competing.
    WORKER_ENVIRONMENT = {"NUMBA_NUM_THREADS": "1"}

    @contextlib.contextmanager
    def _worker_environment(self) -> Iterator[None]:
        """``WORKER_ENVIRONMENT`` set while a worker (or the fork server) starts: it inherits it."""
        saved = {k: os.environ.get(k) for k in self.WORKER_ENVIRONMENT}
        os.environ.update(self.WORKER_ENVIRONMENT)
        try:
            yield
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def _start(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        with self._worker_environment():
            proc = self._ctx.Process(target=_worker_main, args=(child,), daemon=True, name="fes-bench-study-worker")
            proc.start()
        child.close()
        return _Worker(proc, parent)

    def run(self, tasks: Sequence[RunTask], should_stop: Callable[[], bool] | None = None
            ) -> Iterator[list[dict[str, Any]]]:
        from multiprocessing.connection import wait

        groups = collections.deque(batches(tasks, self.group_size))
        attempts: collections.Counter = collections.Counter()
        if not self._workers:
            self._workers = [self._start() for _ in range(self.n)]

        def feed(w: _Worker) -> None:
            while groups and len(w.queue) < self.depth:
                g = groups.popleft()
                w.queue.append(g)
                try:
                    w.conn.send(g)
                except OSError:  # the worker died: its sentinel reports it
                    return

        while groups or any(w.queue for w in self._workers):
            if should_stop is not None and should_stop():
                return
            for w in self._workers:  # idle ones: at the start, and replacements of dead workers
                feed(w)
            busy = [w for w in self._workers if w.queue]
            if not wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=0.25):
                continue
            rows: list[dict[str, Any]] = []
            for i, w in enumerate(list(self._workers)):
                if not w.queue:
                    continue
                try:
                    while w.queue and w.conn.poll():
                        msg = w.conn.recv()
                        if msg == _READY:
                            w.ready = True
                            self._start_failures = 0
                            continue
                        rows += msg
                        w.queue.popleft()
                except (EOFError, OSError):
                    pass
                if w.queue and not w.process.is_alive():
                    w.process.join()
                    rows += self._replace(i, groups, attempts)
                    continue
                feed(w)
            if rows:
                yield rows

    def _replace(self, i: int, groups: collections.deque, attempts: collections.Counter) -> list[dict[str, Any]]:
        """Worker ``i`` died with groups in flight: requeue them (the running one once) on a new worker."""
        w = self._workers[i]
        code = w.process.exitcode
        rows: list[dict[str, Any]] = []
        inflight = list(w.queue)
        if w.ready:
            running = inflight.pop(0)
            key = tuple(t.run_id for t in running)
            attempts[key] += 1
            if attempts[key] >= 2:
                rows = [failed_row(t, f"worker process died twice running this run (exit code {code})")
                        for t in running]
            else:
                inflight.insert(0, running)
        else:
            self._start_failures += 1
            if self._start_failures >= self.MAX_START_FAILURES:
                raise WorkerStartError(f"study worker processes exit before they are ready (exit code {code}); "
                                       "--executor serial runs in this process and shows the error")
        groups.extendleft(reversed(inflight))
        w.conn.close()
        self._workers[i] = self._start()
        return rows

    def close(self) -> None:
        """Stop the workers: idle ones are asked to exit, busy ones (an interrupt) terminated."""
        for w in self._workers:
            if not w.queue:
                try:
                    w.conn.send(None)
                except OSError:
                    pass
        deadline = time.monotonic() + 0.5
        for w in self._workers:
            if not w.queue:
                w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():  # runs in flight (lost by design) or a slow interpreter exit
                w.process.terminate()
                w.process.join(2.0)
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
            w.conn.close()
        self._workers = []


class DaskExecutor(Executor):
    """Tasks on a ``dask.distributed`` cluster: a new local cluster or an existing scheduler.

    The local cluster (a scheduler in this process, ``workers`` worker processes with one thread
    each, all on 127.0.0.1) serves no HTTP at all unless ``dashboard`` (then the scheduler's
    dashboard on 127.0.0.1:8787, or another free port): Dask's own ``LocalCluster`` starts an HTTP
    server on the scheduler (8787) and on every worker even with ``dashboard_address=None``, so
    this one is a ``SpecCluster`` of ``QuietScheduler`` and nannies of ``QuietWorker``. Its
    connections use TLS when Dask's config sets ``distributed.comm.require-encryption`` (with the
    certificates of ``distributed.comm.tls.*``). An existing scheduler (``tcp://`` or ``tls://``)
    is reached with the security of Dask's config (``distributed.security.Security()``).
    """

    def __init__(self, address: str | None = None, workers: int | None = None, group_size: int = 1,
                 dashboard: bool = False) -> None:
        from distributed import Client
        from distributed.security import Security

        self.group_size = group_size
        self.cluster = None
        if address is None:
            problem = _local_cluster_security_problem()
            if problem:
                raise ValueError(problem)
            self.cluster = _local_cluster(max(1, workers or os.cpu_count() or 1), dashboard)
            self.client = Client(self.cluster)
            if dashboard:
                import sys

                print(f"Dask dashboard: {self.cluster.dashboard_link}", file=sys.stderr)
        else:
            if address.startswith("tls://"):
                problem = dask_tls_problem(("client",))
                if problem:
                    raise ValueError(f"{address}: {problem}")
            self.client = Client(address, timeout=30, security=Security())

    def run(self, tasks: Sequence[RunTask], should_stop: Callable[[], bool] | None = None
            ) -> Iterator[list[dict[str, Any]]]:
        import uuid

        from distributed import wait

        token = uuid.uuid4().hex[:8]
        groups = batches(tasks, self.group_size)
        futures = {self.client.submit(run_tasks, g, key=f"fes-bench-study-{g[0].run_id}-{token}", pure=False): g
                   for g in groups}
        pending = set(futures)
        try:
            while pending:
                if should_stop is not None and should_stop():
                    return
                try:
                    done, _ = wait(list(pending), timeout=0.25, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                rows: list[dict[str, Any]] = []
                for f in done:
                    pending.discard(f)
                    try:
                        rows += f.result()
                    except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: recorded, the study goes on
                        rows += [failed_row(t, f"dask: {type(exc).__name__}: {exc}") for t in futures[f]]
                if rows:
                    yield rows
        finally:
            if pending:
                self.client.cancel(list(pending))

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


# ----------------------------------------------------------------------------- the local Dask cluster
#: Environment of the Dask worker processes (as for ``LocalExecutor``).
DASK_WORKER_ENVIRONMENT = {"NUMBA_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
_QUIET = ("QuietScheduler", "QuietWorker")


def _quiet_classes() -> tuple[type, type]:
    """``QuietScheduler``, ``QuietWorker``: Dask's scheduler and worker without their HTTP servers.

    In distributed 2026.11 ``Scheduler`` and ``Worker`` always listen for HTTP (the scheduler on
    8787, or a free port when it is taken; each worker on a free port), whatever ``dashboard`` or
    ``dashboard_address`` say: those choose only whether the Bokeh pages are added to the
    Prometheus, health, info and proxy routes (``distributed.*.http.routes``), and an empty
    route list still leaves a listening HTTP server. These subclasses start none. Built on first
    use (this module imports nothing heavy at the top) and reachable as module attributes, so
    a worker class pickled into a nanny's worker process is found there.
    """
    g = globals()
    if _QUIET[0] not in g:
        from distributed import Scheduler, Worker

        def start_http_server(self: Any, routes: Any, dashboard_address: Any, default_port: int = 0,
                              ssl_options: Any = None) -> None:
            """No HTTP server: nothing listens for HTTP, ``services`` has no ``dashboard``."""

        for name, base in zip(_QUIET, (Scheduler, Worker)):
            cls = type(name, (base,), {"start_http_server": start_http_server, "__module__": __name__,
                                       "__doc__": f"A Dask {base.__name__.lower()} that serves no HTTP."})
            g[name] = cls
    return g[_QUIET[0]], g[_QUIET[1]]


def __getattr__(name: str) -> Any:
    if name in _QUIET:
        return dict(zip(_QUIET, _quiet_classes()))[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _local_cluster(n_workers: int, dashboard: bool = False) -> Any:
    """A Dask cluster on 127.0.0.1: this process's scheduler, ``n_workers`` nanny-watched processes
    with one thread each; no HTTP unless ``dashboard`` (the scheduler's, on 127.0.0.1:8787 or a
    free port); TLS when Dask's config requires encryption."""
    import logging

    from distributed import Nanny, Scheduler, SpecCluster
    from distributed.security import Security
    from distributed.system import MEMORY_LIMIT

    quiet_scheduler, quiet_worker = _quiet_classes()
    security = Security()
    protocol = "tls://" if security.require_encryption else "tcp://"
    host = "127.0.0.1"
    scheduler_options: dict[str, Any] = {"host": host, "port": 0, "protocol": protocol, "security": security,
                                         "dashboard": dashboard, "dashboard_address": f"{host}:8787" if dashboard
                                         else None}
    worker_options = {"host": host, "protocol": protocol, "security": security, "nthreads": 1,
                      "worker_class": quiet_worker, "dashboard": False, "dashboard_address": None,
                      "silence_logs": logging.ERROR, "env": dict(DASK_WORKER_ENVIRONMENT),
                      "memory_limit": MEMORY_LIMIT // n_workers}  # LocalCluster's share
    worker = {"cls": Nanny, "options": worker_options}
    return SpecCluster(scheduler={"cls": Scheduler if dashboard else quiet_scheduler, "options": scheduler_options},
                       workers={i: worker for i in range(n_workers)}, worker=worker, security=security,
                       silence_logs=logging.ERROR, name="fes-bench")
