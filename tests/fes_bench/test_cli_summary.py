"""The run summary reports the loop's real-time factor apart from set-up and compile time
(issue 17: "10 s simulated in 39.2 s (24x real time)" contradicted itself)."""

from __future__ import annotations

import re
from pathlib import Path

from fes_bench.cli import main

PID = Path(__file__).resolve().parents[2] / "protocols" / "pid_elbow_sine.yaml"


def test_summary_line_separates_the_loop_from_the_set_up(tmp_path, capsys) -> None:
    assert main(["run", str(PID), "--set", "simulation.duration=0.5", "--out", str(tmp_path / "r")]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    m = re.match(r"pid_elbow_sine: 0\.5 s simulated at (\d+)x real time \(loop ([\d.e-]+) s\); "
                 r"set-up and compile ([\d.e-]+) s; ([\d.e-]+) s in all -> ", line)
    assert m, line
    rtf, loop, setup, total = (float(g) for g in m.groups())
    assert abs(rtf - 0.5 / loop) <= max(1.0, 0.05 * rtf)  # the factor is the loop's, rounded
    assert loop + setup <= total * 1.05 + 0.01
