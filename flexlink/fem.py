"""Layer 1: Euler–Bernoulli beam finite elements with cubic Hermite shape functions.

The independent reference for assemblies that have no analytic case (``flexlink.analysis``):
a uniform beam of n elements with the nodal dofs (w_k, w'_k), k = 0..n, ordered
[w_0, w'_0, w_1, w'_1, ...]. The element matrices (Przemieniecki, *Theory of Matrix Structural
Analysis*, 1968, eqs. 5.115 and 11.46) are integrated here by Gauss–Legendre quadrature of the
shape functions, which is exact for them (degree <= 6 with 4 points), so that the same points
give the kinetic energy of a beam in rigid motion (an arm's joints) as well. The frequencies
converge with the fourth power of the element length.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

GAUSS_POINTS = 4  # exact for the products of two cubics (degree 6)


def shape_functions(xi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N, dN/dx, d2N/dx2 of one element of length h at xi = s / h in [0, 1]: arrays (len(xi), 4)
    over its dofs (w_a, w'_a, w_b, w'_b)."""
    xi = np.asarray(xi, float)[:, None]
    N = np.hstack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)])
    dN = np.hstack([(6 * xi**2 - 6 * xi) / h, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / h, 3 * xi**2 - 2 * xi])
    ddN = np.hstack([(12 * xi - 6) / h**2, (6 * xi - 4) / h, (6 - 12 * xi) / h**2, (6 * xi - 2) / h])
    return N, dN, ddN


@dataclass(frozen=True)
class HermiteBeam:
    """A beam of ``length`` in ``elements`` Hermite elements, EI and mu per length: numbers, or
    functions of x for a non-uniform beam whose jumps lie at ``breaks`` (nodes are added there,
    so the integrals stay exact and the convergence fourth order on piecewise-uniform beams)."""

    length: float
    EI: float | Callable[[np.ndarray], np.ndarray]
    mu: float | Callable[[np.ndarray], np.ndarray]
    elements: int = 40
    breaks: tuple[float, ...] = ()

    @property
    def nodes(self) -> np.ndarray:
        """Node positions: ``elements`` equal elements, split at the ``breaks`` (a node on
        each jump of EI or mu, so the shape functions can follow the kinks the jumps make)."""
        uniform = self.length / self.elements * np.arange(self.elements + 1)
        if not self.breaks:
            return uniform
        x = np.unique(np.concatenate([uniform, np.clip(self.breaks, 0.0, self.length)]))
        return x[np.concatenate([[True], np.diff(x) > 1e-9 * self.length])]

    @property
    def ndof(self) -> int:
        return 2 * (len(self.nodes) if self.breaks else self.elements + 1)

    def interpolation(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows over all nodal dofs giving w, w', w'' at the points x (0 <= x <= L)."""
        x = np.atleast_1d(np.asarray(x, float))
        if self.breaks:
            nodes = self.nodes
            e = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, len(nodes) - 2)
            h = np.diff(nodes)[e][:, None]
            local = shape_functions((x - nodes[e]) / h[:, 0], h)
        else:
            h = self.length / self.elements
            e = np.minimum((x / h).astype(int), self.elements - 1)
            local = shape_functions(x / h - e, h)
        out = []
        for part in local:
            rows = np.zeros((len(x), self.ndof))
            for k in range(4):
                rows[np.arange(len(x)), 2 * e + k] = part[:, k]
            out.append(rows)
        return tuple(out)

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre points x and weights over the whole beam, GAUSS_POINTS per element."""
        t, w = np.polynomial.legendre.leggauss(GAUSS_POINTS)
        h = self.length / self.elements
        if not self.breaks:
            starts = h * np.arange(self.elements)[:, None]
            return (starts + h * (t + 1) / 2).ravel(), np.tile(h * w / 2, self.elements)
        edges = self.nodes
        half = np.diff(edges)[:, None] / 2
        return (edges[:-1, None] + half * (t + 1)).ravel(), (half * w).ravel()

    def _weighted(self, value, rows: int) -> np.ndarray:
        """int value(x) R^T R dx for the interpolation rows R = ``interpolation(x)[rows]``."""
        x, w = self.quadrature()
        R = self.interpolation(x)[rows]
        if callable(value):
            return R.T @ ((value(x) * w)[:, None] * R)
        return value * R.T @ (w[:, None] * R)

    def stiffness(self) -> np.ndarray:
        """K = int EI N''^T N'' dx over the nodal dofs."""
        return self._weighted(self.EI, 2)

    def mass(self) -> np.ndarray:
        """Consistent mass M = int mu N^T N dx over the nodal dofs."""
        return self._weighted(self.mu, 0)
