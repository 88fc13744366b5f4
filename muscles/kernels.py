"""Kernel dispatch by muscle-model kind, and vectorised loops over muscles.

Compiled callers (the simulation engine) call ``fiber_step``, ``tendon_force`` and
``evaluate`` with the model's integer ``kind`` and a packed property row; these dispatch
to the model's own scalar kernels. A new muscle model joins by adding its branch here.
"""

from __future__ import annotations

import math

import numpy as np

from . import millard2012, thelen2003
from muscles.jit import kernel
from .activation import activation_derivative, activation_step

KIND_THELEN = 1
KIND_MILLARD = 2


@kernel
def fiber_step(kind: int, p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, h: float) -> float:
    if kind == KIND_THELEN:
        return thelen2003.fiber_step(p, a, lf, lmt, vmt, h)
    if kind == KIND_MILLARD:
        return millard2012.fiber_step(p, a, lf, lmt, vmt, h)
    return math.nan


@kernel
def fiber_velocity(kind: int, p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    if kind == KIND_THELEN:
        return thelen2003.fiber_velocity(p, a, lf, lmt, vmt)
    if kind == KIND_MILLARD:
        return millard2012.fiber_velocity(p, a, lf, lmt, vmt)
    return math.nan


@kernel
def tendon_force(kind: int, p: np.ndarray, a: float, lf: float, lmt: float, vmt: float) -> float:
    if kind == KIND_THELEN:
        return thelen2003.tendon_force(p, a, lf, lmt, vmt)
    if kind == KIND_MILLARD:
        return millard2012.tendon_force(p, a, lf, lmt, vmt)
    return math.nan


@kernel
def evaluate(kind: int, p: np.ndarray, a: float, lf: float, lmt: float, vmt: float, out: np.ndarray) -> None:
    if kind == KIND_THELEN:
        thelen2003.evaluate(p, a, lf, lmt, vmt, out)
    elif kind == KIND_MILLARD:
        millard2012.evaluate(p, a, lf, lmt, vmt, out)
    else:
        out[:] = math.nan


@kernel
def equilibrium(kind: int, p: np.ndarray, a: float, lmt: float, vmt: float) -> float:
    if kind == KIND_THELEN:
        return thelen2003.equilibrium(p, a, lmt, vmt)
    if kind == KIND_MILLARD:
        return millard2012.equilibrium(p, a, lmt, vmt)
    return math.nan


# ----------------------------------------------------------------------------- loops
@kernel
def evaluate_many(kind, params, a, lf, lmt, vmt, out) -> None:
    for i in range(a.shape[0]):
        evaluate(kind, params[i], a[i], lf[i], lmt[i], vmt[i], out[i])


@kernel
def equilibrium_many(kind, params, a, lmt, vmt, lf) -> None:
    for i in range(a.shape[0]):
        lf[i] = equilibrium(kind, params[i], a[i], lmt[i], vmt[i])


@kernel
def fiber_step_many(kind, params, a, lf, lmt, vmt, h, new) -> None:
    for i in range(a.shape[0]):
        new[i] = fiber_step(kind, params[i], a[i], lf[i], lmt[i], vmt[i], h)


@kernel
def activation_step_many(params, a, u, h, new) -> None:
    for i in range(a.shape[0]):
        new[i] = activation_step(params[i], a[i], u[i], h)


@kernel
def activation_derivative_many(params, a, u, new) -> None:
    for i in range(a.shape[0]):
        new[i] = activation_derivative(params[i], a[i], u[i])
