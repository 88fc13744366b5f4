"""One compiled specialisation per kernel on the main job's path, and nothing it does not use
(issue 17, bar 5: a cold start compiles every specialisation, ~20 s for the predictor's kernel
alone here).

The Python loop's first period and the compiled loop call the same kernels; a flag passed as a
literal from compiled code (``True`` rather than a run-time bool) would type the call differently
and compile the kernel a second time. Run in a fresh process: the signatures are per process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]

SCRIPT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from fes_bench.controllers.arm_canceller import arm_canceller_kernel
from fes_bench.controllers.asmc import asmc_chain_kernel, asmc_torque_kernel
from fes_bench.controllers.pid import pid_kernel
from fes_bench.controllers.predictor import predictor_kernel
from fes_bench.plant.engine import advance_steps
from fes_bench.run import compiled_loops as loops
from fes_bench.run.kernels import combine_advance
from fes_bench.run.load import load_protocol
from fes_bench.run.protocol_run import run_protocol

for variant in (None, "pid"):
    protocol = load_protocol(sys.argv[1] + "/protocols/tremor_postural_elbow.yaml", ["simulation.duration=0.2"], variant)
    run_protocol(protocol)  # the first period on the Python path, the others in the compiled loop; the twin
print(json.dumps({k.__name__: [str(s) for s in k.signatures]
                  for k in (predictor_kernel, pid_kernel, combine_advance, advance_steps, arm_canceller_kernel,
                            asmc_chain_kernel, asmc_torque_kernel, loops.predictor_periods, loops.pid_periods,
                            loops.arm_canceller_periods, loops.asmc_periods, loops.asmc_torque_periods)}))
"""


def test_the_compiled_loop_reuses_the_python_paths_specialisations() -> None:
    """In a fresh process, the predictor and the PID runs (each with its twin) compile one
    specialisation of each kernel they use, the same the Python path's first period compiled, and
    their own controller's loop once; no other controller's kernel or loop is compiled (each loop
    inlines the one body with its kernel's branch alone: a cold start compiles only what the run
    uses)."""
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(ROOT)], capture_output=True, text=True, cwd=ROOT,
                         timeout=1200, env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0, out.stderr
    signatures = json.loads(out.stdout.strip().splitlines()[-1])
    used = ("predictor_kernel", "pid_kernel", "combine_advance", "advance_steps", "predictor_periods", "pid_periods")
    assert {name: len(s) for name, s in signatures.items()} == {name: int(name in used) for name in signatures}, signatures
    assert all("Literal" not in s for sigs in signatures.values() for s in sigs), signatures


def test_kernels_compiled_during_the_loop_count_as_set_up(monkeypatch) -> None:
    """A kernel compiled (or loaded) inside the loop -- the first period's, on a cold cache --
    is set-up in the run's info, not simulation: the real-time factor is the loop's own. Timed by
    a fake clock: numba's compiler lock held for 100 "seconds" during the first period."""
    from numba.core import event

    from fes_bench.controllers.pid import PID
    from fes_bench.run import runner
    from fes_bench.run.load import load_protocol
    from fes_bench.run.protocol_run import run_protocol

    class Clock:
        now = 0.0

        def perf_counter(self) -> float:
            self.now += 1e-6
            return self.now

    clock = Clock()
    compute = PID.compute

    def compiling_compute(self, obs, ref):
        if not getattr(self, "_compiled_once", False):
            self._compiled_once = True
            event.start_event("numba:compiler_lock")
            clock.now += 100.0
            event.end_event("numba:compiler_lock")
        return compute(self, obs, ref)

    monkeypatch.setattr(runner, "time", clock)
    monkeypatch.setattr(PID, "compute", compiling_compute)
    protocol = load_protocol(ROOT / "protocols" / "tremor_postural_elbow.yaml", ["simulation.duration=0.05"], "pid")
    info = run_protocol(protocol).info
    assert info["setup_time_s"] >= 100.0
    assert info["simulation_wall_time_s"] < 1.0
    assert info["real_time_factor"] > 0.05
