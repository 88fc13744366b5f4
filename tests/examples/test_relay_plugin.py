"""A controller from outside the package: the ``examples/fes_bench_relay`` plug-in.

Reference: issue 14 ("plug-ins from outside the package"). The example is pip-installed into
the test environment (its entry point in the ``fes_bench.controllers`` group is the only link
to fes-bench), then fes-bench, in fresh processes, lists it, validates a protocol naming it
(refusing a misspelt and a mistyped parameter with exit 2) and runs it. Uninstalled afterwards.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "fes_bench_relay"
PROTOCOL = EXAMPLE / "relay_elbow.yaml"


def fes_bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fes_bench.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def installed():
    pip = [sys.executable, "-m", "pip"]
    out = subprocess.run([*pip, "install", "--quiet", "--no-deps", str(EXAMPLE)], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    yield
    subprocess.run([*pip, "uninstall", "--quiet", "--yes", "fes-bench-relay"], capture_output=True, timeout=300)


def test_listed_validated_and_checked(installed) -> None:
    listed = fes_bench("list")
    assert listed.returncode == 0 and "relay" in listed.stdout and "example plug-in" in listed.stdout
    ok = fes_bench("validate", str(PROTOCOL))
    assert ok.returncode == 0, ok.stderr
    bad = fes_bench("validate", str(PROTOCOL), "--set", "controller.params.levle=0.1",
                    "--set", "controller.params.band=wide")
    assert bad.returncode == 2
    assert "controller.params.levle: unknown key; allowed: level, band, feedforward" in bad.stderr
    assert "controller.params.band: expected a number, got 'wide'" in bad.stderr


def test_runs_and_holds_the_elbow(installed, tmp_path) -> None:
    run = fes_bench("run", str(PROTOCOL), "--out", str(tmp_path), "--quiet")
    assert run.returncode == 0, run.stderr
    df = pd.read_parquet(tmp_path / "timeseries.parquet")
    cmd = df["command.r_elbow_flex"].to_numpy()
    # the relay's two levels only: feedforward 0.1 +- level 0.05 (and 0.1 before the first switch)
    assert set(pd.unique(cmd.round(12))) <= {0.05, 0.1, 0.15}
    assert {0.05, 0.15} <= set(pd.unique(cmd.round(12)))
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    # a relay limit cycle about 70 deg: measured 2.9 deg RMS after 1 s (4 s run); 2 s here
    assert metrics["r_elbow_flex"]["settled"]["rms_error_deg"] < 6.0
