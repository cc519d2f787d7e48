"""The per-orientation 3-D integral image of :mod:`graspgrid.filtering.fast` (see its docstring for the certificates).

Float64 rounding in the cell coordinates and index computations here is below 1e-9 cells
(~1e-12 m), far inside the filter's DELTA margins.
"""

from __future__ import annotations

import numpy as np


class SummedAreaTable:
    """Occupied cells (edge ``a`` [m]) of hand-frame samples in axis-aligned boxes: a 3-D integral image.

    Cell coordinates of a hand-frame point w = R^T v are w / a - origin (origin one cell below the
    samples' minimum); a sample lies in cell floor(that).
    """

    def __init__(self, samples_t: np.ndarray, R: np.ndarray, a: float):
        """samples_t (3,N): object-frame samples [m], one row per axis; R (3,3): the hand orientation."""
        self.a = a
        self.M = R * (1.0 / a)  # v @ M = (R^T v) / a
        C = self.M.T @ samples_t  # (3,N)
        self.origin = C.min(1) - 1.0
        C -= self.origin[:, None]
        F = np.floor(C, out=C)  # >= 1: the cells of index 0 (along any axis) are empty
        n = F.max(1).astype(np.int64) + 1
        self.n = n
        # flat index in the z-major layout (n2, n0 * n1): the z running sums are then whole-row adds
        flat = (np.array([n[1], 1, n[0] * n[1]], np.float64) @ F).astype(np.intp)
        # P[i,j,k] = occupied cells in [0,i] x [0,j] x [0,k] (inclusive; the count over cells [0,i)
        # is P[i-1], and P[0] = 0 stands for P[-1]). Occupancy (0/1): only "any point in the box"
        # is ever asked. Box counts use wrap-around integer arithmetic, exact while the number of
        # occupied cells fits the type: uint16 when it does (half the memory traffic), else int32.
        c = np.zeros(int(np.prod(n)), np.uint16)
        c[flat] = 1
        if np.count_nonzero(c) >= np.iinfo(np.uint16).max:
            c = c.astype(np.int32)
        # running sums along z (z-major layout), then along y and x after one transposing copy:
        # slice-wise sums over whole rows, several times faster than cumsum along the short last axis
        ct = c.reshape(n[2], -1)
        for k in range(1, n[2]):
            ct[k] += ct[k - 1]
        P = np.ascontiguousarray(ct.T).reshape(n)
        for j in range(1, n[1]):
            P[:, j] += P[:, j - 1]
        for i in range(1, n[0]):
            P[i] += P[i - 1]
        self.S = P.ravel()
        self.strides = (float(n[1] * n[2]), float(n[2]), 1.0)

    def shifts(self, P: np.ndarray) -> np.ndarray:
        """(3,m) cell coordinates, less one, of the hand-frame shifts R^T p of poses P (m,3) [m]: one
        contiguous row per axis (the -1 turns a cell range's ends i into the prefix indices i - 1)."""
        X = self.M.T @ P.T
        X -= (self.origin + 1.0)[:, None]
        return X

    def _ends(self, X: np.ndarray, lo: np.ndarray, hi: np.ndarray, inner: bool) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per axis, the clipped prefix indices i0 - 1, i1 - 1 of the cell range [i0, i1) of the box
        [X + lo/a, X + hi/a] (X from :meth:`shifts`), times the axis stride."""
        inv = 1.0 / self.a
        ends = []
        for k in range(3):
            x, s, nk = X[k], self.strides[k], float(self.n[k] - 1)
            t0 = x + lo[k] * inv
            if inner:  # cells wholly inside: [ceil(lo), floor(hi))
                np.ceil(t0, out=t0)
                t1 = x + hi[k] * inv
            else:  # cells meeting the box: [floor(lo), floor(hi) + 1)
                np.floor(t0, out=t0)
                t1 = x + (hi[k] * inv + 1.0)
            np.floor(t1, out=t1)
            # t1 >= t0 before clipping (any_inner: boxes >= 1 cell wide), and after it
            np.clip(t0, 0.0, nk, out=t0)
            np.clip(t1, 0.0, nk, out=t1)
            t0 *= s
            t1 *= s
            ends.append((t0.astype(np.intp), t1.astype(np.intp)))
        return ends

    def _any(self, ends: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(m,) bool: some occupied cell in the ranges."""
        (x0, x1), (y0, y1), (z0, z1) = ends
        S = self.S
        a, b, c, d = x0 + y0, x0 + y1, x1 + y0, x1 + y1
        cnt = S[d + z1] - S[b + z1] - S[c + z1] - S[d + z0] + S[a + z1] + S[b + z0] + S[c + z0] - S[a + z0]
        return cnt != 0

    def any_inner(self, X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(m,) bool: some point lies in a cell wholly inside the box [Q + lo, Q + hi].

        X (3,m): shifts in cell units (:meth:`shifts`); lo, hi (3,) [m]: box in the hand frame.
        A box less than (about) one cell wide never certifies (its ranges could cross).
        """
        if np.any(np.asarray(hi) - np.asarray(lo) < 1.001 * self.a):
            return np.zeros(X.shape[1], bool)
        return self._any(self._ends(X, lo, hi, True))

    def any_outer(self, X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(m,) bool: some point lies in a cell that meets the box [Q + lo, Q + hi] (as any_inner)."""
        return self._any(self._ends(X, lo, hi, False))
