"""Procedural layout of the facility: sections → free space, walls, obstacles, route.

The route is a chain of straight sections on a horizontal plane at the
route height ``z_c``; each turns by ±90° or goes straight at its end. A
section's free water is an axis-aligned rectangle in plan (extended over the
junction square at a turn) and a height band centred on ``z_c``. Walls are the
rectangles thickened by the wall thickness minus every free rectangle
(exact 2-D rectangle differences, so no wall ever blocks a junction).
Obstacles (pipe runs, cross beams, crossing pipes, tanks, pipe racks) are
drawn from the seed outside a keep-out tube of ``envelope/2 + clearance``
around the centerline, so the vehicle can always follow the centerline with
at least the section's clearance on every side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nirsflow.errors import UserError

from .config import FacilityConfig, SectionConfig
from .primitives import Primitive, box, cylinder

_HEADINGS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])  # E, N, W, S


@dataclass(frozen=True)
class SectionFrame:
    """Where a section lies: start point (plan, m), heading index (0=+x, 1=+y, ...), extents."""

    start: np.ndarray  # [2]
    heading: int
    length: float
    width: float
    height: float
    back: float  # free water behind the start, along the axis, m
    front: float  # free water beyond the end, m
    own_from: float  # along-axis range not shared with a neighbour's junction, m
    own_to: float

    @property
    def e(self) -> np.ndarray:
        return _HEADINGS[self.heading]

    @property
    def n(self) -> np.ndarray:
        return _HEADINGS[(self.heading + 1) % 4]

    def rect(self, a0: float, a1: float, l0: float, l1: float) -> np.ndarray:
        """World plan rectangle [[xmin, ymin], [xmax, ymax]] of section coords a∈[a0,a1], l∈[l0,l1]."""
        corners = np.array([self.start + a * self.e + lat * self.n
                            for a in (a0, a1) for lat in (l0, l1)])
        return np.stack([corners.min(0), corners.max(0)])

    def free_rect(self) -> np.ndarray:
        return self.rect(-self.back, self.length + self.front, -self.width / 2, self.width / 2)

    def world(self, a: float, lat: float) -> np.ndarray:
        return self.start + a * self.e + lat * self.n


def plan_sections(cfg: FacilityConfig, rng: np.random.Generator) -> list[SectionFrame]:
    """Place the sections in plan, drawing ``random`` turns so that no two sections overlap.

    Each ``random`` turn draws once from ``rng`` which way it tries first
    (left or right, even odds); the turns are then chosen by a depth-first
    search that takes the drawn way whenever the sections placed so far do not
    overlap and backtracks otherwise. Every seed therefore gives a facility
    whenever any choice of the random turns does (the search is total over
    the 2^k choices), and the result depends on the seed alone. A seed whose
    first choices fit keeps them, so the search changes no facility that a
    greedy draw would have built.

    Raises
    ------
    UserError
        No choice of the random turns avoids an overlap (the config itself is
        impossible, for every seed).
    """
    secs = cfg.sections
    widths = [cfg.section_width(s) for s in secs]
    t = cfg.wall_thickness
    options: list[list[int]] = []
    for s in secs[:-1]:  # one draw per random turn, in route order (the rng stream is fixed)
        if s.turn == "random":
            options.append([1, -1] if rng.random() < 0.5 else [-1, 1])
        else:
            options.append([{"left": 1, "right": -1, "straight": 0}[s.turn]])
    headings = [0]
    choice = [0] * len(options)  # index of the option being tried at each junction
    k = 0  # junction being decided: heading of section k + 1
    while k < len(options):
        if choice[k] < len(options[k]):
            headings.append((headings[-1] + options[k][choice[k]]) % 4)
            if _overlaps(_frames(cfg, headings, widths), t) is None:
                k += 1
                continue
            headings.pop()
            choice[k] += 1
            continue
        choice[k] = 0  # every option at k failed: back up one junction
        k -= 1
        if k < 0:
            break
        headings.pop()
        choice[k] += 1
    frames = _frames(cfg, headings, widths)
    clash = _overlaps(frames, t) if len(headings) == len(secs) else (0, len(secs) - 1)
    if k < 0 or clash:
        pair = clash or (0, len(secs) - 1)
        raise UserError(f"facility '{cfg.name}': sections {pair[0]} and {pair[1]} overlap "
                        "for every choice of the random turns",
                        hint="change the turns or lengths of the sections")
    return frames


def _frames(cfg: FacilityConfig, headings: list[int], widths: list[float]) -> list[SectionFrame]:
    """Frames of the first ``len(headings)`` sections."""
    secs = cfg.sections
    n = len(headings)
    frames: list[SectionFrame] = []
    start = np.zeros(2)
    for i in range(n):
        s = secs[i]
        turn_before = i > 0 and headings[i] != headings[i - 1]
        turn_after = i + 1 < n and headings[i + 1] != headings[i]
        back = cfg.start_margin if i == 0 else (widths[i - 1] / 2 if turn_before else 0.0)
        last = i == len(secs) - 1
        front = (cfg.target_radius + cfg.end_margin) if last else (
            widths[i + 1] / 2 if turn_after else 0.0)
        own_from = -back if i == 0 else back
        own_to = s.length + front if last else s.length - front
        frames.append(SectionFrame(start.copy(), headings[i], s.length, widths[i],
                                   cfg.section_height(s), back, front, own_from, own_to))
        start = start + s.length * _HEADINGS[headings[i]]
    return frames


def _overlaps(frames: list[SectionFrame], t: float) -> tuple[int, int] | None:
    """First pair of non-adjacent sections whose walled rectangles intersect."""
    rects = [f.free_rect() for f in frames]
    pad = t + 0.05
    for i in range(len(rects)):
        for j in range(i + 2, len(rects)):
            a, b = rects[i], rects[j]
            if np.all(a[0] - pad < b[1] + pad) and np.all(b[0] - pad < a[1] + pad):
                return (i, j)
    return None


def _subtract(r: np.ndarray, cut: np.ndarray) -> list[np.ndarray]:
    """Plan rectangle ``r`` minus rectangle ``cut``: up to four rectangles."""
    if np.any(cut[0] >= r[1] - 1e-9) or np.any(r[0] >= cut[1] - 1e-9):
        return [r]
    out = []
    (x0, y0), (x1, y1) = r
    (cx0, cy0), (cx1, cy1) = np.maximum(cut[0], r[0]), np.minimum(cut[1], r[1])
    if cx0 > x0:
        out.append(np.array([[x0, y0], [cx0, y1]]))
    if cx1 < x1:
        out.append(np.array([[cx1, y0], [x1, y1]]))
    if cy0 > y0:
        out.append(np.array([[cx0, y0], [cx1, cy0]]))
    if cy1 < y1:
        out.append(np.array([[cx0, cy1], [cx1, y1]]))
    return [o for o in out if np.all(o[1] - o[0] > 1e-3)]


def structure(cfg: FacilityConfig, frames: list[SectionFrame], z_c: float) -> list[Primitive]:
    """Walls, floor, roof and the fill that lowers the ceiling / raises the floor of a section."""
    t = cfg.wall_thickness
    top = 2 * z_c
    free = [f.free_rect() for f in frames]
    prims: list[Primitive] = []
    for r in free:
        (x0, y0), (x1, y1) = r
        strips = [np.array([[x0 - t, y0 - t], [x0, y1 + t]]), np.array([[x1, y0 - t], [x1 + t, y1 + t]]),
                  np.array([[x0, y0 - t], [x1, y0]]), np.array([[x0, y1], [x1, y1 + t]])]
        for cut in free:
            strips = [piece for s in strips for piece in _subtract(s, cut)]
        for s in strips:
            c, h = (s[0] + s[1]) / 2, (s[1] - s[0]) / 2
            prims.append(box([c[0], c[1], z_c], [h[0], h[1], z_c], label="wall"))
    lo = np.min([r[0] for r in free], axis=0) - t
    hi = np.max([r[1] for r in free], axis=0) + t
    c, h = (lo + hi) / 2, (hi - lo) / 2
    prims.append(box([c[0], c[1], -t / 2], [h[0], h[1], t / 2], label="floor"))
    prims.append(box([c[0], c[1], top + t / 2], [h[0], h[1], t / 2], label="roof"))
    for f in frames:
        gap = z_c - f.height / 2
        if gap <= 1e-6 or f.own_to - f.own_from <= 1e-6:
            continue
        r = f.rect(f.own_from, f.own_to, -f.width / 2, f.width / 2)
        c, h = (r[0] + r[1]) / 2, (r[1] - r[0]) / 2
        prims.append(box([c[0], c[1], gap / 2], [h[0], h[1], gap / 2], label="floor_fill"))
        prims.append(box([c[0], c[1], top - gap / 2], [h[0], h[1], gap / 2], label="ceiling_fill"))
    return prims


def obstacles(cfg: FacilityConfig, s: SectionConfig, f: SectionFrame, z_c: float,
              rng: np.random.Generator) -> list[Primitive]:
    """Seeded obstacles of one section, outside the keep-out tube around the centerline."""
    env = cfg.envelope
    ko_l = env.width / 2 + s.clearance  # keep-out half width, m
    ko_z = env.height / 2 + s.clearance  # keep-out half height, m
    half_w, half_h = f.width / 2, f.height / 2
    a0, a1 = f.own_from + 0.3, f.own_to - 0.3
    if a1 - a0 < 0.5:
        return []
    axis_along = "x" if f.heading % 2 == 0 else "y"
    axis_across = "y" if f.heading % 2 == 0 else "x"
    out: list[Primitive] = []
    rack_side = int(rng.choice([-1, 1]))

    def place(a: float, lat: float, z: float) -> np.ndarray:
        p = f.world(a, lat)
        return np.array([p[0], p[1], z])

    def box_sec(a_lo, a_hi, l_lo, l_hi, z_lo, z_hi, label):
        r = f.rect(a_lo, a_hi, l_lo, l_hi)
        c, h = (r[0] + r[1]) / 2, (r[1] - r[0]) / 2
        return box([c[0], c[1], (z_lo + z_hi) / 2], [h[0], h[1], (z_hi - z_lo) / 2], label=label)

    for kind in s.obstacles:
        if kind == "pipe_run":
            for side in rng.permutation([-1, 1])[: int(rng.integers(1, 3))]:
                r = float(rng.uniform(0.05, 0.12))
                lat = side * (half_w - r - 0.02)
                if abs(lat) - r < ko_l:
                    continue
                z = z_c - half_h + r + 0.05
                while z + r <= z_c + half_h - 0.02:
                    out.append(cylinder(place((a0 + a1) / 2, lat, z), r, (a1 - a0) / 2,
                                        axis_along, label="pipe"))
                    z += 2 * r + float(rng.uniform(0.08, 0.3))
        elif kind in ("beams", "crossing_pipes"):
            a = a0 + float(rng.uniform(0.5, 2.0))
            while a < a1 - 0.2:
                above = bool(rng.random() < 0.6)
                if kind == "beams":
                    depth = float(rng.uniform(0.15, 0.3))
                    edge = ko_z + float(rng.uniform(0.0, 0.25))
                    if half_h - edge > 0.05:
                        z_lo, z_hi = ((z_c + edge, z_c + half_h) if above
                                      else (z_c - half_h, z_c - edge))
                        out.append(box_sec(a - depth / 2, a + depth / 2, -half_w, half_w,
                                           z_lo, z_hi, "beam"))
                else:
                    r = float(rng.uniform(0.05, 0.15))
                    off = ko_z + r + float(rng.uniform(0.0, 0.2))
                    if off + r <= half_h:
                        z = z_c + off if above else z_c - off
                        out.append(cylinder(place(a, 0.0, z), r, half_w, axis_across, label="pipe"))
                a += float(rng.uniform(2.0, 4.0))
        elif kind == "tanks":
            a = a0 + 0.2
            side = -rack_side if "pipe_rack" in s.obstacles else int(rng.choice([-1, 1]))
            while True:
                room = half_w - ko_l - 0.1
                radius = float(rng.uniform(0.35, max(0.36, min(0.9, room / 2))))
                if room < 2 * radius * 0.5 or a + 2 * radius > a1:
                    break
                lat = side * (ko_l + radius + float(rng.uniform(0.0, max(0.0, room - 2 * radius))))
                out.append(cylinder(place(a + radius, lat, z_c), radius, half_h, "z", label="tank"))
                a += 2 * radius + float(rng.uniform(0.5, 2.0))
                if "pipe_rack" not in s.obstacles:
                    side = -side
        elif kind == "pipe_rack":
            inner = ko_l + 0.1
            outer = min(half_w - 0.05, inner + 0.5)
            if outer - inner < 0.2:
                continue
            lats = sorted([rack_side * inner, rack_side * outer])
            a = a0
            while a <= a1:
                for lat in lats:
                    out.append(box_sec(a - 0.05, a + 0.05, lat - 0.05, lat + 0.05,
                                       z_c - half_h, z_c + half_h, "rack_post"))
                a += 2.0
            z = z_c - half_h + 0.3
            while z < z_c + half_h - 0.2:
                r = float(rng.uniform(0.04, 0.08))
                for lat in (rack_side * (inner + 0.1), rack_side * (outer - 0.1)):
                    out.append(cylinder(place((a0 + a1) / 2, lat, z), r, (a1 - a0) / 2,
                                        axis_along, label="pipe"))
                z += float(rng.uniform(0.35, 0.6))
    return out
