"""Input sets U and the pointwise infimum inf_{u in U} ||F_m(x) u + p|| (docs/math.md section 3).

U = R^m uses the system's rho (closed form or projection). Bounded sets are convex polygons in
R^2 (a box |u_i| <= b_i, or the differential-drive diamond |u_1| + (d/2)|u_2| <= v of docs/robot.md);
their infimum is computed exactly: the unconstrained minimiser if it is feasible, otherwise the
best point on the polygon's edges (each a one-dimensional clipped least-squares problem).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .systems import ControlAffineSystem


@dataclass(frozen=True)
class Unbounded:
    """U = R^m."""

    def describe(self) -> str:
        return "unbounded"

    def to_json(self) -> dict:
        return {"kind": "unbounded"}


@dataclass(frozen=True)
class BoxInputs:
    """U = {u : |u_i| <= bounds_i}, two inputs."""

    bounds: tuple[float, float]

    def __post_init__(self) -> None:
        if len(self.bounds) != 2:
            raise InputError(f"U box: need 2 bounds (B1,B2), got {len(self.bounds)}")
        for i, b in enumerate(self.bounds):
            if not (np.isfinite(b) and b > 0):
                raise InputError(f"U box: bound B{i + 1} must be a finite number > 0, got {b}")

    def vertices(self) -> np.ndarray:
        b1, b2 = self.bounds
        return np.array([[b1, b2], [-b1, b2], [-b1, -b2], [b1, -b2]])

    def describe(self) -> str:
        return f"box:{self.bounds[0]:g},{self.bounds[1]:g}"

    def to_json(self) -> dict:
        return {"kind": "box", "bounds": list(self.bounds)}


@dataclass(frozen=True)
class DiffDrive:
    """U = {u : |u_1| + (d/2)|u_2| <= v}: one wheel-speed limit v (m/s), wheel separation d (m)."""

    v_wheel: float
    separation: float

    def __post_init__(self) -> None:
        for name, val in (("V (wheel speed limit)", self.v_wheel), ("D (wheel separation)", self.separation)):
            if not (np.isfinite(val) and val > 0):
                raise InputError(f"U diffdrive: {name} must be a finite number > 0, got {val}")

    def vertices(self) -> np.ndarray:
        v, w = self.v_wheel, 2.0 * self.v_wheel / self.separation
        return np.array([[v, 0.0], [0.0, w], [-v, 0.0], [0.0, -w]])

    def describe(self) -> str:
        return f"diffdrive:{self.v_wheel:g},{self.separation:g}"

    def to_json(self) -> dict:
        return {"kind": "diffdrive", "v_wheel": self.v_wheel, "separation": self.separation}


InputSet = Unbounded | BoxInputs | DiffDrive


@dataclass(frozen=True)
class Polygon:
    """A bounded input set as data: its counter-clockwise vertices, shape (k, 2).

    What the jitted J_X takes in place of a ``BoxInputs`` or ``DiffDrive`` (:func:`as_data`): the
    vertices are a leaf of the pytree, not a compile-time constant, so one program serves every
    bound of a given vertex count.
    """

    points: jax.Array

    def vertices(self) -> jax.Array:
        return self.points

    def describe(self) -> str:
        return f"polygon of {self.points.shape[0]} vertices"


jax.tree_util.register_dataclass(Unbounded, data_fields=[], meta_fields=[])
jax.tree_util.register_dataclass(Polygon, data_fields=["points"], meta_fields=[])


def as_data(inputs: InputSet | Polygon, dtype) -> Unbounded | Polygon:
    """``inputs`` as a jit argument: ``Unbounded`` has no leaves; a bounded set its vertices."""
    if isinstance(inputs, (Unbounded, Polygon)):
        return inputs
    return Polygon(jnp.asarray(inputs.vertices(), dtype))


def check_inputs(system: ControlAffineSystem, inputs: InputSet | Polygon) -> None:
    """Bounded input sets are polygons in R^2: they need a system with two inputs."""
    if not isinstance(inputs, Unbounded) and system.m != 2:
        raise InputError(
            f"U {inputs.describe()}: bounded input sets need a system with 2 inputs, {system.name} has {system.m}"
        )


def _inside_polygon(u: jax.Array, vertices: jax.Array) -> jax.Array:
    """True when u lies in the convex polygon with counter-clockwise vertices."""
    edges = jnp.roll(vertices, -1, axis=0) - vertices
    rel = u[None, :] - vertices
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return jnp.all(cross >= 0)


def polygon_residual(a: jax.Array, p: jax.Array, vertices: jax.Array) -> jax.Array:
    """min_{u in polygon} ||a u + p|| for a of shape (n, 2), exact.

    The objective is a convex quadratic; its minimum over a convex polygon is the unconstrained
    minimum when that is feasible, and otherwise lies on an edge.
    """
    gram = a.T @ a
    rhs = -a.T @ p
    det = gram[0, 0] * gram[1, 1] - gram[0, 1] * gram[1, 0]
    regular = jnp.abs(det) > 1e-12 * (1.0 + jnp.trace(gram) ** 2)
    safe_det = jnp.where(regular, det, 1.0)
    u_free = (
        jnp.array([gram[1, 1] * rhs[0] - gram[0, 1] * rhs[1], gram[0, 0] * rhs[1] - gram[1, 0] * rhs[0]])
        / safe_det
    )
    free_ok = regular & _inside_polygon(u_free, vertices)
    free_sq = jnp.sum((a @ u_free + p) ** 2)

    starts = vertices
    dirs = jnp.roll(vertices, -1, axis=0) - vertices

    def edge_sq(v0: jax.Array, d: jax.Array) -> jax.Array:
        r0 = a @ v0 + p
        w = a @ d
        ww = w @ w
        t = jnp.clip(-(r0 @ w) / jnp.where(ww > 0, ww, 1.0), 0.0, 1.0)
        r = r0 + t * w
        return r @ r

    best_edge = jnp.min(jax.vmap(edge_sq)(starts, dirs))
    best = jnp.where(free_ok, jnp.minimum(free_sq, best_edge), best_edge)
    positive = best > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, best, 1.0)), 0.0)


def residual(system: ControlAffineSystem, inputs: InputSet | Polygon, x: jax.Array, p: jax.Array) -> jax.Array:
    """inf_{u in U} ||sum_i u_i f_i(x) + p|| for one point x, shape (n,), and one p, shape (n,)."""
    if isinstance(inputs, Unbounded):
        return system.rho(x, p)
    check_inputs(system, inputs)
    verts = jnp.asarray(inputs.vertices(), dtype=p.dtype)
    return polygon_residual(system.input_matrix(x), p, verts)
