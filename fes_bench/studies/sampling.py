"""Sampling the perturbed parameters of a study: unit designs, value maps and seeds.

Every parameter of a study is one *dimension*: a map from a unit coordinate ``u`` in [0, 1]
to a value (a relative change of a default, an absolute value, or one of a list of values).
A sampling method gives a design ``U`` of shape (runs, dimensions) in the unit cube:

- ``grid``: the full factorial of ``levels`` evenly spaced points per range (ends included)
  and every value of each list;
- ``monte_carlo``: independent uniform draws from a ``numpy.random.Generator``;
- ``latin_hypercube``: ``scipy.stats.qmc.LatinHypercube`` (one point per stratum per axis);
- ``sobol``: Saltelli's design for Sobol indices from a scrambled ``scipy.stats.qmc.Sobol``
  sequence in 2d dimensions: matrices A and B (N points each) and, for every dimension i,
  A with column i taken from B, so ``runs = N (d + 2)`` with N a power of two (Saltelli 2002,
  Saltelli et al. 2010; the layout ``scipy.stats.sobol_indices`` takes).

Everything random comes from the study seed. A Monte Carlo or Latin hypercube column is
drawn by its own generator, seeded by ``SeedSequence([study_seed, hash(parameter name)])``
(a Latin hypercube is independent random permutations per axis, so this is still one): two
studies with the same seed, runs and parameter names sample the same patients, whatever
else either of them perturbs (the tremor study adds tremor frequency to the tracking
study's patients). A Sobol design is joint, from the first child of
``SeedSequence(study_seed)``. The second child spawns one protocol seed per sample, the same
for every controller, so a study is reproducible from its seed alone.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

KINDS = ("relative", "range", "values")
METHODS = ("grid", "monte_carlo", "latin_hypercube", "sobol")


@dataclass(frozen=True)
class Dimension:
    """One sampled parameter.

    Attributes:
        name: column name (``param.<name>`` in ``runs.parquet``), e.g.
            ``muscles.BRA.max_isometric_force``.
        key: the ``perturb`` key of the study file it comes from (for messages).
        kind: ``relative`` (a relative change of each target's default), ``range`` (an
            absolute value) or ``values`` (one of a list).
        targets: protocol tree paths the value is written to (several for ``muscles.*`` with
            ``per_muscle: together``).
        defaults: each target's default (``relative`` only), SI units.
        low, high: bounds of the relative change or of the absolute value.
        values: the list (``values`` only).
        levels: grid points of a range (``grid`` sampling only).
    """

    name: str
    key: str
    kind: Literal["relative", "range", "values"]
    targets: tuple[tuple[str, ...], ...]
    defaults: tuple[float, ...] = ()
    low: float = 0.0
    high: float = 0.0
    values: tuple[Any, ...] = ()
    levels: int = 3

    @property
    def categorical(self) -> bool:
        return self.kind == "values" and any(isinstance(v, str) for v in self.values)

    def coordinate(self, u: float) -> Any:
        """The sampled value at unit coordinate ``u``: relative change, absolute value or list item."""
        if self.kind == "values":
            return self.values[min(int(math.floor(u * len(self.values))), len(self.values) - 1)]
        return self.low + u * (self.high - self.low)

    def assignments(self, value: Any) -> list[tuple[tuple[str, ...], Any]]:
        """(tree path, value written) for every target, given the sampled ``value``."""
        if self.kind == "relative":
            return [(t, d * (1.0 + value)) for t, d in zip(self.targets, self.defaults)]
        return [(t, value) for t in self.targets]

    def grid_units(self) -> np.ndarray:
        """Unit coordinates of this dimension's grid points."""
        if self.kind == "values":
            n = len(self.values)
            return (np.arange(n) + 0.5) / n
        return np.linspace(0.0, 1.0, self.levels)

    def describe(self) -> str:
        if self.kind == "relative":
            return f"{self.low * 100:+g} % .. {self.high * 100:+g} % of the default"
        if self.kind == "range":
            return f"{self.low:g} .. {self.high:g}"
        return ", ".join(str(v) for v in self.values)


def seed_children(study_seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """(design seed, protocol seeds) children of ``SeedSequence(study_seed)``."""
    design, runs = np.random.SeedSequence(study_seed).spawn(2)
    return design, runs


def protocol_seeds(study_seed: int, n: int) -> tuple[int, ...]:
    """One ``simulation.seed`` per sample (uint32), derived from the study seed only."""
    _, runs = seed_children(study_seed)
    return tuple(int(c.generate_state(1, dtype=np.uint32)[0]) for c in runs.spawn(n))


def sobol_base_points(runs: int, d: int) -> int | None:
    """N with ``runs == N (d + 2)`` and N a power of two >= 2, else ``None``."""
    if runs % (d + 2):
        return None
    n = runs // (d + 2)
    return n if n >= 2 and n & (n - 1) == 0 else None


def sobol_run_counts(d: int, count: int = 4) -> list[int]:
    """The first valid ``runs`` of a Sobol design with ``d`` dimensions (for messages)."""
    return [(2 ** k) * (d + 2) for k in range(1, count + 1)]


def column_seed(study_seed: int, name: str) -> np.random.SeedSequence:
    """The seed of one parameter's column: the study seed and a stable hash of its name."""
    digest = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")
    return np.random.SeedSequence([study_seed, digest])


def grid_size(dims: tuple[Dimension, ...]) -> int:
    return int(np.prod([len(d.grid_units()) for d in dims])) if dims else 0


def _qmc(cls: Any, d: int, gen: np.random.Generator, **kwargs: Any) -> Any:
    try:
        return cls(d, rng=gen, **kwargs)
    except TypeError:  # scipy < 1.15 names the generator ``seed``
        return cls(d, seed=gen, **kwargs)


def unit_design(method: str, dims: tuple[Dimension, ...], runs: int | None, study_seed: int) -> np.ndarray:
    """The design in the unit cube, shape (runs, len(dims)); see the module docstring.

    ``runs`` is ignored by ``grid`` (the factorial size) and must be valid for ``sobol``
    (``load_study`` checks both).
    """
    d = len(dims)
    design_seed, _ = seed_children(study_seed)
    gen = np.random.default_rng(design_seed)
    if method == "grid":
        axes = [dim.grid_units() for dim in dims]
        return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, d)
    if runs is None or runs < 1:
        raise ValueError(f"sampling method {method!r} needs runs >= 1")
    from scipy.stats import qmc

    columns = [np.random.default_rng(column_seed(study_seed, dim.name)) for dim in dims]
    if method == "monte_carlo":
        return np.column_stack([g.random(runs) for g in columns]).reshape(runs, d)
    if method == "latin_hypercube":
        return np.column_stack([_qmc(qmc.LatinHypercube, 1, g).random(runs)[:, 0] for g in columns]).reshape(runs, d)
    if method == "sobol":
        n = sobol_base_points(runs, d)
        if n is None:
            raise ValueError(f"sobol sampling needs runs = N (d + 2) with N a power of two; with d = {d}: "
                             f"{', '.join(map(str, sobol_run_counts(d)))}, ...")
        x = _qmc(qmc.Sobol, 2 * d, gen, scramble=True).random_base2(int(math.log2(n)))
        a, b = x[:, :d], x[:, d:]
        blocks = [a, b]
        for i in range(d):
            ab = a.copy()
            ab[:, i] = b[:, i]
            blocks.append(ab)
        return np.vstack(blocks)
    raise ValueError(f"unknown sampling method {method!r}; valid: {', '.join(METHODS)}")
