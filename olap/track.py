"""Tracks: a discretised centre line with heading, curvature, grade and widths.

Three sources:

* ``Track.from_csv``: the racetrack-database format ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` with an
  optional ``z_m`` column (closed loop, the last point does not repeat the first);
* ``Track.from_geojson``: a GeoJSON LineString of lon/lat points, projected to local metres (a
  Polygon's outer ring with a warning; see ``_geojson_line``);
* ``Track.from_segments`` / ``Track.from_toml``: a table of straights and constant-radius arcs,
  for tracks the project authors (exact geometry, no smoothing needed);
* ``Track.from_gps``: a lap's GPS trace (WGS84 latitude / longitude and the sample times, as a
  data logger records them; ``olap.measured.MeasuredLap.gps_track``), smoothed in time for the
  GPS noise (see ``from_gps``): the line the driver took.

Point data are fitted with a smoothing periodic cubic spline (scipy ``splprep``) and resampled
to a uniform step close to ``ds``. The smoothing level ``smoothing`` is the RMS distance [m] the
spline may keep from the given points (the
``s = m * smoothing**2`` condition of ``splprep``): 0 interpolates, larger values remove GPS noise
and curvature spikes but also cut corners. The default, ``DEFAULT_SMOOTHING`` = 0.5 m, removes the
noise of the racetrack-database centre lines (already smoothed once) without flattening corners;
it matters (on Spa, 0.25 vs 0.5 m moves a fixed-line QSS lap by about 2 %), so every summary states
the level used.

Segment tables get a node at every joint of two segments, carrying the tighter side's
curvature, and a short cell of ds^2 / ``JOINT_CELL_SCALE`` on the other side; the rest of each
segment is split into equal steps (``_segment_nodes``). The mesh is then non-uniform, and the
lap time converges to second order in ds as on point data (Estoril: 0.02 % between 2 m and the
converged lap; uniform nodes with cell-averaged curvature were first order, 0.3 %).

Sign conventions: arc length s along the driving direction, heading psi counter-clockwise from +x,
curvature kappa = dpsi/ds > 0 in a left turn, lateral offset n > 0 to the left; ``w_left`` and
``w_right`` are the distances from the centre line to the left and right edges [m]; grade zeta
[rad] > 0 uphill.

Arrays hold N + 1 nodes from s = 0 to s = length; on a closed track node N is node 0 again.
Segment i runs from node i to node i + 1 and is ``np.diff(track.s)[i]`` long; ``Track.ds`` is
the nominal step length / N (every step, on point data). Every track remembers how it was built
and ``Track.resampled(ds)`` rebuilds it at another step from the same source geometry.

Whether a step resolves the corners is judged by the lap-time error it causes: ``olap.mesh``
(``check_mesh``: Richardson extrapolation of QSS laps at ds, ds/2 and ds/4), not here. The
tracks themselves keep purely geometric guards only where no step can give a meaningful lap:

* point data: a spline that turns back on itself (a cusp: a step of 0.05 m turns by more than
  ``MAX_STEP_TURN`` = 2 rad = 115 deg there), naming where, with a hint at the smoothing;
* segment tables: an arc whose one step would turn by more than ``MAX_STEP_TURN`` (its
  curvature is then sampled by a cell that skips most of the corner), naming the segment and
  the largest ds that works;
* a centre line that crosses itself: real circuits do, over a bridge (Suzuka's figure-eight), so
  a crossing is accepted where it can be a bridge and an error where it cannot:
  a near-parallel crossing (< ``CROSSING_MIN_ANGLE`` = 30 deg) or two passes less than 50 m
  apart along the track (a knot of the spline) is an error; with elevation data (a ``z_m``
  column, ``z``) the two passes must be at least ``BRIDGE_CLEARANCE`` = 3 m apart in height, or
  it is a level crossing and an error (a figure-eight without a bridge); without elevation data
  a steep crossing is taken as a bridge with an ``OlapWarning``. ``allow_crossing=True`` accepts
  every crossing silently, ``False`` rejects every one. Crossings found are listed in
  ``track.info["crossings"]``.
"""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .util import fileio
from .errors import OlapWarning, TrackError, check_keys

DEFAULT_SMOOTHING = 0.5  # m RMS, see the module docstring
DEFAULT_DS = 2.0  # m
EARTH_RADIUS = 6371008.8  # m, mean radius (IUGG)
# self-crossings of a point track (see Track.from_points)
CROSSING_MIN_ANGLE = 30.0  # deg: below, a crossing is a near-parallel overlap, never a bridge
BRIDGE_CLEARANCE = 3.0  # m: elevation difference of the two passes that makes a crossing a bridge
LOOP_MIN_SEPARATION = 50.0  # m: two passes closer than this along the track are a knot
MAX_STEP_TURN = 2.0  # rad (115 deg): the most one step may turn (a segment arc; a cusp's test)
CUSP_STEP = 0.05  # m: a step this short that still turns by MAX_STEP_TURN marks a cusp
JOINT_CELL_SCALE = 40.0  # m: the short cell beside a segment joint is ds^2 / this long
# The gap a closed lap of point data may leave between its last point and its first: the
# larger of the track's full width at its ends (CLOSURE_WIDTHS of it: within it both ends lie
# on the same stretch of tarmac, and the periodic spline that joins them moves the centre line
# by less than a half width) and CLOSURE_SPACINGS median point spacings (a loop written
# without repeating its first point leaves one spacing: the racetrack-database's circuits 5
# m, exactly one, against widths of 10-15 m; TUM's four tracks 0.2-1.4 m). Above it the ends
# are different places: closing them would invent track (an arc of 270 deg of radius 300 m
# leaves 424 m), so an unset ``closed`` is an error that names the gap, and so is closed =
# true; an open sprint says closed = false. The step ds plays no part: the spline is fitted
# to the points before it is resampled.
CLOSURE_WIDTHS = 1.0
CLOSURE_SPACINGS = 2.0
# GPS traces (Track.from_gps)
WGS84_A = 6378137.0  # m, semi-major axis of the WGS84 ellipsoid
WGS84_F = 1.0 / 298.257223563  # its flattening
DEFAULT_GPS_NOISE = 1.5  # m, standard deviation of a logger's GPS fix, east and north each
DEFAULT_GPS_ACCEL_NOISE = 1.5  # m/s^2 RMS: the acceleration noise the GPS fit may leave
GPS_MIN_POINTS = 20  # fixes a lap's trace needs at least
GPS_END_WINDOW = 1.0  # s: the ends of a trace fitted to find where the lap closes
GPS_PENALTY_ORDER = 3  # the GPS fit penalises the q-th time derivative of the position


