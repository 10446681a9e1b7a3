"""The map from the image torus to PPTBF cell space, snapped so that the pattern tiles.

Lattice coordinates are x = M·u for an image position u ∈ [0, 1)². One unit of lattice space is one
block of the tiling (a regular cell); M is scaled by 1/√density so that `zoom` counts cells
across the image whatever the tiling's cell density. The pattern on the image torus is periodic only if
the image's two periods, the columns of M, are periods of the tiling. So M is snapped to the
nearest matrix P·K with K an integer matrix and P the tiling's period basis. The snapped M carries
the zoom, the aspect (x stretch) and the rotation as closely as the integer lattice allows: rotation
moves in steps of about 1/zoom radians and cell counts are whole.

Per-cell randomness must agree for a cell and its copies one image period away. Cells are keyed
by an integer anchor (a corner or centre in 1/D lattice units) reduced modulo the image lattice
D·M, with exact integer arithmetic.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ...errors import ParamError
from ...hashing import hash_uniform

MAX_CELLS = 4096
SALT_OFFSET = 601
_STEPS = np.array(list(itertools.product((0, -1, 1), repeat=4)), dtype=np.float64).reshape(-1, 2, 2)


def desired_lattice(zoom: float, aspect: float, rotation: float) -> np.ndarray:
    """M before snapping: zoom · Rot(−α) · diag(1/aspect, 1), with α = rotation · π."""
    a = rotation * math.pi
    rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    return zoom * rot @ np.diag([1.0 / aspect, 1.0])


def snap_lattice(zoom: float, aspect: float, rotation: float, period: np.ndarray, density: float
                 ) -> np.ndarray:
    """The image lattice M = P·K closest to the desired one (Frobenius norm), K integer, det K ≠ 0.

    `density` is the tiling's cells per unit area. Ties keep the plain rounding of P⁻¹·M, so the
    snap is deterministic. Raises a `ParamError` when zoom and aspect ask for more than
    `MAX_CELLS` cells per image.
    """
    want = desired_lattice(zoom / np.sqrt(density), aspect, rotation)
    base = np.rint(np.linalg.solve(period, want))
    ks = base[None] + _STEPS
    dets = ks[:, 0, 0] * ks[:, 1, 1] - ks[:, 0, 1] * ks[:, 1, 0]
    err = np.linalg.norm(period[None] @ ks - want[None], axis=(1, 2))
    err[np.abs(dets) < 0.5] = np.inf
    m = period @ ks[int(np.argmin(err))]
    cells = abs(np.linalg.det(m)) * density
    if cells > MAX_CELLS:
        raise ParamError(f"parameters 'zoom' ({zoom:g}) and 'aspect' ({aspect:g}) give {cells:.0f} cells "
                         f"per image; at most {MAX_CELLS} are supported")
    return m


def lattice_offset(seed: int) -> np.ndarray:
    """The lattice point at the image origin, in [0, 1)², drawn from the seed: a pattern on the torus
    has no preferred origin, and block borders (which cell edges follow) should not line up with
    the image border."""
    return hash_uniform(seed, SALT_OFFSET, np.arange(2))


def integer_lattice(m: np.ndarray, denominator: int) -> np.ndarray:
    """D·M as exact integers (the image lattice in the 1/D units that anchors use)."""
    scaled = np.rint(m * denominator)
    if np.abs(scaled - m * denominator).max() > 1e-6:
        raise ValueError("the snapped lattice is not a multiple of 1/denominator")
    return scaled.astype(np.int64)


def reduce_anchor(anchor: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """Integer points (..., 2) reduced to their representative in the cell L·[0, 1)² of lattice L.

    Two anchors one image period apart reduce to the same point, so hashing the reduced anchor
    gives a cell and all of its periodic copies the same random numbers.
    """
    (a, b), (c, d) = lattice.tolist()
    det = a * d - b * c
    adj = np.array([[d, -b], [-c, a]], dtype=np.int64)
    if det < 0:
        adj, det = -adj, -det
    q = np.floor_divide(anchor @ adj.T, det)
    return anchor - q @ lattice.T


def axis_periods(lattice: np.ndarray) -> tuple[int, int]:
    """Periods (in cells) of per-column and per-row randomness that keep whole lines consistent.

    A column line maps onto column i + M[0, 0] and i + M[0, 1] under the image periods, so the
    per-column values repeat with gcd(M[0, 0], M[0, 1]); rows likewise with the second row of M.
    """
    gx = math.gcd(int(abs(lattice[0, 0])), int(abs(lattice[0, 1])))
    gy = math.gcd(int(abs(lattice[1, 0])), int(abs(lattice[1, 1])))
    return max(gx, 1), max(gy, 1)
