"""Online estimators of g(E[X]) at a styled vertex (SRE section 4; THEORY.md 1.3).

An estimator sees the inner samples X_j (n, 3) of n tree nodes one child index at a time
(``push``), keeps O(1) state per node whatever the number of samples, and returns the
estimate (``finish``). Nodes may need different numbers of samples (``counts``); a sample j is
pushed only for the nodes with ``counts > j``.

* :class:`Direct` - g(mean of N samples): biased, consistent (bias ~ tr(H Sigma) / 2N).
* :class:`Chebyshev` - g fitted by a Chebyshev interpolant on [lo, hi], powers of the mean
  estimated without bias by elementary symmetric polynomials (U-statistics): unbiased for the fit.
* :class:`PowerSeries` - random-prefix Taylor series about a pilot estimate b: unbiased when the
  series converges (SRE Eqs. 13 and 24).
* :class:`Sum`, :class:`Product`, :class:`Compose` - SRE Theorem 4.1: sums may share samples,
  products use disjoint samples, compositions feed i.i.d. inner estimates to an outer estimator.

Leaf estimators other than :class:`Direct` need a per-channel scalar function ``h`` (a
channelwise style's :meth:`~.base.Style.scalar`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import rng
from ..kernels import JIT


class Estimator:
    """Interface. ``begin`` returns a state dict; ``push`` updates it; ``finish`` gives (n, 3)."""

    def begin(self, n: int, keys: np.ndarray) -> dict:
        """State for n nodes; ``keys`` (n,) uint64 give each node's random stream (for random
        sample counts)."""
        raise NotImplementedError

    def counts(self, state: dict) -> np.ndarray:
        """(n,) number of samples each node needs."""
        raise NotImplementedError

    def push(self, state: dict, j: int, x: np.ndarray, sel: np.ndarray) -> None:
        """Sample j of the nodes ``sel`` (indices), values x (len(sel), 3)."""
        raise NotImplementedError

    def finish(self, state: dict, theta=None) -> np.ndarray:
        raise NotImplementedError


@nb.njit(**JIT)
def _welford_push(count, mean, m2, x, sel):
    """Add sample x[i] (m, 3) to the running count, mean and M2 of node sel[i] (serial)."""
    for i in range(sel.shape[0]):
        j = sel[i]
        k = count[j] + 1.0
        count[j] = k
        for c in range(3):
            dlt = x[i, c] - mean[j, c]
            mu = mean[j, c] + dlt / k
            mean[j, c] = mu
            m2[j, c] += dlt * (x[i, c] - mu)


class _Moments:
    """Running mean and variance (Welford) of the samples, for the inner-variance AOV."""

    @staticmethod
    def begin(state, n):
        state["m_n"] = np.zeros(n)
        state["m_mean"] = np.zeros((n, 3))
        state["m_m2"] = np.zeros((n, 3))

    @staticmethod
    def push(state, x, sel):
        _welford_push(state["m_n"], state["m_mean"], state["m_m2"], np.ascontiguousarray(x, np.float64),
                      np.ascontiguousarray(sel, np.int64))

    @staticmethod
    def variance(state) -> np.ndarray:
        """(n,) mean over channels of the unbiased sample variance (0 with fewer than 2 samples)."""
        n = state["m_n"]
        v = state["m_m2"].mean(axis=1) / np.maximum(n - 1.0, 1.0)
        return np.where(n > 1, v, 0.0)


def inner_variance(state: dict) -> np.ndarray:
    return _Moments.variance(state)


def inner_mean(state: dict) -> np.ndarray:
    """(n, 3) running mean of the inner samples: the estimate of I the style is applied to."""
    return state["m_mean"]


class Direct(Estimator):
    """g(mean of N samples) with g = ``style`` (any style, theta-dependent ones included)."""

    def __init__(self, n_samples: int, style):
        if n_samples < 1:
            raise ValueError("n_samples must be >= 1")
        self.n_samples = n_samples
        self.style = style

    def begin(self, n, keys):
        st = {"n": n}
        _Moments.begin(st, n)
        return st

    def counts(self, state):
        return np.full(state["n"], self.n_samples)

    def push(self, state, j, x, sel):
        _Moments.push(state, x, sel)

    def finish(self, state, theta=None):
        return self.style(state["m_mean"], theta)


class Mean(Direct):
    """The sample mean: an unbiased estimate of E[X] (direct application of the identity)."""

    def __init__(self, n_samples: int):
        super().__init__(n_samples, lambda I, theta: I)


def _esp_push(e: np.ndarray, x: np.ndarray, sel: np.ndarray, kmax: int) -> None:
    """Add sample x (m, 3) to elementary symmetric polynomials e (n, K+1, 3) of nodes sel."""
    es = e[sel]
    for k in range(kmax, 0, -1):
        es[:, k] += x * es[:, k - 1]
    e[sel] = es


class Chebyshev(Estimator):
    """Unbiased estimate of the degree-m Chebyshev interpolant of h on [lo, hi].

    With t = (2x - lo - hi) / (hi - lo), h~(x) = sum_k a_k t^k, and E[t]^k is estimated by
    e_k(t_1..t_N) / C(N, k), the mean of products of k distinct samples. Needs N >= m."""

    def __init__(self, h, degree: int, lo: float, hi: float, n_samples: int | None = None):
        if hi <= lo:
            raise ValueError("hi must be > lo")
        self.m = degree
        self.lo, self.hi = lo, hi
        self.n_samples = n_samples if n_samples is not None else degree
        if self.n_samples < degree:
            raise ValueError(f"needs at least {degree} samples for degree {degree}, got {self.n_samples}")
        cheb = np.polynomial.Chebyshev.interpolate(lambda t: h(0.5 * (t * (hi - lo) + lo + hi)), degree)
        self.coef = cheb.convert(kind=np.polynomial.Polynomial).coef  # monomial in t, len m+1
        self.coef = np.pad(self.coef, (0, degree + 1 - len(self.coef)))

    def approx(self, x: np.ndarray) -> np.ndarray:
        """The fitted polynomial h~(x) (what the estimator is unbiased for)."""
        t = (2.0 * x - self.lo - self.hi) / (self.hi - self.lo)
        return np.polynomial.polynomial.polyval(t, self.coef)

    def begin(self, n, keys):
        e = np.zeros((n, self.m + 1, 3))
        e[:, 0] = 1.0
        st = {"n": n, "e": e}
        _Moments.begin(st, n)
        return st

    def counts(self, state):
        return np.full(state["n"], self.n_samples)

    def push(self, state, j, x, sel):
        t = (2.0 * x - self.lo - self.hi) / (self.hi - self.lo)
        _esp_push(state["e"], t, sel, self.m)
        _Moments.push(state, x, sel)

    def finish(self, state, theta=None):
        N = self.n_samples
        inv_c = np.array([1.0 / math.comb(N, k) for k in range(self.m + 1)])
        return np.einsum("k,nkc->nc", self.coef * inv_c, state["e"])


class PowerSeries(Estimator):
    """Random-prefix Taylor series of h about a pilot estimate b (SRE Eqs. 13, 24).

    ``taylor(b, K)`` gives the coefficients a_0..a_K of h about b, per channel. The prefix
    length K has P(K >= k) = q^k; the series uses n = oversample * max(K, 1) samples after
    ``pilot`` pilot samples, whose mean (floored at ``floor``) is b:
    Y = sum_{k <= K} a_k(b) e_k(X - b) / C(n, k) / q^k. Unbiased given b when the series converges.

    The series of x^(1/gamma) about b converges only for |mu - b| < b, and an unlucky pilot
    (e.g. two samples that missed the light) puts b far below mu: the terms then grow like
    ((mu - b) / b)^k / q^k and one node can return 1e30. With ``fallback`` (the scalar map h) a
    node channel whose samples have a mean m with |m - b| >= radius * b returns h(m) instead,
    direct application: finite and consistent, biased like :class:`Direct` with that many
    samples. The test reads the node's own noisy samples, not mu, so it also fires on noisy nodes
    whose series would have converged (measured on gamma 2.2 with uniform(0.3, 1.7) samples: a
    few per cent of the node channels): the guard trades the estimator's unbiasedness there for
    finiteness. ``last_fallbacks`` counts the node channels that fell back."""

    SALT = 0x5E51E5

    def __init__(self, taylor, q: float = 0.6, oversample: int = 2, pilot: int = 2, floor: float = 1e-3,
                 kmax: int = 64, radius: float = 0.9, fallback=None):
        if not 0.0 < q < 1.0:
            raise ValueError("q must be in (0, 1)")
        if not 0.0 < radius <= 1.0:
            raise ValueError("radius must be in (0, 1]")
        self.taylor, self.q, self.over, self.pilot, self.floor, self.kmax = taylor, q, oversample, pilot, floor, kmax
        self.radius, self.fallback = radius, fallback
        self.last_fallbacks = 0

    def begin(self, n, keys):
        u = rng.uniform(rng.child_key(keys, 0, salt=self.SALT), 0)
        K = np.minimum(np.floor(np.log1p(-u) / math.log(self.q)).astype(np.int64), self.kmax)
        ns = self.over * np.maximum(K, 1)
        st = {"n": n, "K": K, "ns": ns, "b": np.zeros((n, 3)), "pilot_sum": np.zeros((n, 3))}
        e = np.zeros((n, int(K.max()) + 1, 3))
        e[:, 0] = 1.0
        st["e"] = e
        _Moments.begin(st, n)
        return st

    def counts(self, state):
        return self.pilot + state["ns"]

    def push(self, state, j, x, sel):
        _Moments.push(state, x, sel)
        if j < self.pilot:
            state["pilot_sum"][sel] += x
            if j == self.pilot - 1:
                state["b"][sel] = np.maximum(state["pilot_sum"][sel] / self.pilot, self.floor)
            return
        kmax = state["e"].shape[1] - 1
        _esp_push(state["e"], x - state["b"][sel], sel, kmax)

    def finish(self, state, theta=None):
        K, ns, e, b = state["K"], state["ns"], state["e"], state["b"]
        kmax = e.shape[1] - 1
        a = self.taylor(b, kmax)  # (n, 3, kmax + 1)
        out = np.zeros((state["n"], 3))
        for k in range(kmax + 1):
            use = K >= k
            c = np.array([1.0 / math.comb(int(m), k) if m >= k else 0.0 for m in ns])
            term = a[:, :, k] * e[:, k] * (c / self.q**k)[:, None]
            out += np.where(use[:, None], term, 0.0)
        self.last_fallbacks = 0
        if self.fallback is not None:
            # Per channel (power series takes per-channel styles only), against the mean of all the
            # node's samples: a black channel (b at its floor, every sample 0) falls back to h(0),
            # which is exact, without taking the lit channels with it.
            m = state["m_mean"]
            bad = np.abs(m - b) >= self.radius * b
            if np.any(bad):
                out = np.where(bad, self.fallback(m), out)
                self.last_fallbacks = int(bad.sum())
        return out


class Sum(Estimator):
    """Y = Y_1 + Y_2; both parts see the same samples (sharing is allowed for sums)."""

    def __init__(self, a: Estimator, b: Estimator):
        self.a, self.b = a, b

    def begin(self, n, keys):
        return {"a": self.a.begin(n, rng.child_key(keys, 1)), "b": self.b.begin(n, rng.child_key(keys, 2)), "n": n}

    def counts(self, state):
        return np.maximum(self.a.counts(state["a"]), self.b.counts(state["b"]))

    def push(self, state, j, x, sel):
        for part, est in (("a", self.a), ("b", self.b)):
            c = est.counts(state[part])[sel]
            use = c > j
            if np.any(use):
                est.push(state[part], j, x[use], sel[use])

    def finish(self, state, theta=None):
        return self.a.finish(state["a"], theta) + self.b.finish(state["b"], theta)


class Product(Estimator):
    """Y = Y_1 Y_2 with disjoint samples: the first counts go to Y_1, the next to Y_2."""

    def __init__(self, a: Estimator, b: Estimator):
        self.a, self.b = a, b

    def begin(self, n, keys):
        return {"a": self.a.begin(n, rng.child_key(keys, 1)), "b": self.b.begin(n, rng.child_key(keys, 2)), "n": n}

    def counts(self, state):
        return self.a.counts(state["a"]) + self.b.counts(state["b"])

    def push(self, state, j, x, sel):
        ca = self.a.counts(state["a"])[sel]
        first = j < ca
        if np.any(first):
            self.a.push(state["a"], j, x[first], sel[first])
        # The second part numbers its own samples from 0: sample j is its sample j - ca.
        for c in np.unique(ca[~first]):
            g = ~first & (ca == c)
            self.b.push(state["b"], int(j - c), x[g], sel[g])

    def finish(self, state, theta=None):
        return self.a.finish(state["a"], theta) * self.b.finish(state["b"], theta)


class Compose(Estimator):
    """Outer estimator fed with i.i.d. inner estimates: inner uses ``inner_n`` samples per estimate.

    Unbiased for f(h(E[X])) when the outer estimator is unbiased for f and the inner for h."""

    def __init__(self, outer: Estimator, inner_factory, inner_n: int):
        self.outer, self.inner_factory, self.inner_n = outer, inner_factory, inner_n

    def begin(self, n, keys):
        return {"outer": self.outer.begin(n, rng.child_key(keys, 1)), "n": n, "keys": keys,
                "inner": None, "group": -1, "inner_est": self.inner_factory()}

    def counts(self, state):
        return self.outer.counts(state["outer"]) * self.inner_n

    def push(self, state, j, x, sel):
        g, r = divmod(j, self.inner_n)
        inner = state["inner_est"]
        if g != state["group"]:  # a new inner estimate starts (only the current one is kept)
            state["inner"] = inner.begin(state["n"], rng.child_key(state["keys"], 100 + g))
            state["group"] = g
        inner.push(state["inner"], r, x, sel)
        if r == self.inner_n - 1:
            z = inner.finish(state["inner"])[sel]
            self.outer.push(state["outer"], g, z, sel)

    def finish(self, state, theta=None):
        return self.outer.finish(state["outer"], theta)