@dataclass(frozen=True, eq=False)
class Track:
    """A discretised track; see the module docstring for conventions. SI units."""

    name: str
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    kappa: np.ndarray
    z: np.ndarray
    grade: np.ndarray
    w_left: np.ndarray
    w_right: np.ndarray
    closed: bool = True
    start_speed: float | None = None
    smoothing: float | str = DEFAULT_SMOOTHING
    source: str = ""
    closure_gap: float = 0.0
    info: dict = field(default_factory=dict)
    # how the track was built, for ``resampled``: (constructor name, its keyword arguments but
    # ds, name and source, the node array s it built); set by the constructors, None for
    # hand-made tracks
    _recipe: tuple | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ basic properties
    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def ds(self) -> float:
        """The nominal step [m]: length / n_segments. Point tracks are uniform (every step is
        ds); segment tables have a node at every joint, so their steps vary
        (``np.diff(track.s)``)."""
        return self.length / self.n_segments

    @property
    def n_segments(self) -> int:
        return len(self.s) - 1

    def __repr__(self):
        kind = "closed" if self.closed else f"sprint from {self.start_speed:g} m/s"
        return (f"Track({self.name!r}, {self.length:.1f} m, {self.n_segments} segments of "
                f"{self.ds:.3f} m, {kind}, smoothing={self.smoothing})")

    def resampled(self, ds: float) -> "Track":
        """This track rebuilt at step ``ds`` [m] from its source geometry (the segment table, or
        the points and the fitting options: the same spline), with this track's closed /
        start_speed and name. TrackError for a track no constructor built (or whose node
        arrays were replaced since), which has no source geometry to resample."""
        from dataclasses import replace

        recipe = self._recipe
        if recipe is None or recipe[2] is not self.s:
            raise TrackError(f"{self.source or self.name}: cannot resample this track: its node "
                             f"arrays were not built by a Track constructor; allowed: tracks "
                             f"from from_csv, from_geojson, from_gps, from_points, "
                             f"from_toml, from_segments, circle, straight")
        ctor, kw, _ = recipe
        tr = getattr(type(self), ctor)(ds=ds, name=self.name, source=self.source, **kw)
        if (tr.closed, tr.start_speed) != (self.closed, self.start_speed):
            tr = replace(tr, closed=self.closed, start_speed=self.start_speed)
        return tr

    def with_start_speed(self, v0: float) -> "Track":
        """An open-sprint copy starting at speed v0 [m/s]."""
        from dataclasses import replace

        return replace(self, closed=False, start_speed=float(v0))

    def corners(self, kappa_min: float = 1.0 / 300.0, min_length: float = 15.0):
        """Corners as (number, s_start, s_apex, s_end, direction), from the curvature: runs with
        |kappa| > kappa_min (radius < 300 m) longer than min_length, merged across gaps shorter
        than 30 m when turning the same way. Numbered from 1 along the lap."""
        k = self.kappa[:-1] if self.closed else self.kappa
        s = self.s[: len(k)]
        on = np.abs(k) > kappa_min
        runs = []
        i = 0
        n = len(k)
        while i < n:
            if on[i]:
                j = i
                while j + 1 < n and on[j + 1] and np.sign(k[j + 1]) == np.sign(k[i]):
                    j += 1
                runs.append([i, j])
                i = j + 1
            else:
                i += 1
        merged = []
        for r in runs:
            if merged and s[r[0]] - s[merged[-1][1]] < 30.0 and \
                    np.sign(k[r[0]]) == np.sign(k[merged[-1][0]]):
                merged[-1][1] = r[1]
            else:
                merged.append(r)
        out = []
        for a, b in merged:
            if s[b] - s[a] + self.ds < min_length:
                continue
            apex = a + int(np.argmax(np.abs(k[a:b + 1])))
            out.append((len(out) + 1, float(s[a]), float(s[apex]), float(s[b]),
                        "left" if k[apex] > 0 else "right"))
        return out

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_file(cls, path, ds: float = DEFAULT_DS, **kw) -> "Track":
        """Dispatch on the extension: .csv, .geojson/.json, .toml (segment table)."""
        path = Path(path)
        ext = path.suffix.lower()
        if ext == ".csv":
            return cls.from_csv(path, ds=ds, **kw)
        if ext in (".geojson", ".json"):
            return cls.from_geojson(path, ds=ds, **kw)
        if ext == ".toml":
            return cls.from_toml(path, ds=ds, **kw)
        raise TrackError(f"{path}: unknown track file type '{ext}'; allowed: .csv "
                         f"(racetrack-database), .geojson, .toml (segment table)")

    @classmethod
    def from_csv(cls, path, ds: float = DEFAULT_DS, smoothing: float = DEFAULT_SMOOTHING,
                 closed: bool | None = None, start_speed: float | None = None,
                 name: str | None = None, allow_crossing: bool | None = None) -> "Track":
        """Racetrack-database CSV: columns x_m, y_m, w_tr_right_m, w_tr_left_m [, z_m]. A
        closed lap when its ends meet (``closed=None``; see ``from_points``)."""
        path = Path(path)
        cols = _read_csv(path)
        return cls.from_points(cols["x_m"], cols["y_m"], cols["w_tr_left_m"],
                               cols["w_tr_right_m"], cols.get("z_m"), ds=ds, smoothing=smoothing,
                               closed=closed, start_speed=start_speed,
                               name=name or path.stem, source=str(path),
                               allow_crossing=allow_crossing)

    @classmethod
    def from_geojson(cls, path, width: float = 12.0, ds: float = DEFAULT_DS,
                     smoothing: float = DEFAULT_SMOOTHING, closed: bool | None = None,
                     start_speed: float | None = None, name: str | None = None,
                     allow_crossing: bool | None = None) -> "Track":
        """GeoJSON LineString (or the first LineString feature) of WGS84 lon/lat points,
        projected equirectangularly about its centroid to local metres; constant ``width`` [m].
        Closed when its ends meet (``closed=None``; see ``from_points``), unless ``closed``
        says.
        A Polygon's outer ring is taken with an ``OlapWarning``; a Polygon with holes and a
        MultiLineString of several parts are errors (``_geojson_line`` says why)."""
        path = Path(path)
        text = fileio.read_text(path, TrackError)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TrackError(f"{path}: not valid JSON ({exc})") from None
        coords, props = _geojson_line(data, path)
        lon, lat = coords[:, 0], coords[:, 1]
        bad = np.nonzero((np.abs(lat) > 90) | (np.abs(lon) > 180))[0]
        if len(bad):
            k = int(bad[0])
            raise TrackError(f"{path}: coordinates must be lon/lat in degrees: point {k + 1} is "
                             f"[{lon[k]:g}, {lat[k]:g}]; allowed: lon in [-180, 180], lat in "
                             f"[-90, 90], in GeoJSON's [lon, lat] order")
        lat0, lon0 = np.radians(lat.mean()), np.radians(lon.mean())
        x = EARTH_RADIUS * math.cos(lat0) * (np.radians(lon) - lon0)
        y = EARTH_RADIUS * (np.radians(lat) - lat0)
        if not (isinstance(width, (int, float)) and width > 0):
            raise TrackError(f"{path}: width = {width!r}: must be > 0 m")
        half = np.full(len(x), width / 2.0)
        return cls.from_points(x, y, half, half, None, ds=ds, smoothing=smoothing, closed=closed,
                               start_speed=start_speed,
                               name=name or props.get("Name") or path.stem, source=str(path),
                               allow_crossing=allow_crossing)

    @classmethod
    def from_gps(cls, lat, lon, t=None, *, rate_hz: float | None = None, width=12.0,
                 ds: float = DEFAULT_DS, smoothing: float = DEFAULT_GPS_NOISE,
                 accel_noise: float = DEFAULT_GPS_ACCEL_NOISE, period: float | None = None,
                 name: str = "gps", source: str = "",
                 allow_crossing: bool | None = None) -> "Track":
        """A closed track from one lap's GPS trace: the line the car drove.

        lat, lon: WGS84 latitude and longitude [deg] of each fix, in driving order; NaN (and
        a fix at exactly 0, 0, the "no fix" of some loggers) is skipped. t: the sample times
        [s], increasing; or ``rate_hz`` [Hz] for a trace sampled at a constant rate.
        width: the track's full width [m], one number or one per fix, split evenly either side
        of the line. smoothing: the GPS noise, the standard deviation [m] of a fix in east and
        in north each (1-2 m for a logger's 10-25 Hz GNSS; 0 keeps every fix: the trace is
        then interpolated). accel_noise: the RMS acceleration [m/s^2] the noise may leave in
        the fitted trajectory. period: the lap time [s] from the first fix to the car's return
        to the same place (``MeasuredLap.gps_track`` gives it when beacons timed the lap);
        default: found from the trace's ends (below).

        1. Projection: equirectangular about the mean latitude phi0 and longitude on the WGS84
           ellipsoid (``wgs84_to_local``), x east and y north [m]. Its scale is exact at phi0
           and off by tan(phi0) dphi east-west at a north-south offset dphi [rad] from it:
           1.3e-4 per km at Estoril (38.75 deg N), < 2e-4 of the length of any circuit below
           60 deg (its extent < 2 km from the mean); north-south it is exact to 1e-5.
        2. Closing the loop: the trace is one lap, the car returning to its first fix after
           ``period``. Without it, the trace's first and last ``GPS_END_WINDOW`` = 1 s are
           fitted with quadratics in time, and the lap time is where the end's (extrapolated
           up to 0.5 s) meets the start's: a trace that ends at its start, or a sample short
           of it, closes the same (to ~0.01 s: the quadratics average the noise). A trace
           whose ends do not meet within 3 m + 2 smoothing is an error (not one lap).
        3. Smoothing, in time: the periodic trajectory r(t) minimising
           sum_i |r(t_i) - p_i|^2 + lambda int |d^3 r / dt^3|^2 dt (a smoothing spline with
           a jerk penalty, Wahba 1990; solved as a Whittaker smoother, Eilers 2003, on a
           periodic grid of half the sample interval, one sparse linear solve per axis). It
           passes the trajectory's content below omega_c and removes it above (transfer
           1 / (1 + (omega / omega_c)^6)), so white noise of sigma = ``smoothing`` at the
           sample interval dt leaves an acceleration noise of sigma sqrt(dt omega_c^5 / 18)
           RMS per axis (the integral of omega^4 |H|^2); omega_c is set so that it is
           ``accel_noise``: omega_c = (18 accel_noise^2 / (sigma^2 dt))^(1/5) (3.1 rad/s, a
           2.1 s period, at 1.5 m, 15 Hz, 1.5 m/s^2). The curvature noise is then
           accel_noise / v^2: small where the car is fast, where a curvature spike would cap
           its speed, larger in slow corners, which it resolves (at 20 m/s the cutoff
           wavelength is ~40 m). A smoothing in arc length cannot do both: on Spa one that
           kept the curvature noise below 1e-3 1/m cut the hairpins (QSS lap -2 %), one that
           resolved them let the straights' noise cap the speed (+3.5 %). Fixed grid, fixed
           lambda: the fit is a linear, continuous function of the fixes (no knot selection;
           see tests/test_properties.py's xfail for the trap splprep's knots set). The
           default accel_noise balances the two errors a lap time sees: noise raises the
           curvature peaks (slower), smoothing rounds them (faster). Measured with 1.5 m
           noise at 15 Hz, means of 3 seeds (tests/test_from_gps.py's car; the LMP3 on the
           OCP racing lines): length within 0.06 %; QSS lap time -0.4 to +0.1 % on
           Hockenheim, Spa, Budapest, Monza, Zandvoort centre lines, -1.4 % on Norisring
           (40 km/h right angles: rounded), +0.7 % (LMP3 +1.7 %) on a circuit of fast
           sweepers only (the noise costs most where the car is at its lateral limit at
           speed: a lower accel_noise there), -1.5 to +0.3 % on racing lines against the
           QSS on the exact line. A residual far from ``smoothing`` raises an
           ``OlapWarning`` (the stated noise is off).
        4. The smooth trajectory, thinned to points >= 5 cm apart, goes to ``from_points``
           (smoothing 0: an interpolating periodic spline through points on a smooth curve)
           for the resampling at ``ds``, heading, curvature, the cusp and crossing checks.

        ``track.info["gps"]`` holds what was done: the origin, omega_c, the residual, the
        period and how it was found. ``track.smoothing`` reads "GPS <smoothing> m".
        """
        from dataclasses import replace

        where = source or name
        check_ds(ds, where)
        for key, val in (("smoothing", smoothing), ("accel_noise", accel_noise)):
            if isinstance(val, bool) or not (isinstance(val, (int, float)) and
                                             math.isfinite(val) and val >= 0):
                raise TrackError(f"{where}: {key} = {val!r}: must be a number >= 0 "
                                 f"({'m' if key == 'smoothing' else 'm/s^2'} RMS)")
        if accel_noise <= 0 and smoothing > 0:
            raise TrackError(f"{where}: accel_noise = {accel_noise!r}: must be > 0 m/s^2 with "
                             f"GPS noise (smoothing = {smoothing:g} m); allowed: > 0")
        recipe = dict(lat=lat, lon=lon, t=t, rate_hz=rate_hz, width=width,
                      smoothing=smoothing, accel_noise=accel_noise, period=period,
                      allow_crossing=allow_crossing)
        lat = _gps_column(lat, "lat", where)
        lon = _gps_column(lon, "lon", where)
        m = len(lat)
        if len(lon) != m:
            raise TrackError(f"{where}: lat has {m} values, lon has {len(lon)}; every fix "
                             f"needs both")
        if t is None:
            if rate_hz is None:
                raise TrackError(f"{where}: give the sample times t [s] (or rate_hz for a "
                                 f"trace sampled at a constant rate): the GPS fit smooths in "
                                 f"time")
            if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float))
                                                 and math.isfinite(rate_hz) and rate_hz > 0):
                raise TrackError(f"{where}: rate_hz = {rate_hz!r}: must be > 0 Hz")
            t = np.arange(m) / float(rate_hz)
        else:
            if rate_hz is not None:
                raise TrackError(f"{where}: give t or rate_hz, not both")
            t = _gps_column(t, "t", where)
            if len(t) != m:
                raise TrackError(f"{where}: t has {len(t)} values for {m} fixes; every fix "
                                 f"needs its time")
            bad = np.nonzero(~np.isfinite(t))[0]
            if len(bad):
                raise TrackError(f"{where}: t at sample {bad[0] + 1} is {t[bad[0]]}: must be a "
                                 f"finite time [s]")
            back = np.nonzero(np.diff(t) <= 0)[0]
            if len(back):
                k = int(back[0]) + 1
                raise TrackError(f"{where}: t does not increase at sample {k + 1} ({t[k - 1]:g} "
                                 f"-> {t[k]:g} s); allowed: increasing sample times")
        if np.ndim(width) == 0:
            if isinstance(width, bool) or not (isinstance(width, (int, float, np.floating))
                                               and math.isfinite(width) and width > 0):
                raise TrackError(f"{where}: width = {width!r}: must be > 0 m")
            wid = np.full(m, float(width))
        else:
            wid = _gps_column(width, "width", where)
            if len(wid) != m:
                raise TrackError(f"{where}: width has {len(wid)} values for {m} fixes; give "
                                 f"one number or one per fix")
            bad = np.nonzero(~(np.isfinite(wid) & (wid > 0)))[0]
            if len(bad):
                raise TrackError(f"{where}: width at sample {bad[0] + 1} is {wid[bad[0]]:g}: "
                                 f"must be > 0 m")
        fix = np.isfinite(lat) & np.isfinite(lon) & ~((lat == 0.0) & (lon == 0.0))
        bad = np.nonzero(fix & ((np.abs(lat) > 90) | (np.abs(lon) > 180)))[0]
        if len(bad):
            k = int(bad[0])
            raise TrackError(f"{where}: fix {k + 1} is lat {lat[k]:g}, lon {lon[k]:g}: not "
                             f"WGS84 degrees; allowed: lat in [-90, 90], lon in [-180, 180]")
        if fix.sum() < GPS_MIN_POINTS:
            raise TrackError(f"{where}: {int(fix.sum())} GPS fixes; a lap's trace needs at "
                             f"least {GPS_MIN_POINTS}")
        t, lat, lon, wid = t[fix], lat[fix], lon[fix], wid[fix]
        x, y, origin = wgs84_to_local(lat, lon)
        t0 = float(t[0])
        if period is None:
            period, gap = _gps_period(t - t0, x, y, smoothing, where)
            how = "from the trace's ends"
        else:
            if isinstance(period, bool) or not (isinstance(period, (int, float, np.floating))
                                                and math.isfinite(period) and period > 0):
                raise TrackError(f"{where}: period = {period!r}: must be the lap time > 0 s")
            period, gap, how = float(period), None, "given"
            span = float(t[-1] - t0)
            if span > period + 0.5 * GPS_END_WINDOW:
                raise TrackError(f"{where}: period = {period:g} s is shorter than the trace "
                                 f"({span:g} s of fixes); allowed: the lap time, >= the trace")
        tg, X, Y, fit = _gps_smooth(t - t0, x, y, period, smoothing, accel_noise)
        wg = np.interp(tg, t - t0, wid, period=period)
        # keep fitted points >= 5 cm apart: a car below 1.5 m/s (at 15 Hz) would bunch them
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(X), np.diff(Y)))])
        keep = np.concatenate([[True], np.diff(np.floor(arc / 0.05)) > 0])
        tr = cls.from_points(X[keep], Y[keep], wg[keep] / 2, wg[keep] / 2, None, ds=ds,
                             smoothing=0.0, closed=True, name=name, source=source,
                             allow_crossing=allow_crossing)
        info = {"origin_deg": origin, "fixes": int(len(t)), "skipped_fixes": int(m - len(t)),
                "period_s": period, "period_from": how, "closure_gap_m": gap,
                "sample_interval_s": fit["dt"], "cutoff_rad_s": fit["omega_c"],
                "noise_m": float(smoothing), "accel_noise_mps2": float(accel_noise),
                "residual_m": fit["residual"]}
        res = fit["residual"]
        if smoothing > 0 and (res > 2.0 * smoothing or res < 0.5 * smoothing):
            off = ("too small (the fit follows the noise)" if res > smoothing else
                   "too large (the fit cuts corners)")
            warnings.warn(f"{where}: the GPS fixes are {res:.2f} m RMS (east, north) from the "
                          f"fitted line, with smoothing = {smoothing:g} m: the stated noise is "
                          f"{off}; give smoothing ~ {res:.1f} m", OlapWarning, stacklevel=2)
        return replace(tr, smoothing=f"GPS {smoothing:g} m", info={**tr.info, "gps": info},
                       _recipe=("from_gps", recipe, tr.s))

    @classmethod
    def from_points(cls, x, y, w_left, w_right, z=None, ds: float = DEFAULT_DS,
                    smoothing: float = DEFAULT_SMOOTHING, closed: bool | None = None,
                    start_speed: float | None = None, name: str = "track",
                    source: str = "", allow_crossing: bool | None = None) -> "Track":
        """Fit a smoothing cubic spline (periodic when closed) through centre-line points and
        resample it, with widths and elevation, to a uniform step close to ``ds``.

        ``closed``: None (the default) is a closed lap when the ends meet, within the closure
        tolerance (``closure_tolerance``: the track's width at its ends, or two point
        spacings), and an error naming the gap otherwise (an open track is declared with
        ``closed=False``, a sprint); True with ends further apart than the tolerance is an
        error too (never a silent closure).

        Repeated consecutive points are dropped. The spline must not turn back on itself (a
        cusp), and a centre line that crosses itself must be able to do so over a bridge (see
        the module docstring; ``allow_crossing``). Whether ds resolves the corners is for
        ``olap.mesh.check_mesh`` to judge, by the lap-time error."""
        from scipy.interpolate import splev, splprep, splrep

        where = source or name
        check_ds(ds, where)
        if isinstance(smoothing, bool) or not (isinstance(smoothing, (int, float))
                                               and math.isfinite(smoothing) and smoothing >= 0):
            raise TrackError(f"{where}: smoothing = {smoothing!r}: must be >= 0 (m RMS)")
        if allow_crossing is not None:
            if not isinstance(allow_crossing, (bool, np.bool_)):
                raise TrackError(f"{where}: allow_crossing = {allow_crossing!r}: allowed: None "
                                 f"(bridges only), true, false")
            allow_crossing = bool(allow_crossing)
        if closed is not None and not isinstance(closed, (bool, np.bool_)):
            raise TrackError(f"{where}: closed = {closed!r}: must be true or false")
        z_known = z is not None
        x, y, wl, wr, z = _point_columns(where, x, y, w_left, w_right, z)
        closed = _closure(where, x, y, wl, wr, closed)
        recipe = dict(x=x, y=y, w_left=wl, w_right=wr, z=z if z_known else None,
                      smoothing=smoothing, closed=closed, start_speed=start_speed,
                      allow_crossing=allow_crossing)
        # recentre: a huge coordinate offset (UTM) must not cost precision
        x0, y0 = float(np.mean(x)), float(np.mean(y))
        x, y = x - x0, y - y0
        pts = np.column_stack([x, y, wl, wr, z])
        step = np.hypot(np.diff(x), np.diff(y))
        keep = np.concatenate([[True], step > 1e-6])  # drop repeated consecutive points
        pts = pts[keep]
        if closed and len(pts) > 1 and math.hypot(*(pts[-1, :2] - pts[0, :2])) < 1e-6:
            pts = pts[:-1]
        if len(pts) < 4:
            raise TrackError(f"{where}: only {len(pts)} distinct points; need at least 4")
        loop = np.vstack([pts, pts[:1]]) if closed else pts
        seg = np.hypot(np.diff(loop[:, 0]), np.diff(loop[:, 1]))
        u = np.concatenate([[0.0], np.cumsum(seg)])
        m = len(loop)
        try:
            tck, _ = splprep([loop[:, 0], loop[:, 1]], u=u, s=m * smoothing**2, k=3,
                             per=1 if closed else 0, quiet=2)
        except Exception as exc:  # scipy raises ValueError / TypeError on degenerate input
            raise TrackError(f"{where}: cannot fit a spline through the centre line ({exc})") \
                from None
        # arc length of the spline by dense Gauss-Legendre-free trapezoid on a fine grid
        fine = np.linspace(u[0], u[-1], max(20 * m, int(u[-1] / 0.25)) + 1)
        dx, dy = splev(fine, tck, der=1)
        speed = np.hypot(dx, dy)
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(fine))])
        length = float(arc[-1])
        n = max(int(round(length / ds)), 4 if closed else 1)
        _check_cusp(where, tck, fine, arc, dx, dy, closed, (x0, y0), smoothing)
        crossings = _check_crossings(where, tck, fine, arc, closed, (x0, y0),
                                     (u, loop[:, 4]) if z_known else None, allow_crossing)
        s = np.linspace(0.0, length, n + 1)
        un = np.interp(s, arc, fine)
        px, py = splev(un, tck)
        d1x, d1y = splev(un, tck, der=1)
        d2x, d2y = splev(un, tck, der=2)
        sp = np.hypot(d1x, d1y)
        kappa = (d1x * d2y - d1y * d2x) / sp**3
        heading = np.unwrap(np.arctan2(d1y, d1x))
        per = closed
        wl_n = _interp(un, u, loop[:, 2], per)
        wr_n = _interp(un, u, loop[:, 3], per)
        zl = loop[:, 4]
        if np.ptp(zl) > 0:
            ztck = splrep(u, zl, k=3, s=m * 0.05**2, per=1 if closed else 0)
            zn = splev(un, ztck)
            grade = np.arctan(splev(un, ztck, der=1) / sp)
        else:
            zn = np.zeros_like(s)
            grade = np.zeros_like(s)
        if closed:  # exact periodicity of the node arrays
            for arr in (kappa, wl_n, wr_n, zn, grade):
                arr[-1] = arr[0]
        return cls(name=name, s=s, x=px + x0, y=py + y0, heading=heading, kappa=kappa, z=zn,
                   grade=grade, w_left=wl_n, w_right=wr_n, closed=closed,
                   start_speed=_start_speed(start_speed, closed, where), smoothing=smoothing,
                   source=source, info={"crossings": crossings} if crossings else {},
                   _recipe=("from_points", recipe, s))

    @classmethod
    def from_toml(cls, path, ds: float = DEFAULT_DS, **kw) -> "Track":
        """A segment-table file (see ``from_segments``) with top-level keys ``segment``
        (array of tables), ``closed``, ``width``, ``name``, ``start_speed``, ``start_x``,
        ``start_y``, ``start_heading``."""
        path = Path(path)
        data = fileio.read_toml(path, TrackError)
        allowed = {"name", "closed", "width", "start_x", "start_y", "start_heading",
                   "start_speed", "segment"}
        check_keys(data, allowed, str(path), TrackError)
        if "segment" not in data:
            raise TrackError(f"{path}: no [[segment]] tables")
        opts = {k: data[k] for k in allowed - {"segment"} if k in data}
        opts.update(kw)
        opts.setdefault("name", path.stem)
        try:
            return cls.from_segments(data["segment"], ds=ds, source=str(path), **opts)
        except TrackError as exc:
            msg = str(exc)
            raise TrackError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None

    @classmethod
    def from_segments(cls, segments, ds: float = DEFAULT_DS, closed: bool = True,
                      width: float = 12.0, start_speed: float | None = None,
                      start_x: float = 0.0, start_y: float = 0.0, start_heading: float = 0.0,
                      name: str = "segments", source: str = "") -> "Track":
        """Exact geometry from straights and constant-radius arcs.

        Each segment: ``type`` = "straight" (``length``) or "arc" (``length``, ``radius``,
        ``direction`` = "left" | "right"); optional ``dz`` (elevation change [m], spread
        linearly) and ``width`` [m]. Every joint is a node; each node carries the curvature,
        grade and width of one segment (the tighter side at a joint), with a short cell on the
        other side (``_segment_nodes``): a non-uniform mesh of round(length / ds) steps, on
        which the lap time converges to second order. Heading, positions and elevation are
        exact. A closed table must turn by +-2 pi and return to its start height; the position
        gap at the end (``closure_gap``) is reported and spread linearly over x, y (plotting
        only: kappa is exact). An arc whose one step would turn by more than MAX_STEP_TURN is
        an error naming it and the largest ds that works.
        """
        where = source or name
        check_ds(ds, where)
        if not isinstance(closed, (bool, np.bool_)):
            raise TrackError(f"{where}: closed = {closed!r}: must be true or false")
        closed = bool(closed)
        for key, val, rule in (("width", width, "> 0 m"), ("start_x", start_x, "in m"),
                               ("start_y", start_y, "in m"),
                               ("start_heading", start_heading, "in rad")):
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not math.isfinite(val) or (key == "width" and val <= 0):
                raise TrackError(f"{where}: {key} = {val!r}: must be a finite number {rule}")
        if not isinstance(segments, list) or not segments:
            raise TrackError(f"{where}: 'segment' must be a non-empty array of tables")
        kap, lens, dzs, wid = [], [], [], []
        for i, sg in enumerate(segments, 1):
            at = f"segment {i}"
            if not isinstance(sg, dict):
                raise TrackError(f"{at}: must be a table")
            typ = sg.get("type")
            if typ == "straight":
                check_keys(sg, {"type", "length", "dz", "width", "name"}, at, TrackError)
                k = 0.0
            elif typ == "arc":
                check_keys(sg, {"type", "length", "radius", "direction", "dz", "width", "name"},
                           at, TrackError)
                r = _seg_number(sg, "radius", at)
                if r <= 0:
                    raise TrackError(f"{at}: radius = {r}: must be > 0 m")
                d = sg.get("direction")
                if d not in ("left", "right"):
                    raise TrackError(f"{at}: direction = {d!r}: allowed: 'left', 'right'")
                k = 1.0 / r if d == "left" else -1.0 / r
            else:
                raise TrackError(f"{at}: type = {typ!r}: allowed: 'straight', 'arc'")
            length = _seg_number(sg, "length", at)
            if length <= 0:
                raise TrackError(f"{at}: length = {length}: must be > 0 m")
            kap.append(k)
            lens.append(length)
            dzs.append(_seg_number(sg, "dz", at, 0.0))
            wid.append(_seg_number(sg, "width", at, width))
            if wid[-1] <= 0:
                raise TrackError(f"{at}: width = {wid[-1]}: must be > 0 m")
        kap, lens, dzs, wid = map(np.asarray, (kap, lens, dzs, wid))
        recipe = dict(segments=[dict(sg) for sg in segments], closed=closed, width=width,
                      start_speed=start_speed, start_x=start_x, start_y=start_y,
                      start_heading=start_heading)
        edges = np.concatenate([[0.0], np.cumsum(lens)])
        total = float(edges[-1])
        psi_edges = start_heading + np.concatenate([[0.0], np.cumsum(kap * lens)])
        z_edges = np.concatenate([[0.0], np.cumsum(dzs)])
        turn = psi_edges[-1] - psi_edges[0]
        if closed:
            if abs(abs(turn) - 2 * math.pi) > 1e-3:
                raise TrackError(f"{where}: a closed track must turn by +-360 deg in total; "
                                 f"these segments turn by {math.degrees(turn):.2f} deg")
            if abs(z_edges[-1]) > 1e-6:
                raise TrackError(f"{where}: a closed track must return to its start height; "
                                 f"the dz values sum to {z_edges[-1]:.3f} m")
        slope = dzs / lens
        s, own = _segment_nodes(where, lens, kap, slope, ds, closed)
        heading = np.interp(s, edges, psi_edges)  # exact: psi is linear over each segment
        kappa = kap[own]
        grade = np.arctan(slope[own])
        # exact positions: integrate each segment in closed form
        seg = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(lens) - 1)
        xe, ye = [start_x], [start_y]
        for j in range(len(lens)):
            xj, yj = _advance(xe[-1], ye[-1], psi_edges[j], kap[j], lens[j])
            xe.append(xj)
            ye.append(yj)
        xe, ye = np.asarray(xe), np.asarray(ye)
        x, y = _advance(xe[seg], ye[seg], psi_edges[seg], kap[seg], s - edges[seg])
        gap = float(math.hypot(xe[-1] - xe[0], ye[-1] - ye[0])) if closed else 0.0
        z = np.interp(s, edges, z_edges)
        if closed:
            x = x - (xe[-1] - xe[0]) * s / total
            y = y - (ye[-1] - ye[0]) * s / total
            x[-1], y[-1], z[-1] = x[0], y[0], z[0]
        w = wid[own] / 2.0
        return cls(name=name, s=s, x=x, y=y, heading=heading, kappa=kappa, z=z, grade=grade,
                   w_left=w.copy(), w_right=w.copy(), closed=closed,
                   start_speed=_start_speed(start_speed, closed, where), smoothing="exact",
                   source=source, closure_gap=gap, _recipe=("from_segments", recipe, s))

    @classmethod
    def circle(cls, radius: float, ds: float = 1.0, width: float = 10.0,
               direction: str = "left") -> "Track":
        """A closed constant-radius circle (skidpad)."""
        return cls.from_segments([{"type": "arc", "length": 2 * math.pi * radius,
                                   "radius": radius, "direction": direction}],
                                 ds=ds, width=width, name=f"circle R={radius:g} m")

    @classmethod
    def straight(cls, length: float, ds: float = 1.0, start_speed: float = 0.0,
                 width: float = 10.0, grade: float = 0.0) -> "Track":
        """An open straight sprint of ``length`` [m] from ``start_speed`` [m/s], constant
        ``grade`` [rad]."""
        return cls.from_segments([{"type": "straight", "length": length,
                                   "dz": length * math.tan(grade)}], ds=ds, closed=False,
                                 width=width, start_speed=start_speed, name=f"straight {length:g} m")


