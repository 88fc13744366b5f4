"""FES stimulation models: pulse trains -> muscle force, vectorised over muscles.

Registered models (``get_stimulation_model(name)``), each with a fatigue variant (flag):

* ``ding2003``: Ding et al. 2003, driven by pulse times (``muscles.stimulation.ding2003``).
* ``ding2007``: Ding et al. 2007, pulse width in seconds (``muscles.stimulation.ding2007``).
* ``hmed2018``: Hmed et al. 2018, pulse intensity in mA (``muscles.stimulation.hmed2018``).
* ``veltink1992``: Veltink et al. 1992 recruitment + activation, current in mA, fatigue after
  Riener (``muscles.stimulation.veltink1992``).

Each model module has a pure core ``advance(state, params, *, t0, t1, pulse_times,
pulse_values, fatigue)`` (pulses at their exact times, the Ding CN sum kept exactly),
``initial_state``, ``force``, ``fused_tetanic_force`` (the normaliser F_tet) and, for the
width/current-modulated ones, ``intensity_for_force``. ``simulate_train`` runs a constant train.

Coupling to a Hill muscle: drive it with ``clip(F / F_tet, 0, 1)``. F / F_tet stays <= 1 for
constant rested trains up to 100 Hz (tested over 1-100 Hz); the clip guards fatigue-free
transients of irregular trains (e.g. doublets) and trains above 100 Hz.
"""

from . import ding2003, ding2007, hmed2018, kernels, veltink1992
from .base import (
    MAX_STEP,
    MODULATIONS,
    StimulationModel,
    StimulationParams,
    get_stimulation_model,
    register_stimulation_model,
    stimulation_models,
)
from .ding2003 import Ding2003, Ding2003Params
from .ding2007 import Ding2007, Ding2007Params
from .hmed2018 import Hmed2018, Hmed2018Params
from .train import simulate_train
from .veltink1992 import Veltink1992, Veltink1992Params

__all__ = [
    "MAX_STEP",
    "MODULATIONS",
    "Ding2003",
    "Ding2003Params",
    "Ding2007",
    "Ding2007Params",
    "Hmed2018",
    "Hmed2018Params",
    "StimulationModel",
    "StimulationParams",
    "Veltink1992",
    "Veltink1992Params",
    "ding2003",
    "ding2007",
    "get_stimulation_model",
    "hmed2018",
    "kernels",
    "register_stimulation_model",
    "simulate_train",
    "stimulation_models",
    "veltink1992",
]
