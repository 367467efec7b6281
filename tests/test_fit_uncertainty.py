"""The fit's uncertainty tested both ways (``olap.fit``, olap/calibration.py): its Jacobian
against finite differences of the laps themselves (the OCP's from the KKT sensitivities of its
solution, the QSS's forward differences), and its standard errors against a Monte Carlo of
synthetic logs, from below as well as from above.

A synthetic log here is the car's own lap sampled at its nodes, with white speed noise of the
stated sigma: at the nodes the simulated trace is exact (no interpolation between samples),
so the fit's model is right and its residuals are the noise alone; least-squares theory then
says the fitted parameters scatter about the car's own values with the covariance
s^2 (J^T J)^-1 the fit reports (Bates & Watts, ch. 2), to its linearisation. Each fit starts
from the car itself and names its method, line and alignment (the defaults may change).

The reference residual here is written out again from the definition (the simulated speed at
each sample's distance fraction of the lap, minus the measured one, over sigma), not taken from
olap.calibration.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.errors import OlapWarning
from olap.measured import MeasuredLap
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
SIGMA = 1.0 / 3.6  # m/s: 1 km/h of speed noise, and the sigma the fits are told
QSS_PARAMETERS = ("tyre.lambda_muy", "tyre.lambda_mux", "powertrain.torque_factor")
OCP_PARAMETERS = ("tyre.lambda_muy", "powertrain.torque_factor")
DRAWS = 80  # noisy logs of the Monte Carlo (~0.1 s a QSS fit)


@pytest.fixture(scope="module")
def estoril5():
    return Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=5.0)


def _log(lap, seed):
    """The lap sampled at its nodes with N(0, SIGMA) speed noise (seeded)."""
    rng = np.random.default_rng(seed)
    v = lap.v + rng.normal(0.0, SIGMA, len(lap.v))
    return MeasuredLap.from_arrays(v, distance=lap.s, name=f"synthetic {seed}")


def _fit(track, car, measured, names, method):
    """olap.fit to the speed trace with every choice explicit; the fit's warning about a
    centre-line fit (the QSS drives the centre line) is expected and filtered."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"(?i).*cent(re|er)[- ]line", category=OlapWarning)
        res = olap.fit(track, car, measured, parameters=list(names), method=method,
                       line="fixed", targets=["speed"], sigma={"speed": SIGMA}, align="scale")
    assert res.success, res.message
    return res


def _residual(lap, measured):
    """The speed residuals of ``lap`` against ``measured``, from the definition: the simulated
    speed at each sample's fraction of the lap's distance (linear between the lap's nodes),
    minus the measured speed, over SIGMA."""
    u = (measured.s - measured.s[0]) / measured.length
    return (np.interp(u * lap.length, lap.s, lap.v) - measured.v) / SIGMA


def _standard_errors(J, r, p0):
    """(standard errors [SI], correlation) of a weighted least-squares fit with Jacobian J =
    d r / d theta (theta = p / p0) and residuals r: s^2 (J^T J)^-1, s^2 = |r|^2 / (m - n)."""
    m, n = J.shape
    cov = (r @ r) / (m - n) * np.linalg.inv(J.T @ J)
    sd = np.sqrt(np.diag(cov))
    return sd * p0, cov / np.outer(sd, sd)


def _check_against(res, se, corr):
    """The fit's standard errors and correlation against a reference computed with the same
    residuals: the correlation to 1e-5, the standard errors in one ratio c for all parameters
    (to 1e-5) with c near 1 (c = 1 when the fit scales by the same residual variance s^2;
    within [0.8, 1.25] it may scale by the stated noise instead, s^2 = 1, as this noise gives
    s^2 = 0.86-1.14). Half the Jacobian makes c = 2, a covariance x 100 c = 10."""
    names = res.parameters
    c = np.array([res.std_errors[n] for n in names]) / se
    assert np.ptp(c) <= 1e-5 * c.mean(), c
    assert 0.8 <= c.mean() <= 1.25, c
    np.testing.assert_allclose(res.correlation, corr, rtol=0, atol=1e-5)


# ---------------------------------------------------------------------- the Jacobians
def test_ocp_fit_jacobian_matches_finite_differences():
    """The OCP's Jacobian (olap.ocp.gradients.lap_sensitivity: the KKT system's parametric
    sensitivity, mapped to the samples) against central differences of OCP solves at
    relative step 1e-4, solved to tol 1e-10: the standard errors agree to 8e-7 (measured;
    3e-6 with a 1e-3 step, so the difference is the differences' own error)."""
    from olap.ocp import LapOCP

    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=10.0)
    track, car = pb.track, pb.vehicle
    ocp = LapOCP(track, car)
    tight = {"tol": 1e-10}
    measured = _log(ocp.solve(car, ipopt=tight), seed=1)
    res = _fit(track, car, measured, OCP_PARAMETERS, "ocp")
    fitted = res.vehicle

    def residual(c):
        lap = ocp.solve(c, warm_start=res.lap, ipopt=tight)
        assert lap.success, lap.message
        return _residual(lap, measured)

    p0 = np.array([car.get(n) for n in OCP_PARAMETERS])
    J = np.empty((len(measured.v), len(OCP_PARAMETERS)))
    for j, name in enumerate(OCP_PARAMETERS):
        p, h = fitted.get(name), 1e-4 * fitted.get(name)
        up = residual(fitted.with_params({name: p + h}))
        down = residual(fitted.with_params({name: p - h}))
        J[:, j] = (up - down) / (2 * h) * p0[j]  # d r / d theta, p = theta p0
    se, corr = _standard_errors(J, residual(fitted), p0)
    _check_against(res, se, corr)


