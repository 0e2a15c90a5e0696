"""Welding seams: smooth plane curves parameterised by arc length s (ROS-free).

A seam is the wall the touch-sensor roller follows (doc/ARCHITECTURE.md, Fig. 6) and the path the
reference point R of Eq. 18 moves along at v_R. Conventions:
- world frame X-Y, the seam starts at the origin heading +X; tangent angle theta(s), curvature
  kappa(s) = dtheta/ds (positive: turning left, counter-clockwise);
- the seam is on the platform's LEFT, i.e. the platform drives on the seam's right side: points on the
  platform side have a negative signed distance (left normal n = (-sin theta, cos theta));
- the reference pose is P_R(s) = (X(s), Y(s), Phi_R = theta(s)): the torch angle is held fixed relative
  to the tangent (torch heading along the tangent; the sensor geometry relies on that).

Every seam is tabulated once on a uniform s grid (x, y, theta, kappa at each node, integrated or
reparameterised to ~1e-12 m) and evaluated by cubic Hermite interpolation (position with the unit
tangent as derivative, theta with kappa as derivative): positions are exact to ~1e-10 m, cheap
enough for the 1 kHz loop (plain floats, no numpy per call). Outside [0, length] a seam continues
along its end tangents (kappa = 0), so projections near the ends stay well defined; the wall itself
ends at ``length``: past it the touch-sensor model (sensors.py) reports the seam's end (the roller
arm swings out), which ``wmm_control.seam_end`` tells apart from a contact lost mid-seam.

Registry: ``SEAMS[name]() -> Seam`` and :func:`make_seam` with a clear error listing the names.
"""
from __future__ import annotations

import math
from typing import Callable, Dict, NamedTuple, Optional, Sequence, Tuple

import numpy as np

V_R_DEFAULT = 0.0075  # [m/s] Table 1 welding speed


class SeamPoint(NamedTuple):
    """Seam geometry at arc length s: position, tangent angle, curvature."""

    x: float       # [m]
    y: float       # [m]
    theta: float   # [rad] tangent angle
    kappa: float   # [1/m] curvature (positive: turning left)


class Projection(NamedTuple):
    """Closest seam point to a query point (foot of the perpendicular)."""

    s: float         # [m] arc length of the foot point
    distance: float  # [m] signed distance of the query point, positive on the seam's left
    point: SeamPoint


