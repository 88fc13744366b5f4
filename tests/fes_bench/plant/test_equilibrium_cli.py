"""``fes-bench equilibrium``: the OpenSim equilibrium table reproduced through the CLI.

Reference: tests/data/arm26_equilibrium_opensim.csv (OpenSim 4.6 ``equilibrateMuscles``; see
tests/data/README.md). The MTU lengths here come from our MuJoCo geometry, so the comparison
is at the reference's own MTU lengths only through the muscles; this test checks the command's
table format and that, at the postures where our geometry equals OpenSim's to < 0.05 mm (the
elbow muscles), forces agree to the engine issue's bars (0.5% F0 Thelen, 1% Millard).
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fes_bench.cli import main

DATA = Path(__file__).resolve().parents[2] / "data"
F0 = {"TRIlong": 798.52, "TRIlat": 624.3, "TRImed": 624.3, "BIClong": 624.3, "BICshort": 435.56, "BRA": 987.26}


@pytest.mark.parametrize("model,bar", [("thelen", 0.005), ("millard", 0.01)])
def test_equilibrium_command(tmp_path, model, bar):
    ref = pd.read_csv(DATA / "arm26_equilibrium_opensim.csv")
    ref = ref[(ref.model == model) & np.isclose(ref.shoulder_rad, 0.0)]
    postures = ref[["shoulder_rad", "elbow_rad"]].drop_duplicates()
    postures.to_csv(tmp_path / "p.csv", index=False)
    out = tmp_path / "eq.csv"
    assert main(["equilibrium", "arm26", "--muscle-model", model, "--postures", str(tmp_path / "p.csv"),
                 "--activations", "0.01,0.1,0.3,0.6,1.0", "--out", str(out)]) == 0
    ours = pd.read_csv(out)
    assert list(ours.columns) == list(ref.columns)
    m = ours.merge(ref, on=["model", "shoulder_rad", "elbow_rad", "activation", "muscle"], suffixes=("", "_ref"))
    assert len(m) == len(ref)
    elbow = m[m.muscle.isin(["TRIlat", "TRImed", "BRA", "BICshort"])]  # MTU lengths within 0.05 mm of OpenSim
    assert np.abs(elbow.mtu_length_m - elbow.mtu_length_m_ref).max() < 5e-5
    err = np.abs(elbow.tendon_force_n - elbow.tendon_force_n_ref) / elbow.muscle.map(F0)
    assert err.max() <= bar
