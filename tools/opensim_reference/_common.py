"""Shared helpers for the OpenSim 4.6 reference scripts (run with /work/osim-venv, not the project venv).

These scripts need the ``opensim`` Python package (cp311 wheel from PyPI); the project itself
never imports OpenSim. Every script takes ``--model`` (path to Arm26 ``arm26.osim``, default the
project's copy ``arm_models/data/arm26.osim``), ``--shipped`` (the folder of the shipped OpenSim
reference files it first reproduces, default ``tests/data``, their copies in the project) and
``--out`` (output folder, default ``tests/data/opensim_extra``).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

import opensim as osim

MUSCLES: tuple[str, ...] = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA")
SHOULDER: str = "r_shoulder_elev"
ELBOW: str = "r_elbow_flex"
REPO_ROOT: Path = Path(__file__).resolve().parents[2]
DEFAULT_MODEL: Path = REPO_ROOT / "arm_models" / "data" / "arm26.osim"
DEFAULT_SHIPPED: Path = REPO_ROOT / "tests" / "data"
DEFAULT_OUT: Path = REPO_ROOT / "tests" / "data" / "opensim_extra"

def parse_args(
    doc: str | None, add_arguments: Callable[[argparse.ArgumentParser], None] | None = None
) -> argparse.Namespace:
    """Parse the ``--model`` / ``--out`` options every script shares, plus the script's own."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if add_arguments is not None:
        add_arguments(parser)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="arm26.osim path")
    parser.add_argument("--shipped", type=Path, default=DEFAULT_SHIPPED,
                        help="folder of the shipped OpenSim reference files (reproduced first)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def quiet_logs() -> None:
    """Silence OpenSim's log below errors (missing .vtp meshes, file-format update notices).

    Also drops the default ``opensim.log`` file sink, which would litter the working directory.
    """
    osim.Logger.removeFileSink()
    osim.Logger.setLevelString("error")


def load_thelen(model_path: Path) -> osim.Model:
    """The Arm26 model as shipped (six Thelen2003Muscle)."""
    return osim.Model(os.fspath(model_path))


def load_millard(model_path: Path) -> osim.Model:
    """Arm26 with each Thelen2003Muscle swapped for a Millard2012EquilibriumMuscle.

    The replacement keeps the muscle's name, its GeometryPath (path points and wraps),
    max_isometric_force, optimal_fiber_length, tendon_slack_length, pennation_angle_at_optimal,
    max_contraction_velocity and the activation / deactivation time constants; every other
    property stays at Millard's default (damped fiber, fiber_damping 0.1, default curves), as
    for the shipped reference files. The muscle order of the force set is kept.
    """
    model = osim.Model(os.fspath(model_path))
    forces = model.updForceSet()
    names = [forces.get(i).getName() for i in range(forces.getSize())]
    if tuple(names) != MUSCLES:
        raise ValueError(f"model {model_path}: force set {names}, expected exactly {MUSCLES}")
    replacements = []
    for name in MUSCLES:
        thelen = osim.Thelen2003Muscle.safeDownCast(forces.get(name))
        millard = osim.Millard2012EquilibriumMuscle()
        millard.setName(name)
        millard.set_path(thelen.get_path())
        millard.setMaxIsometricForce(thelen.getMaxIsometricForce())
        millard.setOptimalFiberLength(thelen.getOptimalFiberLength())
        millard.setTendonSlackLength(thelen.getTendonSlackLength())
        millard.setPennationAngleAtOptimalFiberLength(thelen.getPennationAngleAtOptimalFiberLength())
        millard.setMaxContractionVelocity(thelen.getMaxContractionVelocity())
        millard.set_activation_time_constant(thelen.get_activation_time_constant())
        millard.set_deactivation_time_constant(thelen.get_deactivation_time_constant())
        replacements.append(millard)
    forces.clearAndDestroy()
    for millard in replacements:
        forces.adoptAndAppend(millard)  # ForceSet takes ownership; keeps the muscle order
    model.finalizeConnections()
    return model


def load(model_kind: str, model_path: Path) -> osim.Model:
    """``thelen`` (as shipped) or ``millard`` (swapped) Arm26."""
    if model_kind == "thelen":
        return load_thelen(model_path)
    if model_kind == "millard":
        return load_millard(model_path)
    raise ValueError(f"model_kind {model_kind!r}: expected 'thelen' or 'millard'")


def pin_one_core() -> None:
    """Run on a single CPU (the lowest one allowed), so wall times are one-thread figures."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


# Where OpenSim's Arm26 MTU length jumps in the shoulder angle (wrap solution switches), from
# wrap_jumps.py at 0.01 deg resolution; the same at every elbow angle. (muscle, from, to) in deg.
SHOULDER_PATH_JUMPS_DEG: tuple[tuple[str, float, float], ...] = (
    ("BIClong", -78.44, -78.41),
    ("TRIlong", -16.60, -16.51),
    ("BIClong", 29.50, 29.64),
    ("BIClong", 31.27, 31.28),
    ("TRIlong", 41.61, 41.62),
    ("TRIlong", 70.82, 70.83),
    ("TRIlong", 113.01, 113.17),
    ("TRIlong", 117.80, 117.81),
    ("TRIlong", 144.59, 144.60),
)