class Seam:
    """A tabulated arc-length-parameterised seam (build with :meth:`from_curvature` /
    :meth:`from_parametric`, or take one from :data:`SEAMS`)."""

    def __init__(self, name: str, s_grid: np.ndarray, x: np.ndarray, y: np.ndarray,
                 theta: np.ndarray, kappa: np.ndarray, s_start: float = 0.0, description: str = ''):
        s_grid = np.asarray(s_grid, float)
        if s_grid.ndim != 1 or len(s_grid) < 3:
            raise ValueError('a seam needs at least 3 grid nodes')
        h = np.diff(s_grid)
        if not np.allclose(h, h[0], rtol=1e-9, atol=1e-12) or h[0] <= 0:
            raise ValueError('the seam grid must be uniform and increasing')
        for arr, label in ((x, 'x'), (y, 'y'), (theta, 'theta'), (kappa, 'kappa')):
            if len(arr) != len(s_grid) or not np.all(np.isfinite(arr)):
                raise ValueError(f'seam {label} table must be finite and match the grid')
        self.name = name
        self.description = description
        self.length = float(s_grid[-1] - s_grid[0])
        self.s_start = float(s_start)
        self._s0 = float(s_grid[0])
        self._h = float(h[0])
        self._n = len(s_grid)
        # plain lists: indexing them is much faster than numpy scalars in the per-step evaluations
        self._x = [float(v) for v in x]
        self._y = [float(v) for v in y]
        self._th = [float(v) for v in theta]
        self._k = [float(v) for v in kappa]
        self._grid = (s_grid.copy(), np.asarray(x, float).copy(), np.asarray(y, float).copy())

    # --- construction ---------------------------------------------------------------------------
    @classmethod
    def from_curvature(cls, name: str, kappa: Callable[[float], float], length: float,
                       h: float = 0.002, substeps: int = 4, s_start: float = 0.0,
                       description: str = '') -> 'Seam':
        """Integrate theta' = kappa(s), x' = cos theta, y' = sin theta (RK4, h/substeps) from the origin."""
        if not (math.isfinite(length) and length > 2 * h):
            raise ValueError(f'seam length must be > {2 * h} m, got {length!r}')
        n = int(math.ceil(length / h))
        h = length / n
        s_nodes = np.linspace(0.0, length, n + 1)
        xs, ys, ths, ks = [0.0], [0.0], [0.0], [float(kappa(0.0))]
        x = y = th = 0.0
        dh = h / substeps
        s = 0.0
        for _ in range(n):
            for _ in range(substeps):
                # state (x, y, th); th' depends on s only, so its RK4 stages are Simpson's rule
                k0, km, k1 = kappa(s), kappa(s + 0.5 * dh), kappa(s + dh)
                th_m1 = th + 0.5 * dh * k0
                th_m2 = th + 0.5 * dh * km         # RK4 stage 3 (uses the stage-2 slope km)
                th_e = th + dh * km
                x += dh / 6.0 * (math.cos(th) + 2 * math.cos(th_m1) + 2 * math.cos(th_m2) + math.cos(th_e))
                y += dh / 6.0 * (math.sin(th) + 2 * math.sin(th_m1) + 2 * math.sin(th_m2) + math.sin(th_e))
                th += dh / 6.0 * (k0 + 4 * km + k1)
                s += dh
            xs.append(x)
            ys.append(y)
            ths.append(th)
            ks.append(float(kappa(s)))
        return cls(name, s_nodes, np.array(xs), np.array(ys), np.array(ths), np.array(ks), s_start,
                   description)

    @classmethod
    def from_parametric(cls, name: str, p: Callable, dp: Callable, ddp: Callable, u0: float, u1: float,
                        h: float = 0.002, n_fine: int = 40000, s_start: float = 0.0,
                        description: str = '') -> 'Seam':
        """Reparameterise a regular curve p(u) (numpy-vectorised p, p', p'' -> (x, y) arrays) by arc
        length, translated/rotated so that it starts at the origin heading +X."""
        u = np.linspace(u0, u1, n_fine + 1)
        # arc length by 3-point Gauss-Legendre per fine interval
        gl_x = np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
        gl_w = np.array([5.0, 8.0, 5.0]) / 9.0
        du = np.diff(u)
        mid = 0.5 * (u[:-1] + u[1:])
        seg = np.zeros_like(mid)
        for xi, wi in zip(gl_x, gl_w):
            dx, dy = dp(mid + 0.5 * du * xi)
            seg += wi * np.hypot(dx, dy)
        seg *= 0.5 * du
        s_of_u = np.concatenate([[0.0], np.cumsum(seg)])
        length = float(s_of_u[-1])
        n = int(math.ceil(length / h))
        s_nodes = np.linspace(0.0, length, n + 1)
        # u(s) by cubic Hermite on the fine table (du/ds = 1/|p'|), then one Newton polish on |p'|
        speed = np.hypot(*dp(u))
        idx = np.clip(np.searchsorted(s_of_u, s_nodes) - 1, 0, n_fine - 1)
        sa, sb = s_of_u[idx], s_of_u[idx + 1]
        ua, ub = u[idx], u[idx + 1]
        hs = sb - sa
        t = np.clip((s_nodes - sa) / hs, 0.0, 1.0)
        h00, h10, h01, h11 = _hermite_basis(t)
        u_s = h00 * ua + h10 * hs / speed[idx] + h01 * ub + h11 * hs / speed[idx + 1]
        px, py = p(u_s)
        dx, dy = dp(u_s)
        ddx, ddy = ddp(u_s)
        theta = np.unwrap(np.arctan2(dy, dx))
        kappa = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
        # place the start at the origin heading +X
        c, s_ = math.cos(-theta[0]), math.sin(-theta[0])
        x0, y0 = px[0], py[0]
        xr = c * (px - x0) - s_ * (py - y0)
        yr = s_ * (px - x0) + c * (py - y0)
        return cls(name, s_nodes, xr, yr, theta - theta[0], kappa, s_start, description)

    # --- evaluation -----------------------------------------------------------------------------
    def point(self, s: float) -> SeamPoint:
        """Position, tangent angle and curvature at arc length s (straight extension outside [0, L])."""
        s = float(s)
        if not math.isfinite(s):
            raise ValueError(f'arc length must be finite, got {s!r}')
        u = (s - self._s0) / self._h
        last = self._n - 1
        if u < -1e-9 or u > last + 1e-9:     # (the tolerance keeps s = 0 and s = L on the table)
            i = 0 if u < 0.0 else last
            ds = s - (self._s0 + i * self._h)
            th = self._th[i]
            return SeamPoint(self._x[i] + ds * math.cos(th), self._y[i] + ds * math.sin(th), th, 0.0)
        i = int(u) if u > 0.0 else 0
        if i >= last:
            i = last - 1
        t = u - i
        t2 = t * t
        t3 = t2 * t
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = t3 - 2 * t2 + t
        h01 = -2 * t3 + 3 * t2
        h11 = t3 - t2
        h = self._h
        tha, thb = self._th[i], self._th[i + 1]
        ka, kb = self._k[i], self._k[i + 1]
        x = h00 * self._x[i] + h10 * h * math.cos(tha) + h01 * self._x[i + 1] + h11 * h * math.cos(thb)
        y = h00 * self._y[i] + h10 * h * math.sin(tha) + h01 * self._y[i + 1] + h11 * h * math.sin(thb)
        th = h00 * tha + h10 * h * ka + h01 * thb + h11 * h * kb
        return SeamPoint(x, y, th, ka + t * (kb - ka))

    def position(self, s: float) -> Tuple[float, float]:
        p = self.point(s)
        return p.x, p.y

    def tangent_angle(self, s: float) -> float:
        return self.point(s).theta

    def curvature(self, s: float) -> float:
        return self.point(s).kappa

    def reference_pose(self, s: float) -> Tuple[float, float, float]:
        """P_R = (X_R, Y_R, Phi_R) of Eq. 18 at arc length s (torch angle fixed to the tangent)."""
        p = self.point(s)
        return p.x, p.y, p.theta

    def reference_at_time(self, t: float, v_R: float = V_R_DEFAULT,
                          s0: Optional[float] = None) -> Tuple[float, float, float]:
        """Reference point R moving along the seam at constant speed v_R from s0 (default s_start)."""
        return self.reference_pose((self.s_start if s0 is None else s0) + v_R * t)

    def project(self, x: float, y: float, s_guess: Optional[float] = None, tol: float = 1e-12,
                max_iter: int = 30) -> Projection:
        """Foot of the perpendicular from (x, y) onto the seam (closest point), Newton on
        g(s) = (c(s) - p) . t(s) with g'(s) = 1 - kappa d. Without ``s_guess`` a coarse search over
        the table gives the start (global); with it, the nearest local solution (warm start)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f'cannot project a non-finite point ({x!r}, {y!r})')
        s = self._coarse(x, y) if s_guess is None else float(s_guess)
        for _ in range(max_iter):
            pt = self.point(s)
            c, sn = math.cos(pt.theta), math.sin(pt.theta)
            rx, ry = x - pt.x, y - pt.y
            g = -(rx * c + ry * sn)          # (c - p) . t
            d = -rx * sn + ry * c            # (p - c) . n
            dg = 1.0 - pt.kappa * d
            if dg < 0.2:                     # beyond the centre of curvature: damp the step
                dg = 0.2
            step = -g / dg
            if step > 0.05:
                step = 0.05
            elif step < -0.05:
                step = -0.05
            s += step
            if abs(step) < tol:
                break
        pt = self.point(s)
        d = -(x - pt.x) * math.sin(pt.theta) + (y - pt.y) * math.cos(pt.theta)
        return Projection(s, d, pt)

    def _coarse(self, x: float, y: float) -> float:
        sg, xg, yg = self._grid
        i = int(np.argmin((xg - x) ** 2 + (yg - y) ** 2))
        # if the nearest node is an end node, the foot may lie on the straight extension
        if i == 0 or i == len(sg) - 1:
            th = self._th[i]
            return float(sg[i] + (x - xg[i]) * math.cos(th) + (y - yg[i]) * math.sin(th))
        return float(sg[i])

    def sample(self, s_from: float = 0.0, s_to: Optional[float] = None, n: int = 500) -> np.ndarray:
        """(n, 4) array of [x, y, theta, kappa] for plots and markers."""
        s_to = self.length if s_to is None else s_to
        return np.array([self.point(s) for s in np.linspace(s_from, s_to, n)])

    def __repr__(self) -> str:
        return f'Seam({self.name!r}, length={self.length:.3f} m)'


def _hermite_basis(t):
    t2 = t * t
    t3 = t2 * t
    return 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2


def _smoothstep(z: float) -> float:
    """C2 ramp 0 -> 1 on [0, 1] (quintic), so the curvature is continuous with continuous slope."""
    if z <= 0.0:
        return 0.0
    if z >= 1.0:
        return 1.0
    return z * z * z * (10.0 + z * (-15.0 + 6.0 * z))


# --- the seam library ---------------------------------------------------------------------------
def straight_arc_1m(straight: float = 0.2, radius: float = 1.0, arc_angle: float = math.pi / 2,
                    ramp: float = 0.1) -> Seam:
    """Straight run, then a left arc of radius 1 m; the curvature ramps in smoothly over ``ramp``."""
    k_arc = 1.0 / radius
    length = straight + ramp + radius * arc_angle

    def kappa(s):
        return k_arc * _smoothstep((s - straight) / ramp)
    return Seam.from_curvature('straight_arc_1m', kappa, length, s_start=0.05,
                               description=f'{straight} m straight, then a left arc R = {radius} m')


def arc_0p5m(radius: float = 0.5, arc_angle: float = math.pi) -> Seam:
    """Constant-curvature left arc of radius 0.5 m (the platform drives outside it)."""
    return Seam.from_curvature('arc_0p5m', lambda s: 1.0 / radius, radius * arc_angle, s_start=0.1,
                               description=f'left arc R = {radius} m')


def s_curve(amplitude: float = 0.1, wavelength: float = 2.0, periods: float = 1.5) -> Seam:
    """Sinusoid y = A sin(2 pi x / lambda) (min radius 1/(A k^2) = 1.01 m for the defaults)."""
    k = 2.0 * math.pi / wavelength

    def p(u):
        return u, amplitude * np.sin(k * u)

    def dp(u):
        return np.ones_like(u), amplitude * k * np.cos(k * u)

    def ddp(u):
        return np.zeros_like(u), -amplitude * k * k * np.sin(k * u)
    return Seam.from_parametric('s_curve', p, dp, ddp, 0.0, periods * wavelength, s_start=0.05,
                                description=f'sinusoid A = {amplitude} m, wavelength {wavelength} m')


LONG_SPLINE_WAYPOINTS = ((0.0, 0.0), (1.0, 0.0), (2.0, 0.12), (3.0, 0.35), (4.0, 0.45),
                         (5.0, 0.3), (6.0, 0.05), (7.0, -0.05), (8.0, 0.0))


def long_spline(waypoints: Sequence[Tuple[float, float]] = LONG_SPLINE_WAYPOINTS) -> Seam:
    """Natural cubic spline y(x) through waypoints (C2: continuous curvature), ~8 m long."""
    xs = np.array([w[0] for w in waypoints], float)
    ys = np.array([w[1] for w in waypoints], float)
    if len(xs) < 3 or np.any(np.diff(xs) <= 0):
        raise ValueError('long_spline waypoints need >= 3 points with increasing x')
    m = _natural_spline_moments(xs, ys)

    def seg(u):
        u = np.asarray(u, float)
        i = np.clip(np.searchsorted(xs, u) - 1, 0, len(xs) - 2)
        hh = xs[i + 1] - xs[i]
        a = (xs[i + 1] - u) / hh
        b = (u - xs[i]) / hh
        return i, hh, a, b

    def p(u):
        i, hh, a, b = seg(u)
        y = a * ys[i] + b * ys[i + 1] + ((a ** 3 - a) * m[i] + (b ** 3 - b) * m[i + 1]) * hh * hh / 6.0
        return np.asarray(u, float), y

    def dp(u):
        i, hh, a, b = seg(u)
        dy = (ys[i + 1] - ys[i]) / hh + (-(3 * a * a - 1) * m[i] + (3 * b * b - 1) * m[i + 1]) * hh / 6.0
        return np.ones_like(dy), dy

    def ddp(u):
        i, hh, a, b = seg(u)
        return np.zeros_like(a), a * m[i] + b * m[i + 1]
    return Seam.from_parametric('long_spline', p, dp, ddp, float(xs[0]), float(xs[-1]), s_start=0.05,
                                description=f'natural cubic spline through {len(xs)} waypoints')


def _natural_spline_moments(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Second derivatives at the knots of the natural cubic spline (tridiagonal solve)."""
    n = len(xs)
    h = np.diff(xs)
    a = np.zeros((n, n))
    rhs = np.zeros(n)
    a[0, 0] = a[-1, -1] = 1.0
    for i in range(1, n - 1):
        a[i, i - 1] = h[i - 1]
        a[i, i] = 2.0 * (h[i - 1] + h[i])
        a[i, i + 1] = h[i]
        rhs[i] = 6.0 * ((ys[i + 1] - ys[i]) / h[i] - (ys[i] - ys[i - 1]) / h[i - 1])
    return np.linalg.solve(a, rhs)


SEAMS: Dict[str, Callable[[], Seam]] = {
    'straight_arc_1m': straight_arc_1m,
    'arc_0p5m': arc_0p5m,
    's_curve': s_curve,
    'long_spline': long_spline,
}

_CACHE: Dict[str, Seam] = {}


def make_seam(name: str) -> Seam:
    """The seam called ``name`` (cached: seams are immutable); ValueError lists the valid names."""
    if name not in SEAMS:
        raise ValueError(f'unknown seam {name!r}; valid seams: {", ".join(sorted(SEAMS))}')
    if name not in _CACHE:
        _CACHE[name] = SEAMS[name]()
    return _CACHE[name]
