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
        self.problems = [(_short(path), _short(msg)) for path, msg in problems]
        lines = [f"{source}: {path or '<top>'}: {msg}" for path, msg in self.problems[:MAX_PROBLEMS]]
        if len(self.problems) > MAX_PROBLEMS:
            lines.append(f"{source}: ... and {len(self.problems) - MAX_PROBLEMS} more problems")
        super().__init__("\n".join(lines))


#: Longest key path or message printed (characters); a value quoted in a message is cut first.
MAX_MESSAGE = 300
#: Most problems printed for one file.
MAX_PROBLEMS = 50


def _short(text: str) -> str:
    text = str(text)
    if len(text) <= MAX_MESSAGE:
        return text
    return f"{text[:MAX_MESSAGE - 40]}... ({len(text):,} characters, cut)"


class UsageError(Exception):
    """Bad input on the command line or in a file: exit code 2 with this message."""


class SimulationDiverged(RuntimeError):
    """The simulation left the physical range; the message names time and state."""

    def __init__(self, time: float, what: str):
        self.time = time
        self.what = what
        super().__init__(f"simulation diverged at t = {time:.6g} s: {what}")
