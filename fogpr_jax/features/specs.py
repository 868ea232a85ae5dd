"""Feature specs: data that names a task's feature vector x = C(p^f), and ``compute``.

A :class:`FeatureSpec` is a frozen, hashable dataclass (a valid ``jit`` static argument) holding a
tuple of terms; ``compute`` concatenates the terms' values and ANDs their validity flags. The
numeric settings of a term (radius, viewpoint) live in the spec rather than a params pytree on
purpose: they define the task's feature, configs name them, and no sweep varies them.

Registry (``make_spec(name, **overrides)``), named by what the spec computes:

===================================  =============================================  =====
``centroid_pair_distance``           [centroid, distance of ``pair``]               4-D
``centroid_surface_variation``       [centroid, surface variation at ``point``]     4-D
``centroid_root_surface_variation``  [centroid, √(surface variation) at ``point``]  4-D
``centroid_surface_variation_offset`` [centroid, surface variation, group offset]  4+K-D
``two_points``                       [positions of ``points`` (two indices)]        6-D
``point_positions``                  [positions of ``points`` (default: all)]       3K-D
``extended_fpfh``                    extended FPFH, 3 × ``bins`` (45)               135-D
===================================  =============================================  =====

The names of the scenes that use them (``rolled_towel``, ``plastic_sheet``, ``peg_in_hole``,
``towel_folding``) are kept as aliases (:data:`ALIASES`); ``fogpr_jax.sim.registry`` says which
scene uses which spec.

Indices index into the feedback point set passed to ``compute`` (negative from the end).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping

import jax
import jax.numpy as jnp

from fogpr_jax.features import fpfh as _fpfh
from fogpr_jax.features import geometry as _geo
from fogpr_jax.features.geometry import Neighbourhood

__all__ = [
    "Centroid",
    "Positions",
    "PairDistance",
    "GroupOffset",
    "SurfaceVariation",
    "ExtendedFPFH",
    "FeatureSpec",
    "compute",
    "make_spec",
    "register_spec",
    "spec_names",
    "ALIASES",
]


def _ints(xs, what):
    try:
        out = tuple(int(i) for i in xs)
    except TypeError:
        raise TypeError(f"{what} must be a sequence of point indices, got {xs!r}") from None
    return out


def _as_nb(nb) -> Neighbourhood:
    if isinstance(nb, Neighbourhood):
        return nb
    if isinstance(nb, Mapping):
        return Neighbourhood(**nb)
    raise TypeError(f"neighbourhood must be a Neighbourhood or a dict of its fields, got {nb!r}")


def _enough(points, mask, min_fraction: float):
    """At least ``min_fraction`` of the N points valid (tracked and finite)."""
    _, v = _geo.valid_points(points, mask)
    need = max(1, int(-(-min_fraction * points.shape[0] // 1)))  # ceil, at least one point
    return jnp.sum(v) >= need


def _fraction(value, what: str) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{what} must be a fraction in [0, 1], got {value}")
    return value


@dataclasses.dataclass(frozen=True)
class Centroid:
    """Centroid of the valid points (3-D); valid only with at least ``min_fraction`` of them.

    The default 1.0 needs every point: a centroid over whichever points are visible moves by
    centimetres when one of five points spread over 0.4 m is lost, and a controller would chase
    that. The tracker (:mod:`fogpr_jax.features.tracker`) holds briefly lost points instead.
    """

    min_fraction: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "min_fraction", _fraction(self.min_fraction, "Centroid.min_fraction"))

    @property
    def dim(self) -> int:
        return 3

    def __call__(self, points, mask):
        c, ok = _geo.centroid(points, mask)
        return c, ok & _enough(points, mask, self.min_fraction)


@dataclasses.dataclass(frozen=True)
class Positions:
    """Stacked positions of ``indices`` (3K-D)."""

    indices: tuple = (0, -1)

    def __post_init__(self):
        object.__setattr__(self, "indices", _ints(self.indices, "Positions.indices"))
        if not self.indices:
            raise ValueError("Positions.indices must name at least one point")

    @property
    def dim(self) -> int:
        return 3 * len(self.indices)

    def __call__(self, points, mask):
        return _geo.positions(points, mask, self.indices)


@dataclasses.dataclass(frozen=True)
class PairDistance:
    """Distance between the two points of ``pair`` (1-D)."""

    pair: tuple = (0, -1)

    def __post_init__(self):
        object.__setattr__(self, "pair", _ints(self.pair, "PairDistance.pair"))
        if len(self.pair) != 2:
            raise ValueError(f"PairDistance.pair must hold two point indices, got {self.pair}")

    @property
    def dim(self) -> int:
        return 1

    def __call__(self, points, mask):
        d, ok = _geo.pair_distance(points, mask, self.pair)
        return d[None], ok


@dataclasses.dataclass(frozen=True)
class GroupOffset:
    """Offset between the means of two point groups, ``mean(p_b) − mean(p_a)``, on ``axes``
    (K-D, K = len(axes), 0 = x, 1 = y, 2 = z); valid only with every point of both groups.

    On a sheet held at its short edges, the offset of its two outer columns sees the grippers'
    relative height (a tilt) and sideways shift, which its centroid and a surface variation
    barely change.
    """

    a: tuple = (0,)
    b: tuple = (-1,)
    axes: tuple = (0, 1, 2)

    def __post_init__(self):
        object.__setattr__(self, "a", _ints(self.a, "GroupOffset.a"))
        object.__setattr__(self, "b", _ints(self.b, "GroupOffset.b"))
        object.__setattr__(self, "axes", _ints(self.axes, "GroupOffset.axes"))
        if not self.a or not self.b:
            raise ValueError(f"GroupOffset needs at least one point in each group, got a={self.a}, b={self.b}")
        if not self.axes or any(ax not in (0, 1, 2) for ax in self.axes) or len(set(self.axes)) != len(self.axes):
            raise ValueError(f"GroupOffset.axes must be distinct axes among 0, 1, 2 (x, y, z), got {self.axes}")

    @property
    def dim(self) -> int:
        return len(self.axes)

    def __call__(self, points, mask):
        d, ok = _geo.group_offset(points, mask, self.a, self.b)
        return d[jnp.asarray(self.axes)], ok


@dataclasses.dataclass(frozen=True)
class SurfaceVariation:
    """Surface variation σ = λ0/(λ0+λ1+λ2) around point ``index`` (1-D); its square root with
    ``root=True``.

    σ grows with the square of a bend (λ0 is the out-of-plane variance), so near a flat sheet a
    bend barely changes it; √σ (the out-of-plane spread over the total spread) grows linearly.
    """

    index: int = 0
    neighbourhood: Neighbourhood = Neighbourhood()
    root: bool = False

    def __post_init__(self):
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "neighbourhood", _as_nb(self.neighbourhood))
        object.__setattr__(self, "root", bool(self.root))

    @property
    def dim(self) -> int:
        return 1

    def __call__(self, points, mask):
        s, ok = _geo.surface_variation_at(points, mask, self.index, self.neighbourhood)
        if self.root:
            pos = s > 0
            s = jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)  # where-before-sqrt: finite grads at 0
        return s[None], ok


@dataclasses.dataclass(frozen=True)
class ExtendedFPFH:
    """Extended FPFH histogram, 3 × ``bins``-D (soft or hard bins); valid only with at least
    ``min_fraction`` of the points (a histogram of a partial cloud is biased)."""

    bins: int = 45
    soft: bool = True
    neighbourhood: Neighbourhood = Neighbourhood()
    viewpoint: tuple = (0.0, 0.0, 10.0)
    min_fraction: float = 0.9

    def __post_init__(self):
        object.__setattr__(self, "min_fraction", _fraction(self.min_fraction, "ExtendedFPFH.min_fraction"))
        object.__setattr__(self, "bins", int(self.bins))
        object.__setattr__(self, "soft", bool(self.soft))
        object.__setattr__(self, "neighbourhood", _as_nb(self.neighbourhood))
        vp = tuple(float(a) for a in self.viewpoint)
        if len(vp) != 3:
            raise ValueError(f"ExtendedFPFH.viewpoint must be (x, y, z), got {self.viewpoint}")
        object.__setattr__(self, "viewpoint", vp)
        if self.bins < 1:
            raise ValueError(f"ExtendedFPFH.bins must be >= 1, got {self.bins}")

    @property
    def dim(self) -> int:
        return 3 * self.bins

    def __call__(self, points, mask):
        h, ok = _fpfh.extended_fpfh(points, mask, self.bins, self.soft, self.neighbourhood, self.viewpoint)
        return h, ok & _enough(points, mask, self.min_fraction)


_TERMS = (Centroid, Positions, PairDistance, GroupOffset, SurfaceVariation, ExtendedFPFH)


@dataclasses.dataclass(frozen=True)
class FeatureSpec:
    """A task's feature vector: ``x = [term_1(p); term_2(p); …]`` (hashable, jit-static).

    Attributes:
      name: registry or user name. terms: tuple of term objects (Centroid, Positions, …).
    """

    name: str
    terms: tuple

    def __post_init__(self):
        terms = tuple(self.terms)
        for t in terms:
            if not isinstance(t, _TERMS):
                raise TypeError(f"FeatureSpec terms must be one of {[c.__name__ for c in _TERMS]}, got {t!r}")
        if not terms:
            raise ValueError("FeatureSpec needs at least one term")
        object.__setattr__(self, "terms", terms)

    @property
    def dim(self) -> int:
        return sum(t.dim for t in self.terms)


def _compute_one(spec: FeatureSpec, points, mask):
    xs, oks = zip(*(t(points, mask) for t in spec.terms))
    x = jnp.concatenate([jnp.asarray(a, points.dtype).reshape(-1) for a in xs])
    return x, jnp.all(jnp.stack([jnp.asarray(o) for o in oks]))


def compute(spec: FeatureSpec, points, mask):
    """Feature vector of one feedback point set (or a batch, over leading axes).

    Args:
      spec: FeatureSpec (static under jit: ``jax.jit(compute, static_argnums=0)``).
      points: (..., N, 3) float32/float64; NaN/inf rows count as lost.
      mask: (..., N) bool, True where the point was tracked.
    Returns:
      (x (..., spec.dim) in points' dtype, valid (...) bool). Never NaN: an uncomputable term
      gives zeros and valid = False.
    """
    if not isinstance(spec, FeatureSpec):
        raise TypeError(f"spec must be a FeatureSpec (features.make_spec(name)), got {type(spec).__name__}")
    points, mask = _geo.check_points(points, mask, leading_ok=True)
    fn = lambda p, m: _compute_one(spec, p, m)  # noqa: E731
    for _ in range(points.ndim - 2):
        fn = jax.vmap(fn)
    return fn(points, mask)


# ----------------------------------------------------------------------------------------------
# Registry


def _centroid_pair_distance(pair=(0, -1), min_fraction=1.0):
    return FeatureSpec("centroid_pair_distance", (Centroid(min_fraction), PairDistance(pair)))


def _centroid_surface_variation(point=0, neighbourhood=Neighbourhood("knn", k=10), min_fraction=1.0):
    return FeatureSpec("centroid_surface_variation", (Centroid(min_fraction), SurfaceVariation(point, neighbourhood)))


def _centroid_root_surface_variation(point=0, neighbourhood=Neighbourhood("knn", k=10), min_fraction=1.0):
    # Not a scene's default: on the plastic sheet it did no better than σ itself (README).
    return FeatureSpec("centroid_root_surface_variation",
                       (Centroid(min_fraction), SurfaceVariation(point, neighbourhood, root=True)))


def _centroid_surface_variation_offset(point=0, neighbourhood=Neighbourhood("knn", k=10), min_fraction=1.0,
                                       groups=((0,), (-1,)), axes=(0, 1, 2)):
    try:
        a, b = groups
    except (TypeError, ValueError):
        raise ValueError(f"groups must be two sequences of point indices (a, b), got {groups!r}") from None
    base = _centroid_surface_variation(point, neighbourhood, min_fraction)
    return FeatureSpec("centroid_surface_variation_offset", base.terms + (GroupOffset(a, b, axes),))


def _two_points(points=(0, -1)):
    if len(tuple(points)) != 2:
        raise ValueError(f"two_points tracks two points, got points={points}")
    return FeatureSpec("two_points", (Positions(points),))


def _point_positions(points=None, n_points=None):
    """Positions of ``points`` (indices into the feedback set); by default all ``n_points`` of it."""
    if points is None:
        if n_points is None:
            raise ValueError("point_positions needs points=(indices...) or n_points=K")
        points = tuple(range(int(n_points)))
    return FeatureSpec("point_positions", (Positions(points),))


def _extended_fpfh(bins=45, soft=True, neighbourhood=Neighbourhood("adaptive", radius=5.0),
                   viewpoint=(0.0, 0.0, 10.0), min_fraction=0.9):
    return FeatureSpec("extended_fpfh", (ExtendedFPFH(bins, soft, neighbourhood, viewpoint, min_fraction),))


_REGISTRY: dict[str, Callable[..., FeatureSpec]] = {
    "centroid_pair_distance": _centroid_pair_distance,
    "centroid_surface_variation": _centroid_surface_variation,
    "centroid_root_surface_variation": _centroid_root_surface_variation,
    "centroid_surface_variation_offset": _centroid_surface_variation_offset,
    "two_points": _two_points,
    "point_positions": _point_positions,
    "extended_fpfh": _extended_fpfh,
}

# Older names of the specs: the tasks that use them (make_spec accepts both).
ALIASES: dict[str, str] = {
    "rolled_towel": "centroid_pair_distance",
    "plastic_sheet": "centroid_surface_variation",
    "peg_in_hole": "two_points",
    "towel_folding": "extended_fpfh",
}


def spec_names() -> tuple[str, ...]:
    """Registered spec names (without the :data:`ALIASES`)."""
    return tuple(_REGISTRY)


def register_spec(name: str, factory: Callable[..., FeatureSpec]) -> None:
    """Register ``factory(**overrides) -> FeatureSpec`` under ``name`` (a new task)."""
    if name in _REGISTRY or name in ALIASES:
        raise ValueError(f"feature spec {name!r} is already registered")
    _REGISTRY[name] = factory


def make_spec(name: str, **overrides: Any) -> FeatureSpec:
    """The registered spec ``name`` (or an alias) with keyword overrides (e.g. ``pair=(0, -1)``).

    Raises:
      ValueError for an unknown name; TypeError for an unknown override.
    """
    name = ALIASES.get(name, name)
    if name not in _REGISTRY:
        raise ValueError(f"unknown feature spec {name!r}; registered: {', '.join(_REGISTRY)}")
    try:
        return _REGISTRY[name](**overrides)
    except TypeError as e:
        import inspect

        allowed = ", ".join(inspect.signature(_REGISTRY[name]).parameters)
        raise TypeError(f"make_spec({name!r}): {e}; allowed overrides: {allowed}") from None
