#!/usr/bin/env python3
"""Fit a straight/arc segment table of the Autodromo do Estoril (4.182 km).

Reads the coarse GeoJSON outline ../shared/tracks/geojson/pt-1972.geojson
(relative to the repository root, i.e. /work/shared/...), projects it to
local metres, and fits a sequence of straights and constant-radius arcs to it
with scipy.optimize.least_squares.  Hard constraints built into the model:

* total length exactly TOTAL_LENGTH (the last straight takes the remainder),
* total heading change exactly -2*pi (the last arc of the Parabolica takes
  the remainder), i.e. a clockwise closed lap,

and the closure gap (end point vs start point) is a heavily weighted residual.
Writes tracks/estoril.toml atomically (temp file + os.replace).

Self-contained: numpy + scipy only (does not import olap).

Usage:  python tools/fit_estoril.py [--png /tmp/estoril_fit.png]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np
from scipy.optimize import least_squares

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GEOJSON = os.path.join(REPO, "..", "shared", "tracks", "geojson", "pt-1972.geojson")
OUT_TOML = os.path.join(REPO, "tracks", "estoril.toml")

EARTH_R = 6371008.8          # m, mean Earth radius
TOTAL_LENGTH = 4182.0        # m, official length of the current layout
DEFAULT_WIDTH = 12.0         # m
MIN_RADIUS = 15.0            # m, lower bound on every arc radius
W_CLOSURE = 20.0             # weight of the closure-gap residual
W_REVERSE = 0.5              # weight of fitted-curve -> outline distances
MAIN_STRAIGHT = 986.0        # m, quoted main-straight length (soft target)
W_MAIN = 0.5                 # weight of (main straight - MAIN_STRAIGHT)
W_START = 5.0                # weight of start point -> first outline vertex
W_BOUND = 50.0               # weight of soft bounds on the derived segments
SAMPLE_STEP = 4.0            # m, nominal sampling of the fitted geometry
DENSIFY_OVER = 40.0          # m, densify outline chords longer than this (straights)
DENSIFY_STEP = 20.0          # m

# --------------------------------------------------------------------------
# Segment template, in driving order from the start line (the first vertex of
# the GeoJSON, on the main straight).  Corner numbering follows the usual
# 13-turn (4 left, 9 right) description of the current layout; the names are
# the commonly used ones, the exact split of the numbering in the back part is
# approximate.
#   straight: (name, "S", L0, Lmin, Lmax, z_end, width)
#   arc:      (name, "L"/"R", theta0_deg, thmin_deg, thmax_deg, R0, Rmin, Rmax, z_end, width)
# z_end is the authored elevation (m, relative to the start line) at the end
# of the segment (None: linear in distance between the neighbouring anchors);
# dz = z_end - z_start.  L0 = None for the derived straight,
# theta0 = None for the derived arc.
# --------------------------------------------------------------------------
S, L, R = "S", "L", "R"
TEMPLATE = [
    ("Main straight, start line -> braking for Curva 1 (downhill)", S, 400.0, 300.0, 480.0, -6.0, 14.0),
    ("T1 Curva 1 (right, downhill)", R, 118.0, 90.0, 150.0, 32.0, 20.0, 60.0, -8.0, None),
    ("short straight", S, 30.0, 0.0, 120.0, None, None),
    ("left kink after Curva 1 (not numbered; R > 300 m)", L, 18.0, 5.0, 35.0, 400.0, 320.0, 1500.0, None, None),
    ("short straight", S, 30.0, 0.0, 100.0, None, None),
    ("T2 Curva 2 (right, downhill)", R, 68.0, 45.0, 90.0, 40.0, 20.0, 90.0, -18.0, None),
    ("straight towards Curva 3 (uphill)", S, 170.0, 100.0, 240.0, None, None),
    ("T3 Curva 3 (right hairpin, uphill)", R, 174.0, 150.0, 200.0, 30.0, 18.0, 50.0, -12.0, None),
    ("straight down to Curva VIP", S, 100.0, 50.0, 160.0, -15.0, None),
    ("T4 Curva VIP (blind left hairpin)", L, 182.0, 160.0, 200.0, 38.0, 20.0, 60.0, -17.0, None),
    ("back straight, part 1 (gentle climb)", S, 225.0, 150.0, 300.0, -14.0, None),
    ("T5 (fast right)", R, 27.0, 10.0, 45.0, 60.0, 25.0, 300.0, None, None),
    ("back straight, part 2 (climbing)", S, 450.0, 380.0, 520.0, -4.0, None),
    ("T6 Parabolica Interior (left hairpin, heavy braking), tight entry", L, 60.0, 20.0, 120.0, 35.0, 20.0, 80.0, None, None),
    ("T6 Parabolica Interior, wider exit", L, 120.0, 60.0, 160.0, 60.0, 25.0, 120.0, -2.0, None),
    ("straight back to the south-west", S, 330.0, 260.0, 400.0, -1.0, None),
    ("T7 Gancho (right hook)", R, 134.0, 110.0, 160.0, 40.0, 20.0, 90.0, None, None),
    ("uphill straight to Orelha", S, 200.0, 150.0, 260.0, None, None),
    ("T8 Orelha (right)", R, 78.0, 50.0, 110.0, 60.0, 25.0, 150.0, 8.0, None),
    ("short straight, climbing", S, 30.0, 5.0, 80.0, None, None),
    ("T9 Esses / chicane, left (tight, uphill)", L, 55.0, 52.0, 80.0, 19.0, 18.0, 30.0, None, None),
    ("chicane, short link", S, 5.0, 2.0, 15.0, None, None),
    ("T10 Esses / chicane, right (tight, uphill)", R, 55.0, 52.0, 80.0, 19.0, 18.0, 30.0, None, None),
    ("short straight, climbing", S, 30.0, 5.0, 80.0, 13.0, None),
    ("T11 long right", R, 35.0, 10.0, 60.0, 120.0, 40.0, 400.0, 17.0, None),
    ("short straight", S, 20.0, 0.0, 60.0, None, None),
    ("T12 fast left (crest)", L, 87.0, 60.0, 110.0, 50.0, 25.0, 200.0, 20.0, None),
    ("straight into the Parabolica", S, 40.0, 0.0, 100.0, None, None),
    ("T13 Parabolica Ayrton Senna, entry", R, 90.0, 50.0, 140.0, 100.0, 50.0, 200.0, 22.0, 13.0),
    ("T13 Parabolica Ayrton Senna, exit (opens onto the straight)", R, None, 50.0, 140.0, 110.0, 50.0, 250.0, 14.0, 13.0),
    ("Main straight, Parabolica exit -> start line (downhill)", S, None, 450.0, 700.0, 0.0, 14.0),
]


# ----------------------------------------------------------------- outline --
def load_outline(path: str) -> tuple[np.ndarray, float, float]:
    with open(path, encoding="utf-8") as f:
        gj = json.load(f)
    geom = None
    for feat in gj.get("features", []):
        g = feat.get("geometry") or {}
        if g.get("type") == "LineString":
            geom = np.asarray(g["coordinates"], dtype=float)[:, :2]
            break
    if geom is None:
        raise SystemExit(f"no LineString in {path}")
    if np.allclose(geom[0], geom[-1]):
        geom = geom[:-1]
    lon0, lat0 = geom.mean(axis=0)
    x = np.radians(geom[:, 0] - lon0) * EARTH_R * math.cos(math.radians(lat0))
    y = np.radians(geom[:, 1] - lat0) * EARTH_R
    pts = np.column_stack([x, y])
    # clockwise orientation expected (signed area < 0)
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    if area > 0:
        pts = pts[::-1]
    return pts, lon0, lat0


def densify(closed_pts: np.ndarray, over: float, step: float) -> np.ndarray:
    """Outline vertices plus extra points on chords longer than `over`."""
    out = []
    n = len(closed_pts)
    for i in range(n):
        a, b = closed_pts[i], closed_pts[(i + 1) % n]
        out.append(a)
        c = float(np.linalg.norm(b - a))
        if c > over:
            k = int(math.ceil(c / step))
            for j in range(1, k):
                out.append(a + (b - a) * j / k)
    return np.asarray(out)


def point_to_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point p[i] to the polyline poly (open, as given)."""
    a = poly[:-1]
    ab = poly[1:] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("kij,ij->ki", ap, ab) / ab2, 0.0, 1.0)
    proj = a[None, :, :] + t[..., None] * ab[None, :, :]
    d2 = np.sum((p[:, None, :] - proj) ** 2, axis=2)
    return np.sqrt(d2.min(axis=1))


