"""The simulated side of a fit (``FitModel``): the laps of the trial cars, the residuals at the
measured samples (placed by the log's alignment, whose shift and scale may be fitted with the
car) and their Jacobians (forward differences on the QSS, the KKT sensitivities of the OCP:
``olap.ocp.gradients.lap_sensitivity``)."""
from __future__ import annotations

import numpy as np

from ..errors import SolverError, VehicleError
from .alignment import path_distance
from .targets import KWH


FD_STEP = 1e-3  # relative forward-difference step of the QSS Jacobian


PENALTY = 1e3  # residual scale where the car cannot lap (a failed solve): the trust region shrinks


OCP_TOL = 1e-8  # the sensitivities read the active set off the solution: solve it tightly


# the alignment's unknowns fitted with the car, counted from the first alignment in these units
# (metres of shift, per mille of scale: of the order of the car's theta), within +-ALIGN_BOUND
ALIGN_UNITS = {"shift": 1.0, "scale": 1e-3}


ALIGN_STEP = 1e-3  # units: the forward-difference step of the alignment's columns (1 mm, 1e-6)


def car_at(vehicle, groups, p0, theta):
    """The car with each group's members at their starting values ``p0`` times the group's
    factor ``theta``."""
    values = {}
    for (name, members), t in zip(groups.items(), theta):
        for m in members:
            values[m] = p0[m] * float(t)
    return vehicle.with_params(values)


def _interp_matrix(xq, xp, closed):
    """Sparse linear-interpolation weights W with W @ f(xp) = np.interp(xq, xp, f)."""
    import scipy.sparse as sp

    xq = np.asarray(xq, float)
    j = np.clip(np.searchsorted(xp, xq, side="right") - 1, 0, len(xp) - 2)
    w = np.clip((xq - xp[j]) / (xp[j + 1] - xp[j]), 0.0, 1.0)
    rows = np.arange(len(xq))
    return sp.csr_matrix((np.concatenate([1 - w, w]), (np.concatenate([rows, rows]),
                                                      np.concatenate([j, j + 1]))),
                         shape=(len(xq), len(xp)))


