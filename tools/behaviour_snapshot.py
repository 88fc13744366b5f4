"""Fingerprint every shipped protocol's results, to show a refactoring changed no behaviour.

Runs every protocol under ``protocols/`` (studies excluded), its default and each variant, and
records per run (companions such as the no-FES twin included) the ``metrics.json`` content and
a SHA-256 of the time series (column names, dtypes and raw values, so the hash does not depend
on Parquet's file metadata or writer version). Bit-identical results give identical hashes.

    python tools/behaviour_snapshot.py --out /tmp/before.json
    ... refactor ...
    python tools/behaviour_snapshot.py --out /tmp/after.json --compare /tmp/before.json

``--compare`` prints one line per run (same / metrics differ / time series differ) and exits 1
if anything differs. Hashes are comparable only on the same dependency stack (requirements.lock)
and machine architecture.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def frame_hash(df: Any) -> str:
    h = hashlib.sha256()
    for name in df.columns:
        col = df[name].to_numpy()
        h.update(str(name).encode())
        h.update(str(col.dtype).encode())
        if col.dtype == object:
            h.update(json.dumps([str(v) for v in col]).encode())
        else:
            h.update(np.ascontiguousarray(col).tobytes())
    return h.hexdigest()


def json_safe(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def record(result: Any, key: str, out: dict[str, Any]) -> None:
    out[key] = {"metrics": json_safe(result.metrics), "timeseries_sha256": frame_hash(result.timeseries),
                "rows": int(len(result.timeseries))}
    for name, companion in result.companions.items():
        record(companion, f"{key}/{name}", out)


def snapshot(only: list[str], known: set[str] | None = None) -> dict[str, Any]:
    import yaml

    try:  # the public API (the layered layout)
        from fes_bench import load_protocol, run_protocol
        load_protocol.__name__  # noqa: B018  (resolves the lazy name)
    except (ImportError, AttributeError):  # the flat layout before it
        from fes_bench.config import load_protocol  # type: ignore[no-redef]
        from fes_bench.runner import run_protocol  # type: ignore[no-redef]

    out: dict[str, Any] = {}
    for path in sorted((REPO / "protocols").rglob("*.yaml")):
        tree = yaml.safe_load(path.read_text())
        if not isinstance(tree, dict) or ("base" in tree and "perturb" in tree):
            continue  # a study file
        rel = str(path.relative_to(REPO))
        if only and not any(o in rel for o in only):
            continue
        if known is not None and rel not in known:
            print(f"{rel}: not in the earlier snapshot, skipped", file=sys.stderr)
            continue
        for variant in [None, *sorted(tree.get("variants") or {})]:
            key = f"{rel}#{variant or 'default'}"
            t0 = time.perf_counter()
            result = run_protocol(load_protocol(path, [], variant))
            record(result, key, out)
            print(f"{key}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--compare", help="an earlier snapshot to compare with")
    ap.add_argument("--only", nargs="*", default=[], help="substrings of protocol paths to run")
    args = ap.parse_args()
    before = json.loads(Path(args.compare).read_text()) if args.compare else None
    # a protocol added since the earlier snapshot has nothing to be compared with: not run
    snap = snapshot(args.only, None if before is None else {k.split("#")[0] for k in before})
    Path(args.out).write_text(json.dumps(snap, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(snap)} runs to {args.out}")
    if before is None:
        return 0
    bad = 0
    for key in sorted(set(before) | set(snap)):
        if key not in snap or key not in before:
            status = "missing after" if key not in snap else "new"
        elif before[key]["timeseries_sha256"] != snap[key]["timeseries_sha256"]:
            status = "time series differ"
        elif before[key]["metrics"] != snap[key]["metrics"]:
            status = "metrics differ"
        else:
            status = "same"
        bad += status != "same"
        print(f"{status:>20}  {key}")
    print(f"{len(snap) - bad} of {len(set(before) | set(snap))} runs identical")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
