"""Sparse matrices from pair weights: what every implicit solve assembles."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def pair_matrix(rows: np.ndarray, columns: np.ndarray, values: np.ndarray, diagonal: np.ndarray, n: int) -> sp.csr_matrix:
    """The n × n CSR matrix with ``values`` at (rows, columns) and ``diagonal`` on the diagonal.

    Repeated (row, column) pairs are summed, as a pair operator sums over neighbours.
    """
    everything = np.arange(n)
    rows, columns = np.concatenate([rows, everything]), np.concatenate([columns, everything])
    return sp.coo_matrix((np.concatenate([values, diagonal]), (rows, columns)), shape=(n, n)).tocsr()
