"""Numba kernel: paint fibre cross-sections (discs) into a slab of binary slices.

Cost: O(Σ r²) pixel writes for the discs, no allocation.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _paint_discs(mask, k, row, col, r_px):  # pragma: no cover - numba
    """Set ``mask[k[i], y, x] = 1`` where ``(y - row[i])² + (x - col[i])² ≤ r_px[i]²`` (pixel centres)."""
    nz, ny, nx = mask.shape
    for i in range(k.size):
        kk = k[i]
        if kk < 0 or kk >= nz:
            continue
        r = r_px[i]
        r2 = r * r
        y0 = max(0, int(np.ceil(row[i] - r)))
        y1 = min(ny - 1, int(np.floor(row[i] + r)))
        x0 = max(0, int(np.ceil(col[i] - r)))
        x1 = min(nx - 1, int(np.floor(col[i] + r)))
        for y in range(y0, y1 + 1):
            dy = y - row[i]
            for x in range(x0, x1 + 1):
                dx = x - col[i]
                if dx * dx + dy * dy <= r2:
                    mask[kk, y, x] = 1
