"""The NLP's decision variables by name: where each lives in x, what a segment sees of them, and
the segment's data. Every index array is computed here, once (``Layout``); the transcription
reads its variables by name (``z0.v``, ``z1.a``, ``u.fd``), never by offset.

x holds, per node k, its scaled state z_k and, per segment k (from node k to node k + 1; on a
closed lap the last segment ends at node 0), its scaled controls u_k; with planning, u_k ends
with q_k, the running sum, and one more variable q_init (= 0) closes x. A segment's local
vector is y = (z0, z1, u, [q_prev]).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..lap import segment_grade
from ..vehicle import G

V_SCALE = 50.0  # m/s: the speed variables are v / V_SCALE

FREE_LINE = ("n", "xi", "ay")  # a free line's node state besides v: n [m], xi [rad], ay / g
SCALES = {"v": V_SCALE, "n": 1.0, "xi": 1.0, "ay": G}  # any other variable: a force / (m g)
# with regeneration the braking force fb = fbm + fr [N]: its mechanical (friction brake) share
# fbm and its regenerative share fr, both >= 0, so that fr <= fb is two bounds, not a row (the
# row's slack and multiplier cost IPOPT iterations: Spa 2 m, electric prototype, the Pareto
# front's four budgets in two chains 124 -> 113 iterations, the same laps)
BRAKE_SHARES = ("fbm", "fr")
# a planning NLP of a car whose dynamics leave the tyres' cornering drag D to the energy (a
# quasi-static car: ``cornering_drag_in_dynamics`` False): the hub force fh >= 0,
# fh >= fd - fb + D [N], whose work the energy row counts (an epigraph: where the row binds or
# is minimised fh = max(F + D, 0), the hub force of olap.lap.energy; a max() in the row
# instead made IPOPT degenerate). Its tyres' slip is a smooth function of fh in the row.
HUB = ("fh",)
DATA = ("kappa0", "kappa1", "grade", "ds", "nseg", "ds_ref")  # a segment's data d, in order


class Vars(Mapping):
    """Named values (CasADi expressions or arrays), read as ``z.v`` or ``z["v"]``."""

    __slots__ = ("_values",)

    def __init__(self, values):
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __repr__(self):
        return f"Vars({', '.join(self._values)})"


@dataclass(frozen=True)
class Local:
    """A segment's local variables by name: its start node z0, its end node z1 (both
    ``Layout.node``), its controls u (``Layout.segment``) and, with planning, the previous
    segment's running sum q_prev (else None)."""

    z0: Vars
    z1: Vars
    u: Vars
    q_prev: object = None
    x_prev: Vars = field(default_factory=lambda: Vars({}))  # the powertrain states at the segment's start (``Layout.states``)


