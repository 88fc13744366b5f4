"""Dask executor hardening: no HTTP from the local cluster, TLS to an existing scheduler.

The TLS tests make a throw-away CA and a certificate for 127.0.0.1 with the ``openssl`` CLI
(skipped without it), start a TLS-only ``LocalCluster`` and run a small study through
``run_study(executor="dask=tls://...")``: its rows must equal the serial executor's. A plain-TCP
client and a client whose certificate another CA signed must both be refused by that scheduler.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
from pathlib import Path

import dask
import distributed  # noqa: F401 - its config defaults before any dask.config.set (whose exit would drop them)
import pandas as pd
import psutil
import pytest
import yaml

from fes_bench.cli import main
from fes_bench.studies.execute import (VOLATILE_COLUMNS, DaskExecutor, dask_tls_problem, make_executor,
                                       parse_executor)
from fes_bench.studies.run import run_study
from fes_bench.studies.spec import load_study

from test_studies import BASE, STUDY as SMALL_STUDY  # the same base protocol and study

DASHBOARD_PORT = 8787

#: 4 patients x 2 controllers, 0.3 s runs: test_studies' study with two mass levels (its 1e7 N
#: half diverges within ms).
STUDY = {**SMALL_STUDY, "name": "tiny",
         "perturb": {**SMALL_STUDY["perturb"],
                     "bodies.r_ulna_radius_hand.mass": {"relative": [-0.2, 0.2], "levels": 2}},
         "summary": {"rank_by": "r_elbow_flex.all.rms_error_deg", "worst": 1}}

#: Every TLS key of Dask's config, unset (so the user's own Dask config cannot leak in).
NO_TLS = {"distributed.comm.require-encryption": None, "distributed.comm.tls.ca-file": None,
          **{f"distributed.comm.tls.{role}.{part}": None for role in ("client", "scheduler", "worker")
             for part in ("cert", "key")}}


def write_study(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(BASE))
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(STUDY, sort_keys=False))
    return path


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=list(VOLATILE_COLUMNS)).sort_values("run_id").reset_index(drop=True)


# ----------------------------------------------------------------------------- sockets
def _listening_ports(pid: int) -> set[int]:
    return {c.laddr.port for c in psutil.Process(pid).net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}


def _refused(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    except ConnectionRefusedError:
        return True
    return False


def _speaks_http(port: int) -> bool:
    """Whether 127.0.0.1:``port`` answers an HTTP request. A Dask comm speaks first (its handshake),
    so a port that sends bytes before the request is not HTTP and gets no garbage request."""
    with socket.create_connection(("127.0.0.1", port), timeout=2) as s:
        s.settimeout(0.5)
        try:
            return s.recv(5) == b"HTTP/"
        except socket.timeout:
            pass
        s.sendall(b"GET / HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
        s.settimeout(3.0)
        try:
            return s.recv(5) == b"HTTP/"
        except (socket.timeout, ConnectionError):
            return False


@pytest.fixture(scope="class")
def quiet_cluster():
    """The executor's local cluster (2 workers); whether 8787 was free before it started."""
    before = _listening_ports(os.getpid())
    free_before = _refused(DASHBOARD_PORT)
    with dask.config.set(NO_TLS):
        ex = make_executor("dask", workers=2)
    try:
        yield ex, before, free_before
    finally:
        ex.close()


class TestLocalDaskClusterServesNoHTTP:
    """distributed's LocalCluster(dashboard_address=None) still serves HTTP on 8787 and on every worker
    (measured with 2026.11); the executor's cluster listens for Dask comms only."""

    def test_its_sockets_serve_no_http(self, quiet_cluster):
        ex, before, _ = quiet_cluster
        scheduler = ex.cluster.scheduler
        assert "dashboard" not in scheduler.services and not hasattr(scheduler, "http_server")
        assert ex.cluster.dashboard_link == "" and "dashboard" not in ex.client.scheduler_info()["services"]
        info = ex.client.run(lambda dask_worker: (os.getpid(), sorted(dask_worker.services),
                                                  hasattr(dask_worker, "http_server")))
        assert len(info) == 2 and all(services == [] and not http for _, services, http in info.values())
        assert ex.cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        # every socket the cluster listens on: the scheduler's and nannies' (this process) and the workers'
        ports = _listening_ports(os.getpid()) - before
        for pid, _, _ in info.values():
            ports |= _listening_ports(pid)
        assert len(ports) >= 5  # scheduler, 2 nannies, 2 workers
        assert [p for p in sorted(ports) if _speaks_http(p)] == []

    def test_nothing_listens_on_the_dashboard_port(self, quiet_cluster):
        ex, _, free_before = quiet_cluster
        if not free_before:
            pytest.skip(f"127.0.0.1:{DASHBOARD_PORT} was already in use before the cluster started (not by it); "
                        "test_its_sockets_serve_no_http checks the cluster's own sockets")
        assert len(ex.client.scheduler_info()["workers"]) == 2  # the cluster is up
        assert _refused(DASHBOARD_PORT), f"something listens on {DASHBOARD_PORT} while the cluster is up"


