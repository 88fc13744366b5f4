"""Hill-type muscle models reimplemented from OpenSim (NumPy/SciPy only; no MuJoCo).

* ``Thelen2003Muscle``: OpenSim's Thelen2003Muscle.
* ``Millard2012EquilibriumMuscle``: OpenSim's Millard2012EquilibriumMuscle (``muscles.bezier``
  holds its segmented quintic Bezier curves).
* First-order activation dynamics (``muscles.activation``).
* Static equilibrium (``MuscleModel.equilibrium``).

Every model is a ``MuscleModel``: a set of named muscles (optionally a batch of perturbed
instances) whose methods broadcast over muscles and batch. Register new models with
``register_muscle_model``; look them up with ``get_muscle_model(name)``.
"""

from .base import (
    MuscleModel,
    MuscleQuantities,
    get_muscle_model,
    muscle_models,
    properties_from_overrides,
    register_muscle_model,
)
from .millard2012 import Millard2012Properties
from .models import Millard2012EquilibriumMuscle, Thelen2003Muscle
from .properties import MuscleProperties
from .thelen2003 import Thelen2003Properties

__all__ = [
    "Millard2012EquilibriumMuscle",
    "Millard2012Properties",
    "MuscleModel",
    "MuscleProperties",
    "MuscleQuantities",
    "Thelen2003Muscle",
    "Thelen2003Properties",
    "get_muscle_model",
    "muscle_models",
    "properties_from_overrides",
    "register_muscle_model",
]
