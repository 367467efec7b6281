"""The style every figure shares: one colour per method (``METHOD_COLORS``, ``lap_colors``),
the legend labels of laps (``lap_label``), legends of the series that draw something, the
corners shaded and numbered, titles that fit the figure, and the figure's making and saving
(``new_figure``, ``finish``, ``save``: atomically, at ``DPI``)."""
from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.collections import Collection, PathCollection
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from ..lap import format_time
from ..util.fileio import atomic_path


KMH = 3.6
PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
# one colour per method, the same in every figure
METHOD_COLORS = {"qss": "tab:blue", "ocp fixed": "tab:orange", "ocp free": "tab:green",
                 "point mass": "tab:purple", "two-track": "tab:red", "measured": "black"}
PREFERRED = METHOD_COLORS  # the former name
# for laps no method claims: none of them is a method's colour
OTHER_COLORS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray", "goldenrod",
                "navy", "teal", "crimson", "darkslategray")
# how a label names a method (checked in this order, on the label in lower case with '-', '_'
# and ',' as spaces): the method and line first ("point mass, OCP, free line": "ocp free"),
# then the model (a label naming a model only: "two-track")
METHOD_KEYS = ((r"\bmeasured\b", "measured"), (r"\bocp (free|racing)\b", "ocp free"),
               (r"\bocp (fixed|centre|gps)\b", "ocp fixed"), (r"\bocp\b", "ocp fixed"),
               (r"\bqss\b", "qss"))
MODEL_KEYS = ((r"\bpoint ?mass\b", "point mass"), (r"\btwo ?track\b", "two-track"))
LABEL_KEYS = METHOD_KEYS + MODEL_KEYS
SPEED_CMAP = "turbo"
DPI = 120


# ---------------------------------------------------------------------- helpers
def as_list(laps):
    """``laps`` as a list (one lap: a list of it)."""
    if isinstance(laps, (list, tuple)):
        return list(laps)
    return [laps]


def lap_kind(lap) -> str:
    """A lap's kind for its colour: its method ("qss", "measured", ...), an OCP lap's with its
    line ("ocp fixed", "ocp free")."""
    method = getattr(lap, "method", "lap")
    if method == "ocp":
        info = getattr(lap, "info", None) or {}
        return f"ocp {info.get('line', 'fixed')}"
    return method


def lap_label(lap) -> str:
    """Legend label of a lap: what it is (``Lap.label``: model, method, line; a measured lap's
    name), its lap time, '(failed)' when unconverged."""
    kind = lap_kind(lap)
    if kind == "measured":
        name = getattr(lap, "name", "") or "measured"
    else:
        name = getattr(lap, "label", None) or kind.upper()
    t = getattr(lap, "time", None)
    label = f"{name} {format_time(t)}" if t is not None and np.isfinite(t) else name
    if getattr(lap, "success", True) is False:
        label += " (failed)"
    return label


def legend_labels(laps, labels):
    """The legend label of each lap: ``labels`` (one per lap), default ``lap_label``."""
    if labels is None:
        return [lap_label(lap) for lap in laps]
    labels = list(labels)
    if len(labels) != len(laps):
        raise ValueError(f"{len(labels)} labels for {len(laps)} laps")
    return [str(x) for x in labels]


def method_key(lap=None, label=None):
    """The key in ``METHOD_COLORS`` of a lap: "measured" for logged data, else the method a
    ``label`` names ("point mass", "two-track", "OCP free line ...", "QSS ..."), else the lap's
    own ("qss", "ocp fixed", "ocp free"); None when neither is a known method."""
    if lap is not None and lap_kind(lap) == "measured":
        return "measured"
    if label is not None:
        key = label_key(label, LABEL_KEYS)
        if key is not None:
            return key
    if lap is not None:
        kind = lap_kind(lap)
        return kind if kind in METHOD_COLORS else None
    return None


