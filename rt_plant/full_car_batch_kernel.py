"""The batch full car's step (:class:`rt_plant.full_car_batch.BatchFullCar`) as one compiled
loop (numba): the Horner evaluation of the Taylor action described there, for blocks of
LANE_BLOCK lanes at a time so that the three augmented vectors of a block stay in the L1 cache,
with the lanes as the innermost loop (vectorized by the compiler) and the zero entries of the
constant operators skipped (the position rows of X h are h times one rate, the factor rows
touch a few states each: about half of the (18, 18) entries are zero).

The same operations as the numpy form (one product of the constant operator with the
augmented vectors, the lanes' factor coefficients, the add of w) in the same order per lane,
except for the order of each product's sum, which BLAS chooses for itself: the two agree to
rounding (tests/unit/rt_plant/test_full_car_batch_kernel.py), as the batch agrees with the
scalar plant. No fast-math: no reassociation, no fused multiply-add.

numba compiles the loop at its first call in a process and keeps the machine code in its cache
(``__pycache__`` beside this file, or numba's user cache where that is read-only): the first
batch run on a machine pays about 8 s once, later processes load it in a fraction of a second.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from rt_plant.full_car import N_DOF, N_STATES

__all__ = ["LANE_BLOCK", "taylor_action"]

LANE_BLOCK = 64
"""Lanes per block: 3 x 22 x 64 float64 = 33 KiB of working vectors."""


@njit(cache=True, nogil=True)
def taylor_action(
    x: Any,
    out: Any,
    forcing: Any,
    damping: Any,
    lifted: Any,
    any_lifted: bool,
    first: Any,
    operators: Any,
    columns: Any,
) -> None:
    """out = x + r for every lane (columns of x, (14, B)), r the Horner sum of
    :class:`rt_plant.full_car_batch.BatchFullCar`: w = [A_0 h; C; T] x with the factor rows
    scaled by the lanes' k_B (``damping``, (4, B)) and lifted flags (``lifted``, (4, B) of 1.0 and
    0.0, read only when ``any_lifted``), plus ``forcing`` (14, B) on the state rows; then
    r = w + (operator r, factor rows scaled alike) for each of ``operators`` ((d - 1, 22, 22),
    already divided by n = d .. 2); the factor rows of r expanded into the rate rows by
    ``columns`` (7, 8). ``first`` is [A_0 h; C; T] (22, 14). Without a lifted tire only the
    first 18 rows and columns take part."""
    n = 22 if any_lifted else 18
    lanes = x.shape[1]
    block = LANE_BLOCK
    w = np.empty((22, block))
    r = np.empty((22, block))
    big = np.empty((22, block))
    for b0 in range(0, lanes, block):
        m = min(block, lanes - b0)
        for i in range(n):
            for lane in range(m):
                w[i, lane] = 0.0
            for j in range(N_STATES):
                c = first[i, j]
                if c != 0.0:
                    for lane in range(m):
                        w[i, lane] += c * x[j, b0 + lane]
        _scale_factor_rows(w, damping, lifted, any_lifted, b0, m)
        for i in range(N_STATES):
            for lane in range(m):
                w[i, lane] += forcing[i, b0 + lane]
        for i in range(n):
            for lane in range(m):
                r[i, lane] = w[i, lane]
        for k in range(operators.shape[0]):
            for i in range(n):
                for lane in range(m):
                    big[i, lane] = 0.0
                for j in range(n):
                    c = operators[k, i, j]
                    if c != 0.0:
                        for lane in range(m):
                            big[i, lane] += c * r[j, lane]
            _scale_factor_rows(big, damping, lifted, any_lifted, b0, m)
            for i in range(n):
                for lane in range(m):
                    r[i, lane] = big[i, lane] + w[i, lane]
        for i in range(N_STATES):
            for lane in range(m):
                out[i, b0 + lane] = x[i, b0 + lane] + r[i, lane]
        for i in range(N_DOF):  # the factor rows' sum first, then added (as the numpy form)
            for lane in range(m):
                big[i, lane] = 0.0
            for j in range(n - N_STATES):
                c = columns[i, j]
                if c != 0.0:
                    for lane in range(m):
                        big[i, lane] += c * r[N_STATES + j, lane]
            for lane in range(m):
                out[N_DOF + i, b0 + lane] += big[i, lane]


@njit(cache=True, nogil=True, inline="always")
def _scale_factor_rows(
    v: Any, damping: Any, lifted: Any, any_lifted: bool, b0: int, m: int
) -> None:
    """The lanes' own coefficients on the factor rows of a block of augmented vectors."""
    for i in range(4):
        for lane in range(m):
            v[N_STATES + i, lane] *= damping[i, b0 + lane]
    if any_lifted:
        for i in range(4):
            for lane in range(m):
                v[N_STATES + 4 + i, lane] *= lifted[i, b0 + lane]