class FitModel:
    """The simulated side: residuals of a lap and, for the OCP, their Jacobian."""

    def __init__(self, track, vehicle, groups, data, sigma, method, line, ipopt):
        self.track, self.vehicle, self.groups = track, vehicle, groups
        self.data, self.sigma, self.method, self.line = data, sigma, method, line
        self.ipopt = dict({"tol": OCP_TOL}, **(ipopt or {}))
        self.u0, self.k = 0.0, 1.0  # the alignment: sample place = (u0 + k u) mod 1 of the line
        self.n_car = len(groups)
        self.nuisance = ()  # the alignment's unknowns fitted with the car ("shift", "scale")
        self.base = (0.0, 1.0, 1.0)  # (u0, k, line length [m]) they are counted from
        self.p0 = {m: float(vehicle.get(m)) for ms in groups.values() for m in ms}
        self.ocp = None
        self.warm = None
        self.cache = {}
        self.nfev = 0
        self.failures = 0
        self._measured = None
        if method == "ocp":
            from ..ocp import LapOCP

            self.ocp = LapOCP(track, vehicle, line=line)

    # -------------------------------------------------------------- laps
    def lap(self, theta):
        theta = np.asarray(theta, float)[:self.n_car]
        key = tuple(np.round(theta, 15))
        if key in self.cache:
            return self.cache[key]
        self.nfev += 1
        try:
            car = car_at(self.vehicle, self.groups, self.p0, theta)
            if self.method == "qss":
                from ..qss import solve_qss

                lap = solve_qss(self.track, car)
            else:
                lap = self.ocp.solve(car, warm_start=self.warm, ipopt=self.ipopt)
                if lap.success and lap.solution is not None:
                    self.warm = lap
        except (VehicleError, SolverError) as exc:
            lap = exc
        if not isinstance(lap, Exception) and not lap.success:
            lap = SolverError(f"{lap.status}: {lap.message}")
        if len(self.cache) > 64:
            self.cache.clear()
        self.cache[key] = lap
        return lap

    # -------------------------------------------------------------- residuals
    def sim_values(self, lap):
        """kind -> simulated values at the measured points / figures, SI."""
        from ..lap.energy import energy

        d, out = self.data, {}
        if d.trace or d.corners:
            path = path_distance(lap)
            xq = self.positions(path)
            W = _interp_matrix(xq, path, lap.closed)
            for kind in d.trace:
                arr = lap.v if kind == "speed" else getattr(lap, kind)
                out[kind] = W @ np.asarray(arr, float)
            if d.corners:
                out["min_speeds"] = np.array([self._corner_min(lap, path, c)[0]
                                              for c in d.corners])
        if "time" in d.figures:
            out["time"] = np.array([lap.time])
        if "top_speed" in d.figures:
            out["top_speed"] = np.array([lap.top_speed])
        if "energy" in d.figures:
            out["energy"] = np.array([energy(lap, lap.vehicle).store_kwh * KWH])
        return out

    def align_to(self, alignment, nuisance=()):
        """Place the samples by ``alignment`` (``olap.calibration.alignment.Alignment``, forward),
        and fit the ``nuisance`` unknowns of it with the car: "shift" [m] and "scale" [per mille]
        from it (``ALIGN_UNITS``), the last entries of theta."""
        self.u0, self.k = float(alignment.u0), float(alignment.k)
        self.base = (self.u0, self.k, float(alignment.path_length))
        self.nuisance = tuple(nuisance)

    def set_nuisance(self, theta):
        """Place the samples by the alignment's unknowns of ``theta`` (its entries after the
        car's: ``nuisance``), counted from ``base``."""
        a = np.asarray(theta, float)[self.n_car:]
        u0, k, length = self.base
        for name, x in zip(self.nuisance, a):
            if name == "shift":
                u0 = self.base[0] + x * ALIGN_UNITS["shift"] / length
            else:
                k = self.base[1] * (1.0 + x * ALIGN_UNITS["scale"])
        self.u0, self.k = u0, k

    def _fraction(self, u):
        return np.mod(self.u0 + self.k * np.asarray(u, float), 1.0)

    def positions(self, path):
        """The samples' places along a lap's line of distances ``path`` [m] (the last: its
        length), by the current alignment."""
        return self._fraction(self.data.u) * path[-1]

    def _corner_min(self, lap, path, c):
        """(min speed, node index) of the simulated lap inside a measured corner window."""
        lo, hi = self._fraction(np.array(c[:2])) * path[-1]
        inside = (path >= lo) & (path <= hi) if lo <= hi else (path >= lo) | (path <= hi)
        idx = np.nonzero(inside)[0]
        if len(idx) == 0:
            idx = np.array([int(np.argmin(np.abs(path - lo)))])
        k = idx[int(np.argmin(lap.v[idx]))]
        return float(lap.v[k]), int(k)

    def measured_values(self):
        """kind -> the measured values the residuals are taken against, SI (fixed: made once)."""
        if self._measured is None:
            self._measured = self._measured_values()
        return self._measured

    def _measured_values(self):
        d, out = self.data, {}
        for kind, arr in d.trace.items():
            out[kind] = arr
        if d.corners:
            out["min_speeds"] = np.array([d.speed[np.argmin(np.abs(d.u - c[2]))]
                                          for c in d.corners])
        for kind, val in d.figures.items():
            out[kind] = np.array([val])
        return out

    def kinds(self):
        return list(self.data.trace) + (["min_speeds"] if self.data.corners else []) + \
            list(self.data.figures)

    def residual(self, theta):
        self.set_nuisance(theta)
        lap = self.lap(theta)
        meas = self.measured_values()
        if isinstance(lap, Exception):
            self.failures += 1
            n = sum(len(meas[k]) for k in self.kinds())
            return np.full(n, PENALTY)
        sim = self.sim_values(lap)
        return np.concatenate([(sim[k] - meas[k]) / self.sigma[k] for k in self.kinds()])

    # -------------------------------------------------------------- Jacobians
    def jacobian(self, theta):
        if self.method == "qss":
            return self._fd_jacobian(theta)
        self.set_nuisance(theta)
        lap = self.lap(theta)
        if isinstance(lap, Exception) or lap.solution is None:
            return self._fd_jacobian(theta)
        from ..ocp.gradients import lap_sensitivity

        members = [m for ms in self.groups.values() for m in ms]
        S = lap_sensitivity(lap, members)
        col = {m: i for i, m in enumerate(S.parameters)}
        d = self.data
        path = path_distance(lap)
        blocks = {}
        if d.trace:
            W = _interp_matrix(self.positions(path), path, lap.closed)
            for kind in d.trace:
                if kind != "speed":
                    return self._fd_jacobian(theta)  # ax, ay: no closed-form sensitivity here
                blocks[kind] = W @ S.dv
        if d.corners:
            rows = [S.dv[self._corner_min(lap, path, c)[1]] for c in d.corners]
            blocks["min_speeds"] = np.array(rows)
        if "time" in d.figures:
            blocks["time"] = S.dT[None, :]
        if "top_speed" in d.figures:
            blocks["top_speed"] = S.dv[int(np.argmax(lap.v))][None, :]
        if "energy" in d.figures:
            blocks["energy"] = S.dE[None, :]
        Jp = np.vstack([blocks[k] / self.sigma[k] for k in self.kinds()])  # d r / d p_member
        J = np.zeros((Jp.shape[0], len(theta)))
        for j, (name, ms) in enumerate(self.groups.items()):
            for m in ms:
                J[:, j] += Jp[:, col[m]] * self.p0[m]
        if self.nuisance:  # the alignment's columns: the same lap, the samples moved
            cols = range(self.n_car, len(theta))
            J[:, self.n_car:] = self._fd_jacobian(theta, self.residual(theta), cols)[:, self.n_car:]
        return J

    def _fd_jacobian(self, theta, r0=None, columns=None):
        """Forward differences: a FD_STEP relative step of the car's theta (a solve each), an
        ALIGN_STEP of the alignment's (the lap cached: an interpolation each)."""
        theta = np.asarray(theta, float)
        r0 = self.residual(theta) if r0 is None else r0
        J = np.zeros((len(r0), len(theta)))
        for j in range(len(theta)) if columns is None else columns:
            h = FD_STEP * max(abs(theta[j]), 1e-3) if j < self.n_car else ALIGN_STEP
            t = theta.copy()
            t[j] += h
            J[:, j] = (self.residual(t) - r0) / h
        self.set_nuisance(theta)
        return J
