"""The structured conic program that every synthesis step produces, solver-neutral.

Decision vector x = (theta, gamma): theta dense and small (controller coefficients), gamma one slack per
H2 cone. The problem is

    minimise    c_theta . theta + c_gamma . gamma
    subject to  for every SOC block and every cone k of it:
                    s_k = h[k] - G[k] @ theta - g[k] * gamma[gamma_index[k]]  in  SOC(dim)
                for every linear block:
                    s = h - G_theta @ theta - G_gamma @ gamma  in  K  (K = R+^m or {0}^m)

with SOC(d) = {s in R^d : s_0 >= ||s_1..s_{d-1}||}. Every cone touches theta and at most one gamma entry,
and every gamma entry appears in at most one cone: this is the arrow structure a structured solver
eliminates cone by cone (METHOD section 10). Linear rows may couple many gamma entries (an averaged H2
bound), but there are few of them.

Each block carries a ``name`` (the constraint group) and per-cone ``plant`` and ``freq_index`` tags so a
solver's dual certificate or the primal slacks can be mapped back to "which constraint, which plant, which
frequency" for diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import ValidationError


@dataclass(frozen=True)
class PolyRows:
    """The rows of an SOC block in factored (polynomial) form, as the synthesis assembles them.

    Every theta entry belongs to one block beta of ``ConicProblem.theta_blocks`` = ((start, length,
    power), ...), and its column in the cone rows is a monomial of the evaluation point: with z the
    point of cone k (``z[point[k]]``, on the unit circle: the values of z^-1 on a frequency grid),

        G[k, a, start_beta + j] = Re(C[k, a, beta] * z^(power_beta + j)),   j = 0 .. length_beta - 1.

    So a cone stores nb complex numbers per row instead of n_theta reals, products with G become
    polynomial evaluations at the points, and G^T W G a sum of power moments over the points (what the
    structured interior-point method exploits, ``solvers.ipm_kkt``).

    Parameters
    ----------
    z : (P,) complex, the evaluation points.
    point : (K,) int, the point of every cone.
    C : (K, d, nb) complex.
    """

    z: np.ndarray
    point: np.ndarray
    C: np.ndarray

    def __post_init__(self) -> None:
        if self.C.ndim != 3 or self.point.shape != (self.C.shape[0],):
            raise ValidationError("factored SOC rows: C must be (K, d, nb) and point (K,)")
        if self.point.size and (self.point.min() < 0 or self.point.max() >= self.z.size):
            raise ValidationError("factored SOC rows: point index out of range")
        # the solver's power sums use conj(z^e) = z^-e
        if self.z.size and np.max(np.abs(np.abs(self.z) - 1.0)) > 1e-12:
            raise ValidationError("factored SOC rows: the evaluation points must lie on the unit circle")

    def dense(self, theta_blocks: tuple[tuple[int, int, int], ...], n_theta: int) -> np.ndarray:
        """G (K, d, n_theta) from the factored form."""
        K, d, nb = self.C.shape
        if nb != len(theta_blocks):
            raise ValidationError(f"factored SOC rows have {nb} blocks, the problem {len(theta_blocks)}")
        G = np.zeros((K, d, n_theta))
        zk = self.z[self.point]
        for b, (start, length, power) in enumerate(theta_blocks):
            pw = zk[:, None] ** (power + np.arange(length))[None, :]  # (K, length)
            G[:, :, start : start + length] = np.real(self.C[:, :, b, None] * pw[:, None, :])
        return G


class SOCBlock:
    """``count`` second-order cones of one dimension. See the module docstring for the convention.

    Parameters
    ----------
    name : str
        Constraint group, e.g. ``"Hinf S dsa"``.
    G : (K, d, n_theta) float, or None with ``poly``
        Dense coefficients; with ``poly`` given they are formed (once) only when ``G`` is read.
    h : (K, d) float
    gamma_index : (K,) int or None
        Index into gamma of the slack this cone touches; None when no cone of the block has one.
    g : (K, d) float or None
        Coefficients of that slack.
    plant, freq_index : (K,) int
        Tags for diagnostics.
    poly : PolyRows or None
        The factored form of G (needs the problem's ``theta_blocks``).
    """

    def __init__(self, name: str, G: np.ndarray | None, h: np.ndarray, gamma_index: np.ndarray | None = None,
                 g: np.ndarray | None = None, plant: np.ndarray | None = None,
                 freq_index: np.ndarray | None = None, poly: PolyRows | None = None) -> None:
        self.name, self.h, self.gamma_index, self.g = name, h, gamma_index, g
        self.plant, self.freq_index, self.poly = plant, freq_index, poly
        self._G = G
        self._theta_blocks: tuple | None = None
        self._n_theta: int | None = None
        if G is None and poly is None:
            raise ValidationError(f"SOC block {name!r}: give G or its factored form")
        if h.ndim != 2:
            raise ValidationError(f"SOC block {name!r}: h must be (K, d), got {h.shape}")
        if G is not None and (G.ndim != 3 or h.shape != G.shape[:2]):
            raise ValidationError(f"SOC block {name!r}: G {G.shape} and h {h.shape} mismatch")
        if poly is not None and poly.C.shape[:2] != h.shape:
            raise ValidationError(f"SOC block {name!r}: factored rows {poly.C.shape[:2]} and h {h.shape} mismatch")
        if h.shape[1] < 1:
            raise ValidationError(f"SOC block {name!r}: cone dimension must be >= 1")
        if (gamma_index is None) != (g is None):
            raise ValidationError(f"SOC block {name!r}: gamma_index and g go together")
        if g is not None and (g.shape != h.shape or gamma_index.shape != (self.count,)):
            raise ValidationError(f"SOC block {name!r}: gamma coefficients have the wrong shape")

    def _attach(self, theta_blocks: tuple, n_theta: int) -> None:
        """Called by ConicProblem: the theta layout the factored form refers to."""
        self._theta_blocks, self._n_theta = theta_blocks, n_theta

    @property
    def G(self) -> np.ndarray:
        if self._G is None:
            if self._theta_blocks is None:
                raise ValidationError(f"SOC block {self.name!r}: factored rows outside a ConicProblem")
            self._G = self.poly.dense(self._theta_blocks, self._n_theta)
        return self._G

    def replace(self, **changes) -> "SOCBlock":
        """A copy with some fields changed; changing ``G`` drops the factored form."""
        kw = dict(name=self.name, G=self._G, h=self.h, gamma_index=self.gamma_index, g=self.g,
                  plant=self.plant, freq_index=self.freq_index, poly=self.poly)
        if "G" in changes:
            kw["poly"] = None
        kw.update(changes)
        if kw["G"] is None and kw["poly"] is self.poly and self.poly is not None and self._theta_blocks is not None:
            blk = SOCBlock(**kw)
            blk._attach(self._theta_blocks, self._n_theta)
            return blk
        return SOCBlock(**kw)

    @property
    def count(self) -> int:
        return self.h.shape[0]

    @property
    def dim(self) -> int:
        return self.h.shape[1]


@dataclass(frozen=True)
class LinearBlock:
    """Rows ``h - G_theta @ theta - G_gamma @ gamma`` in R+ (``kind="nonneg"``) or {0} (``"zero"``)."""

    name: str
    G_theta: np.ndarray
    G_gamma: sp.csr_matrix
    h: np.ndarray
    kind: str = "nonneg"

    def __post_init__(self) -> None:
        if self.kind not in ("nonneg", "zero"):
            raise ValidationError(f"linear block {self.name!r}: kind must be 'nonneg' or 'zero'")
        m = self.h.shape[0]
        if self.G_theta.shape[0] != m or self.G_gamma.shape[0] != m:
            raise ValidationError(f"linear block {self.name!r}: row counts differ")

    @property
    def rows(self) -> int:
        return self.h.shape[0]


@dataclass(frozen=True)
class ConicProblem:
    """A linear objective over (theta, gamma) with SOC and linear blocks (module docstring)."""

    c_theta: np.ndarray
    c_gamma: np.ndarray
    soc: tuple[SOCBlock, ...] = ()
    linear: tuple[LinearBlock, ...] = ()
    theta_names: tuple[str, ...] = field(default=())
    theta_blocks: tuple[tuple[int, int, int], ...] | None = None

    def __post_init__(self) -> None:
        nt, ng = self.n_theta, self.n_gamma
        if self.theta_blocks is not None:
            tb = tuple((int(a), int(b), int(c)) for a, b, c in self.theta_blocks)
            cover = np.zeros(nt, int)
            for start, length, _ in tb:
                cover[start : start + length] += 1
            if not np.all(cover == 1):
                raise ValidationError("theta_blocks must cover every theta entry exactly once")
            object.__setattr__(self, "theta_blocks", tb)
        for b in self.soc:
            if b.poly is not None:
                if self.theta_blocks is None:
                    raise ValidationError(f"SOC block {b.name!r} is factored but the problem has no theta_blocks")
                if b.poly.C.shape[2] != len(self.theta_blocks):
                    raise ValidationError(f"SOC block {b.name!r} has {b.poly.C.shape[2]} factored blocks, "
                                          f"expected {len(self.theta_blocks)}")
                b._attach(self.theta_blocks, nt)
            elif b.G.shape[2] != nt:
                raise ValidationError(f"SOC block {b.name!r} has {b.G.shape[2]} theta columns, expected {nt}")
            if b.gamma_index is not None and b.count and (b.gamma_index.min() < 0 or b.gamma_index.max() >= ng):
                raise ValidationError(f"SOC block {b.name!r} refers to a gamma entry out of range")
        for b in self.linear:
            if b.G_theta.shape[1] != nt or b.G_gamma.shape[1] != ng:
                raise ValidationError(f"linear block {b.name!r} has the wrong number of columns")

    @property
    def n_theta(self) -> int:
        return self.c_theta.size

    @property
    def n_gamma(self) -> int:
        return self.c_gamma.size

    @property
    def n(self) -> int:
        return self.n_theta + self.n_gamma

    @property
    def n_cones(self) -> int:
        return sum(b.count for b in self.soc)

    def objective(self, theta: np.ndarray, gamma: np.ndarray) -> float:
        return float(self.c_theta @ theta + self.c_gamma @ gamma)

    def soc_slacks(self, block: SOCBlock, theta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """s_k of every cone of ``block``, shape (K, d)."""
        s = block.h - block.G @ theta
        if block.g is not None:
            s = s - block.g * gamma[block.gamma_index][:, None]
        return s

    def soc_margins(self, theta: np.ndarray, gamma: np.ndarray) -> dict[str, np.ndarray]:
        """Per block, s_0 - ||s_1:|| for every cone (>= 0 means satisfied)."""
        out = {}
        for b in self.soc:
            s = self.soc_slacks(b, theta, gamma)
            out[b.name] = s[:, 0] - np.linalg.norm(s[:, 1:], axis=1)
        return out

    def to_standard(self) -> tuple[np.ndarray, sp.csc_matrix, np.ndarray, list[tuple[str, int, int]]]:
        """The problem as ``min q.x  s.t.  A x + s = b, s in K`` (Clarabel/SCS convention).

        Returns ``q``, sparse ``A``, ``b`` and the cone list ``[(kind, dim, count), ...]`` with kinds
        ``"zero"``, ``"nonneg"``, ``"soc"`` in row order: zero rows first, then nonneg, then the SOC blocks.
        """
        nt, ng = self.n_theta, self.n_gamma
        rows_A, rows_b, cones = [], [], []
        for kind in ("zero", "nonneg"):
            for b in self.linear:
                if b.kind == kind and b.rows:
                    rows_A.append(sp.hstack([sp.csr_matrix(b.G_theta), b.G_gamma], format="csr"))
                    rows_b.append(b.h)
                    cones.append((kind, b.rows, 1))
        for b in self.soc:
            K, d = b.count, b.dim
            if not K:
                continue
            Gt = sp.csr_matrix(b.G.reshape(K * d, nt))
            if b.g is not None:
                cols = np.repeat(b.gamma_index, d)
                Gg = sp.csr_matrix((b.g.reshape(-1), (np.arange(K * d), cols)), shape=(K * d, ng))
            else:
                Gg = sp.csr_matrix((K * d, ng))
            rows_A.append(sp.hstack([Gt, Gg], format="csr"))
            rows_b.append(b.h.reshape(-1))
            cones.append(("soc", d, K))
        A = sp.vstack(rows_A, format="csc") if rows_A else sp.csc_matrix((0, nt + ng))
        bvec = np.concatenate(rows_b) if rows_b else np.zeros(0)
        q = np.concatenate([self.c_theta, self.c_gamma])
        return q, A, bvec, cones