# ------------------------------------------------------- segment geometry --
def integrate(segs, x0, y0, psi0, step=SAMPLE_STEP, nsamp=None):
    """Exact integration of (kind, length, kappa) segments.

    Returns (sample points, end pose).  nsamp[i] fixes the number of samples
    of segment i (keeps the residual function smooth during the fit)."""
    x, y, psi = x0, y0, psi0
    pts = [(x, y)]
    for i, (kind, length, kappa) in enumerate(segs):
        n = nsamp[i] if nsamp is not None else max(1, int(math.ceil(length / step)))
        s = np.linspace(0.0, length, n + 1)[1:]
        if abs(kappa) < 1e-12:
            px = x + s * math.cos(psi)
            py = y + s * math.sin(psi)
        else:
            px = x + (np.sin(psi + kappa * s) - math.sin(psi)) / kappa
            py = y - (np.cos(psi + kappa * s) - math.cos(psi)) / kappa
        pts.extend(zip(px, py))
        if abs(kappa) < 1e-12:
            x, y = x + length * math.cos(psi), y + length * math.sin(psi)
        else:
            x = x + (math.sin(psi + kappa * length) - math.sin(psi)) / kappa
            y = y - (math.cos(psi + kappa * length) - math.cos(psi)) / kappa
        psi = psi + kappa * length
    return np.asarray(pts), (x, y, psi)