# ---------------------------------------------------------------------- helpers
def _advance(x, y, psi, k, L):
    """Position after running a length L along a constant-curvature path from (x, y, psi)."""
    x, y, psi, k, L = map(np.asarray, (x, y, psi, k, L))
    small = np.abs(k * L) < 1e-9
    ks = np.where(small, 1.0, k)
    xa = x + (np.sin(psi + k * L) - np.sin(psi)) / ks
    ya = y - (np.cos(psi + k * L) - np.cos(psi)) / ks
    xs = x + L * np.cos(psi)
    ys = y + L * np.sin(psi)
    return np.where(small, xs, xa), np.where(small, ys, ya)


def _joint_cell(ds):
    """Length [m] of the short cell beside a joint whose two sides differ (``_segment_nodes``):
    ds^2 / JOINT_CELL_SCALE, at most ds / 4."""
    return min(ds * ds / JOINT_CELL_SCALE, 0.25 * ds)


def _segment_layout(lens, kap, slope, ds, closed):
    """The mesh of a segment table at step ds (see ``_segment_nodes``): per table segment the
    start and end (lo, hi [m]) of its regular part and its number of equal steps m there, the
    short cells at its start / end (pad0, pad1 [m], 0 for none), and the owner of the node at
    each joint."""
    nt = len(lens)
    edges = np.concatenate([[0.0], np.cumsum(lens)])
    total = float(edges[-1])
    n = max(int(round(total / ds)), 4 if closed else 1)  # segments in all, as on point data
    eps = _joint_cell(total / n)
    owner = np.minimum(np.arange(nt + 1), nt - 1)  # of the node at each joint
    pad0, pad1 = np.zeros(nt), np.zeros(nt)
    for j in list(range(1, nt)) + ([0] if closed and nt > 1 else []):
        a, b = (j - 1) % nt, j
        if kap[a] == kap[b] and slope[a] == slope[b]:
            continue
        if abs(kap[a]) > abs(kap[b]):
            owner[j] = a
            pad0[b] = eps
        else:
            pad1[a] = eps
    if closed:
        owner[nt] = owner[0]
    pad0, pad1 = np.minimum(pad0, lens / 4.0), np.minimum(pad1, lens / 4.0)
    lo, hi = edges[:-1] + pad0, edges[1:] - pad1
    rest = hi - lo
    # the n - (short cells) regular steps shared out in proportion to the lengths (largest
    # remainder), at least one per segment
    k = n - int(np.count_nonzero(pad0) + np.count_nonzero(pad1))
    quota = rest * max(k, nt) / rest.sum()
    m = np.maximum(1, np.floor(quota)).astype(np.int64)
    while m.sum() > max(k, nt):  # the minimum of one step took more than the share
        i = int(np.argmin(np.where(m > 1, rest / np.maximum(m - 1, 1), np.inf)))
        m[i] -= 1
    extra = max(k, nt) - int(m.sum())
    if extra > 0:
        m[np.argsort(m - quota, kind="stable")[:extra]] += 1
    return lo, hi, m, pad0, pad1, owner


