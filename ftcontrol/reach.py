"""What a planar arm can still reach with one joint locked (Numba, callable from Python).

A 3R arm with joint j locked at θ is a 2R arm of one real and one virtual link, whose
workspace is an annulus: centre c and radii [|a − b|, a + b] with

* j = 1: c = l1 (cos θ, sin θ), a = l2, b = l3 (the arm hangs from the end of link 1);
* j = 2: c = 0, a = l_v = |l1 + l2 e^{iθ}|, b = l3 (eq. 50-63's virtual link);
* j = 3: c = 0, a = l1, b = |l2 + l3 e^{iθ}|.

A 2R arm with a joint locked is left with one joint: it reaches a circle (inner = outer
radius). Lengths in m, angles in rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Least reach margin [m] at which a point counts as reachable with a joint locked, by number
#: of joints: for a 3R arm 5 mm inside the reduced workspace (the default
#: ``reference.reach_margin``, inside which the controller follows the path unclamped);
#: a 2R arm with a locked joint is left with a circle of zero width, so within 5 mm of it.
REACHABLE_MARGIN = {3: 0.005, 2: -0.005}


@njit(cache=True)
def reduced_annulus(l, locked, theta):
    """(c_x, c_y, r_in, r_out) [m] of the arm with joint ``locked`` (0-based) at ``theta``."""
    n = l.shape[0]
    if n == 3:
        if locked == 0:
            return l[0] * math.cos(theta), l[0] * math.sin(theta), abs(l[1] - l[2]), l[1] + l[2]
        if locked == 1:
            a = math.sqrt(l[0] ** 2 + l[1] ** 2 + 2.0 * l[0] * l[1] * math.cos(theta))
            return 0.0, 0.0, abs(a - l[2]), a + l[2]
        b = math.sqrt(l[1] ** 2 + l[2] ** 2 + 2.0 * l[1] * l[2] * math.cos(theta))
        return 0.0, 0.0, abs(l[0] - b), l[0] + b
    if locked == 0:
        r = l[1]
        return l[0] * math.cos(theta), l[0] * math.sin(theta), r, r
    r = math.sqrt(l[0] ** 2 + l[1] ** 2 + 2.0 * l[0] * l[1] * math.cos(theta))
    return 0.0, 0.0, r, r


@njit(cache=True)
def reach_margin(l, locked, theta, x, y):
    """Signed distance [m] of (x, y) inside the reduced annulus (negative: out of reach)."""
    cx, cy, r_in, r_out = reduced_annulus(l, locked, theta)
    r = math.hypot(x - cx, y - cy)
    return min(r - r_in, r_out - r)


def reach_margins(
    l: np.ndarray, locked: int, thetas: np.ndarray, x: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """:func:`reach_margin` [m] for many lock angles ``thetas`` [rad] and points (x, y) [m] at
    once: shape (len(thetas), *x.shape)."""
    l = np.asarray(l, dtype=float)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    thetas = np.atleast_1d(np.asarray(thetas, dtype=float))
    out = np.empty((len(thetas), *x.shape))
    for k, th in enumerate(thetas):
        cx, cy, r_in, r_out = reduced_annulus(l, locked, float(th))
        r = np.hypot(x - cx, y - cy)
        out[k] = np.minimum(r - r_in, r_out - r)
    return out
