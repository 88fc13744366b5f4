"""``fes-bench validate`` on a 5 MB protocol against parsing it once (issue 15, bar 5).

Two generated 5 MB protocols, both derived from ``protocols/pid_elbow_sine.yaml``:

* ``steps``: the elbow reference is a ``steps`` signal of ~250,000 levels (a recorded motion
  pasted inline);
* ``variants``: ~20,000 variants, each a PID controller block with its own gain (a generated sweep).

For each, in one run and side by side (the machine is noisy), best and median of ``--repeats``:
PyYAML's safe load with libyaml's C parser (the fastest "parsing it once"), ``yaml.safe_load``
itself (PyYAML's pure-Python parser, what the loader used before; one repeat: it is ~8x slower), the project's strict parser
(``parse_yaml``: duplicate keys, YAML 1.2 floats, alias-expansion count) and the whole
``fes-bench validate`` (read, parse, convert, check every variant), in process.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fes_bench.cli import main  # noqa: E402
from fes_bench.protocol.yaml_io import parse_yaml  # noqa: E402

#: PyYAML's fastest safe loader (libyaml's when built with it), what ``yaml.safe_load`` would be at best.
SAFE = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
BASE = ROOT / "protocols" / "pid_elbow_sine.yaml"
TARGET_BYTES = 5_000_000


def steps_protocol() -> str:
    tree = yaml.safe_load(BASE.read_text())
    n = 1
    while True:
        times = [round(0.0001 * i, 4) for i in range(n)]
        values = [round(0.5 + 0.001 * (i % 500), 3) for i in range(n)]
        tree["reference"]["r_elbow_flex"]["signal"] = {"steps": {"times": times, "values": values}}
        text = yaml.safe_dump(tree, default_flow_style=None, width=120)
        if len(text) >= TARGET_BYTES:
            return text
        n = int(n * TARGET_BYTES / len(text)) + 1


def variants_protocol() -> str:
    tree = yaml.safe_load(BASE.read_text())
    controller = tree["controller"]

    def variant(i: int) -> dict:
        return {"controller": {**controller, "params": {**controller["params"], "kp": round(1.0 + i * 1e-3, 6)}}}

    one = len(yaml.safe_dump({"v000000": variant(0)}))
    tree["variants"] = {f"v{i:06d}": variant(i) for i in range(TARGET_BYTES // one + 1)}
    return yaml.safe_dump(tree)


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main_bench() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'protocol':10s} {'MB':>5s} {'step':28s} {'best s':>8s} {'median s':>9s} {'/ C parse':>10s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in (("steps", steps_protocol), ("variants", variants_protocol)):
            text = make()
            path = Path(tmp) / f"{name}.yaml"
            path.write_text(text)

            def validate() -> None:
                os.utime(path)  # a new mtime: validate parses again (its parse-once cache is per file version)
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
                    code = main(["validate", str(path)])
                if code != 0:
                    raise SystemExit(f"{name}: validate failed: {err.getvalue()[:500]}")

            rows = [("libyaml safe load (C parse)", timed(lambda: yaml.load(text, Loader=SAFE), args.repeats)),
                    ("yaml.safe_load (pure Python)", timed(lambda: yaml.safe_load(text), 1)),
                    ("parse_yaml (strict)", timed(lambda: parse_yaml(text, name), args.repeats)),
                    ("fes-bench validate", timed(validate, args.repeats))]
            ref = min(rows[0][1])
            for step, times in rows:
                print(f"{name:10s} {len(text) / 1e6:5.2f} {step:28s} {min(times):8.3f} {statistics.median(times):9.3f} "
                      f"{min(times) / ref:10.2f}")


if __name__ == "__main__":
    main_bench()
