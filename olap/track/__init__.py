"""Tracks: a discretised centre line with heading, curvature, grade and widths.

The sources:

* ``Track.from_csv``: the racetrack-database format ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` with an
  optional ``z_m`` column (closed loop, the last point does not repeat the first);
* ``Track.from_geojson``: a GeoJSON LineString of lon/lat points, projected to local metres (a
  Polygon's outer ring with a warning; see ``readers.geojson_line``);
* ``Track.from_segments`` / ``Track.from_toml``: a table of straights and constant-radius arcs,
  for tracks the project authors (exact geometry, no smoothing needed);
* ``Track.from_xml``: a fastest-lap circuit (``<circuit format="discrete" dimensions="3">``): a
  3D road (``olap.track.road``: banking, slope, the ribbon's curvatures; CSV ``banking_deg``
  columns and segment ``banking`` / ``normal_curvature`` keys make one too);
* ``Track.from_kml``: the road's left and right edges, two KML files of lon,lat[,alt] lines
  (fastest-lap's edge pairs; ``olap.track.kml``): a 3D road when they carry altitudes;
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

Segment tables get a node at every joint of two segments, carrying the tighter side's curvature,
and a short cell of ds^2 / ``JOINT_CELL_SCALE`` on the other side; the rest of each segment is
split into equal steps (``geometry._segment_nodes``). The mesh is then non-uniform, and the lap
time converges to second order in ds as on point data (Estoril: 0.02 % between 2 m and the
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

The modules: ``geometry`` (``Track``), ``readers`` (CSV and GeoJSON files), ``gps`` (WGS84 and
the smoothing of a GPS trace), ``shape`` (the geometric checks), ``road`` (the 3D road: its
frame, curvatures, fastest-lap's files and their checks), ``kml`` (KML edge pairs).
"""
from .geometry import DEFAULT_DS, DEFAULT_SMOOTHING, JOINT_CELL_SCALE, Track
from .gps import (DEFAULT_GPS_ACCEL_NOISE, DEFAULT_GPS_NOISE, GPS_END_WINDOW, GPS_MIN_POINTS,
                  GPS_PENALTY_ORDER, WGS84_A, WGS84_F, local_to_wgs84, wgs84_to_local)
from .readers import CSV_COLUMNS, CSV_OPTIONAL, EARTH_RADIUS
from .road import MAX_ROAD_ANGLE, ribbon_curvatures
from .shape import (BRIDGE_CLEARANCE, CLOSURE_SPACINGS, CLOSURE_WIDTHS, CROSSING_MIN_ANGLE,
                    CUSP_STEP, LOOP_MIN_SEPARATION, MAX_STEP_TURN, check_ds, closure_tolerance)

__all__ = ["BRIDGE_CLEARANCE", "CLOSURE_SPACINGS", "CLOSURE_WIDTHS", "CROSSING_MIN_ANGLE",
           "CSV_COLUMNS", "CSV_OPTIONAL", "CUSP_STEP", "DEFAULT_DS", "DEFAULT_GPS_ACCEL_NOISE",
           "DEFAULT_GPS_NOISE", "DEFAULT_SMOOTHING", "EARTH_RADIUS", "GPS_END_WINDOW",
           "GPS_MIN_POINTS", "GPS_PENALTY_ORDER", "JOINT_CELL_SCALE", "LOOP_MIN_SEPARATION",
           "MAX_ROAD_ANGLE", "MAX_STEP_TURN", "Track", "WGS84_A", "WGS84_F", "check_ds",
           "closure_tolerance", "local_to_wgs84", "ribbon_curvatures", "wgs84_to_local"]