def _segment_nodes(where, lens, kap, slope, ds, closed):
    """Nodes of a segment table: (s [m], owner), owner[k] the table segment whose curvature,
    grade and width node k carries.

    Every joint of two segments is a node. Where the two sides differ (curvature or grade), the
    node carries the side with the larger |curvature| (the speed at the joint must respect the
    tighter limit, which holds just past it), and a node ``_joint_cell`` = ds^2 /
    JOINT_CELL_SCALE away on the other side starts a short cell, so that the one cell whose end
    nodes disagree with the geometry between them is O(ds^2) long: the lap time converges to
    second order in ds, as on point data (without the short cell the end nodes of an O(ds) cell
    disagree with it at every joint: first order). The lap has round(length / ds) segments in
    all, as point data: the regular steps are shared out among the table segments in proportion
    to their lengths, equal within each.

    TrackError when one step of an arc turns by more than MAX_STEP_TURN (its curvature would be
    sampled by one cell of a corner it skips), naming the arc and the largest ds that works."""
    lo, hi, m, pad0, pad1, owner = _segment_layout(lens, kap, slope, ds, closed)
    turn = np.abs(kap) * (hi - lo) / m
    bad = np.nonzero(turn > MAX_STEP_TURN)[0]
    if len(bad):
        def fits(h):
            lo_, hi_, m_ = _segment_layout(lens, kap, slope, h, closed)[:3]
            return bool(np.all(np.abs(kap) * (hi_ - lo_) / m_ <= MAX_STEP_TURN))

        a, b = 0.05, float(ds)  # the largest ds that fits (bisection; 0.01 m resolution)
        if fits(a):
            for _ in range(30):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if fits(mid) else (a, mid)
            a = math.floor(100.0 * a) / 100.0
            while a > 0.05 and not fits(a):
                a -= 0.01
        i = int(bad[0])
        raise TrackError(
            f"{where}: ds = {ds:g} m is too coarse for segment {i + 1} (an arc of radius "
            f"{1.0 / abs(kap[i]):.1f} m, {lens[i]:.1f} m long): one {(hi - lo)[i] / m[i]:.2f} m "
            f"step turns by {math.degrees(turn[i]):.0f} deg there; allowed: a step that turns "
            f"by at most {math.degrees(MAX_STEP_TURN):.0f} deg, here ds <= {a:.2f} m")
    edges = np.concatenate([[0.0], np.cumsum(lens)])
    s, own = [], []
    for i in range(len(lens)):
        k = np.arange(0 if pad0[i] else 1, m[i] + (1 if pad1[i] else 0))
        s += [edges[i]] + list(lo[i] + (hi[i] - lo[i]) * k / m[i])
        own += [owner[i]] + [i] * len(k)
    s.append(edges[-1])
    own.append(owner[-1])
    return np.asarray(s, dtype=float), np.asarray(own, dtype=np.int64)


