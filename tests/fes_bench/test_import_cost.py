"""What a command imports (issue 17, bar 5: the main job's start-up): the command line imports
nothing heavy, and loading a protocol never imports the filters and optimisers of SciPy
(``scipy.signal`` alone costs ~2 s here), which only the run and its metrics use."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def imported_after(code: str) -> set[str]:
    script = (f"import sys; sys.path.insert(0, {str(ROOT)!r})\n{code}\n"
              "import json; print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_the_command_line_imports_nothing_heavy() -> None:
    mods = imported_after("import fes_bench.cli")
    assert not {"numba", "scipy", "pandas", "mujoco", "dm_control", "pyarrow"} & mods


def test_loading_a_protocol_imports_no_scipy_filters_or_optimisers() -> None:
    mods = imported_after("from fes_bench.cli import main\n"
                          "assert main(['validate', 'protocols/tremor_postural_elbow.yaml']) == 0")
    assert "fes_bench.drives.tremor" in mods and "fes_bench.controllers.lti" in mods  # they use SciPy when they run
    assert not {"scipy.signal", "scipy.optimize", "scipy.stats", "pandas"} & mods
