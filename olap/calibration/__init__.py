"""Calibrating a car to a measured lap: weighted least squares over vehicle parameters.

``fit(track, vehicle, measured, parameters=[...])`` chooses the values of a few vehicle
parameters (any numeric parameter for the QSS; the OCP's NLP parameters for the optimal lap:
grip scales, aero areas, power or torque factor, mass, rolling resistance, efficiencies...) so
that the simulated lap matches a measured one (``olap.measured.MeasuredLap``) in the weighted
least-squares sense

    min_theta  sum_i ((sim_i(p(theta)) - meas_i) / sigma_i)^2,   p_j = theta_j p0_j,

with ``scipy.optimize.least_squares`` (trust-region reflective, bounds on theta). theta is the
ratio of each parameter to its starting value, so every unknown is of order one. The residuals
(``targets``):

* ``speed`` (also ``ax``, ``ay``): the measured trace, one residual per measured sample, against
  the simulated one at the same place. The place of each sample is the log's alignment to the
  simulated lap (``olap.calibration.alignment``: the start offset of its beacon along the track, its
  direction, and its distance scale error, found by cross-correlating the speed and curvature
  traces over every offset, both directions and a +-2.5 % range of scales) against the starting
  car's lap, then refined with the car: its shift [m] and scale [per mille] are unknowns of the
  least squares beside the car's parameters (``ALIGN_UNITS``, within +-``ALIGN_BOUND``), so the
  samples sit where the fitted car's lap puts them, and the car's standard errors include what
  the alignment leaves uncertain (``FitResult.alignment_errors``: the shift's and the scale's).
  A braking zone's speed changes by ~3 km/h per metre: an alignment 0.4 m off moves a fitted
  drag area by several standard errors. A log that runs the other way round to the track is
  fitted on the track reversed.
* ``time`` (lap time), ``top_speed``, ``min_speeds`` (the measured trace's corner minima, each
  against the simulated minimum in the same corner), ``energy`` (store energy per lap: fuel
  litres times the fuel's energy density, or battery kWh). A fit to summary figures only (a
  ``MeasuredLap.from_figures``) uses these alone, with at most as many parameters as figures.

sigma (``sigma=``): the standard deviation of each kind of residual in SI units; defaults in
``SIGMA`` (1 km/h on speeds, 0.5 m/s^2 on accelerations, 0.05 s on the lap time, 2 % of the
measured energy). With the true noise levels the fit is maximum likelihood.

Jacobians: the QSS by forward differences (a 1e-3 relative step: the QSS lap is piecewise
smooth in the parameters and costs milliseconds); the OCP from the parametric sensitivity of
its KKT conditions (``olap.ocp.gradients.lap_sensitivity``: one factorisation per iteration
instead of one solve per parameter).

Line (``line``): the line the car drove. A fit to a real lap uses the free racing line by default
(the OCP, ``line="free"``), or the log's own GPS line (``line="gps"``: the track rebuilt from the
lap's GPS trace, ``MeasuredLap.gps_track``, driven as a fixed line by the QSS, or the OCP with
``method="ocp"``). A centre-line fit (``method="qss"`` on a track's centre line, or
``line="fixed"``) is done only when asked for, with an ``OlapWarning``: a centre line is no
racing line (longer, tighter corners: the bundled LMP3 laps Estoril's centre line ~12 % slower than
its free line) and the fit makes up for it with too much grip. A track that is itself a GPS line
(``Track.from_gps``) is the driven line: no warning.

Goodness of fit (after every fit, ``FitResult.goodness``): the chi-square of the weighted
residuals, chi2 = |r|^2, with m - n degrees of freedom, and its reduced value chi2 / (m - n),
which is ~1 when the residuals are the stated noise; each trace's RMS over its sigma. Residuals of
a trace are correlated along the lap (a model error spans a braking zone, not a sample), so the
test's spread is taken from the effective sample count n_eff = n / (1 + 2 sum_k rho_k) of each
trace (rho_k its residuals' autocorrelation at lag k, summed up to the first lag where it turns
negative: Geyer's initial positive sequence, Geyer 1992, Stat. Sci. 7). A fit is a **misfit**
(``success=False``, ``status="misfit"``) when its residuals are ``MISFIT_RATIO`` = 2 times the
stated noise or more, and that excess is beyond the chance of n_eff samples: a reduced
chi-square or a trace's (RMS / sigma)^2 above MISFIT_RATIO^2 = 4 and above 1 + 3 sqrt(2 /
n_eff) (3 standard deviations of a chi-square's mean over n_eff independent samples), or a
single figure (lap time, top speed, energy) more than ``MISFIT_FIGURE`` = 5 sigma away. Its
message gives the figures and the likely causes: the log not aligned to the track, the wrong
line, a model too simple for the car, or noise larger than stated (``sigma``). A misfit's
parameters are identified by nothing.

Uncertainty (Bates & Watts, Nonlinear Regression Analysis, ch. 2): the covariance of theta is
s^2 (J^T J)^-1 with J the weighted Jacobian at the optimum and s^2 = |r|^2 / (m - n) the
residual variance (m residuals, n parameters; s^2 = 1 when m = n), hence standard errors and
the correlation matrix. A parameter the data cannot identify is flagged: |correlation| >
``CORRELATION_LIMIT`` with another, a near-singular J^T J (its condition number, of the
column-scaled J, above ``CONDITION_LIMIT``), a relative standard error above
``REL_ERROR_LIMIT``, or a value at its bound (least_squares' active bound, or within
``BOUND_TOLERANCE`` of it). Residuals of a speed trace are correlated in distance, so these errors
are lower bounds on the true ones: ``goodness["n_eff"]`` says by how much (the errors of n_eff
independent samples are sqrt(m / n_eff) times larger).

The modules: ``targets`` (what is fitted to), ``model`` (the simulated side: laps, residuals,
Jacobians), ``fitting`` (``fit``), ``goodness`` (goodness of fit, uncertainty), ``result``
(``FitResult``), ``writeback`` (the fitted car's file), ``alignment`` (a log laid on a lap).
"""
from .fitting import DEFAULT_BOUNDS, fit, parameter_groups, resolve_line
from .model import FD_STEP
from .result import LINE_NAMES, LINES, FitResult, goodness_line
from .targets import SHOW, SIGMA, TARGETS, UNITS
from .writeback import set_toml_value, write_fitted_vehicle

__all__ = ["DEFAULT_BOUNDS", "FD_STEP", "FitResult", "LINES", "LINE_NAMES", "SHOW", "SIGMA",
           "TARGETS", "UNITS", "fit", "goodness_line", "parameter_groups", "resolve_line",
           "set_toml_value", "write_fitted_vehicle"]
