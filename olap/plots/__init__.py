"""Figures of laps, vehicles and energy (matplotlib), in the style of the seed paper's figures.

Every function builds and returns a :class:`matplotlib.figure.Figure` of its own, never touching
pyplot's global state, so it is safe on a headless machine (Agg), in threads and in notebooks
(the figure displays as the cell's value, after ``%matplotlib inline``). Nothing here calls
``show()``. ``write_figures`` saves the standard set as PNGs, each atomically;
``write_validation_figures`` the comparison of simulated laps with a measured one.

Laps are :class:`olap.Lap` results or :class:`olap.measured.MeasuredLap` logged data; anything
with ``s`` [m] and ``v`` [m/s] arrays (and ``ax``/``ay``/``t`` where a figure needs them) works.
Plots use km/h for speeds, g for accelerations, m for distances, N for forces and kWh for
energies.

Colours: each method has one colour in every figure (``METHOD_COLORS``: QSS, OCP fixed line,
OCP free line, point mass, two-track, measured), found from the lap's label when it names one
(``labels=("point mass", "two-track")``), else from the lap's method (``method_key``). Laps no
method claims, or a second lap of a method already drawn, take the next of ``OTHER_COLORS``.

The figures by family: ``laps`` (profiles, accelerations, aerodynamic forces, time delta, the
track map, ``write_figures``), ``gg`` (g-g diagrams and the g-g-v surface), ``energy`` (the
energy split), ``validation`` (a measured lap, a fit), ``stint`` (a stint's plan and its files),
``analyses`` (the sensitivities' tornado, the Pareto front); ``style`` the colours, labels,
legends and saving they share.
"""
from .analyses import pareto_figure, tornado_figure, write_pareto, write_tornado
from .energy import TERM_NAMES, energy_balance, energy_split
from .gg import gg_compare, gg_diagram, gg_envelope, gg_speeds, ggv_grid, ggv_surface
from .laps import accel_traces, aero_traces, speed_profile, time_delta, track_map, write_figures
from .states import states_figure
from .stint import stint_figure, write_stint
from .style import (DPI, KMH, METHOD_COLORS, OTHER_COLORS, PALETTE, PREFERRED, SPEED_CMAP,
                    draws_data, lap_colors, lap_label, method_color, method_key)
from .validation import fit_figure, validation_figure, write_fit_figure, write_validation_figures

__all__ = ["speed_profile", "track_map", "gg_diagram", "gg_compare", "gg_envelope", "gg_speeds",
           "ggv_grid", "ggv_surface", "accel_traces", "aero_traces", "energy_split", "energy_balance",
           "time_delta", "validation_figure", "write_figures", "write_validation_figures",
           "lap_label", "lap_colors", "method_key", "method_color", "METHOD_COLORS",
           "stint_figure", "write_stint", "fit_figure", "write_fit_figure", "tornado_figure",
           "write_tornado", "pareto_figure", "write_pareto", "DPI", "KMH", "OTHER_COLORS",
           "PALETTE", "PREFERRED", "SPEED_CMAP", "TERM_NAMES", "draws_data", "states_figure"]