def _interp(un, u, vals, periodic):
    if periodic:
        return np.interp(un, u, vals, period=u[-1])
    return np.interp(un, u, vals)


def check_ds(ds, where):
    """A ``TrackError`` unless ``ds`` is a step in [0.05, 50] m (``where``: what gave it)."""
    if isinstance(ds, bool) or not (isinstance(ds, (int, float)) and math.isfinite(ds)
                                    and 0.05 <= ds <= 50):
        raise TrackError(f"{where}: ds = {ds!r}: must be a step in [0.05, 50] m")


def _point_columns(where, x, y, w_left, w_right, z):
    """The point columns as equally long 1-D float arrays of finite numbers, widths > 0."""
    cols = {}
    for key, val in (("x", x), ("y", y), ("w_left", w_left), ("w_right", w_right), ("z", z)):
        if val is None:
            continue
        try:
            arr = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            raise TrackError(f"{where}: {key} must be an array of numbers") from None
        if arr.ndim != 1:
            raise TrackError(f"{where}: {key} must be a 1-D array of numbers (one per point), "
                             f"got shape {arr.shape}")
        cols[key] = arr
    npts = len(cols["x"])
    for key, arr in cols.items():
        if len(arr) != npts:
            raise TrackError(f"{where}: {key} has {len(arr)} values for {npts} points; every "
                             f"column needs one value per point")
        bad = np.nonzero(~np.isfinite(arr))[0]
        if len(bad):
            raise TrackError(f"{where}: {key} at point {bad[0] + 1} is {arr[bad[0]]}: must be a "
                             f"finite number")
    for key in ("w_left", "w_right"):
        bad = np.nonzero(cols[key] <= 0)[0]
        if len(bad):
            raise TrackError(f"{where}: track width <= 0 at point {bad[0] + 1} ({key} = "
                             f"{cols[key][bad[0]]:g} m); widths must be > 0 m")
    z = cols.get("z", np.zeros(npts))
    return cols["x"], cols["y"], cols["w_left"], cols["w_right"], z


