"""Vectorised sonar: rays from every transducer of every robot against walls, points and robots.

Cone model (default): each transducer casts ``rays`` rays spread evenly across a ``cone`` wide
beam and reports the nearest echo among them, so it sees the nearest object anywhere in the cone
(Moravec and Elfes, 1985). A ray whose nearest surface is a wall or a robot met beyond
``max_incidence`` from the surface normal returns nothing (specular reflection: the sound goes
elsewhere); DATA points are clutter and reflect diffusely. Readings get Gaussian noise of
``sigma`` m. Ray model (MobileSim): one ray on the axis, no dropouts, uniform +-``ray_noise`` m.
Ranges are from the transducer face; no echo within ``max_range`` reads ``max_range``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from brooks.services.sim.cull import (
    beam_circle_pairs,
    cast_wall_pairs,
    ray_pairs,
    robot_buckets,
)
from brooks.services.sim.world import Segments

CHUNK = 400_000
"""Largest rays x obstacles block evaluated at once (bounds memory to tens of MB)."""


@dataclass(frozen=True)
class SonarParams:
    """Every sonar parameter, SI; see docs/simulator.md for the choice of each default."""

    mode: str = "cone"  # "cone" or "ray"
    cone: float = math.radians(30.0)  # rad, full beam width
    rays: int = 5  # rays across the cone
    max_incidence: float = math.radians(60.0)  # rad from the normal; beyond it: no echo
    sigma: float = 0.01  # m, Gaussian range noise (cone model)
    ray_noise: float = 0.0005  # m, uniform +- range noise (ray model, MobileSim)
    max_range: float = 5.0  # m from the transducer face

    def __post_init__(self):
        if self.mode not in ("cone", "ray"):
            raise ValueError(f"sonar mode {self.mode!r}: use cone or ray")
        if self.rays < 1 or self.max_range <= 0 or self.sigma < 0 or self.ray_noise < 0:
            raise ValueError("sonar: rays >= 1, max_range > 0, noise >= 0")

    def offsets(self) -> np.ndarray:
        """Ray angles relative to the transducer axis, rad."""
        if self.mode == "ray" or self.rays == 1:
            return np.zeros(1)
        return np.linspace(-self.cone / 2.0, self.cone / 2.0, self.rays)


def cast_segments(
    o: np.ndarray, d: np.ndarray, seg: Segments | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays (origins ``o``, unit directions ``d``, (R, 2)) on segments (S, 4).

    Returns (range m, cos of incidence), inf range where nothing is hit. In-place arithmetic
    keeps the number of small temporary arrays down; the results are those of the plain
    formulas, bit for bit.
    """
    s = seg if isinstance(seg, Segments) else Segments(seg)
    r = len(o)
    best_t = np.full(r, np.inf)
    best_c = np.ones(r)
    if len(s) == 0 or r == 0:
        return best_t, best_c
    px, py, ex, ey = s.px, s.py, s.ex, s.ey
    step = max(1, CHUNK // len(s))
    for i in range(0, r, step):
        ox, oy = o[i : i + step, 0:1], o[i : i + step, 1:2]
        dx, dy = d[i : i + step, 0:1], d[i : i + step, 1:2]
        denom = dx * ey
        denom -= dy * ex
        wx, wy = px - ox, py - oy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = wx * ey
            t -= wy * ex
            t /= denom  # along the ray, m
            u = wx * dy
            u -= wy * dx
            u /= denom  # along the segment, 0..1
        ok = np.abs(denom) > 1e-12
        ok &= t > 0.0
        ok &= u >= 0.0
        ok &= u <= 1.0
        t[~ok] = np.inf
        k = t.argmin(axis=1)
        rows = np.arange(len(k))
        best_t[i : i + step] = t[rows, k]
        best_c[i : i + step] = np.abs(denom[rows, k]) / s.length[k]
    return best_t, best_c


def cast_circles(
    o: np.ndarray,
    d: np.ndarray,
    ray: np.ndarray,
    circle: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of rays (origins ``o``, unit directions ``d``, (R, 2)) on circles (C, 2).

    Only the candidate pairs ``(ray[i], circle[i])`` are tried; a ray starting inside a circle
    ignores it. Returns per ray (range m, cos of incidence, circle index), inf where no hit.
    """
    r = len(o)
    best_t = np.full(r, np.inf)
    best_c = np.ones(r)
    best_k = np.zeros(r, dtype=int)
    if len(ray) == 0:
        return best_t, best_c, best_k
    f = o[ray] - centres[circle]
    dd = d[ray]
    b = f[:, 0] * dd[:, 0] + f[:, 1] * dd[:, 1]
    c = f[:, 0] * f[:, 0] + f[:, 1] * f[:, 1] - radii[circle] ** 2
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t = -b - sq
    ok = (disc >= 0.0) & (c > 0.0) & (t > 0.0)
    ray, circle, t, sq = ray[ok], circle[ok], t[ok], sq[ok]
    np.minimum.at(best_t, ray, t)
    win = t == best_t[ray]  # the nearest pair of each ray (ties: either, deterministically)
    best_c[ray[win]] = sq[win] / radii[circle[win]]
    best_k[ray[win]] = circle[win]
    return best_t, best_c, best_k


def cone_pairs(
    origins: np.ndarray,
    axes: np.ndarray,
    half: float,
    group_owner: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    owner: np.ndarray,
    reach: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate (transducer, circle) pairs: the circle is within ``reach`` m of the transducer
    at ``origins`` (G, 2), overlaps its beam (axis angle ``axes`` (G,) +- ``half`` rad) and is
    not the transducer's own robot. An exact superset of the pairs any ray of the beam can hit.
    """
    gs, cs = [], []
    ux, uy = np.cos(axes), np.sin(axes)
    ch, sh = math.cos(half), math.sin(half)
    r2, far = radii * radii, (reach + radii) ** 2
    step = max(1, CHUNK // max(1, len(centres)))
    for i in range(0, len(origins), step):
        vx = centres[None, :, 0] - origins[i : i + step, 0:1]
        vy = centres[None, :, 1] - origins[i : i + step, 1:2]
        d2 = vx * vx + vy * vy
        along = vx * ux[i : i + step, None] + vy * uy[i : i + step, None]
        # angle(axis, centre) <= half + asin(r / d)
        #   <=>  along >= cos(half) sqrt(d2 - r2) - sin(half) r   (no trigonometry per pair)
        edge = ch * np.sqrt(np.maximum(d2 - r2, 0.0)) - sh * radii
        ok = (d2 > r2) & (d2 <= far) & (along >= edge - 1e-9)
        ok &= owner[None, :] != group_owner[i : i + step, None]
        g, c = np.nonzero(ok)
        gs.append(g + i)
        cs.append(c)
    return np.concatenate(gs), np.concatenate(cs)


class SonarModel:
    """A ring of transducers (T, 3: x m, y m, heading rad in the robot frame) and its params.

    The per-ray layout (T*K rays, K per transducer) is computed once.
    """

    def __init__(self, ring, params: SonarParams):
        self.params = params
        ring = np.asarray(ring, dtype=float).reshape(-1, 3)
        self.count = len(ring)
        offsets = params.offsets()
        self.k = len(offsets)
        self.offsets = offsets
        self._rx = np.repeat(ring[:, 0], self.k)
        self._ry = np.repeat(ring[:, 1], self.k)
        self._ang = (ring[:, 2:3] + offsets[None, :]).ravel()
        self._cos_max = math.cos(params.max_incidence)
        self._axis = ring[:, 2]
        self._half = float(np.abs(offsets).max())
        self.ring = float(np.hypot(ring[:, 0], ring[:, 1]).max()) if len(ring) else 0.0
        """m: the furthest transducer from the robot centre."""

    def rays(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions, (N*T*K, 2) each, for robots at ``poses`` (N, 3)."""
        x, y, th = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
        c, s = np.cos(th), np.sin(th)
        o = np.empty((len(poses) * len(self._ang), 2))
        o[:, 0] = (x + c * self._rx - s * self._ry).ravel()
        o[:, 1] = (y + s * self._rx + c * self._ry).ravel()
        ang = (th + self._ang).ravel()
        d = np.empty_like(o)
        d[:, 0] = np.cos(ang)
        d[:, 1] = np.sin(ang)
        return o, d

    def axes(self, poses: np.ndarray) -> np.ndarray:
        """World angle of every transducer axis, (N*T,), rad."""
        return (poses[:, 2:3] + self._axis[None, :]).ravel()

    def ranges(
        self,
        poses: np.ndarray,
        radii: np.ndarray,
        segments: Segments | np.ndarray,
        points: np.ndarray,
        point_radius: float,
        rng: np.random.Generator,
        index=None,
    ) -> np.ndarray:
        """Ranges (N, T), m from each transducer face, for robots at ``poses`` with ``radii``.

        Obstacles: wall ``segments`` (S, 4), DATA ``points`` (P, 2), the other robots' bodies.
        ``index`` (a ``cull.SonarIndex`` of these walls and points): try only the obstacles
        within reach of each robot, with the same results; None tries all of them.
        """
        params = self.params
        n, nt, k = len(poses), self.count, self.k
        o, d = self.rays(poses)
        if index is not None and index.cull_walls(n):
            best, cos_inc = cast_wall_pairs(o, d, nt * k, segments, index.walls, poses[:, :2])
        else:
            best, cos_inc = cast_segments(o, d, segments)
        specular = None
        if n > 1 or len(points):
            limit = None
            if index is None:
                centres, rad, owner, g, c = self._brute_pairs(o, poses, radii, points, point_radius)
            else:
                centres, rad, owner, g, c, limit = self._culled_pairs(
                    o, d, best, poses, radii, points, point_radius, index
                )
            if index is None:
                ray = (g[:, None] * k + np.arange(k)[None, :]).ravel()
                c = np.repeat(c, k)
            else:  # only the rays that can meet each circle, and not behind a known echo
                ray, c = ray_pairs(o[::k], self.axes(poses), self.offsets, g, c, centres, rad)
                if limit is not None:
                    v = centres[c] - o[ray]
                    keep = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) - rad[c] <= limit[ray]
                    ray, c = ray[keep], c[keep]
            t_c, c_c, k_c = cast_circles(o, d, ray, c, centres, rad)
            closer = t_c < best
            best = np.where(closer, t_c, best)
            cos_inc = np.where(closer, c_c, cos_inc)
            specular = ~(closer & (owner[k_c] < 0))  # DATA points reflect diffusely
        if params.mode == "cone":
            lost = cos_inc < self._cos_max
            if specular is not None:
                lost &= specular
            best[lost] = np.inf
        best = best.reshape(n, nt, k).min(axis=2)
        echo = best <= params.max_range
        if params.mode == "cone":
            noise = rng.normal(0.0, params.sigma, best.shape)
        else:
            noise = rng.uniform(-params.ray_noise, params.ray_noise, best.shape)
        out = np.where(echo, best + noise, params.max_range)
        return np.clip(out, 0.0, params.max_range)

    def _brute_pairs(self, o, poses, radii, points, point_radius):
        """Circles (robots, then the points near any robot) and every candidate pair of them."""
        n, reach = len(poses), self.params.max_range
        centres, rad, owner = poses[:, :2], radii, np.arange(n)
        if len(points):
            near = _points_near(points, poses[:, :2], reach + 1.0)
            centres = np.concatenate([centres, near])
            rad = np.concatenate([rad, np.full(len(near), point_radius)])
            owner = np.concatenate([owner, np.full(len(near), -1)])
        group = np.repeat(np.arange(n), self.count)
        g, c = cone_pairs(
            o[:: self.k], self.axes(poses), self._half, group, centres, rad, owner, reach
        )
        return centres, rad, owner, g, c

    def _culled_pairs(self, o, d, best, poses, radii, points, point_radius, index):
        """As ``_brute_pairs``, through the grid: the same pairs in the same order, less those of
        points hidden behind a nearer hit (walls in ``best``, or nearer points), and with only
        the points some beam reaches among the circles."""
        n, nt, reach = len(poses), self.count, self.params.max_range
        ray_o, o, axes, xy = o, o[:: self.k], self.axes(poses), poses[:, :2]
        if n == 1:
            g = c = np.zeros(0, dtype=np.int64)
        elif n <= index.FEW_ROBOTS:
            g, c = cone_pairs(
                o, axes, self._half, np.repeat(np.arange(n), nt), xy, radii, np.arange(n), reach
            )
        else:
            buckets = robot_buckets(xy, max(1.0, 2.0 * float(radii.max())))
            g, c = beam_circle_pairs(
                o,
                axes,
                self._half,
                nt,
                xy,
                self.ring,
                buckets,
                float(radii.max()),
                reach,
                owner=np.arange(n),
            )[:2]
        centres, rad, owner, limit = xy, radii, np.arange(n), None
        if index.points is not None:
            seen = (ray_o, d, self.offsets, best)
            gp, p, limit = beam_circle_pairs(
                o,
                axes,
                self._half,
                nt,
                xy,
                self.ring,
                index.points,
                point_radius,
                reach,
                None,
                seen,
            )
            used, rank = np.unique(p, return_inverse=True)
            centres = np.concatenate([xy, points[used]])
            rad = np.concatenate([radii, np.full(len(used), point_radius)])
            owner = np.concatenate([owner, np.full(len(used), -1)])
            g, c = np.concatenate([g, gp]), np.concatenate([c, n + rank])
            order = np.lexsort((c, g))
            g, c = g[order], c[order]
        return centres, rad, owner, g, c, limit


def _points_near(points: np.ndarray, centres: np.ndarray, reach: float) -> np.ndarray:
    """The points within ``reach`` m of any robot centre (cheap culling for big maps)."""
    lo, hi = centres.min(axis=0) - reach, centres.max(axis=0) + reach
    inside = np.all((points >= lo) & (points <= hi), axis=1)
    return points[inside]