@dataclass(frozen=True)
class Layout:
    """Where every decision variable of the NLP lives in x.

    node: the names of a node's variables, in order ("v", a free line's n, xi, ay, then the
    car's own, ``vehicle.ocp_node_variables``); control: a segment's controls ("fd", the
    braking force "fb", the car's own, ``vehicle.ocp_segment_variables``; with regeneration
    the braking force in two shares, ``BRAKE_SHARES``: "fbm" then, after the car's own,
    "fr"); planning:
    whether each segment also carries q (the running sum of its energy or time) and x ends
    with q_init; nseg: segments; closed: a lap (the last segment ends at node 0) or a sprint
    (nseg + 1 nodes); own_scales: (name, scale) of the car's variables that are not forces
    (``vehicle.ocp_scales``); net: the segments carry no force variables, their net force is
    the one the dynamics ask (control holds only the car's own).
    """

    node: tuple
    control: tuple
    planning: bool
    nseg: int
    closed: bool
    own_scales: tuple = ()

    # A fixed-line minimum-time problem of a car whose tangential force is fd - fb and whose rows
    # bound the drive and braking forces from above (``vehicle.ocp_net_force``: the quasi-static
    # cars) needs no force variables: the segment's net force F = fd - fb is the one its
    # dynamics ask (eq. 1 solved for F) and its rows bound F (as fd) and -F (as fb), so the
    # dynamics are no row. The same feasible speeds (a drive and a braking force at once never
    # widens what F can be) and the same laps (bench/robustness.py's 50 fixed-line runs of
    # either car within 4e-7); the KKT system loses 3 rows and columns a node and gains 2 (the
    # point mass's |F| within its grip is two rows): point mass 11 -> 10, two-track 20 -> 17.
    # Spa 2 m, 310 kW LMP3, callgrind, IPOPT's call: two-track 355 -> 282 M instructions an
    # iteration, the point mass the same (its factorisation fills more: 96 -> 104 M, its
    # back-solves less). On a free line F depends on both nodes' n and xi (through sigma), so
    # each of its rows couples the whole segment: more work an iteration (point mass 380 -> 399
    # M, two-track 611 -> 622 M), and it keeps fd and fb, as planning does (the store energy
    # takes the drive force, fd >= max(F, 0)).
    net: bool = False
    # the powertrain's states (``vehicle.powertrain_states()``: SOC, temperatures), carried
    # like the running sum q: each segment holds its end value, x ends with their values at
    # the first node ("<name>_init"), so a closed lap's states are not periodic
    states: tuple = ()

    @classmethod
    def of(cls, vehicle, line, planning, regen, nseg, closed) -> "Layout":
        """The layout of a problem: the line's node state, the car's node variables, the
        controls (``regen``: the regenerative share fr of the braking force; a fixed-line
        minimum-time problem of a car with ``ocp_net_force``: no force variables, ``net``)."""
        node = ("v",) + (FREE_LINE if line == "free" else ()) + \
            tuple(vehicle.ocp_node_variables(line))
        group = vehicle.powertrain_states()
        states = () if group is None else tuple(group.names)
        net = planning is None and line == "fixed" and bool(vehicle.ocp_net_force) and \
            not states  # the states take the drive force fd
        forces = () if net else ("fd", "fbm" if regen else "fb")
        if planning is not None and not net and not vehicle.cornering_drag_in_dynamics:
            forces = forces + HUB  # the hub force the energy row counts (``HUB``)
        control = forces + tuple(vehicle.ocp_segment_variables(line)) + \
            tuple(vehicle.powertrain.controls) + ("fr",) * bool(regen)  # (a hybrid's "fe")
        scales = tuple(vehicle.ocp_scales(line).items()) + \
            tuple((k, group.scale(k)) for k in states)
        return cls(node=node, control=control, planning=planning is not None, nseg=int(nseg),
                   closed=bool(closed), own_scales=scales, net=net, states=states)

    def scale(self, name, mg):
        """The scale of variable ``name`` (x holds value / scale): SCALES, the car's own
        (``own_scales``), else a force's m g [N]."""
        if name in SCALES:
            return SCALES[name]
        return dict(self.own_scales).get(name, mg)

    # ------------------------------------------------------------------ sizes
    @property
    def segment(self) -> tuple:
        """A segment's own variables in x, in order: its controls, q with planning, then the
        powertrain states at its end."""
        return self.control + ("q",) * self.planning + self.states

    @property
    def nz(self) -> int:
        return len(self.node)

    @property
    def nu(self) -> int:
        return len(self.segment)

    @property
    def M(self) -> int:
        """Nodes with variables (a closed lap's last node is its first)."""
        return self.nseg if self.closed else self.nseg + 1

    @property
    def nx(self) -> int:
        return (self.nz + self.nu) * self.nseg + (0 if self.closed else self.nz) + \
            self.planning + len(self.states)

    @property
    def ny(self) -> int:
        """Size of a segment's local vector y = (z0, z1, u, [q_prev], [the states' previous
        values])."""
        return 2 * self.nz + self.nu + self.planning + len(self.states)

    # ------------------------------------------------------------------ where in x
    @cached_property
    def index(self) -> dict:
        """name -> index array into x: node variables over the M nodes, segment variables over
        the segments, "q_init" the one variable before the first segment's q, "<state>_init"
        each powertrain state's at the first node (x's last variables)."""
        block = self.nz + self.nu
        node0 = np.arange(self.M) * block
        seg0 = np.arange(self.nseg) * block + self.nz
        out = {name: node0 + k for k, name in enumerate(self.node)}
        out.update({name: seg0 + j for j, name in enumerate(self.segment)})
        if self.planning:
            out["q_init"] = np.array([self.nx - 1 - len(self.states)])
        for k, name in enumerate(self.states):
            out[f"{name}_init"] = np.array([self.nx - len(self.states) + k])
        return out

    def __getitem__(self, name) -> np.ndarray:
        return self.index[name]

    def __contains__(self, name) -> bool:
        return name in self.index

    @cached_property
    def local(self) -> np.ndarray:
        """(nseg, ny): where each segment's local variables y live in x."""
        k = np.arange(self.nseg)
        block = self.nz + self.nu
        start, end = k * block, ((k + 1) % self.M) * block
        cols = [start[:, None] + np.arange(self.nz), end[:, None] + np.arange(self.nz),
                start[:, None] + self.nz + np.arange(self.nu)]
        if self.planning:
            cols.append(np.concatenate([self.index["q_init"], self.index["q"][:-1]])[:, None])
        for name in self.states:
            cols.append(np.concatenate([self.index[f"{name}_init"],
                                        self.index[name][:-1]])[:, None])
        return np.concatenate(cols, axis=1)

    def state_nodes(self, x, name) -> np.ndarray:
        """The powertrain state ``name`` at every point of the lap (nseg + 1): its first
        node's value, then each segment's end value, in the state's units."""
        return np.concatenate([x[self.index[f"{name}_init"]], x[self.index[name]]])

    def unpack(self, y) -> Local:
        """The local vector y of a segment (an SX symbol of size ny) by name."""
        nz, nu = self.nz, self.nu
        base = 2 * nz + nu + self.planning
        return Local(z0=Vars({n: y[k] for k, n in enumerate(self.node)}),
                     z1=Vars({n: y[nz + k] for k, n in enumerate(self.node)}),
                     u=Vars({n: y[2 * nz + j] for j, n in enumerate(self.segment)}),
                     q_prev=y[2 * nz + nu] if self.planning else None,
                     x_prev=Vars({n: y[base + k] for k, n in enumerate(self.states)}))


def data_names(road: bool = False) -> tuple:
    """The names of a segment's data d, in order: ``DATA``, and on a 3D road (``road``) the
    road-frame terms of its nodes (``olap.ocp.road_frame.ROAD_DATA``)."""
    from .road_frame import ROAD_DATA

    return DATA + ROAD_DATA if road else DATA


def segment_data(track) -> np.ndarray:
    """(len(data_names), nseg) data of the segments: their nodes' curvatures kappa0, kappa1
    [1/m], grade [rad], length ds [m], the number of segments nseg, and the nominal step ds_ref
    = track.ds [m] (length / nseg, the unit of the time and energy terms); on a 3D road
    (``track.is_3d``) then its nodes' road-frame terms (``olap.ocp.road_frame.road_data``)."""
    nseg = track.n_segments
    data = np.vstack([track.kappa[:nseg], track.kappa[1:nseg + 1], segment_grade(track),
                      np.diff(track.s), np.full(nseg, float(nseg)), np.full(nseg, track.ds)])
    if not getattr(track, "is_3d", False):
        return data
    from .road_frame import road_data

    return np.vstack([data, road_data(track, nseg)])