def closure_tolerance(x, y, w_left, w_right) -> float:
    """The largest gap [m] between the last point and the first that a closed lap of these
    points may leave (see ``CLOSURE_WIDTHS``): the track's full width at its ends, or
    ``CLOSURE_SPACINGS`` median point spacings, whichever is larger."""
    width = 0.5 * (w_left[0] + w_right[0] + w_left[-1] + w_right[-1])
    step = np.hypot(np.diff(x), np.diff(y))
    step = step[step > 1e-6]
    spacing = float(np.median(step)) if len(step) else 0.0
    return max(CLOSURE_WIDTHS * float(width), CLOSURE_SPACINGS * spacing)


def _closure(where, x, y, wl, wr, closed) -> bool:
    """Whether the points are a closed lap: ``closed`` when given, else whether the ends meet;
    an error where a closed lap's ends are further apart than ``closure_tolerance``."""
    if closed is not None and not closed:
        return False
    if len(x) < 2:
        return True if closed is None else bool(closed)
    gap = math.hypot(x[-1] - x[0], y[-1] - y[0])
    tol = closure_tolerance(x, y, wl, wr)
    if gap <= tol:
        return True
    why = (f"more than the {tol:.1f} m a closed lap may leave between its last point and its "
           f"first (the track's width at its ends, or two point spacings)")
    if closed is None:
        raise TrackError(f"{where}: the track is open: its ends are {gap:.0f} m apart, {why}; "
                         f"for a sprint from its first point to its last declare it: [track] "
                         f"closed = false (Python: closed=False), with start_speed in m/s "
                         f"(default 0); for a lap, give the points that close it")
    raise TrackError(f"{where}: closed = true, but its ends are {gap:.0f} m apart, {why}: "
                     f"closing it would invent {gap:.0f} m of track; give the points that close "
                     f"it, or declare a sprint: [track] closed = false")


def _turn_per_step(h, fine, arc, psi, closed):
    """Net heading change |psi(a + h) - psi(a)| over every window [a, a + h] of the fine grid."""
    length = arc[-1]
    if closed:
        arc2 = np.concatenate([arc, arc[1:] + length])
        psi2 = np.concatenate([psi, psi[1:] + (psi[-1] - psi[0])])
        return np.abs(np.interp(arc + h, arc2, psi2) - psi)
    ok = arc + h <= length
    turn = np.zeros_like(arc)
    turn[ok] = np.abs(np.interp(arc[ok] + h, arc, psi) - psi[ok])
    return turn


def _check_cusp(where, tck, fine, arc, dx, dy, closed, offset, smoothing):
    """TrackError where the spline turns back on itself (a cusp): a step of CUSP_STEP = 0.05 m
    (the smallest ds allowed) turns by more than MAX_STEP_TURN there, so no step can follow the
    centre line and no lap on it means anything. Whether a ds resolves the corners is judged by
    the lap-time error it causes (``olap.mesh.check_mesh``), not here."""
    psi = np.unwrap(np.arctan2(dy, dx))
    turn = _turn_per_step(CUSP_STEP, fine, arc, psi, closed)
    k = int(np.argmax(turn))
    if turn[k] <= MAX_STEP_TURN:
        return
    from scipy.interpolate import splev

    win = (arc >= arc[k] - CUSP_STEP) & (arc <= arc[k] + 2 * CUSP_STEP)
    d1x, d1y = dx[win], dy[win]
    d2x, d2y = splev(fine[win], tck, der=2)
    kap = np.abs(d1x * d2y - d1y * d2x) / np.hypot(d1x, d1y) ** 3
    j = int(np.argmax(kap))
    s_apex = float(arc[win][j])
    px, py = splev(fine[win][j], tck)
    at = (f"at s = {s_apex:.0f} m (x = {float(px) + offset[0]:.1f}, "
          f"y = {float(py) + offset[1]:.1f})")
    raise TrackError(
        f"{where}: the centre line turns back on itself {at}: a cusp of the spline "
        f"(radius {1.0 / kap[j]:.2g} m) that no step can follow (out-of-order or noisy "
        f"points?); allowed: corners a step of >= {CUSP_STEP:g} m can follow; try a larger "
        f"smoothing (now {smoothing:g} m RMS)")