class Model:
    """Maps the free parameter vector to a segment list with exact constraints."""

    def __init__(self, template):
        self.t = template
        self.free = []          # (segment index, "L" | "th" | "R")
        x0, lo, hi = [], [], []
        for i, row in enumerate(template):
            if row[1] == S:
                _, _, L0, Lmin, Lmax, _, _ = row
                if L0 is not None:
                    self.free.append((i, "L"))
                    x0.append(L0); lo.append(Lmin); hi.append(Lmax)
            else:
                _, _, th0, thmin, thmax, R0, Rmin, Rmax, _, _ = row
                if th0 is not None:
                    self.free.append((i, "th"))
                    x0.append(math.radians(th0)); lo.append(math.radians(thmin)); hi.append(math.radians(thmax))
                self.free.append((i, "R"))
                x0.append(R0); lo.append(max(Rmin, MIN_RADIUS)); hi.append(Rmax)
        self.derived_L = [i for i, r in enumerate(template) if r[1] == S and r[2] is None]
        self.derived_th = [i for i, r in enumerate(template) if r[1] != S and r[2] is None]
        assert len(self.derived_L) == 1 and len(self.derived_th) == 1
        self.x0 = np.array(x0); self.lo = np.array(lo); self.hi = np.array(hi)

    def segments(self, p):
        """Returns list of (kind, length, kappa), and soft-bound violations."""
        vals = {}
        for (i, what), v in zip(self.free, p):
            vals[(i, what)] = v
        # derived heading: sum of signed turn angles == -2*pi exactly
        turn = 0.0
        for i, row in enumerate(self.t):
            if row[1] != S and i not in self.derived_th:
                sign = 1.0 if row[1] == L else -1.0
                turn += sign * vals[(i, "th")]
        j = self.derived_th[0]
        sign_j = 1.0 if self.t[j][1] == L else -1.0
        vals[(j, "th")] = (-2.0 * math.pi - turn) / sign_j
        # derived length: total == TOTAL_LENGTH exactly
        tot = 0.0
        for i, row in enumerate(self.t):
            if row[1] == S and i not in self.derived_L:
                tot += vals[(i, "L")]
            elif row[1] != S:
                tot += vals[(i, "th")] * vals[(i, "R")]
        k = self.derived_L[0]
        vals[(k, "L")] = TOTAL_LENGTH - tot
        segs, viol = [], []
        for i, row in enumerate(self.t):
            if row[1] == S:
                segs.append(("straight", vals[(i, "L")], 0.0))
            else:
                th, rad = vals[(i, "th")], vals[(i, "R")]
                sign = 1.0 if row[1] == L else -1.0
                segs.append(("arc", th * rad, sign / rad))
        th_d = vals[(j, "th")]
        thmin, thmax = math.radians(self.t[j][3]), math.radians(self.t[j][4])
        viol.append(max(0.0, thmin - th_d) + max(0.0, th_d - thmax))
        L_d = vals[(k, "L")]
        viol.append(max(0.0, self.t[k][3] - L_d) + max(0.0, L_d - self.t[k][4]))
        return segs, np.array(viol), vals