def test_qss_fit_jacobian_is_the_laps_finite_difference(estoril5):
    """The QSS fit's Jacobian is a forward difference of QSS laps (olap.calibration.FD_STEP,
    relative to theta): the same differences of the reference residual give its standard
    errors and correlations to round-off (the weighting, the parameter scaling and the
    samples' positions included). That a forward difference is the right one for a lap that
    is only piecewise smooth in its parameters is the Monte Carlo's to show (below): central
    differences differ from it by up to 38 % on one draw (lambda_mux), not on average."""
    from olap.calibration import FD_STEP

    track, car = estoril5.track, estoril5.vehicle
    measured = _log(olap.solve_qss(track, car), seed=2)
    res = _fit(track, car, measured, QSS_PARAMETERS, "qss")
    fitted = res.vehicle
    p0 = np.array([car.get(n) for n in QSS_PARAMETERS])
    theta = np.array([fitted.get(n) for n in QSS_PARAMETERS]) / p0

    def residual(th):
        c = car.with_params({n: t * p for n, t, p in zip(QSS_PARAMETERS, th, p0)})
        return _residual(olap.solve_qss(track, c), measured)

    r0 = residual(theta)
    forward = np.empty((len(r0), 3))
    for j in range(3):
        h = FD_STEP * max(abs(theta[j]), 1e-3)
        forward[:, j] = (residual(theta + np.eye(3)[j] * h) - r0) / h
    se, corr = _standard_errors(forward, r0, p0)
    _check_against(res, se, corr)


# ---------------------------------------------------------------------- the Monte Carlo
@pytest.fixture(scope="module")
def monte_carlo(estoril5):
    """DRAWS QSS fits of the car to its own lap with independent noise: (estimates, standard
    errors), both relative to the car's values, (DRAWS, 3)."""
    track, car = estoril5.track, estoril5.vehicle
    lap = olap.solve_qss(track, car)
    p0 = np.array([car.get(n) for n in QSS_PARAMETERS])
    est, se = [], []
    for seed in range(100, 100 + DRAWS):
        res = _fit(track, car, _log(lap, seed), QSS_PARAMETERS, "qss")
        est.append([res.values[n] for n in QSS_PARAMETERS] / p0 - 1)
        se.append([res.std_errors[n] for n in QSS_PARAMETERS] / p0)
    return np.array(est), np.array(se)


def test_standard_errors_are_the_spread_of_a_monte_carlo(monte_carlo):
    """The fitted values' spread over DRAWS independent logs against the standard errors the
    fits report: their ratio within [0.65, 1.35] for every parameter. The sample deviation of 80
    draws is uncertain by 1 / sqrt(2 x 79) = 8 %; the QSS's forward-difference Jacobian (a lap
    piecewise smooth in its parameters) makes the errors ~10 % conservative (200 draws:
    spread / error 0.92, 0.89, 0.91; 1.01, 0.98, 1.01 with central differences), so the band
    is that bias and 3-4 sampling deviations. Errors x 2 (half the Jacobian) or x 10 (the
    covariance x 100) fall far outside, as do errors too small by a factor of 1.5."""
    est, se = monte_carlo
    ratio = est.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all((0.65 <= ratio) & (ratio <= 1.35)), dict(zip(QSS_PARAMETERS, ratio))
    # the estimates are unbiased: their mean within 4 standard errors of the mean of DRAWS
    assert np.all(np.abs(est.mean(axis=0)) <= 4 * se.mean(axis=0) / np.sqrt(DRAWS)), est.mean(0)


def test_about_68_percent_of_the_draws_are_within_one_standard_error(monte_carlo):
    """The share of draws whose fitted value is within one reported standard error of the
    car's: 68.3 % for a normal estimate with the right error (72.9 % with errors 10 % too
    large). Of 80 draws the share is binomial, deviation sqrt(0.683 x 0.317 / 80) = 5.2 %:
    every parameter within [0.50, 0.88] (3.5 deviations below 68.3 %, 3 above 72.9 %), and
    the 240 together (correlated parameters: no tighter than one's) within [0.55, 0.85]. With
    errors x 2 the share is 95 %, with errors / 2 38 %."""
    est, se = monte_carlo
    inside = np.abs(est) <= se
    share = inside.mean(axis=0)
    assert np.all((0.50 <= share) & (share <= 0.88)), dict(zip(QSS_PARAMETERS, share))
    assert 0.55 <= inside.mean() <= 0.85, inside.mean()
