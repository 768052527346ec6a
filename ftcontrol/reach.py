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

from numba import njit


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
