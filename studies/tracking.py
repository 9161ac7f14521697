"""How well a closed loop tracks the gradient flow of its V (docs/j-study.md, "Metrics").

The reference dynamics of the gradient-flow-approximation controller is x' = -gamma grad V(x)
(docs/math.md section 2); :func:`gradient_flow_path` integrates it by RK4 (``lax.scan``) from the
closed loop's own start, and the functions below compare a sampled closed-loop path with it.
Everything but the flow is plain NumPy on arrays with the run axis first and the time axis second:
x (R, K, 3), phi (R, K', 3), u1 (R, K). Also here: the censored ranking of convergence times, the
lower median, Spearman's rho and its percentile bootstrap over candidates.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

CHORD_FLOOR = 1e-9  # m, the least chord of :func:`path_ratio`
DEADBAND = 1e-3  # m/s, |u_1| below it is no direction for :func:`reversals`


# ---------------------------------------------------------------- the reference path


def gradient_flow_path(
    V: Callable, params, x0, gamma, dt: float, samples: int, substeps: int = 2
) -> np.ndarray:
    """phi(t_k), t_k = k dt, k = 0 .. samples - 1, of phi' = -gamma grad V(phi), phi(0) = x0: classical
    RK4 with ``substeps`` steps of dt / substeps per sample (``lax.scan``), batched over runs.

    V(params, x) as the candidate families have it; params a pytree with a leading run axis R,
    x0 (R, 3), gamma (R,) or a scalar. Returns (R, samples, 3)."""
    x0 = jnp.asarray(x0, jnp.float64)
    gamma = jnp.broadcast_to(jnp.asarray(gamma, jnp.float64), x0.shape[:1])
    h = dt / substeps

    def one(prm, x, g):
        grad = jax.grad(lambda y: V(prm, y))

        def f(y):
            return -g * grad(y)

        def rk4(y, _):
            k1 = f(y)
            k2 = f(y + 0.5 * h * k1)
            k3 = f(y + 0.5 * h * k2)
            k4 = f(y + h * k3)
            return y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4), None

        def sample(y, _):
            nxt, _ = jax.lax.scan(rk4, y, None, length=substeps)
            return nxt, y

        _, path = jax.lax.scan(sample, x, None, length=samples)
        return path

    return np.asarray(jax.jit(jax.vmap(one))(params, x0, gamma))


def values_along(V: Callable, params, path) -> np.ndarray:
    """V at every sample of paths (R, K, 3) -> (R, K); params with the run axis R."""
    path = jnp.asarray(path, jnp.float64)
    return np.asarray(jax.jit(jax.vmap(lambda prm, xs: jax.vmap(lambda y: V(prm, y))(xs)))(params, path))


# ---------------------------------------------------------------- tracking metrics


def rms_distance(x, phi) -> np.ndarray:
    """sqrt(mean_k |x(t_k) - phi(t_k)|^2) over the K samples of x (phi at least as long): (R,)."""
    x, phi = np.asarray(x), np.asarray(phi)
    k = x.shape[1]
    return np.sqrt(np.mean(np.sum((x - phi[:, :k]) ** 2, axis=-1), axis=1))


def progress_distance(x, phi, v_x, v_phi, v0, p: float) -> np.ndarray:
    """d_p = |x(s_p) - phi(t_p)| at matched progress p in V (docs/j-study.md): the level is
    (1 - p) V(x0); t_p the first flow sample at or below it (else the flow's last sample), s_p the
    first closed-loop sample at or below it (else the closed-loop sample of least V). (R,)."""
    x, phi, v_x, v_phi = map(np.asarray, (x, phi, v_x, v_phi))
    level = (1.0 - p) * np.asarray(v0)[:, None]
    below_phi, below_x = v_phi <= level, v_x <= level
    tp = np.where(below_phi.any(axis=1), np.argmax(below_phi, axis=1), phi.shape[1] - 1)
    sp = np.where(below_x.any(axis=1), np.argmax(below_x, axis=1), np.argmin(v_x, axis=1))
    r = np.arange(len(x))
    return np.linalg.norm(x[r, sp] - phi[r, tp], axis=-1)


def path_ratio(x) -> np.ndarray:
    """Length of the position path (x1, x2) over its chord |p(last) - p(0)| (at least
    CHORD_FLOOR): 1 for a straight path, (R,)."""
    p = np.asarray(x)[..., :2]
    length = np.sum(np.linalg.norm(np.diff(p, axis=1), axis=-1), axis=1)
    chord = np.maximum(np.linalg.norm(p[:, -1] - p[:, 0], axis=-1), CHORD_FLOOR)
    return length / chord


def excursion(x_init, phi) -> np.ndarray:
    """max over the samples of x_init (the initial stage) of the distance from the closed-loop
    position to the nearest sample of the flow's position path phi: (R,), m. The flow's own path
    has excursion 0 whatever its speed along it."""
    from scipy.spatial import cKDTree

    p, q = np.asarray(x_init)[..., :2], np.asarray(phi)[..., :2]
    return np.array([np.max(cKDTree(qi).query(pi)[0]) for pi, qi in zip(p, q)])


def reversals(u1, deadband: float = DEADBAND) -> np.ndarray:
    """Sign changes of u_1 (the driving direction) along each row, samples with |u_1| < deadband
    skipped: (R,) integers."""
    u1 = np.asarray(u1)
    out = np.zeros(len(u1), dtype=int)
    for i, row in enumerate(u1):
        s = np.sign(row[np.abs(row) >= deadband])
        out[i] = int(np.count_nonzero(s[1:] != s[:-1]))
    return out


# ---------------------------------------------------------------- convergence, censored


def censored_score(t_conv, final_distance, horizon: float) -> np.ndarray:
    """t_conv where the run converged, horizon + distance at the horizon where it did not: every
    censored run ranks after every converged one, and censored runs rank by their distance."""
    t = np.asarray(t_conv, dtype=float)
    d = np.asarray(final_distance, dtype=float)
    if np.any(np.isfinite(t) & (t > horizon)):
        raise ValueError("censored_score: a converged time beyond the horizon")
    return np.where(np.isfinite(t), t, horizon + d)


def lower_median(a, axis: int = -1) -> np.ndarray:
    """The ((n - 1) // 2)-th smallest along axis: a median that is one of the values."""
    a = np.sort(np.asarray(a), axis=axis)
    return np.take(a, (a.shape[axis] - 1) // 2, axis=axis)


# ---------------------------------------------------------------- rank correlation


def _ranks(a: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    if np.any(np.isnan(a)):
        raise ValueError("ranks: NaN values cannot be ranked")
    return rankdata(a, method="average", axis=-1)


def _rho_of_ranks(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    ra = ra - ra.mean(axis=-1, keepdims=True)
    rb = rb - rb.mean(axis=-1, keepdims=True)
    den = np.sqrt(np.sum(ra**2, axis=-1) * np.sum(rb**2, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.sum(ra * rb, axis=-1) / np.where(den > 0, den, 1.0), np.nan)


def spearman(a, b) -> float | None:
    """Spearman's rho (Pearson's r of the ranks, ties averaged); None when either side is constant."""
    r = float(_rho_of_ranks(_ranks(np.asarray(a, float)), _ranks(np.asarray(b, float))))
    return None if np.isnan(r) else r


def bootstrap_ci(a, b, resamples: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float] | None:
    """Percentile bootstrap interval of Spearman's rho: the candidates resampled with replacement
    ``resamples`` times (NumPy generator ``seed``), resamples with a constant side dropped; None
    when fewer than half remain."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), size=(resamples, len(a)))
    rho = _rho_of_ranks(_ranks(a[idx]), _ranks(b[idx]))
    rho = rho[~np.isnan(rho)]
    if len(rho) < resamples / 2:
        return None
    lo, hi = np.percentile(rho, [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)
