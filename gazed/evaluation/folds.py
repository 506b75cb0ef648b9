"""K-fold splits of the human movements for judging the motion model out of sample.

A movement is judged against a model that never saw it. The person looked at
some targets many times, so a split by movement alone would mostly hold out
repeats of targets the model knows, and a split by target alone would never
ask what the model does on a target it knows but with a new movement. So:

- end points are grouped into clusters (greedy, in data order: a movement
  joins the first cluster whose seed is within `radius_deg` of it);
- a cluster with at least `repeat_min` movements (a target the person
  repeated) has its movements dealt round the folds, so each fold holds out
  repeats of targets that are also in its training part;
- smaller clusters go whole to one fold: new targets for that fold's model.

Deterministic for a given seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RADIUS_DEG = 5.0      # end points this close are "the same target" (issue 21's clusters)
REPEAT_MIN = 3        # a target repeated this often is dealt across the folds


def end_point_clusters(ends: np.ndarray, radius_deg: float = RADIUS_DEG) -> np.ndarray:
    """(N,) cluster label of each (N, 2) end point (see the module doc)."""
    e = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    labels = -np.ones(len(e), dtype=np.int64)
    n = 0
    for i in range(len(e)):
        if labels[i] >= 0:
            continue
        near = (np.linalg.norm(e - e[i], axis=1) <= radius_deg) & (labels < 0)
        labels[near] = n
        n += 1
    return labels


@dataclass(frozen=True)
class Folds:
    """Which fold holds each movement out, and the clusters that decided it."""

    fold: np.ndarray        # (N,) int in [0, k)
    cluster: np.ndarray     # (N,) end-point cluster
    k: int

    def test(self, f: int) -> np.ndarray:
        """Indices held out by fold f."""
        return np.flatnonzero(self.fold == f)

    def train(self, f: int) -> np.ndarray:
        """Indices fold f's model is trained on."""
        return np.flatnonzero(self.fold != f)

    def repeated(self, f: int) -> np.ndarray:
        """Held-out indices of fold f whose target is also in its training part."""
        te = self.test(f)
        known = set(self.cluster[self.train(f)].tolist())
        return te[np.isin(self.cluster[te], list(known))]

    def describe(self) -> dict:
        sizes = np.bincount(self.fold, minlength=self.k)
        rep = [len(self.repeated(f)) for f in range(self.k)]
        return {"k": self.k, "held_out": sizes.tolist(), "held_out_repeats_of_known_targets": rep,
                "held_out_new_targets": [int(s - r) for s, r in zip(sizes, rep)],
                "clusters": int(self.cluster.max() + 1) if len(self.cluster) else 0}


def make_folds(ends: np.ndarray, k: int, *, seed: int = 0, radius_deg: float = RADIUS_DEG,
               repeat_min: int = REPEAT_MIN) -> Folds:
    """Split the movements with end points `ends` into k folds (module doc)."""
    e = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    if k < 2:
        raise ValueError("need at least 2 folds")
    if len(e) < 2 * k:
        raise ValueError(f"{len(e)} movements are too few for {k} folds")
    labels = end_point_clusters(e, radius_deg)
    rng = np.random.default_rng(seed)
    fold = -np.ones(len(e), dtype=np.int64)
    nxt = 0                                  # the next fold to deal to: keeps the sizes even
    for c in rng.permutation(int(labels.max()) + 1):
        members = np.flatnonzero(labels == c)
        if len(members) >= repeat_min:
            for j, i in enumerate(rng.permutation(members)):
                fold[i] = (nxt + j) % k
            nxt = (nxt + len(members)) % k
        else:
            fold[members] = nxt
            nxt = (nxt + 1) % k
    return Folds(fold, labels, k)
