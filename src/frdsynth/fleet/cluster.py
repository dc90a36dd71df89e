"""k-medoids clustering of a fleet on a distance matrix (FasterPAM, the ``kmedoids`` package), the rule
that picks the members a cluster's controller is designed on, and a 2-D embedding for the report."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError


@dataclass(frozen=True)
class Clustering:
    """A partition of n units into k clusters around medoids.

    ``labels`` (n,): cluster of each unit, 0..k-1; ``medoids`` (k,): the unit index of each cluster's
    medoid, increasing (cluster c is the one whose medoid is the c-th smallest index); ``sizes`` (k,);
    ``loss``: the sum over the units of the distance to their medoid.
    """

    k: int
    labels: np.ndarray
    medoids: np.ndarray
    sizes: np.ndarray
    loss: float

    def __post_init__(self) -> None:
        for name in ("labels", "medoids", "sizes"):
            a = np.array(getattr(self, name), dtype=np.intp)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.medoids.shape != (self.k,) or self.sizes.shape != (self.k,):
            raise ValidationError(f"a clustering with k = {self.k} needs k medoids and k sizes")
        if np.any((self.labels < 0) | (self.labels >= self.k)):
            raise ValidationError(f"cluster labels must be in 0..{self.k - 1}")

    @property
    def n(self) -> int:
        return self.labels.size

    def members(self, c: int) -> np.ndarray:
        """Unit indices of cluster ``c``, increasing."""
        _check_cluster(self, c)
        return np.flatnonzero(self.labels == c)


def _check_cluster(clustering: Clustering, c) -> int:
    if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 0 <= c < clustering.k:
        raise ValidationError(f"cluster must be an integer in 0..{clustering.k - 1} (got {c!r})")
    return int(c)


def check_distances(D) -> np.ndarray:
    """``D`` as a float (n, n) array, n >= 1, after checking it is a distance matrix: finite,
    non-negative, symmetric (to 1e-12 relative), zero diagonal."""
    D = np.asarray(D, dtype=float)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] == 0:
        raise ValidationError(f"the distance matrix must be square (n, n) with n >= 1 (got shape {D.shape})")
    if not np.all(np.isfinite(D)):
        raise ValidationError("the distance matrix contains NaN or inf")
    if np.any(D < 0):
        raise ValidationError("the distance matrix has negative entries")
    if np.any(np.diag(D) != 0):
        raise ValidationError("the distance matrix must be zero on the diagonal")
    if np.max(np.abs(D - D.T), initial=0.0) > 1e-12 * max(1.0, float(D.max())):
        raise ValidationError("the distance matrix is not symmetric")
    return D


def _from_medoids(D: np.ndarray, medoids) -> Clustering:
    """The clustering that assigns every unit to its nearest medoid (ties: the smaller medoid index);
    each medoid to itself."""
    medoids = np.sort(np.asarray(medoids, dtype=np.intp))
    labels = np.argmin(D[:, medoids], axis=1)
    labels[medoids] = np.arange(medoids.size)
    k = medoids.size
    return Clustering(k, labels, medoids, np.bincount(labels, minlength=k),
                      float(D[np.arange(D.shape[0]), medoids[labels]].sum()))


def cluster(D, k: int, seed: int) -> Clustering:
    """k-medoids clustering of the units of the distance matrix ``D`` (n, n).

    FasterPAM (Schubert & Rousseeuw 2021) from a random initialisation drawn from ``seed``, single
    threaded so that a seed gives one result. k = 1 gives the 1-medoid (the unit with the least total
    distance to all others; ties: the smallest index), k >= n one cluster per unit. Clusters are
    numbered by increasing medoid index.
    """
    D = check_distances(D)
    n = D.shape[0]
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValidationError(f"k must be a positive integer (got {k!r})")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValidationError(f"seed must be a non-negative integer (got {seed!r})")
    if k >= n:
        return _from_medoids(D, np.arange(n))
    if k == 1:
        return _from_medoids(D, [int(np.argmin(D.sum(axis=1)))])
    import kmedoids

    result = kmedoids.fasterpam(np.ascontiguousarray(D), int(k), random_state=int(seed), n_cpu=1)
    return _from_medoids(D, result.medoids)


def design_members(D, clustering: Clustering, c: int, *, max_members: int = 9) -> np.ndarray:
    """The members of cluster ``c`` that its controller is designed on: all of them when there are at
    most ``max_members``, else a subset that covers the cluster's extremes.

    Farthest-point rule: start from the medoid; then repeatedly add the member farthest from those
    already chosen (largest distance to its nearest chosen one; ties: the smallest index), until
    ``max_members`` are chosen. Returns unit indices in the order chosen, the medoid first. (The
    designed controller is verified on every member afterwards.)
    """
    D = check_distances(D)
    if D.shape[0] != clustering.n:
        raise ValidationError(f"the distance matrix has {D.shape[0]} units, the clustering {clustering.n}")
    c = _check_cluster(clustering, c)
    if isinstance(max_members, bool) or not isinstance(max_members, (int, np.integer)) or max_members < 1:
        raise ValidationError(f"max_members must be a positive integer (got {max_members!r})")
    members = clustering.members(c)
    medoid = int(clustering.medoids[c])
    chosen = [medoid]
    nearest = D[medoid, members].copy()  # distance of each member to its nearest chosen one
    nearest[members == medoid] = -np.inf  # chosen ones stay out, even among duplicates
    for _ in range(min(max_members, members.size) - 1):
        i = int(np.argmax(nearest))
        chosen.append(int(members[i]))
        np.minimum(nearest, D[members[i], members], out=nearest)
        nearest[i] = -np.inf
    return np.array(chosen, dtype=np.intp)


def embedding_2d(D) -> np.ndarray:
    """Classical multidimensional scaling of ``D`` to the plane, (n, 2): the top two eigenvectors of the
    doubly centred -D^2/2, scaled by the square roots of their eigenvalues (negative ones clipped to 0).
    Exact (up to rotation and reflection) when the distances are Euclidean in the plane. Signs are fixed
    so that each axis's largest-magnitude coordinate is positive."""
    D = check_distances(D)
    n = D.shape[0]
    J = np.eye(n) - 1.0 / n
    B = -0.5 * J @ (D * D) @ J
    lam, V = np.linalg.eigh((B + B.T) / 2)
    order = np.argsort(lam)[::-1][:2]
    X = np.zeros((n, 2))
    for col, idx in enumerate(order):
        v = V[:, idx] * np.sqrt(max(lam[idx], 0.0))
        X[:, col] = v if v[np.argmax(np.abs(v))] >= 0 else -v
    return X
