"""Our strict config loader against pydantic v2 and msgspec, on the same protocol blocks.

Issue 14 asks to weigh a well-kept validation library against the hand-written loader
(``fes_bench.protocol.schema``), measured: load time, error quality, lines. This script mirrors
the protocol's plain blocks (``simulation``, ``model``, ``sensors``, ``outputs``, ``metrics`` and
a PID ``controller``) as strict, frozen pydantic models and msgspec structs (unknown keys
forbidden, no type coercion; pydantic in JSON mode, where strict mode takes a list for a tuple),
then, in one run:

* parses those blocks of every shipped protocol with each library and with ours
  (``convert_dataclass`` on the same dataclasses the loader uses), best of ``--repeats``;
* prints each library's message for the same broken inputs.

Needs ``pip install pydantic msgspec`` (not dependencies of fes-bench).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Literal, Mapping, Optional, Union

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import msgspec  # noqa: E402
from pydantic import BaseModel, ConfigDict, Field, ValidationError  # noqa: E402

from fes_bench.controllers.pid import PIDParams  # noqa: E402
from fes_bench.errors import ConfigError  # noqa: E402
from fes_bench.protocol import spec  # noqa: E402
from fes_bench.protocol.schema import Problems, convert_dataclass  # noqa: E402

BLOCKS = ("simulation", "model", "sensors", "outputs", "metrics")


# ----------------------------------------------------------------------------- pydantic
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class PBody(_Strict):
    mass: Optional[float] = None
    inertia_scale: Optional[float] = None
    mass_center: Optional[tuple[float, float, float]] = None
    inertia: Optional[tuple[float, float, float, float, float, float]] = None


class PPosture(_Strict):
    units: Literal["deg", "rad"]
    angles: Mapping[str, float] = Field(default_factory=dict)
    speeds: Mapping[str, float] = Field(default_factory=dict)


class PModel(_Strict):
    arm: Literal["arm26"] = "arm26"
    muscle_model: str = "thelen"
    activation_dynamics: Literal["opensim", "dissertation"] = "opensim"
    actuation: Literal["muscles", "torque"] = "muscles"
    locked_joints: tuple[str, ...] = ()
    muscles: Mapping[str, Mapping[str, float]] = Field(default_factory=dict)
    bodies: Mapping[str, PBody] = Field(default_factory=dict)
    initial_posture: PPosture = PPosture(units="deg")
    initial_activation: Union[float, Mapping[str, float], Literal["excitation"]] = "excitation"


class PSimulation(_Strict):
    duration: float
    timestep: float = 0.001
    seed: int = 0


class PSensors(_Strict):
    rate_hz: Optional[float] = None
    noise_std: float = 0.0
    quantization: float = 0.0
    delay: float = 0.0
    units: Literal["deg", "rad"] = "deg"


class POutputs(_Strict):
    folder: str = "runs/{name}"
    signals: tuple[str, ...] = ("*",)
    formats: tuple[Literal["parquet", "csv"], ...] = ("parquet",)
    rerun: bool = False
    decimation: int = 1


class PMetrics(_Strict):
    settle_window: float = 1.0
    settling_band: float = 2.0
    units: Literal["deg", "rad"] = "deg"
    tremor_band_hz: tuple[float, float] = (3.0, 12.0)


class PPid(_Strict):
    kp: float = 2.0
    ki: float = 4.0
    kd: float = 0.05
    derivative_filter_time: float = 0.01
    feedforward: float = 0.0
    limit: float = 1.0


PYDANTIC = {"simulation": PSimulation, "model": PModel, "sensors": PSensors, "outputs": POutputs,
            "metrics": PMetrics}


# ----------------------------------------------------------------------------- msgspec
class _S(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    pass


class MBody(_S):
    mass: Optional[float] = None
    inertia_scale: Optional[float] = None
    mass_center: Optional[tuple[float, float, float]] = None
    inertia: Optional[tuple[float, float, float, float, float, float]] = None


class MPosture(_S):
    units: Literal["deg", "rad"]
    angles: dict[str, float] = {}
    speeds: dict[str, float] = {}


class MModel(_S):
    arm: Literal["arm26"] = "arm26"
    muscle_model: str = "thelen"
    activation_dynamics: Literal["opensim", "dissertation"] = "opensim"
    actuation: Literal["muscles", "torque"] = "muscles"
    locked_joints: tuple[str, ...] = ()
    muscles: dict[str, dict[str, float]] = {}
    bodies: dict[str, MBody] = {}
    initial_posture: MPosture = MPosture(units="deg")
    initial_activation: Union[float, dict[str, float], Literal["excitation"]] = "excitation"


class MSimulation(_S):
    duration: float
    timestep: float = 0.001
    seed: int = 0


class MSensors(_S):
    rate_hz: Optional[float] = None
    noise_std: float = 0.0
    quantization: float = 0.0
    delay: float = 0.0
    units: Literal["deg", "rad"] = "deg"


class MOutputs(_S):
    folder: str = "runs/{name}"
    signals: tuple[str, ...] = ("*",)
    formats: tuple[Literal["parquet", "csv"], ...] = ("parquet",)
    rerun: bool = False
    decimation: int = 1


class MMetrics(_S):
    settle_window: float = 1.0
    settling_band: float = 2.0
    units: Literal["deg", "rad"] = "deg"
    tremor_band_hz: tuple[float, float] = (3.0, 12.0)


class MPid(_S):
    kp: float = 2.0
    ki: float = 4.0
    kd: float = 0.05
    derivative_filter_time: float = 0.01
    feedforward: float = 0.0
    limit: float = 1.0


MSGSPEC = {"simulation": MSimulation, "model": MModel, "sensors": MSensors, "outputs": MOutputs,
           "metrics": MMetrics}
OURS = {"simulation": spec.SimulationConfig, "model": spec.ModelConfig, "sensors": spec.SensorConfig,
        "outputs": spec.OutputsConfig, "metrics": spec.MetricsConfig}


def ours(block: str, tree, path: str = "") -> object:
    problems = Problems()
    out = convert_dataclass(tree, OURS[block] if block != "pid" else PIDParams, path or block, problems)
    if problems:
        raise ConfigError("<file>", problems.items)
    return out


def pyd(block: str, tree) -> object:
    # strict pydantic takes a YAML list as a tuple only in JSON mode (Python mode wants a tuple)
    return (PYDANTIC.get(block) or PPid).model_validate_json(json.dumps(tree))


def msg(block: str, tree) -> object:
    return msgspec.convert(tree, MSGSPEC.get(block) or MPid, strict=True)


def trees() -> list[dict]:
    out = []
    for f in sorted((ROOT / "protocols").rglob("*.yaml")):
        t = yaml.safe_load(f.read_text())
        if "base" in t and "perturb" in t:
            continue
        out.append(t)
    return out


def timing(fn, repeats: int) -> float:
    data = [(b, t[b]) for t in trees() for b in BLOCKS if b in t]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(20):
            for b, tree in data:
                fn(b, tree)
        best = min(best, (time.perf_counter() - t0) / (20 * len(data)))
    return best


BROKEN = [
    ("typo'd key", "simulation", {"duration": 1.0, "timestpe": 0.001}),
    ("string for a number", "simulation", {"duration": "1e-7"}),
    ("nested wrong type", "model", {"initial_posture": {"units": "deg", "angles": {"r_elbow_flex": "ninety"}}}),
    ("bad choice", "sensors", {"units": "degrees"}),
    ("PID gain as a string", "pid", {"kp": "2.0", "kdd": 0.1}),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print("parse time per block (best of repeats), the shipped protocols' plain blocks:")
    for name, fn in (("fes_bench.protocol.schema", ours), ("pydantic", pyd), ("msgspec", msg)):
        print(f"  {name:<26} {timing(fn, args.repeats) * 1e6:8.1f} us")
    for case, block, tree in BROKEN:
        print(f"\n{case}: {block} = {tree}")
        for name, fn in (("ours", ours), ("pydantic", pyd), ("msgspec", msg)):
            try:
                fn(block, tree)
                text = "accepted"
            except (ConfigError, ValidationError, msgspec.ValidationError) as exc:
                text = " | ".join(line.strip() for line in str(exc).splitlines() if line.strip())
            print(f"  {name:<9} {text[:230]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