def label_key(label, keys):
    """The first key of ``keys`` ((pattern, key), ...) whose pattern ``label`` matches."""
    text = " ".join(re.sub(r"[-_,]", " ", str(label).lower()).split())
    for pattern, key in keys:
        if re.search(pattern, text):
            return key
    return None


def model_key(lap, label):
    """The model a lap's label (or its car) names, for figures of one method's laps of
    several models (``--compare-models``): "point mass", "two-track", else None."""
    if label is not None:
        key = label_key(label, MODEL_KEYS)
        if key is not None:
            return key
    model = getattr(getattr(lap, "vehicle", None), "model", None)
    return {"point_mass": "point mass", "two_track": "two-track"}.get(model)


def method_color(lap=None, label=None):
    """The colour of a lap's method (``method_key``) in every figure, None when it has none."""
    return METHOD_COLORS.get(method_key(lap, label))


def lap_colors(laps, labels=None, keys=None):
    """Each lap's colour: its method's (``method_key``, or ``keys``: one per lap), unless an
    earlier lap of the figure took it; then the next of ``OTHER_COLORS``. Laps of one method
    and of different models (``--compare-models``) take their models' colours."""
    laps = list(laps)
    labels = [None] * len(laps) if labels is None else list(labels)
    if keys is None:
        keys = [method_key(lap, label) for lap, label in zip(laps, labels)]
    keys = list(keys)
    models = [model_key(lap, label) for lap, label in zip(laps, labels)]
    if len(laps) > 1 and len(set(keys)) < len(keys) and None not in models \
            and len(set(models)) == len(models):  # one method, several models: by model
        keys = models
    used, out = set(), []
    for key in keys:
        c = METHOD_COLORS.get(key)
        if c is None or c in used:
            free = [x for x in OTHER_COLORS if x not in used]
            c = free[0] if free else OTHER_COLORS[len(out) % len(OTHER_COLORS)]
        used.add(c)
        out.append(c)
    return out


def track_of(laps):
    """The track of the first lap that carries one (None: none does)."""
    for lap in laps:
        tr = getattr(lap, "track", None)
        if tr is not None:
            return tr
    return None


def vehicle_of(laps, vehicle=None):
    """``vehicle``, else the car of the first lap that carries one (a ValueError: none)."""
    if vehicle is not None:
        return vehicle
    for lap in laps:
        veh = getattr(lap, "vehicle", None)
        if veh is not None:
            return veh
    raise ValueError("no vehicle: pass vehicle= (the laps carry none)")


def has_channel(lap, name):
    """Whether ``lap`` has the channel ``name`` at each of its points."""
    arr = getattr(lap, name, None)
    return arr is not None and len(np.atleast_1d(arr)) == len(lap.s)


def draws_data(artist) -> bool:
    """Whether a legend handle draws anything (a line with a finite point, a scatter with a
    point, a filled area, a bar)."""
    if isinstance(artist, Line2D):
        x = np.asarray(artist.get_xdata(), float)
        y = np.asarray(artist.get_ydata(), float)
        return bool(np.any(np.isfinite(x) & np.isfinite(y)))
    if isinstance(artist, PathCollection):
        return len(artist.get_offsets()) > 0
    if isinstance(artist, Collection):
        return len(artist.get_paths()) > 0
    if isinstance(artist, BarContainer):
        return len(artist.patches) > 0
    return True


def legend_entries(axes):
    """(handles, labels) of the labelled artists of ``axes`` that draw something, each label
    once."""
    handles, labels, seen = [], [], set()
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab in seen or not draws_data(h):
                continue
            seen.add(lab)
            handles.append(h)
            labels.append(lab)
    return handles, labels


def legend(where, axes=None, **kw):
    """A legend on ``where`` (an axes or the figure) of the series of ``axes`` (default
    ``where``) that have data: none when there is no such series."""
    axes = [where] if axes is None else list(axes)
    handles, labels = legend_entries(axes)
    if not handles:
        return None
    return where.legend(handles, labels, **kw)