def test_dashboard_only_when_asked_for_and_on_localhost():
    with dask.config.set(NO_TLS):
        ex = make_executor("dask:dashboard", workers=1)
    try:
        server = ex.cluster.scheduler.services["dashboard"]
        assert {c.laddr.ip for c in psutil.Process().net_connections(kind="inet")
                if c.status == psutil.CONN_LISTEN and c.laddr.port == server.port} == {"127.0.0.1"}
        assert ex.cluster.dashboard_link.startswith("http://127.0.0.1:")
        assert _speaks_http(server.port)
        info = ex.client.run(lambda dask_worker: sorted(dask_worker.services))
        assert list(info.values()) == [[]]  # the workers still serve nothing
    finally:
        ex.close()


# ----------------------------------------------------------------------------- executor specs
@pytest.mark.parametrize("spec", ["dask=ucx://127.0.0.1:8786", "dask=127.0.0.1:8786", "dask=tcp://127.0.0.1",
                                  "dask=tcp://:8786", "dask=inproc://x"])
def test_only_tcp_and_tls_scheduler_addresses(spec):
    with pytest.raises(ValueError, match="dask=tcp://HOST:PORT or dask=tls://HOST:PORT"):
        parse_executor(spec)
    assert parse_executor("dask=tcp://10.0.0.1:8786") == ("dask", "tcp://10.0.0.1:8786")
    with pytest.raises(ValueError, match="expected local, serial, dask, dask:dashboard"):
        parse_executor("ray")


def test_tls_without_certificates_is_refused_before_anything_runs(tmp_path, capsys):
    path = write_study(tmp_path / "in")
    with dask.config.set(NO_TLS):
        with pytest.raises(ValueError) as info:
            parse_executor("dask=tls://127.0.0.1:8786")
        for key in ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert",
                    "distributed.comm.tls.client.key"):
            assert key in str(info.value)
        assert main(["study", str(path), "--out", str(tmp_path / "out"), "--executor",
                     "dask=tls://127.0.0.1:8786", "--quiet"]) == 2
        assert "distributed.comm.tls.ca-file" in capsys.readouterr().err
        assert not (tmp_path / "out").exists()
        # a local cluster told to require encryption without certificates: refused as well
        with dask.config.set({"distributed.comm.require-encryption": True}):
            with pytest.raises(ValueError, match="require-encryption.*distributed.comm.tls.scheduler.cert"):
                parse_executor("dask")
    with dask.config.set({**NO_TLS, "distributed.comm.tls.ca-file": str(tmp_path / "nope.pem"),
                          "distributed.comm.tls.client.cert": str(tmp_path / "nope.crt")}):
        assert f"no such file {tmp_path / 'nope.pem'}" in dask_tls_problem(("client",))


# ----------------------------------------------------------------------------- TLS
def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def _make_ca(folder: Path, name: str) -> None:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{name}-ca.key", "-out", f"{name}-ca.crt", "-days", "2", "-subj", f"/CN={name} test CA",
             "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign",
             cwd=folder)


def _make_cert(folder: Path, ca: str, name: str) -> None:
    """``name.crt``/``name.key`` for 127.0.0.1, signed by ``ca``; usable by servers and clients."""
    (folder / f"{name}.ext").write_text("basicConstraints=CA:FALSE\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n"
                                        "keyUsage=digitalSignature,keyEncipherment\n"
                                        "extendedKeyUsage=serverAuth,clientAuth\n")
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", f"{name}.key",
             "-out", f"{name}.csr", "-subj", "/CN=127.0.0.1", cwd=folder)
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}-ca.crt", "-CAkey", f"{ca}-ca.key",
             "-CAcreateserial", "-out", f"{name}.crt", "-days", "2", "-extfile", f"{name}.ext", cwd=folder)


