"""PPTBF windows: the cell distance, the cellular window with its smoothed polygon, the radial window.

The cellular window of a pixel's nearest cell is cv = 1 − ‖x − p₀‖ / b, with b the distance from
the feature point p₀ to the cell border along the ray p₀ → x. The border is approximated by a
polygon with 2^round(arity) vertices at a random start angle (capped at `MAX_VERTICES`, which is
within 0.5 % of the true border). The vertex radii depend only on the cell, so they are computed
once per cell: in closed form for Voronoi cells (larp 0, norm 2), otherwise by marching along each
vertex ray to the first step where p₀ is no longer the nearest point under the cell distance and
bisecting that step (the shader's search, vectorised), then one Newton step (`implicit_root`).
Per pixel, the ray is intersected with the polygon edge (linear cell), the chord between edge
midpoints (chamfered) or the quadratic Bézier through the midpoints around the vertex (rounded),
lerped by smoothness.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch

from .cells import FAR, CellTable, take
from .scalars import Scalar, constant_in, expm1, plain, shortcut
from .tilings import TilingType

SALT_START_ANGLE = 301
MAX_VERTICES = 32
MIN_NORM = 0.5  # L_n for n below this is too degenerate to be a distance
BORDER_NEIGHBOURS = 24
MARCH_STEPS = 8
BISECTION_STEPS = 7
EPS = 1e-6
POWER_FLOOR = 1e-30  # under a gradient, 0^p is taken as this^p (0 in float32), whose derivatives are finite


def log_power(a: torch.Tensor, p: Scalar) -> torch.Tensor:
    """log(a^p) = p·log a for a ≥ 0 (−inf at 0), with finite derivatives under a gradient."""
    if a.requires_grad or (isinstance(p, torch.Tensor) and p.requires_grad):
        a = a.clamp(min=POWER_FLOOR)
    return torch.log(a) * p


def power(a: torch.Tensor, p: Scalar) -> torch.Tensor:
    """a^p for a ≥ 0 as exp(p·log a): several times faster than `pow` on CPU, and 0^p = 0."""
    return torch.exp(log_power(a, p))


def blend_norm(vx: torch.Tensor, vy: torch.Tensor, n: Scalar) -> torch.Tensor:
    """‖(vx, vy)‖ in the PPTBF norm: L_n up to n = 2, then blended towards L∞.

    For n > 2 the notes use (n − 2)·L∞ + (3 − n)·L_n, so n = 3 is L∞.
    """
    ax, ay = vx.abs(), vy.abs()
    if shortcut(n, 2.0):
        ln = torch.sqrt(ax * ax + ay * ay)
    elif shortcut(n, 1.0):
        ln = ax + ay
    else:
        p = n.clamp(min=MIN_NORM) if isinstance(n, torch.Tensor) else max(n, MIN_NORM)
        ln = power(power(ax, p) + power(ay, p), 1.0 / p)
    if n <= 2.0:
        return ln
    return (n - 2.0) * torch.maximum(ax, ay) + (3.0 - n) * ln


def border_rooms(point: torch.Tensor, centre: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """(…, 4): how far each point is from its cell's border ahead (+) on x and y, then minus how far
    behind (−) on x and y (each at least EPS in size).

    |d| over the room on d's side is then max(d / ahead, d / −behind), with no branch on the sign
    per pixel (a `where` costs several arithmetic operations) and the same floats as the division
    by the room on its side. A property of the cell, so the table computes it once and pixels
    gather it.
    """
    return torch.cat([(centre + half - point).clamp(min=EPS), -(point - centre + half).clamp(min=EPS)], -1)


def cell_distance(dx: torch.Tensor, dy: torch.Tensor, rooms: Sequence[torch.Tensor], larp: Scalar, norm: Scalar
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """D(x, p) = (1 − λ)·‖x − p‖_n + λ·max(e_x, e_y) for offsets (dx, dy) = x − p, and ‖x − p‖_n itself
    (the radial windows' distance, so they need not compute it again).

    e is |x − p| over the room from p to its cell's border on x's side, from the four
    `border_rooms` (each broadcasting with dx), so λ = 1 gives the rectangles of the tiling and
    λ = 0 the (L_n) Voronoi cells of the points.
    """
    dist = blend_norm(dx, dy, norm)
    if shortcut(larp, 0.0):
        return dist, dist
    ahead_x, ahead_y, behind_x, behind_y = rooms
    e = torch.maximum(torch.maximum(dx / ahead_x, dx / behind_x), torch.maximum(dy / ahead_y, dy / behind_y))
    return (1.0 - larp) * dist + larp * e, dist


def vertex_count(arity: float) -> int:
    """Vertices of the cell polygon: 2^round(arity), at least 4, capped at `MAX_VERTICES`."""
    return min(2 ** max(int(round(arity)), 2), MAX_VERTICES)


def border_radii(cells: CellTable, tiling: TilingType, angle0: torch.Tensor, arity: Scalar, larp: Scalar,
                 norm: Scalar, rows: torch.Tensor | None = None) -> torch.Tensor:
    """Distance from each cell's point to its border at the polygon's vertex angles, (N, V), for the
    inner cells among table `rows` (default: every inner cell).

    Other rows stay 0 (no pixel has them as its nearest cell, or none asked for them). The marched
    radii are smooth in the parameters, with the implicit derivative of the border (`implicit_root`);
    the closed form of Voronoi cells, taken whenever larp is 0 and the norm 2, passes no derivative
    in those two.
    """
    count = vertex_count(plain(arity))
    n_cells = len(cells.point)
    radii = constant_in(arity, torch.zeros(n_cells, count, device=cells.point.device))
    rows = torch.nonzero(cells.inner)[:, 0] if rows is None else rows[cells.inner[rows]]
    if not len(rows):
        return radii
    p0, c0, h0 = cells.point[rows], cells.centre[rows], cells.half[rows]
    near = cells.neighbours(p0, tiling)
    # the cells that can bound this one: rectangles touching or close to its own, then near points
    apart = ((take(cells.centre, near) - c0[:, None]).abs() - take(cells.half, near) - h0[:, None]).clamp(min=0)
    score = apart.norm(dim=-1) + 0.1 * (take(cells.point, near) - p0[:, None]).norm(dim=-1)
    score = torch.where(near != rows[:, None], score, torch.full_like(score, FAR))
    score, order = score.topk(min(BORDER_NEIGHBOURS, score.shape[1]), dim=1, largest=False)
    near = near.gather(1, order)
    gap2 = ((take(cells.point, near) - p0[:, None]) ** 2).sum(-1)  # squared: no root to differentiate at 0
    ok = (score < FAR / 2)[:, None, :]  # (C, 1, K): empty slots and the cell itself do not bound it
    pj, cj, hj = (take(t, near)[:, None] for t in (cells.point, cells.centre, cells.half))
    rooms0 = border_rooms(p0, c0, h0)[:, None, None].unbind(-1)
    rooms_j = border_rooms(pj, cj, hj)[:, :, None].unbind(-1)

    angle = angle0[rows][:, None] + 2 * math.pi / count * torch.arange(count, device=p0.device)
    ray = torch.stack([torch.cos(angle), torch.sin(angle)], -1)  # (C, V, 2)
    reach = 2.0 * h0.sum(-1)[:, None].expand(-1, count)  # no cell reaches past twice its rectangle
    if plain(larp) == 0.0 and plain(norm) == 2.0:  # by value, so a gradient never changes the radii
        ahead = ((pj - p0[:, None, None]) * ray[:, :, None]).sum(-1)  # (C, V, K)
        bounding = ok & (ahead > EPS)
        cross = 0.5 * gap2[:, None, :] / torch.where(bounding, ahead, torch.ones_like(ahead))
        cross = torch.where(bounding, cross, torch.full_like(cross, float("inf")))
        radii[rows] = torch.minimum(cross.amin(-1), reach)
        return radii

    # per axis, contiguous (C, V, 1) and (C, 1, 1, K): arithmetic on interleaved (…, 2) pairs is slower
    ray_x, ray_y = ray[..., 0, None], ray[..., 1, None]
    p0_x, p0_y = p0[:, 0, None, None], p0[:, 1, None, None]
    pj_x, pj_y = pj[..., 0][:, :, None].contiguous(), pj[..., 1][:, :, None].contiguous()
    blocked = torch.zeros(ok.shape, device=p0.device).masked_fill(~ok, float("inf"))[:, :, None]

    def margin(t: torch.Tensor) -> torch.Tensor:
        """Own cell distance minus the nearest neighbour's at p0 + t·ray (t: (C, V, …)); ≤ 0 inside."""
        y_x, y_y = p0_x + t * ray_x, p0_y + t * ray_y  # (C, V, M)
        own = cell_distance(y_x - p0_x, y_y - p0_y, rooms0, larp, norm)[0]
        other = cell_distance(y_x[..., None] - pj_x, y_y[..., None] - pj_y, rooms_j, larp, norm)[0]
        return own - (other + blocked).amin(-1)

    with torch.no_grad():  # the march and bisection only choose; the Newton step carries the derivative
        # march out to the first step outside (the cell may reappear beyond a neighbour, so no plain
        # bisection over [0, reach]), then bisect that step, against every bounding neighbour (the
        # few nearest at the step's ends miss one that is nearest only inside the step)
        steps = reach[..., None] * torch.arange(1, MARCH_STEPS + 1, device=p0.device) / MARCH_STEPS
        outside = ~(margin(steps) <= 0)  # a NaN margin counts as outside
        first = torch.where(outside.any(-1), outside.to(torch.int8).argmax(-1), MARCH_STEPS)
        hi = reach * (first + 1).clamp(max=MARCH_STEPS) / MARCH_STEPS
        lo = reach * first / MARCH_STEPS
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            keep = margin(mid[..., None])[..., 0] <= 0
            lo, hi = torch.where(keep, mid, lo), torch.where(keep, hi, mid)
    found = first < MARCH_STEPS
    radii[rows] = implicit_root(lambda t: margin(t[..., None])[..., 0], lo, found, reach / 1024)
    return radii


def implicit_root(g, root: torch.Tensor, found: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """The zero of t ↦ g(t) near `root` (bisected to within `step`, found where `found`): one Newton
    step from it, whose derivative is the implicit one, dt/dθ = −(∂g/∂θ)/(∂g/∂t).

    Bisection alone gives the border as a staircase in the parameters (steps of `step`, a
    thousandth of the cell), so the image would jump under a change of jitter, larp or norm
    smaller than that; the Newton step makes the border a smooth function of them. It is kept
    within ± `step` of the bisected root, so a kink of g (a change of the nearest neighbour)
    cannot throw it away.
    """
    value = g(root)
    with torch.no_grad():
        slope = (g(root + step) - g(root - step)) / (2 * step)
    usable = found & torch.isfinite(value.detach()) & (slope.abs() > EPS)
    shift = value / torch.where(usable, slope, torch.ones_like(slope))
    shift = torch.maximum(torch.minimum(shift, step), -step)
    return root - torch.where(usable, shift, torch.zeros_like(shift))


def start_angles(cells: CellTable) -> torch.Tensor:
    """The random start angle of each cell's polygon."""
    return 2 * math.pi * cells.draw(SALT_START_ANGLE, 1)[:, 0]


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _divide(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
    """num / den with |den| kept ≥ EPS (a ray parallel to a boundary meets it far away)."""
    return num / torch.where(den.abs() < EPS, torch.full_like(den, EPS), den)


def _ray_line(ray: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance along the unit ray from the origin to the line through a and b."""
    return _divide(_cross(a, b), _cross(ray, b - a))


def _ray_bezier(ray: torch.Tensor, a: torch.Tensor, ctrl: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance along the unit ray to the quadratic Bézier a → b with control point ctrl."""
    c0, c1, c2 = _cross(ray, a), _cross(ray, ctrl), _cross(ray, b)
    qa, qb, qc = c0 - 2 * c1 + c2, 2 * (c1 - c0), c0
    disc = (qb * qb - 4 * qa * qc).clamp(min=0).sqrt()
    q = -0.5 * (qb + torch.where(qb >= 0, disc, -disc))
    r1, r2 = _divide(qc, q), _divide(q, qa)
    tau = torch.where((r1 >= 0) & (r1 <= 1), r1, r2).clamp(0, 1)[..., None]
    point = (1 - tau) ** 2 * a + 2 * tau * (1 - tau) * ctrl + tau ** 2 * b
    return (point * ray).sum(-1)


def polygon_vertices(angle0: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """Every cell's polygon vertices relative to its point, (N, V, 2): once per cell, not per pixel."""
    count = radii.shape[1]
    angle = angle0[:, None] + 2 * math.pi / count * torch.arange(count, device=radii.device)
    return radii[..., None] * torch.stack([torch.cos(angle), torch.sin(angle)], -1)


def cellular_window(x: torch.Tensor, rows: torch.Tensor, point: torch.Tensor, angle0: torch.Tensor,
                    vertices: torch.Tensor, smoothness: Scalar) -> torch.Tensor:
    """cv ∈ [0, 1] for points x (P, 2) in the cells of table rows (P,), from the cells' points (N, 2),
    polygon start angles (N,) and vertices (N, V, 2) (`polygon_vertices`)."""
    count = vertices.shape[1]
    step = 2 * math.pi / count
    rel = x - take(point, rows)
    dist = rel.norm(dim=-1)
    ray = rel / dist.clamp(min=EPS)[:, None]
    turn = torch.remainder(torch.atan2(rel[:, 1], rel[:, 0]) - take(angle0, rows), 2 * math.pi)
    sector = torch.floor(turn / step).to(torch.int64).clamp(0, count - 1)
    idx = torch.remainder(sector[:, None] + torch.arange(-1, 3, device=x.device), count)  # (P, 4)
    vert = take(vertices.flatten(0, 1), rows[:, None] * count + idx)
    a, b, c, e = vert.unbind(1)
    border = _ray_line(ray, b, c)
    if not shortcut(smoothness, 0.0):
        m0, m1, m2 = (a + b) / 2, (b + c) / 2, (c + e) / 2
        first = (_cross(ray, m1) > 0)[:, None]  # the ray passes the corner at b, else the one at c
        lo, corner, hi = torch.where(first, m0, m1), torch.where(first, b, c), torch.where(first, m1, m2)
        chamfer = _ray_line(ray, lo, hi)
        if smoothness <= 1:
            border = (1 - smoothness) * border + smoothness * chamfer
        else:
            w = smoothness - 1
            border = (1 - w) * chamfer + w * _ray_bezier(ray, lo, corner, hi)
    return (1.0 - dist / border.clamp(min=EPS)).clamp(0.0, 1.0)


def cellular_profile(cv: torch.Tensor, sigma: Scalar) -> torch.Tensor:
    """(e^{(cv − 1)σ} − e^{−σ}) / (1 − e^{−σ}): 0 on the border, 1 at the point, → cv as σ → 0."""
    s = sigma.clamp(min=EPS) if isinstance(sigma, torch.Tensor) else max(sigma, EPS)
    return (torch.expm1((cv - 1.0) * s) - expm1(-s)) / -expm1(-s)


def radial_window(s: torch.Tensor, shape: int, footprint: float) -> torch.Tensor:
    """Radial window of a point at distance s: clamped Gaussian (shapes 0, 1), triangle (2), box (3)."""
    if shape in (0, 1):
        floor = math.exp(-2.0 * footprint)
        w = (torch.exp(-2.0 * s) - floor) / (1.0 - floor)
    elif shape == 2:
        w = 1.0 - s / footprint
    else:
        w = (s <= footprint).to(s.dtype)
    return w.clamp(0.0, 1.0)