def _segment_crossings(px, py, closed):
    """Proper intersections of the non-adjacent segments of a polyline (closed: the last point
    joins the first): arrays (i, j, ti, tj), i < j, segment i from point i to i + 1 crossed at
    parameter ti in [0, 1). Candidate pairs come from a uniform grid of the segment midpoints
    (cell = the longest segment), so the cost is linear in the number of points."""
    if closed:
        px, py = np.append(px, px[0]), np.append(py, py[0])
    ax, ay, dx, dy = px[:-1], py[:-1], np.diff(px), np.diff(py)
    nseg = len(dx)
    h = float(np.max(np.hypot(dx, dy))) if nseg else 0.0
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0))
    if nseg < 3 or h <= 0:
        return empty
    mx, my = ax + 0.5 * dx, ay + 0.5 * dy
    cx = np.floor((mx - mx.min()) / h).astype(np.int64)
    cy = np.floor((my - my.min()) / h).astype(np.int64)
    rows = int(cy.max()) + 3
    key = (cx + 1) * rows + (cy + 1)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    seg = np.arange(nseg)
    I, J = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            target = key + ox * rows + oy
            lo = np.searchsorted(skey, target, "left")
            cnt = np.searchsorted(skey, target, "right") - lo
            tot = int(cnt.sum())
            if not tot:
                continue
            first = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)
            I.append(np.repeat(seg, cnt))
            J.append(order[np.arange(tot) + first])
    i, j = np.concatenate(I), np.concatenate(J)
    keep = j > i + 1
    if closed:
        keep &= ~((i == 0) & (j == nseg - 1))
    i, j = i[keep], j[keep]
    den = dx[i] * dy[j] - dy[i] * dx[j]
    ex, ey = ax[j] - ax[i], ay[j] - ay[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        ti = (ex * dy[j] - ey * dx[j]) / den
        tj = (ex * dy[i] - ey * dx[i]) / den
    hit = (den != 0) & (ti >= 0) & (ti < 1) & (tj >= 0) & (tj < 1)
    i, j, ti, tj = i[hit], j[hit], ti[hit], tj[hit]
    srt = np.lexsort((j, i))
    return i[srt], j[srt], ti[srt], tj[srt]


def _check_crossings(where, tck, fine, arc, closed, offset, elevation, allow):
    """Find where the centre line crosses itself and judge each crossing (module docstring).
    elevation: (u, z) of the given points, or None without elevation data. Returns the
    crossings as dicts (s1, s2 [m], x, y [m], angle [deg], dz [m] or None)."""
    from scipy.interpolate import splev

    if allow is True:
        return []
    length = float(arc[-1])
    m = max(int(math.ceil(length / 1.0)), 16)  # a polyline with ~1 m chords
    sc = np.linspace(0.0, length, m + 1)
    uc = np.interp(sc, arc, fine)
    px, py = splev(uc, tck)
    px, py = np.asarray(px), np.asarray(py)
    if closed:  # the last point is the first again
        px, py = px[:-1], py[:-1]
    i, j, ti, tj = _segment_crossings(px, py, closed)
    out = []
    npt = len(px)
    for a, b, ta, tb in zip(i, j, ti, tj):
        a1, b1 = (a + 1) % npt, (b + 1) % npt
        s1 = sc[a] + ta * (length / m)
        s2 = sc[b] + tb * (length / m)
        if out and abs(s1 - out[-1]["s1"]) < 10.0 and abs(s2 - out[-1]["s2"]) < 10.0:
            continue  # the same crossing, hit by neighbouring chords
        d1 = np.array([px[a1] - px[a], py[a1] - py[a]])
        d2 = np.array([px[b1] - px[b], py[b1] - py[b]])
        cos = abs(float(d1 @ d2)) / float(np.linalg.norm(d1) * np.linalg.norm(d2))
        angle = math.degrees(math.acos(min(cos, 1.0)))
        x = float(px[a] + ta * d1[0]) + offset[0]
        y = float(py[a] + ta * d1[1]) + offset[1]
        dz = None
        if elevation is not None:
            u, z = elevation
            za = np.interp(uc[a] + ta * (uc[a + 1] - uc[a]), u, z)
            zb = np.interp(uc[b] + tb * (uc[b + 1] - uc[b]), u, z)
            dz = float(abs(za - zb))
        out.append({"s1": float(s1), "s2": float(s2), "x": x, "y": y, "angle": angle,
                    "dz": dz})
    for c in out:
        sep = abs(c["s2"] - c["s1"])
        if closed:
            sep = min(sep, length - sep)
        at = (f"at x = {c['x']:.1f}, y = {c['y']:.1f} (s = {c['s1']:.0f} m and "
              f"{c['s2']:.0f} m, at {c['angle']:.0f} deg)")
        ok = "allowed: crossings over a bridge"
        if allow is False:
            raise TrackError(f"{where}: the centre line crosses itself {at} and "
                             f"allow_crossing = false; allowed: no crossing (or "
                             f"allow_crossing = true for a bridge)")
        if sep < LOOP_MIN_SEPARATION:
            raise TrackError(f"{where}: the centre line loops on itself {at}, only {sep:.0f} m "
                             f"apart along the track (a knot of the spline: noisy or "
                             f"out-of-order points?); {ok}, passes >= "
                             f"{LOOP_MIN_SEPARATION:g} m apart; try a larger smoothing")
        if c["angle"] < CROSSING_MIN_ANGLE:
            raise TrackError(f"{where}: the centre line overlaps itself {at}: a near-parallel "
                             f"crossing, not a bridge (check the point order); {ok}, at >= "
                             f"{CROSSING_MIN_ANGLE:g} deg (or allow_crossing = true)")
        if c["dz"] is not None and c["dz"] < BRIDGE_CLEARANCE:
            raise TrackError(f"{where}: the centre line crosses itself at level {at}: the two "
                             f"passes are {c['dz']:.1f} m apart in height, no bridge; {ok}, "
                             f">= {BRIDGE_CLEARANCE:g} m apart in z (or allow_crossing = true)")
        if c["dz"] is None:
            warnings.warn(f"{where}: the centre line crosses itself {at}; taken as a bridge "
                          f"(no elevation data to check it: give z_m, or allow_crossing = true "
                          f"to accept it silently, false to reject it)", OlapWarning,
                          stacklevel=4)
    return out


def _start_speed(v0, closed, where):
    if closed:
        return None
    v0 = 0.0 if v0 is None else v0
    if not (isinstance(v0, (int, float)) and math.isfinite(v0) and v0 >= 0):
        raise TrackError(f"{where}: start_speed = {v0!r}: must be >= 0 m/s")
    return float(v0)


def _seg_number(sg, key, at, default=None):
    if key not in sg:
        if default is None:
            raise TrackError(f"{at}: missing key '{key}'")
        return float(default)
    val = sg[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise TrackError(f"{at}: {key} = {val!r}: must be a finite number")
    return float(val)


CSV_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")


def _read_csv(path: Path) -> dict:
    """Columns of a racetrack-database CSV by name; errors name the file and row."""
    lines = fileio.read_text(path, TrackError).splitlines()
    header = None
    rows = []
    for lineno, line in enumerate(lines, 1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            if header is None and not rows:
                header = [c.strip() for c in text.lstrip("#").split(",")]
            continue
        parts = [p.strip() for p in text.split(",")]
        if header is None and not rows and not _is_float(parts[0]):
            header = parts  # a header without '#'
            continue
        rows.append((lineno, parts))
    if header is None:
        header = list(CSV_COLUMNS) + (["z_m"] if rows and len(rows[0][1]) == 5 else [])
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise TrackError(f"{path}: missing column(s) {', '.join(missing)}; expected header "
                         f"'# x_m,y_m,w_tr_right_m,w_tr_left_m' (optional z_m)")
    unknown = [c for c in header if c not in CSV_COLUMNS + ("z_m",)]
    if unknown:
        raise TrackError(f"{path}: unknown column(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(CSV_COLUMNS + ('z_m',))}")
    data = np.empty((len(rows), len(header)))
    for r, (lineno, parts) in enumerate(rows):
        if len(parts) != len(header):
            raise TrackError(f"{path}: line {lineno}: {len(parts)} values, expected "
                             f"{len(header)} ({','.join(header)})")
        for c, p in enumerate(parts):
            try:
                val = float(p)
            except ValueError:
                raise TrackError(f"{path}: line {lineno}, column {header[c]}: '{p}' is not a "
                                 f"number") from None
            if not math.isfinite(val):
                raise TrackError(f"{path}: line {lineno}, column {header[c]}: {p} is not "
                                 f"finite")
            data[r, c] = val
    if len(rows) < 4:
        raise TrackError(f"{path}: {len(rows)} data rows; a track needs at least 4 points")
    for c, name in enumerate(header):
        if name.startswith("w_tr_"):
            bad = np.nonzero(data[:, c] <= 0)[0]
            if len(bad):
                raise TrackError(f"{path}: line {rows[bad[0]][0]}, column {name}: track width "
                                 f"<= 0 ({data[bad[0], c]:g} m); widths must be > 0 m")
    return {name: data[:, c] for c, name in enumerate(header)}


def _is_float(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _geojson_line(data, path):
    """The centre line of a GeoJSON document: (lon/lat coordinates (n, 2), properties).

    The first LineString (a bare geometry, a Feature, or the first such Feature of a
    FeatureCollection) is the centre line; a MultiLineString of one part counts as that part.
    Without one:

    * a MultiLineString of several parts is an error: olap cannot tell which part is the centre
      line, nor whether the parts join end to end (join them into one LineString);
    * a Polygon is taken as its outer ring with an ``OlapWarning``: closed circuit outlines are
      often saved as polygons (a closed ring), and that ring is then the centre line, so
      refusing it would only make the user convert the file; the warning says so, because a
      polygon may also be an area, and because the ring's order is the driving direction, which
      RFC 7946 writers may have turned counter-clockwise. A Polygon with holes is an error: it
      is an area (the track surface between an outer and an inner edge) whose outer ring is an
      edge, not the centre line."""
    found = {"line": [], "multi": [], "polygon": []}

    def collect(obj, props):
        t = obj.get("type") if isinstance(obj, dict) else None
        if t == "FeatureCollection":
            for f in obj.get("features") or []:
                collect(f, {})
        elif t == "Feature":
            collect(obj.get("geometry") or {}, obj.get("properties") or {})
        elif t == "LineString":
            found["line"].append((obj.get("coordinates"), props))
        elif t == "MultiLineString":
            parts = obj.get("coordinates") or []
            if isinstance(parts, list) and len(parts) == 1:
                found["line"].append((parts[0], props))
            else:
                found["multi"].append((parts, props))
        elif t == "Polygon":
            found["polygon"].append((obj.get("coordinates") or [None], props))

    collect(data, {})
    if found["line"]:
        coords, props = found["line"][0]
    elif found["multi"]:
        parts = found["multi"][0][0]
        raise TrackError(f"{path}: the centre line is a MultiLineString of "
                         f"{len(parts) if isinstance(parts, list) else 'no'} parts: which part "
                         f"is the centre line, and do they join end to end? allowed: one "
                         f"LineString (or a MultiLineString of one part); join the parts into "
                         f"one LineString")
    elif found["polygon"]:
        rings, props = found["polygon"][0]
        if isinstance(rings, list) and len(rings) > 1:
            raise TrackError(f"{path}: a Polygon with {len(rings) - 1} hole(s) is an area (the "
                             f"track surface between its outer and inner edges?), not a centre "
                             f"line; allowed: a LineString centre line, or a Polygon without "
                             f"holes whose ring is the centre line")
        coords = rings[0] if isinstance(rings, list) and rings else None
        warnings.warn(f"{path}: a Polygon, not a LineString: its outer ring is taken as the "
                      f"centre line (a closed loop, driven in the ring's order: check the "
                      f"direction, RFC 7946 writers make outer rings counter-clockwise); if it "
                      f"outlines an area (the track surface), give the centre line as a "
                      f"LineString instead", OlapWarning,
                      stacklevel=3)
    else:
        raise TrackError(f"{path}: no LineString found (need a LineString geometry, or a "
                         f"Feature/FeatureCollection with one; a Polygon's outer ring is also "
                         f"taken)")
    try:
        arr = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise TrackError(f"{path}: LineString coordinates are not numbers") from None
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise TrackError(f"{path}: LineString coordinates must be [lon, lat] pairs")
    if not np.all(np.isfinite(arr)):
        raise TrackError(f"{path}: LineString has non-finite coordinates")
    return arr[:, :2], props


# ---------------------------------------------------------------------- GPS traces
def _wgs84_radii(lat0_rad: float):
    """Meridian (M) and prime-vertical (N) radii of curvature [m] of the WGS84 ellipsoid at
    latitude lat0 [rad]: a (1 - e^2) / w^3 and a / w, w = sqrt(1 - e^2 sin^2 lat0)."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    w = math.sqrt(1.0 - e2 * math.sin(lat0_rad) ** 2)
    return WGS84_A * (1.0 - e2) / w**3, WGS84_A / w


def wgs84_to_local(lat, lon, origin=None):
    """WGS84 latitude / longitude [deg] to local east / north metres (x, y) about ``origin`` =
    (lat0, lon0) [deg] (default: the mean of the points; longitudes across the antimeridian
    are unwrapped): x = N(lat0) cos(lat0) (lon - lon0), y = M(lat0) (lat - lat0), the
    equirectangular projection on the ellipsoid's local radii (``_wgs84_radii``). Exact at
    lat0; the east-west scale is off by tan(lat0) (lat - lat0) elsewhere (1.3e-4 per km
    north or south of lat0 at 38.75 deg). Returns (x, y, (lat0, lon0))."""
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    if origin is None:
        ref = float(lon.flat[0]) if lon.size else 0.0
        lat0 = float(np.mean(lat))
        lon0 = ref + float(np.mean((lon - ref + 180.0) % 360.0 - 180.0))
    else:
        lat0, lon0 = float(origin[0]), float(origin[1])
    m_rad, n_rad = _wgs84_radii(math.radians(lat0))
    dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
    x = n_rad * math.cos(math.radians(lat0)) * np.radians(dlon)
    y = m_rad * np.radians(lat - lat0)
    return x, y, (lat0, lon0)


def local_to_wgs84(x, y, origin):
    """The inverse of ``wgs84_to_local`` about ``origin`` = (lat0, lon0) [deg]: (lat, lon)
    [deg] of local east / north metres x, y."""
    lat0, lon0 = float(origin[0]), float(origin[1])
    m_rad, n_rad = _wgs84_radii(math.radians(lat0))
    lat = lat0 + np.degrees(np.asarray(y, float) / m_rad)
    lon = lon0 + np.degrees(np.asarray(x, float) / (n_rad * math.cos(math.radians(lat0))))
    return lat, (lon + 180.0) % 360.0 - 180.0


def _gps_column(values, key, where):
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise TrackError(f"{where}: {key} must be an array of numbers") from None
    if arr.ndim != 1:
        raise TrackError(f"{where}: {key} must be a 1-D array (one value per fix), got shape "
                         f"{arr.shape}")
    return arr


def _gps_period(t, x, y, sigma, where):
    """The lap time [s] of a trace from t = 0 (its first fix) to t[-1], and how far [m RMS]
    its ends stay from one smooth path: the fixes of the first and last GPS_END_WINDOW s, the
    last ones shifted back by the lap time span + tau, are fitted by one cubic in time each
    axis, tau in [-W/2, W/2] minimising the misfit (``Track.from_gps``, step 2). TrackError
    when the ends do not join."""
    from scipy.optimize import minimize_scalar

    win = GPS_END_WINDOW
    span = float(t[-1])
    a = np.nonzero(t <= win)[0]
    b = np.nonzero(t >= span - win)[0]
    if len(a) < 4:
        a = np.arange(4)
    if len(b) < 4:
        b = np.arange(len(t) - 4, len(t))
    pts = np.column_stack([np.concatenate([x[a], x[b]]), np.concatenate([y[a], y[b]])])

    def misfit(tau):
        tj = np.concatenate([t[a], t[b] - span - tau])
        basis = np.vander(tj / win, 4)
        coef = np.linalg.lstsq(basis, pts, rcond=None)[0]
        return float(np.mean(np.sum((basis @ coef - pts) ** 2, axis=1)))

    res = minimize_scalar(misfit, bounds=(-0.5 * win, 0.5 * win), method="bounded",
                          options={"xatol": 1e-6})
    gap = math.sqrt(res.fun)
    limit = 3.0 + 2.0 * sigma
    if gap > limit or abs(res.x) > 0.5 * win - 1e-3:
        start = (float(x[0]), float(y[0]))
        end = (float(x[-1]), float(y[-1]))
        raise TrackError(f"{where}: the GPS trace does not close: its ends are {gap:.0f} m "
                         f"RMS off one path (first fix at {start[0]:.0f}, {start[1]:.0f} m, "
                         f"last at {end[0]:.0f}, {end[1]:.0f} m from their mean); allowed: "
                         f"one lap, from a crossing of the line to the next (ends within "
                         f"{limit:.0f} m), or give period = the lap time")
    return span + float(res.x), gap


def _noise_integral(q):
    """int_0^inf w^4 / (1 + w^(2q))^2 dw = B(5/(2q), 2 - 5/(2q)) / (2q) (pi/18 for q = 3)."""
    a = 5.0 / (2 * q)
    return math.gamma(a) * math.gamma(2.0 - a) / (2 * q)


def _gps_smooth(t, x, y, period, sigma, accel_noise):
    """The periodic jerk-penalised smoothing of a GPS trace (``Track.from_gps``, step 3): grid
    times [s], X, Y [m] on a grid of half the median sample interval, and a dict (dt,
    omega_c [rad/s], residual [m RMS per axis]). sigma = 0: the fixes themselves."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    u = np.mod(t, period)
    dt = float(np.median(np.diff(t)))
    if sigma == 0:
        order = np.argsort(u, kind="stable")
        return u[order], x[order], y[order], {"dt": dt, "omega_c": math.inf, "residual": 0.0}
    q = GPS_PENALTY_ORDER
    ck = _noise_integral(q)
    omega_c = (math.pi * accel_noise**2 / (ck * sigma**2 * dt)) ** 0.2
    lam = 1.0 / (dt * omega_c ** (2 * q))
    k = max(int(math.ceil(2.0 * period / dt)), 16)
    g = period / k
    pos = u / g
    j = np.floor(pos).astype(np.int64) % k
    f = pos - np.floor(pos)
    m = len(u)
    rows = np.concatenate([np.arange(m), np.arange(m)])
    w = sp.csr_matrix((np.concatenate([1.0 - f, f]), (rows, np.concatenate([j, (j + 1) % k]))),
                      shape=(m, k))
    i = np.arange(k)
    coef = [(-1) ** (q - r) * math.comb(q, r) for r in range(q + 1)]
    dq = sp.csr_matrix((np.repeat(coef, k), (np.tile(i, q + 1), np.concatenate(
        [(i + r - q // 2) % k for r in range(q + 1)]))), shape=(k, k))
    lu = splu((w.T @ w + (lam / g ** (2 * q - 1)) * (dq.T @ dq)).tocsc())
    xs, ys = lu.solve(w.T @ x), lu.solve(w.T @ y)
    res = math.sqrt(float(np.mean((w @ xs - x) ** 2 + (w @ ys - y) ** 2)) / 2.0)
    return np.arange(k) * g, xs, ys, {"dt": dt, "omega_c": omega_c, "residual": res}
