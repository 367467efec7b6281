"""Measured (logged) laps and their comparison with a simulated one, seed paper Tables 1-2.

``MeasuredLap.from_csv`` reads a data-logger export, one of

* a plain CSV: a header row, optionally a units row, then one row per sample;
* an **AiM Race Studio CSV export** (Race Studio 2 and 3, first line ``"Format","AiM CSV
  File"``): quoted metadata lines (``Venue``/``Session``, ``Vehicle``, ``Racer``, ``Date``,
  ``Time``, ``Sample Rate``, ``Duration``, ``Segment``, ``Beacon Markers`` = the session times
  [s] of the lap ends, the last one being the session's end, ``Segment Times``), a blank line,
  the channel-name row (``"Time","GPS Speed","GPS Latitude",...``), the units row (``"s",
  "km/h","deg",...``), in some Race Studio 2 versions a repeated name row before it or a row of
  channel ids after it, then the samples, every field quoted;
* a **MoTeC i2 CSV export** (first line ``"Format","MoTeC CSV File",...``): metadata lines of
  one or two key/value pairs each (``Venue``, ``Vehicle``, ``Driver``, ``Device``, ``Log
  Date``, ``Log Time``, ``Sample Rate``, ``Duration``, ``Range``, ``Beacon Markers`` = the
  beacon times [s], space separated), blank lines, the channel-name row (``"Time",
  "Distance","Ground Speed","G Force Lat",...,"Lap Number"``), the units row (``"s","m",
  "km/h","G",...,""``), blank lines, the samples.

The layouts are those of the exports as documented by open-source readers of them (e.g. the
AiM CSV notes of the MyChron2Insta360 and Telemetry Overlay projects, several MoTeC i2 CSV
readers on GitHub): the format is recognised from the first line, the channel row is the last
row starting with "Time" above the first row of numbers, the units row the one after it.

Columns are found by name (``COLUMN_NAMES`` lists the names recognised for each role,
case-insensitive, ignoring spaces, dashes and dots) or mapped explicitly with
``columns={"speed": "GPS Speed", ...}``. Units come from ``units={"speed": "mph", ...}``, else
from the units row, else from the header itself ("Speed [km/h]", "speed (mph)", "v_kmh",
"t_ms"), else the defaults in ``DEFAULT_UNITS`` (speed in km/h, as loggers show it); "g" / "G"
is olap's ``vehicle.G`` = 9.81 m/s^2 (the seed paper's; loggers mean standard gravity, 9.80665,
0.034 % less). Latitude and longitude stay in WGS84 degrees (a coordinate, not a quantity: they
only go to ``Track.from_gps``); a fix of exactly (0, 0) is "no fix" (NaN).

**Laps.** A log of several laps is split at the line crossings, found from (in this order) a
lap-number channel (``Lap Number``; the crossing time taken from a beacon marker or a distance
reset within the sample interval where the number changes, else its middle), the metadata's
beacon markers, or a distance channel that resets to ~0 (a drop to <= 5 % of a value >= 100
m). The samples either side of a crossing are interpolated to it, so each lap runs from line
to line and its time is the crossing times' difference. The part before the first crossing is
the **out-lap**, the one after the last the **in-lap** (incomplete, unless a beacon marks the
log's start or, except AiM's session-end marker, its end); a lap whose distance differs by more
than ``LAP_LENGTH_TOLERANCE`` = 5 % from the laps' usual distance (the one most laps share) is
flagged "short" or "long" (a split beacon, a missed one); none of these is ever the "fastest".
Laps are numbered as Race Studio does: the out-lap 0, then 1, 2, ...

``from_csv(path, lap=...)``: ``lap=None`` takes the log's only complete lap (a file of one lap
is one lap); a log of several complete laps is an error listing them with their times, since
which lap a simulation is compared with or fitted to is the user's choice (``lap="fastest"``,
the fastest complete lap, or ``lap=N``, any lap by number, also an out-lap). ``read_log(path)``
lists the laps without building them; ``MeasuredLap.laps(path)`` builds every one.

The samples are aligned by distance: with distance and speed the time is integrated at constant
acceleration per interval (as olap's own laps are); with time and speed only, the distance is
integrated (trapezoidal rule). Any problem in a file raises :class:`olap.errors.ProblemError`
naming the file, the row and the column. ``MeasuredLap.gps_track`` builds the track the driver
took from the lap's GPS trace (``olap.track.Track.from_gps``).

``compare(sim_lap, measured)`` returns a :class:`Comparison`: lap time, average and top speed and
(when the measured lap has it) energy, each with its error (sim - real) / real in %, the paper's
"predicted real trajectory time" (sim time minus the extra distance driven in the simulation at
the simulation's average speed, Table 1 footnote) and the RMS speed difference over distance,
with the measured distance scaled to the simulated length. ``Comparison.to_text()`` prints the
paper's table layout.

The modules: ``loggers`` (reading a logger's file), ``laps`` (its laps, ``MeasuredLap``),
``comparison`` (``compare``, ``table``).
"""
from .comparison import PAPER_FUEL_ENERGY_DENSITY, Comparison, Row, compare, table
from .laps import LAP_LENGTH_TOLERANCE, MAX_SPEED, LogInfo, LogLap, MeasuredLap, read_log
from .loggers import COLUMN_NAMES, DEFAULT_UNITS, FORMAT_NAMES, ROLES, UNITS

__all__ = ["MeasuredLap", "LogInfo", "LogLap", "read_log", "Comparison", "Row", "compare",
           "table", "COLUMN_NAMES", "UNITS", "DEFAULT_UNITS", "FORMAT_NAMES", "ROLES",
           "LAP_LENGTH_TOLERANCE", "MAX_SPEED", "PAPER_FUEL_ENERGY_DENSITY"]