def corner_marks(ax, track, text=True, fontsize=8):
    """Shade each corner (entry to exit) and write its number at the top of the axes."""
    if track is None:
        return []
    corners = track.corners()
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    last, row = -np.inf, 0
    for number, s0, apex, s1, _ in corners:
        ax.axvspan(s0, s1, color="0.5", alpha=0.08, lw=0, zorder=0)
        if text:
            row = 1 - row if apex - last < 0.025 * track.length else 0
            last = apex
            ax.text(apex, 0.97 - 0.07 * row, f"T{number}", transform=trans, ha="center",
                    va="top", fontsize=fontsize, color="0.3", fontweight="bold")
    return corners


def side_colorbar(fig, ax, mappable):
    """A colourbar in an inset just right of ``ax``: it follows the axes box after an equal
    aspect has shrunk it (a layout-managed colourbar would stay at the original box's edge)."""
    cax = ax.inset_axes([1.03, 0.08, 0.035, 0.84])
    return fig.colorbar(mappable, cax=cax)


def titles(fig):
    """The titles of ``fig`` that have a text: its axes' titles and its suptitle."""
    out = [t for ax in fig.axes for t in (ax.title,) if t.get_text()]
    sup = getattr(fig, "_suptitle", None)
    if sup is not None and sup.get_text():
        out.append(sup)
    return out


def fit_titles(fig, pad_px=4.0):
    """Wrap, and if need be shrink, every title (axes titles and the suptitle) that does not fit
    in the figure: a title is centred on its axes, so the room is twice the distance from that
    centre to the nearer figure edge. The text is broken after ': ' (a track's name) first,
    then between words."""
    for _ in range(4):
        fig.draw_without_rendering()
        fb = fig.bbox
        bad = []
        for t in titles(fig):
            bb = t.get_window_extent()
            if bb.x0 < fb.x0 + pad_px - 0.5 or bb.x1 > fb.x1 - pad_px + 0.5 \
                    or bb.y1 > fb.y1 + 0.5:
                bad.append((t, bb))
        if not bad:
            return fig
        for t, bb in bad:
            centre = 0.5 * (bb.x0 + bb.x1)
            room = 2.0 * min(centre - fb.x0, fb.x1 - centre) - 2.0 * pad_px
            text = t.get_text()
            lines = text.split("\n")
            longest = max(len(x) for x in lines)
            if bb.width > 0 and room > 0 and len(lines) < 3:
                chars = max(12, int(longest * room / bb.width * 0.97))
                head, sep, tail = text.replace("\n", " ").partition(": ")
                if sep and len(head) + 1 <= chars and "\n" not in text:
                    parts = [head + ":"] + textwrap.wrap(tail, chars)
                else:
                    parts = textwrap.wrap(text.replace("\n", " "), chars)
                t.set_text("\n".join(parts))
            else:
                t.set_fontsize(t.get_fontsize() * max(0.6, room / max(bb.width, 1.0)))
    return fig


def finish(fig):
    """``fig`` with a constrained layout (unless it has a layout of its own) and titles that fit
    (``fit_titles``)."""
    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")
    return fit_titles(fig)


def new_figure(figsize):
    """A new Figure of ``figsize`` [in] at ``DPI`` (never pyplot's)."""
    return Figure(figsize=figsize, dpi=DPI)


def finite_laps(laps, labels):
    """(laps, labels) of the laps whose speeds are all finite (not a failed solve's)."""
    keep = [k for k, lap in enumerate(laps) if np.all(np.isfinite(np.asarray(lap.v, float)))]
    return [laps[k] for k in keep], [labels[k] for k in keep]


# ---------------------------------------------------------------------- all at once
def save(fig, path: Path) -> Path:
    """``fig`` written atomically to ``path`` (its format from the suffix, at ``DPI``)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=DPI)
    return path