def elevation_nodes(lengths, z_end):
    """z at the start and at every segment end; None entries interpolated in s."""
    s_nodes = np.concatenate([[0.0], np.cumsum(lengths)])
    known = [(0, 0.0)] + [(i + 1, z) for i, z in enumerate(z_end) if z is not None]
    if known[-1][0] != len(lengths):
        raise ValueError("the last segment needs an explicit z_end")
    z = np.interp(s_nodes, [s_nodes[i] for i, _ in known], [v for _, v in known])
    for i, v in known:          # keep anchors exact
        z[i] = v
    return list(z)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--geojson", default=GEOJSON)
    ap.add_argument("--out", default=OUT_TOML)
    ap.add_argument("--png", default=None, help="optional overlay plot (outline vs fit)")
    args = ap.parse_args(argv)

    outline, lon0, lat0 = load_outline(args.geojson)
    closed = np.vstack([outline, outline[:1]])
    perim = float(np.sum(np.linalg.norm(np.diff(closed, axis=0), axis=1)))
    targets = densify(outline, DENSIFY_OVER, DENSIFY_STEP)

    model = Model(TEMPLATE)
    # start pose: first outline vertex, heading of the first chord
    d0 = outline[1] - outline[0]
    pose0 = np.array([outline[0, 0], outline[0, 1], math.atan2(d0[1], d0[0])])
    p0 = np.concatenate([model.x0, pose0])
    lo = np.concatenate([model.lo, pose0 - [30.0, 30.0, 0.3]])
    hi = np.concatenate([model.hi, pose0 + [30.0, 30.0, 0.3]])
    segs0, _, _ = model.segments(model.x0)
    nsamp = [max(1, int(math.ceil(abs(l) / SAMPLE_STEP))) for _, l, _ in segs0]

    def residuals(p):
        segs, viol, _ = model.segments(p[:-3])
        segs = [(k, max(l, 1e-6), c) for k, l, c in segs]
        pts, (xe, ye, _) = integrate(segs, *p[-3:], nsamp=nsamp)
        r_fwd = point_to_polyline(targets, pts)
        r_rev = W_REVERSE * point_to_polyline(pts[::3], closed)
        r_cl = W_CLOSURE * np.array([xe - p[-3], ye - p[-2]])
        r_st = W_START * (p[-3:-1] - outline[0])
        r_ms = W_MAIN * np.array([segs[0][1] + segs[-1][1] - MAIN_STRAIGHT])
        return np.concatenate([r_fwd, r_rev, r_cl, r_st, r_ms, W_BOUND * viol])

    p = p0
    for _ in range(3):   # re-sample between rounds so sampling follows the lengths
        res = least_squares(residuals, p, bounds=(lo, hi), x_scale="jac",
                            diff_step=1e-4, max_nfev=4000)
        p = res.x
        segs, _, _ = model.segments(p[:-3])
        nsamp = [max(1, int(math.ceil(abs(l) / SAMPLE_STEP))) for _, l, _ in segs]

    segs, viol, vals = model.segments(p[:-3])
    if np.any(viol > 1e-6):
        print("WARNING: derived segment out of its range:", viol, file=sys.stderr)
    x0, y0, psi0 = p[-3:]
    fine, (xe, ye, psie) = integrate(segs, x0, y0, psi0, step=0.25)
    d_vert = point_to_polyline(outline, fine)
    d_dens = point_to_polyline(targets, fine)
    d_rev = point_to_polyline(fine, closed)
    gap = math.hypot(xe - x0, ye - y0)
    total_len = sum(l for _, l, _ in segs)
    heading = sum(l * c for _, l, c in segs)

    # elevation
    z_nodes = elevation_nodes([l for _, l, _ in segs], [row[-2] for row in TEMPLATE])
    dzs = np.diff(z_nodes)
    dz_sum = float(np.sum(dzs))
    widths = [row[-1] for row in TEMPLATE]

    n_arcs = sum(1 for k, _, _ in segs if k == "arc")
    n_written = sum(1 for k, l, _ in segs if k == "arc" or l >= 0.01)
    print(f"outline: {len(outline)} vertices, perimeter {perim:.1f} m; "
          f"{len(targets)} fit targets")
    print(f"RMS deviation (outline vertices -> fit): {np.sqrt(np.mean(d_vert**2)):.2f} m, "
          f"max {d_vert.max():.2f} m")
    iw = int(np.argmax(d_vert))
    print(f"  worst vertex #{iw} at ({outline[iw, 0]:.1f}, {outline[iw, 1]:.1f}); "
          f"start line {math.hypot(x0 - outline[0, 0], y0 - outline[0, 1]):.2f} m from vertex 0")
    print(f"RMS deviation (densified outline -> fit): {np.sqrt(np.mean(d_dens**2)):.2f} m, "
          f"max {d_dens.max():.2f} m")
    print(f"RMS deviation (fit -> outline polyline):  {np.sqrt(np.mean(d_rev**2)):.2f} m, "
          f"max {d_rev.max():.2f} m")
    print(f"total length {total_len:.3f} m, closure gap {gap:.3f} m, "
          f"heading total {heading:.9f} rad ({math.degrees(heading):.6f} deg)")
    print(f"segments {n_written} written ({n_arcs} arcs), sum dz {dz_sum:.2e} m, "
          f"elevation range {max(z_nodes) - min(z_nodes):.1f} m")
    main_straight = segs[0][1] + segs[-1][1]
    print(f"main straight (last + first segment) {main_straight:.1f} m")
    for row, (k, l, c) in zip(TEMPLATE, segs):
        extra = f"R={1/abs(c):6.1f} {math.degrees(l*abs(c)):6.1f} deg" if k == "arc" else ""
        print(f"  {k:8s} {l:8.2f} m  {extra:22s} {row[0]}")

    write_toml(args.out, segs, dzs, widths, x0, y0, psi0, lon0, lat0,
               d_vert, d_dens, gap, total_len, heading, perim, z_nodes)
    print(f"wrote {args.out}")

    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(9, 11))
        ax.plot(closed[:, 0], closed[:, 1], "o-", ms=3, lw=1, label="GeoJSON outline")
        ax.plot(fine[:, 0], fine[:, 1], "-", lw=1.2, label="fitted segments")
        # arc extents
        pts_i = np.asarray([integrate(segs[:i], x0, y0, psi0)[1][:2]
                            for i in range(len(segs) + 1)])
        ax.plot(pts_i[:, 0], pts_i[:, 1], "k+", ms=6, label="segment ends")
        ax.plot([x0], [y0], "r*", ms=12, label="start line")
        ax.set_aspect("equal"); ax.grid(True); ax.legend()
        ax.set_title(f"Estoril fit: RMS {np.sqrt(np.mean(d_vert**2)):.2f} m, "
                     f"max {d_vert.max():.2f} m, gap {gap:.2f} m")
        fig.savefig(args.png, dpi=90)
        print(f"wrote {args.png}")
    return 0


