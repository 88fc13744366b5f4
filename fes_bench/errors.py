"""The errors every layer may raise (the bottom of the house: imports nothing of fes_bench).

* ``ConfigError``: problems in a protocol or study file (or a ``--set``), each with its key path;
  the CLI prints it and exits 2.
* ``UsageError``: other bad input on the command line or in a file; exit 2 with its message.
* ``SimulationDiverged``: the physics left its valid range; the message names time and state.
"""

from __future__ import annotations

from typing import Sequence


class ConfigError(ValueError):
    """One or more problems in a configuration file, each with its key path."""

    def __init__(self, source: str, problems: Sequence[tuple[str, str]]):
        self.source = source
        self.problems = list(problems)
        lines = [f"{source}: {path or '<top>'}: {msg}" for path, msg in self.problems]
        super().__init__("\n".join(lines))


class UsageError(Exception):
    """Bad input on the command line or in a file: exit code 2 with this message."""


class SimulationDiverged(RuntimeError):
    """The simulation left the physical range; the message names time and state."""

    def __init__(self, time: float, what: str):
        self.time = time
        self.what = what
        super().__init__(f"simulation diverged at t = {time:.6g} s: {what}")
