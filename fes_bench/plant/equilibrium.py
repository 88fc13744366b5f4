"""``fes-bench equilibrium``: static muscle equilibrium of Arm26 on postures and activations."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from arm_models.arm26 import ARM26_MUSCLES, default_spec, mtu_geometry

from fes_bench.plant.build import muscle_model

COLUMNS = ("model", "shoulder_rad", "elbow_rad", "activation", "muscle", "mtu_length_m", "fiber_length_m",
           "pennation_rad", "tendon_force_n", "active_fiber_force_n", "passive_fiber_force_n")


def equilibrium_table(model_name: str, postures: np.ndarray, activations: Sequence[float]) -> pd.DataFrame:
    """Rows as ``arm26_equilibrium_opensim.csv``: every posture x activation x muscle (zero velocity)."""
    spec = default_spec()
    muscles = muscle_model(model_name, spec)
    lengths, _ = mtu_geometry(spec, np.asarray(postures, float))  # (N, M)
    acts = np.asarray(list(activations), float)
    L = np.broadcast_to(lengths[:, None, :], (lengths.shape[0], acts.size, lengths.shape[1]))
    A = np.broadcast_to(acts[None, :, None], L.shape)
    q = muscles.equilibrium(A, L)
    rows = []
    for i, (sh, el) in enumerate(postures):
        for k, a in enumerate(acts):
            for m, name in enumerate(ARM26_MUSCLES):
                rows.append((model_name, float(sh), float(el), float(a), name, float(L[i, k, m]),
                             float(q.fiber_length[i, k, m]), float(q.pennation_angle[i, k, m]),
                             float(q.tendon_force[i, k, m]), float(q.active_fiber_force[i, k, m]),
                             float(q.passive_fiber_force[i, k, m])))
    return pd.DataFrame(rows, columns=list(COLUMNS))