def write_toml(path, segs, dzs, widths, x0, y0, psi0, lon0, lat0,
               d_vert, d_dens, gap, total_len, heading, perim, z_nodes):
    lines = [
        'name = "Estoril"',
        "closed = true",
        f"width = {DEFAULT_WIDTH:.1f}",
        f"start_x = {x0:.3f}",
        f"start_y = {y0:.3f}",
        f"start_heading = {psi0:.6f}",
        "",
        "# Autodromo do Estoril (Circuito Estoril), current 4.182 km layout, clockwise, 13 turns.",
        "# Generated by tools/fit_estoril.py -- do not edit by hand, re-run the script.",
        "# Plan view: straights + constant-radius arcs fitted (scipy least_squares) to the coarse",
        f"# GeoJSON outline pt-1972.geojson ({len(d_vert)} vertices, perimeter {perim:.0f} m), projected",
        f"# equirectangularly about its centroid (lon {lon0:.6f}, lat {lat0:.6f}, R = {EARTH_R} m);",
        "# x east, y north, metres.  The start line is the outline's first vertex (on the main straight),",
        f"# so the main straight ({segs[0][1] + segs[-1][1]:.0f} m here; ~986 m quoted) is split into the",
        "# first and the last segment.",
        f"# Fit: RMS {np.sqrt(np.mean(d_vert**2)):.2f} m / max {d_vert.max():.2f} m (outline vertices), "
        f"RMS {np.sqrt(np.mean(d_dens**2)):.2f} m / max {d_dens.max():.2f} m (densified);",
        f"# total length {total_len:.1f} m, heading change {heading:.6f} rad (-2 pi), closure gap {gap:.2f} m.",
        "# Corners: 13 (4 left, 9 right) + an unnumbered left kink (R > 300 m) after Curva 1; the names",
        "# and the numbering of the back part (T7-T12) are approximate.  The outline is too coarse to",
        "# show the tight uphill chicane (T9/T10): its shape and position are authored, not fitted.",
        "# Elevation: AUTHORED / PLAUSIBLE, NOT SURVEYED.  ~40 m total range as commonly quoted:",
        "# the main straight runs downhill to Curva 1, Curvas 1-2 descend, Curva 3 climbs, the back",
        "# part (Gancho, Orelha, the Esses chicane, T11-T12) climbs to the top at the Parabolica",
        "# Ayrton Senna, which then drops onto the main straight.",
        f"# Elevation range: {max(z_nodes) - min(z_nodes):.1f} m (z from {min(z_nodes):.1f} to "
        f"{max(z_nodes):.1f} m relative to the start line).",
        "# Widths: 14 m main straight, 13 m Parabolica, 12 m elsewhere (approximate).",
        "",
    ]
    rows, carry = [], 0.0
    for row, (kind, length, kappa), dz, w in zip(TEMPLATE, segs, dzs, widths):
        dz = dz + carry
        carry = 0.0
        if kind == "straight" and length < 0.01:
            carry = dz   # degenerate link: dropped, its dz goes to the next segment
            print(f"WARNING: dropped degenerate straight ({length:.4f} m): {row[0]}", file=sys.stderr)
            continue
        rows.append([row[0], kind, length, kappa, round(float(dz), 6), w])
    # make the written (rounded) dz values sum to exactly zero
    rows[-1][4] = round(-sum(r[4] for r in rows[:-1]), 6)
    for name, kind, length, kappa, dz, w in rows:
        lines.append(f"# {name}")
        lines.append("[[segment]]")
        lines.append(f'type = "{kind}"')
        lines.append(f"length = {length:.9f}")
        if kind == "arc":
            lines.append(f"radius = {1.0 / abs(kappa):.9f}")
            lines.append(f'direction = "{"left" if kappa > 0 else "right"}"')
        if dz != 0.0:
            lines.append(f"dz = {dz:.6f}")
        if w is not None:
            lines.append(f"width = {w:.1f}")
        lines.append("")
    text = "\n".join(lines)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".estoril.", suffix=".toml.tmp",
                               dir=os.path.dirname(os.path.abspath(path)))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


if __name__ == "__main__":
    sys.exit(main())