def _tls_config(folder: Path, ca: str, cert: str) -> dict:
    config = {"distributed.comm.require-encryption": True, "distributed.comm.tls.ca-file": str(folder / f"{ca}-ca.crt")}
    for role in ("scheduler", "worker", "client"):
        config[f"distributed.comm.tls.{role}.cert"] = str(folder / f"{cert}.crt")
        config[f"distributed.comm.tls.{role}.key"] = str(folder / f"{cert}.key")
    return config


@pytest.fixture(scope="module")
def certificates(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.skip("the openssl command is needed to make the test certificates")
    folder = tmp_path_factory.mktemp("tls")
    _make_ca(folder, "cluster")
    _make_cert(folder, "cluster", "node")
    _make_ca(folder, "other")
    _make_cert(folder, "other", "stranger")
    return folder


@pytest.fixture(scope="module")
def tls_cluster(certificates):
    """A TLS-only LocalCluster (2 worker processes) as someone else's scheduler would be."""
    from distributed import LocalCluster
    from distributed.security import Security

    config = _tls_config(certificates, "cluster", "node")
    with dask.config.set(config):
        # its (unwanted) HTTP server moved off 8787, not to disturb the test above
        cluster = LocalCluster(protocol="tls", security=Security(), n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR, env={"NUMBA_NUM_THREADS": "1"})
        try:
            yield cluster, config
        finally:
            cluster.close()


def test_study_over_tls_gives_the_serial_rows(tls_cluster, tmp_path):
    cluster, config = tls_cluster
    assert cluster.scheduler_address.startswith("tls://127.0.0.1:")
    study = load_study(write_study(tmp_path / "in"))
    serial = run_study(study, tmp_path / "serial", executor="serial", summarize=False)
    with dask.config.set(config):
        tls = run_study(study, tmp_path / "tls", executor=f"dask={cluster.scheduler_address}", summarize=False)
    table = pd.read_parquet(tmp_path / "tls" / "runs.parquet")
    assert len(table) == 8 and (table["status"] == "ok").sum() == 4 and (table["status"] == "diverged").sum() == 4
    pd.testing.assert_frame_equal(comparable(table), comparable(pd.read_parquet(tmp_path / "serial" / "runs.parquet")))
    pd.testing.assert_frame_equal(comparable(tls.table), comparable(serial.table))
    assert not table["worker"].str.endswith(f":{os.getpid()}").any()  # they ran on the cluster's workers


def test_tls_scheduler_refuses_plain_tcp_and_foreign_certificates(tls_cluster, certificates):
    from distributed import Client
    from distributed.security import Security

    cluster, config = tls_cluster
    hostport = cluster.scheduler_address.split("://", 1)[1]
    # a client that does not speak TLS: the scheduler drops it, no connection is made
    with dask.config.set(NO_TLS):
        with pytest.raises(OSError):  # distributed's CommClosedError: "Connection reset by peer"
            Client(f"tcp://{hostport}", security=Security(require_encryption=False), timeout=3)
    # TLS with a certificate signed by another CA: the scheduler does not trust it
    with dask.config.set(_tls_config(certificates, "other", "stranger")):
        assert dask_tls_problem(("client",)) is None  # well-formed files, just not trusted
        with pytest.raises(OSError, match="TLS certificate does not match"):
            Client(cluster.scheduler_address, security=Security(), timeout=3)
    # the cluster's own certificate works (and the executor uses Dask's config for it)
    with dask.config.set(config):
        ex = DaskExecutor(cluster.scheduler_address)
        try:
            assert len(ex.client.scheduler_info()["workers"]) == 2
        finally:
            ex.close()


def test_local_cluster_uses_tls_when_the_config_requires_it(certificates):
    """With ``distributed.comm.require-encryption`` the executor's own cluster talks TLS (a task is
    enough here: the study rows over TLS are compared above)."""
    with dask.config.set(_tls_config(certificates, "cluster", "node")):
        ex = make_executor("dask", workers=1)
        try:
            assert ex.cluster.scheduler_address.startswith("tls://127.0.0.1:")
            workers = ex.client.scheduler_info()["workers"]
            assert len(workers) == 1 and all(a.startswith("tls://127.0.0.1:") for a in workers)
            assert ex.client.submit(sum, [1, 2], pure=False).result(timeout=60) == 3
            assert "dashboard" not in ex.cluster.scheduler.services
        finally:
            ex.close()
