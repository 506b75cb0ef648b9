"""Two-sample tests for "is this set of movements drawn like the human one?".

Pure numpy, no fitting beyond a logistic regression:

- `energy_u`: the unbiased (U-statistic) estimator of the squared energy
  distance 2 E|X-Y| - E|X-X'| - E|Y-Y'| (Szekely & Rizzo). The within-set
  means leave out each point's zero distance to itself, so two samples of one
  distribution give 0 on average (it can come out slightly negative); the
  biased V-statistic, and its square root, do not (between two random halves
  of the 167 human movements the bias alone is 0.27).
- `permutation_p`: the share of label permutations of the pooled sample whose
  statistic is at least the observed one ((1 + count) / (1 + n), never 0).
- `RobustScale`: features centred on a reference's median and divided by its
  inter-quartile range, fitted on training data only, so held-out scores do
  not leak into their own scale and one heavy-tailed feature cannot dominate.
- `classifier_accuracy`: a classifier two-sample test (Lopez-Paz & Oquab
  2017): an L2 logistic regression trained to tell the two sets apart,
  scored on folds it was not trained on; 0.5 means it cannot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Statistic = Callable[[np.ndarray, np.ndarray], float]


def _finite_rows(x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    return a[np.all(np.isfinite(a), axis=1)]


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1), 0.0))


def energy_u(x, y) -> float:
    """Unbiased estimate of the squared energy distance between (n, d) and (m, d)
    samples (rows with a NaN dropped); 0 in expectation for one distribution."""
    a, b = _finite_rows(x), _finite_rows(y)
    n, m = len(a), len(b)
    if n < 2 or m < 2:
        return float("nan")
    xy = _pairwise(a, b).mean()
    xx = _pairwise(a, a).sum() / (n * (n - 1))
    yy = _pairwise(b, b).sum() / (m * (m - 1))
    return float(2.0 * xy - xx - yy)


def energy_u_from(dist: np.ndarray, n: int) -> float:
    """`energy_u` from the pooled (n + m, n + m) distance matrix, the first n
    rows being the first sample (what a permutation test reuses)."""
    N = len(dist)
    m = N - n
    xy = dist[:n, n:].mean()
    xx = dist[:n, :n].sum() / (n * (n - 1))
    yy = dist[n:, n:].sum() / (m * (m - 1))
    return float(2.0 * xy - xx - yy)


def permutation_p(x, y, *, n_perm: int = 999, seed: int = 0) -> tuple[float, float]:
    """(energy_u, permutation p value) for the hypothesis that x and y come from
    one distribution; the pooled distance matrix is computed once."""
    a, b = _finite_rows(x), _finite_rows(y)
    if len(a) < 2 or len(b) < 2:
        return float("nan"), float("nan")
    pooled = np.vstack([a, b])
    dist = _pairwise(pooled, pooled)
    obs = energy_u_from(dist, len(a))
    rng = np.random.default_rng(seed)
    count = 0
    for _ in range(n_perm):
        idx = rng.permutation(len(pooled))
        if energy_u_from(dist[np.ix_(idx, idx)], len(a)) >= obs:
            count += 1
    return obs, float((1 + count) / (1 + n_perm))


@dataclass(frozen=True)
class RobustScale:
    """Centre on the reference's median, divide by its inter-quartile range."""

    centre: np.ndarray
    iqr: np.ndarray

    @classmethod
    def fit(cls, ref) -> RobustScale:
        r = np.asarray(ref, dtype=np.float64)
        centre = np.nanmedian(r, axis=0)
        iqr = np.nanpercentile(r, 75, axis=0) - np.nanpercentile(r, 25, axis=0)
        return cls(centre, np.where(iqr > 1e-12, iqr, 1.0))

    def __call__(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.centre) / self.iqr


def _logistic_fit(x: np.ndarray, y: np.ndarray, l2: float, iters: int = 50) -> np.ndarray:
    """Newton's method on the L2-penalised log-likelihood; x has a bias column."""
    w = np.zeros(x.shape[1])
    reg = np.full(x.shape[1], l2)
    reg[-1] = 0.0                                  # the bias is not penalised
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-np.clip(x @ w, -30, 30)))
        g = x.T @ (p - y) + reg * w
        h = (x * (p * (1 - p))[:, None]).T @ x + np.diag(reg) + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(h, g)
        w -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    return w


def classifier_accuracy(x, y, *, folds: int = 5, l2: float = 1.0, seed: int = 0) -> float:
    """Held-out accuracy of a logistic regression telling x (label 0) from y
    (label 1), k-fold; the larger set is subsampled so both weigh the same
    (0.5 = indistinguishable). Features are standardised on each training fold."""
    a, b = _finite_rows(x), _finite_rows(y)
    rng = np.random.default_rng(seed)
    n = min(len(a), len(b))
    if n < folds:
        return float("nan")
    a = a[rng.permutation(len(a))[:n]]
    b = b[rng.permutation(len(b))[:n]]
    data = np.vstack([a, b])
    label = np.r_[np.zeros(n), np.ones(n)]
    fold = np.r_[rng.permutation(n) % folds, rng.permutation(n) % folds]
    right = 0
    for k in range(folds):
        tr, te = fold != k, fold == k
        mu, sd = data[tr].mean(0), data[tr].std(0)
        sd = np.where(sd > 1e-12, sd, 1.0)
        z = (data - mu) / sd
        z = np.hstack([z, np.ones((len(z), 1))])
        w = _logistic_fit(z[tr], label[tr], l2)
        right += int(np.sum(((z[te] @ w) > 0) == (label[te] > 0.5)))
    return float(right / len(data))
