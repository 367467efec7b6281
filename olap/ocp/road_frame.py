"""The OCP on a 3D road (``olap.track.road``): the road-frame terms of a segment as CasADi
expressions, built once per problem shape like the rest of the transcription.

A 3D track's segments carry, besides ``layout.DATA``, the road-frame terms of their two nodes
(``ROAD_DATA``: gravity in the road frame gx, gy, gz [m/s^2], the normal curvature kappa_n,
the torsion tau [1/m] and its rate [1/m^2], ``olap.track.road.node_road``). Each node of the
segment then gets (``node_terms``, the formulas of ``olap.track.road.path_terms``):

* ``gz``: the apparent vertical acceleration g cos theta cos phi + v^2 kappa_n on the centre
  line (on a free line the normal curvature of the ribbon along the path at its offset n and
  heading error xi) [m/s^2]: the car's normal load is m gz plus its downforce;
* ``ay_tyre``: the lateral acceleration the tyres hold, ay + g cos theta sin phi on the
  centre line (banking's lateral gravity; on a free line gravity's component across the
  path) [m/s^2];
* ``gx``: gravity's component along the path [m/s^2] (g sin theta on the centre line): a
  free line's segment grade is the mean of its nodes' asin(gx / g) (``segment_grade``); the
  fixed line keeps the track's segment grade (the QSS's, ``olap.lap.segment_grade``).

On a flat track (``track.is_3d`` false) nothing here is used: the nodes' gz is the number G
and ay_tyre is ay itself, so the car's rows are the same expressions as before the 3D road
(the NLP bit for bit). The car reads gz and ay_tyre in its rows (``vehicle.ocp_path_rows``;
a car whose rows do is ``road_frame``); the solvers never ask which car it is.
"""
from __future__ import annotations

import numpy as np

from ..track.road import ROAD_NODE, node_road, path_terms
from ..vehicle import G

ROAD_DATA = tuple(f"{k}{i}" for i in (0, 1) for k in ROAD_NODE)  # a 3D segment's extra data


def road_data(track, nseg: int) -> np.ndarray:
    """(len(ROAD_DATA), nseg): the road-frame terms (``olap.track.road.node_road``) of each
    segment's start node, then of its end node."""
    road = node_road(track, G)
    rows = [road[k][:nseg] for k in ROAD_NODE] + [road[k][1:nseg + 1] for k in ROAD_NODE]
    return np.vstack(rows)


def node_terms(data, i: int, node: dict, line: str) -> dict:
    """{gz, ay_tyre, gx} [m/s^2] of node ``i`` (0 the segment's start, 1 its end) of a segment
    whose data ``data`` (a ``Vars``) has ROAD_DATA, for its node quantities ``node`` (v, w, ay,
    kappa and, on a free line, n, xi): ``olap.track.road.path_terms`` at the node's offset and
    heading error (on the fixed line n = 0, xi = 0: gz + w kappa_n, gy, gx)."""
    import casadi as ca

    road = {k: data[f"{k}{i}"] for k in ROAD_NODE}
    if line == "free":
        gz, gy, gx = path_terms(road, node["kappa"], node["w"], node["n"], ca.cos(node["xi"]),
                                ca.sin(node["xi"]))
    else:
        gz, gy, gx = road["gz"] + node["w"] * road["kappa_n"], road["gy"], road["gx"]
    return {"gz": gz, "ay_tyre": node["ay"] + gy, "gx": gx}


def segment_grade(node0, node1):
    """A free line's segment grade on a 3D road [rad]: the mean of its nodes' path slopes
    asin(gx / g) (``olap.lap.path_grades`` of the lap, the same)."""
    import casadi as ca

    return 0.5 * (ca.asin(node0.gx / G) + ca.asin(node1.gx / G))
