"""The discretised track (``Track``, see ``olap.track``): its arrays and segment tables, and
its constructors (from a file, point data, a GPS trace, a segment table)."""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OlapWarning, TrackError, check_keys
from ..util import fileio
from .gps import (DEFAULT_GPS_ACCEL_NOISE, DEFAULT_GPS_NOISE, gps_fixes, gps_smooth, lap_period,
                  wgs84_to_local)
from .readers import EARTH_RADIUS, geojson_line, read_csv
from .road import ROAD_KEYS, points_road, segments_road
from .shape import MAX_STEP_TURN, check_crossings, check_cusp, check_ds, closure, point_columns


DEFAULT_SMOOTHING = 0.5  # m RMS, see the module docstring
DEFAULT_DS = 2.0  # m


JOINT_CELL_SCALE = 40.0  # m: the short cell beside a segment joint is ds^2 / this long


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
    # the 3D road (``olap.track.road``): banking phi [rad], normal curvature kappa_n and
    # torsion tau [1/m] per node; None on a flat road (kappa is then dpsi/ds, grade the slope)
    banking: np.ndarray | None = None
    kappa_n: np.ndarray | None = None
    torsion: np.ndarray | None = None
    # how the track was built, for ``resampled``: (constructor name, its keyword arguments but
    # ds, name and source, the node array s it built); set by the constructors, None for
    # hand-made tracks
    _recipe: tuple | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ basic properties
    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def is_3d(self) -> bool:
        """Whether the track is a 3D road (banking and normal curvature; ``olap.track.road``),
        not a flat road with a grade."""
        return self.banking is not None

    def road_arrays(self) -> tuple:
        """(slope theta [rad], banking phi [rad], normal curvature kappa_n [1/m]) per node;
        zeros of banking and kappa_n on a flat road (``olap.track.road``)."""
        zero = np.zeros_like(self.s)
        return (self.grade, zero if self.banking is None else self.banking,
                zero if self.kappa_n is None else self.kappa_n)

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
                             f"from from_csv, from_geojson, from_kml, from_gps, from_points, "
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
        """Dispatch on the extension: .csv, .geojson/.json, .toml (segment table), .xml
        (fastest-lap); a .kml edge is an error pointing at ``from_kml`` (a pair of files)."""
        path = Path(path)
        ext = path.suffix.lower()
        if ext == ".csv":
            return cls.from_csv(path, ds=ds, **kw)
        if ext in (".geojson", ".json"):
            return cls.from_geojson(path, ds=ds, **kw)
        if ext == ".toml":
            return cls.from_toml(path, ds=ds, **kw)
        if ext == ".xml":
            return cls.from_xml(path, ds=ds, **kw)
        if ext == ".kml":
            raise TrackError(f"{path}: a KML file is one edge of the road; allowed: both edges, "
                             f"Track.from_kml(left, right) (--track left.kml,right.kml, "
                             f"[track] kml = [left, right])")
        raise TrackError(f"{path}: unknown track file type '{ext}'; allowed: .csv "
                         f"(racetrack-database), .geojson, .toml (segment table), .xml "
                         f"(fastest-lap), a pair of .kml edges (Track.from_kml)")

    @classmethod
    def from_kml(cls, left, right, *, ds: float = DEFAULT_DS,
                 smoothing: float | None = None, step: float | None = None,
                 road_smoothing: float | None = None, closed: bool | None = None,
                 start_speed: float | None = None, name: str | None = None,
                 source: str | None = None, allow_crossing: bool | None = None,
                 flatten: bool = False) -> "Track":
        """A track from the road's left and right edges, two KML files of lon,lat[,alt]
        LineStrings in the driving direction (fastest-lap's ``*_left.kml``, ``*_right.kml``):
        ``olap.track.kml`` (projection to the tangent plane at the left edge's first point,
        the pairing of the edges, the centre line as the pairs' midpoints, widths, and for 3D
        edges the elevation and the banking from the edges' altitudes), then ``from_points``
        (``smoothing`` [m RMS] of the centre line, default ``KML_SMOOTHING`` = 1 m;
        ``allow_crossing``). ``step`` [m]: the
        edges' sampling (default ``KML_STEP``); ``road_smoothing`` [m]: the Gaussian along the
        road for elevation and banking (default ``KML_ROAD_SMOOTHING``). Closed when both edges'
        ends meet (``closed=None``), a sprint with ``closed=False``; an open pair is an error
        unless declared so. ``flatten``: a 3D pair's centre line flat (elevation and banking
        ignored)."""
        from .kml import KML_ROAD_SMOOTHING, KML_SMOOTHING, KML_STEP, edge_pairs

        smoothing = KML_SMOOTHING if smoothing is None else smoothing

        left, right = Path(left), Path(right)
        where = source or f"{left}, {right}"
        check_ds(ds, where)
        for key, val in (("step", step), ("road_smoothing", road_smoothing)):
            if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))
                                    or not math.isfinite(val) or val < (0.1 if key == "step"
                                                                        else 0.0)
                                    or val > 50.0):
                raise TrackError(f"{where}: {key} = {val!r}: must be a number in "
                                 f"[{0.1 if key == 'step' else 0:g}, 50] m")
        if closed is not None and not isinstance(closed, (bool, np.bool_)):
            raise TrackError(f"{where}: closed = {closed!r}: must be true or false")
        if not isinstance(flatten, (bool, np.bool_)):
            raise TrackError(f"{where}: flatten = {flatten!r}: must be true or false")
        p = edge_pairs(left, right, step=KML_STEP if step is None else step,
                       road_smoothing=KML_ROAD_SMOOTHING if road_smoothing is None
                       else road_smoothing, closed=closed)
        flat = p["banking"] is None or flatten
        stem = left.stem
        for tail in ("_left_3d", "_left", "-left", "_3d"):
            stem = stem[:-len(tail)] if stem.lower().endswith(tail) else stem
        from dataclasses import replace

        tr = cls.from_points(p["x"], p["y"], p["w"], p["w"], None if flat else p["z"], ds=ds,
                             smoothing=smoothing, closed=p["closed"], start_speed=start_speed,
                             name=name or stem, source=where, allow_crossing=allow_crossing,
                             banking=None if flat else p["banking"])
        recipe = dict(left=str(left), right=str(right), smoothing=smoothing, step=step,
                      road_smoothing=road_smoothing, closed=closed, start_speed=start_speed,
                      allow_crossing=allow_crossing, flatten=flatten)
        info = {**tr.info, "kml": {"origin_deg": p["origin"], "edge_gaps_m": p["gap"],
                                   "three_d": p["banking"] is not None}}
        return replace(tr, info=info, _recipe=("from_kml", recipe, tr.s))

    @classmethod
    def from_xml(cls, path, ds: float = DEFAULT_DS, closed: bool | None = None,
                 start_speed: float | None = None, name: str | None = None,
                 source: str | None = None, flatten: bool = False) -> "Track":
        """A fastest-lap track file (``<circuit format="discrete" dimensions="3">``, or "2"):
        the 3D road of its arclength, centre line, yaw / pitch / roll and widths nl, nr with
        their derivatives, resampled to a uniform step close to ``ds`` (``olap.track.road``:
        frame, signs, the curvatures). A 3D file gives a 3D track (``is_3d``), a 2D one a flat
        track. Closed as its ``type`` says, unless ``closed`` = False (a sprint from its first
        point at ``start_speed``). ``flatten``: the same centre line with its elevation and
        banking ignored (a flat track: the heading's rate dpsi/ds as its curvature, the same
        s), for comparing a 3D road with its flat twin."""
        from .road import fastest_lap_road, read_fastest_lap

        path = Path(path)
        where = source or str(path)
        check_ds(ds, where)
        d = read_fastest_lap(path)
        if closed is not None and not isinstance(closed, (bool, np.bool_)):
            raise TrackError(f"{where}: closed = {closed!r}: must be true or false")
        if closed and not d["closed"]:
            raise TrackError(f"{where}: closed = true, but the file's <circuit type=\"open\">; "
                             f"allowed: closed = false (or unset) for an open circuit")
        if closed is False:
            d["closed"] = False
        r = fastest_lap_road(where, d, ds)
        if not isinstance(flatten, (bool, np.bool_)):
            raise TrackError(f"{where}: flatten = {flatten!r}: must be true or false")
        flat = d["dimensions"] == 2 or flatten
        kw = {k: r[k] for k in ("s", "x", "y", "z", "heading", "kappa", "grade", "w_left",
                                "w_right")}
        if flat:
            kw["z"], kw["grade"] = np.zeros_like(r["s"]), np.zeros_like(r["s"])
            kw["kappa"] = r["kappa_flat"]
        else:
            kw.update(banking=r["banking"], kappa_n=r["kappa_n"], torsion=r["torsion"])
        recipe = dict(path=str(path), closed=closed, start_speed=start_speed, flatten=flatten)
        return cls(name=name or path.stem, closed=d["closed"],
                   start_speed=_start_speed(start_speed, d["closed"], where),
                   smoothing="exact", source=where, _recipe=("from_xml", recipe, r["s"]),
                   **kw)

    @classmethod
    def from_csv(cls, path, ds: float = DEFAULT_DS, smoothing: float = DEFAULT_SMOOTHING,
                 closed: bool | None = None, start_speed: float | None = None,
                 name: str | None = None, allow_crossing: bool | None = None) -> "Track":
        """Racetrack-database CSV: columns x_m, y_m, w_tr_right_m, w_tr_left_m [, z_m]
        [, banking_deg]. A closed lap when its ends meet (``closed=None``; see
        ``from_points``). ``banking_deg``: the road's banking at each point [deg] (> 0 the
        left edge higher, ``olap.track.road``; held in radians inside): a 3D road."""
        path = Path(path)
        cols = read_csv(path)
        bank = cols.get("banking_deg")
        return cls.from_points(cols["x_m"], cols["y_m"], cols["w_tr_left_m"],
                               cols["w_tr_right_m"], cols.get("z_m"), ds=ds, smoothing=smoothing,
                               closed=closed, start_speed=start_speed,
                               name=name or path.stem, source=str(path),
                               allow_crossing=allow_crossing,
                               banking=None if bank is None else np.radians(bank))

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
        MultiLineString of several parts are errors (``geojson_line`` says why)."""
        path = Path(path)
        text = fileio.read_text(path, TrackError)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TrackError(f"{path}: not valid JSON ({exc})") from None
        coords, props = geojson_line(data, path)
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
        t, lat, lon, wid, m = gps_fixes(lat, lon, t, rate_hz, width, where)
        x, y, origin = wgs84_to_local(lat, lon)
        t0 = float(t[0])
        period, gap, how = lap_period(t - t0, x, y, period, smoothing, where)
        tg, X, Y, fit = gps_smooth(t - t0, x, y, period, smoothing, accel_noise)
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
    def from_fastf1(cls, lap, *, width=12.0, ds: float = DEFAULT_DS,
                    smoothing: float = DEFAULT_GPS_NOISE, accel_noise: float | None = None,
                    period: float | None = None, name: str | None = None, source: str = "",
                    allow_crossing: bool | None = None) -> "Track":
        """A closed track from a FastF1 lap's positions (a ``fastf1.core.Lap`` or its
        ``Telemetry``: X, Y, Z in 1/10 m and Time), the line the car drove, its grade from Z:
        ``olap.track.fastf1.track_from_fastf1`` (the steps of ``from_gps``; accel_noise
        default ``FASTF1_ACCEL_NOISE`` = 4 m/s^2, for an F1 car's corners)."""
        from .fastf1 import FASTF1_ACCEL_NOISE, track_from_fastf1

        return track_from_fastf1(cls, lap, width=width, ds=ds, smoothing=smoothing,
                                 accel_noise=FASTF1_ACCEL_NOISE if accel_noise is None
                                 else accel_noise, period=period, name=name,
                                 source=source, allow_crossing=allow_crossing)

    @classmethod
    def from_points(cls, x, y, w_left, w_right, z=None, ds: float = DEFAULT_DS,
                    smoothing: float = DEFAULT_SMOOTHING, closed: bool | None = None,
                    start_speed: float | None = None, name: str = "track",
                    source: str = "", allow_crossing: bool | None = None,
                    banking=None) -> "Track":
        """Fit a smoothing cubic spline (periodic when closed) through centre-line points and
        resample it, with widths and elevation, to a uniform step close to ``ds``.

        ``banking``: the road's banking at each point [rad] (> 0 left edge up,
        ``olap.track.road``), or None: a flat road. With it the track is a 3D road
        (``road.points_road``).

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
        x, y, wl, wr, z = point_columns(where, x, y, w_left, w_right, z)
        bank = None if banking is None else point_columns(where, x, y, wl, wr, banking)[4]
        closed = closure(where, x, y, wl, wr, closed)
        recipe = dict(x=x, y=y, w_left=wl, w_right=wr, z=z if z_known else None,
                      smoothing=smoothing, closed=closed, start_speed=start_speed,
                      allow_crossing=allow_crossing, banking=bank)
        # recentre: a huge coordinate offset (UTM) must not cost precision
        x0, y0 = float(np.mean(x)), float(np.mean(y))
        x, y = x - x0, y - y0
        pts = np.column_stack([x, y, wl, wr, z, np.zeros_like(x) if bank is None else bank])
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
        check_cusp(where, tck, fine, arc, dx, dy, closed, (x0, y0), smoothing)
        crossings = check_crossings(where, tck, fine, arc, closed, (x0, y0),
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
        road = {}
        if bank is not None:
            road = points_road(where, s, un, u, loop[:, 5], closed, sp, kappa, grade, wl_n,
                               wr_n)
            kappa = road.pop("kappa")
        if closed:  # exact periodicity of the node arrays
            for arr in (kappa, wl_n, wr_n, zn, grade, *road.values()):
                arr[-1] = arr[0]
        return cls(name=name, s=s, x=px + x0, y=py + y0, heading=heading, kappa=kappa, z=zn,
                   grade=grade, w_left=wl_n, w_right=wr_n, closed=closed,
                   start_speed=_start_speed(start_speed, closed, where), smoothing=smoothing,
                   source=source, info={"crossings": crossings} if crossings else {},
                   _recipe=("from_points", recipe, s), **road)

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
        linearly) and ``width`` [m]; and for a 3D road (``olap.track.road.segments_road``)
        ``banking`` [deg] (> 0 the left edge higher; an arc's ``radius`` is then its
        horizontal radius) and ``normal_curvature`` [1/m] (< 0 a crest, > 0 a dip). Every joint is a node; each node carries the curvature,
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
        kap, lens, dzs, wid, road = [], [], [], [], []
        for i, sg in enumerate(segments, 1):
            at = f"segment {i}"
            if not isinstance(sg, dict):
                raise TrackError(f"{at}: must be a table")
            typ = sg.get("type")
            if typ == "straight":
                check_keys(sg, {"type", "length", "dz", "width", "name"} | ROAD_KEYS, at,
                           TrackError)
                k = 0.0
            elif typ == "arc":
                check_keys(sg, {"type", "length", "radius", "direction", "dz", "width", "name"}
                           | ROAD_KEYS, at, TrackError)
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
            road.append([_seg_number(sg, k, at, 0.0) for k in sorted(ROAD_KEYS)])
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
        road = segments_road(where, s, np.asarray(road)[own], kappa, grade, w)
        if road:
            kappa = road.pop("kappa")
        return cls(name=name, s=s, x=x, y=y, heading=heading, kappa=kappa, z=z, grade=grade,
                   w_left=w.copy(), w_right=w.copy(), closed=closed,
                   start_speed=_start_speed(start_speed, closed, where), smoothing="exact",
                   source=source, closure_gap=gap, _recipe=("from_segments", recipe, s), **road)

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
