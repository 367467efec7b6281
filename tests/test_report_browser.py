"""The lap report in a real browser: Debian's headless Chromium driven by Playwright opens the
report of the default problem (olap solve --method both --line free --report), offline (every
request but the file itself is refused, and there must be none), and checks that it loads with
no JavaScript error, that the map and the traces draw (non-blank screenshot regions) and that
the distance cursor is linked: the mouse on the speed trace moves the markers on the map and
on the g-g diagram to that distance, and the line on every trace; on the map it moves them to
the nearest point. The screenshot is kept beside the report, in the run's temporary folder
(pytest's basetemp, ``browser*/report_default.png``).

Skipped (with the reason) only when no browser can be had; under CI (CI=true) a missing
browser is a failure: .ci/run installs Chromium and Playwright."""
from __future__ import annotations

import io
import os
import shutil

import numpy as np
import pytest

from olap.cli import main

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"]
SCREENSHOT = "report_default.png"  # kept in the report's folder (a tmp_path_factory folder)
# how long the page may take to draw before the test calls it a hang (not a speed limit: a loaded
# machine can take many seconds)
HANG_GUARD_MS = 600_000


def _chromium() -> str | None:
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _need(what: str):
    if os.environ.get("CI"):
        pytest.fail(f"CI must run the browser test: {what} (see .ci/run)")
    pytest.skip(what)


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need("playwright is not installed (pip install playwright)")
    try:
        import bokeh  # noqa: F401
    except ImportError:
        _need("the report extra is not installed (pip install 'olap[report]')")
    exe = _chromium()
    if exe is None:
        _need("no Chromium (apt-get install chromium)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def default_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser")
    assert main(["solve", "--method", "both", "--line", "free", "--out", str(out), "--report",
                 str(out / "lap.html"), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def page(browser, default_report):
    """The report loaded offline, with the console errors and the refused requests."""
    pg = browser.new_page(viewport={"width": 1250, "height": 1000})
    errors, refused = [], []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda exc: errors.append(str(exc)))

    def route(r):
        if r.request.url.startswith(("file:", "data:", "blob:")):
            r.continue_()
        else:
            refused.append(r.request.url)
            r.abort()

    pg.route("**/*", route)
    pg.goto((default_report / "lap.html").as_uri())
    pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                         "['map', 'speed', 'gg'].every(n => Bokeh.index.find_one("
                         "Bokeh.documents[0].get_model_by_name(n)))", timeout=HANG_GUARD_MS)
    pg.wait_for_timeout(500)  # the last paint
    pg.errors, pg.refused = errors, refused
    yield pg
    pg.close()


def _box(pg, name) -> dict:
    """The plot frame of model ``name`` in page (viewport) pixels."""
    return pg.evaluate("""(name) => {
        const v = Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name(name));
        const r = v.el.getBoundingClientRect(), f = v.frame.bbox;
        return {left: r.left + f.left, top: r.top + f.top, width: f.width, height: f.height};
    }""", name)


def _model(pg, name, attr="data"):
    return pg.evaluate("([n, a]) => { const m = Bokeh.documents[0].get_model_by_name(n); "
                       "const v = m[a]; return (a === 'data') ? Object.fromEntries("
                       "Object.entries(v).map(([k, x]) => [k, Array.from(x)])) : v; }",
                       [name, attr])


def test_loads_offline_without_errors(page):
    assert page.errors == []
    assert page.refused == []  # self-contained: not one request to the network


def test_plots_render(page, default_report):
    from PIL import Image

    # the kept screenshot shows the cursor: the mouse on the speed trace, 40 % of the way
    page.evaluate("() => Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name('speed'))"
                  ".el.scrollIntoView()")
    b = _box(page, "speed")
    page.mouse.move(b["left"] + 0.4 * b["width"] - 4, b["top"] + 0.5 * b["height"])
    page.mouse.move(b["left"] + 0.4 * b["width"], b["top"] + 0.5 * b["height"])
    page.wait_for_timeout(200)
    page.evaluate("() => window.scrollTo(0, 0)")
    page.screenshot(path=str(default_report / SCREENSHOT), full_page=True)
    for name in ("map", "speed", "gg"):
        page.evaluate("(n) => Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name(n))"
                      ".el.scrollIntoView()", name)
        b = _box(page, name)
        shot = Image.open(io.BytesIO(page.screenshot())).convert("RGB")
        crop = np.asarray(shot.crop((int(b["left"]), int(b["top"]), int(b["left"] + b["width"]),
                                     int(b["top"] + b["height"]))), dtype=int)
        ink = np.any(np.abs(crop - 255) > 40, axis=2).mean()  # not (near) white
        colours = len(np.unique(crop.reshape(-1, 3) // 16, axis=0))
        # a drawn plot: lines over a few % of its frame, in several colours (an empty frame
        # is white with a light grid: under 1 % and a handful of shades)
        assert ink > 0.02, (name, ink)
        assert colours > 8, (name, colours)


def test_cursor_on_the_speed_trace_moves_every_marker(page, default_report):
    from olap.report import read_lap_csv

    ref = read_lap_csv(default_report / "lap_qss.csv")
    page.evaluate("() => Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name('speed'))"
                  ".el.scrollIntoView()")
    seen = []
    for frac in (0.3, 0.7):
        b = _box(page, "speed")
        px, py = b["left"] + frac * b["width"], b["top"] + 0.5 * b["height"]
        page.mouse.move(px - 5, py)
        page.mouse.move(px, py)
        page.wait_for_timeout(200)
        # the distance under the mouse, by the plot's own scale
        s = page.evaluate("([x]) => { const v = Bokeh.index.find_one(Bokeh.documents[0]"
                          ".get_model_by_name('speed')); return v.frame.x_scale.invert("
                          "x - v.el.getBoundingClientRect().left); }", [px])
        cur = _model(page, "cursor_0")
        i = int(np.argmin(np.abs(ref.s - s)))  # the reference lap's node nearest s
        # float32 in the page: 1e-7 relative, 1e-3 m on coordinates of a few km
        assert cur["s"][0] == pytest.approx(ref.s[i], abs=1e-2)
        assert cur["x"][0] == pytest.approx(ref.x[i], abs=1e-2)
        assert cur["y"][0] == pytest.approx(ref.y[i], abs=1e-2)
        ocp = _model(page, "cursor_1")  # the other lap's marker: at the same distance
        assert ocp["s"][0] == pytest.approx(s, abs=2.5)  # within a node (ds = 2 m)
        px_m = page.evaluate("() => { const v = Bokeh.index.find_one(Bokeh.documents[0]"
                             ".get_model_by_name('speed')); return Math.abs(v.frame.x_scale"
                             ".invert(1) - v.frame.x_scale.invert(0)); }")  # m per pixel
        for trace in ("speed", "delta", "ax", "ay", "forces", "energy"):
            # the event's distance: the mouse's, to a hundredth of a pixel (sub-pixel offsets)
            assert _model(page, f"span_{trace}", "location") == pytest.approx(s, abs=0.01 * px_m)
        assert "cursor at" in _model(page, "readout", "text")
        seen.append((cur["x"][0], cur["y"][0]))
    assert np.hypot(seen[1][0] - seen[0][0], seen[1][1] - seen[0][1]) > 50.0  # it moved


def test_cursor_on_the_map_picks_the_nearest_point(page, default_report):
    from olap.report import read_lap_csv

    ref = read_lap_csv(default_report / "lap_qss.csv")
    page.evaluate("() => window.scrollTo(0, 0)")
    i = len(ref.s) // 3
    b = _box(page, "map")
    px, py = page.evaluate("([x, y]) => { const v = Bokeh.index.find_one(Bokeh.documents[0]"
                           ".get_model_by_name('map')); const r = v.el.getBoundingClientRect();"
                           " return [r.left + v.frame.x_scale.compute(x), r.top + "
                           "v.frame.y_scale.compute(y)]; }", [float(ref.x[i]), float(ref.y[i])])
    assert b["left"] <= px <= b["left"] + b["width"] and b["top"] <= py <= b["top"] + b["height"]
    page.mouse.move(px + 3, py + 3)
    page.mouse.move(px, py)
    page.wait_for_timeout(200)
    cur = _model(page, "cursor_0")
    # the mouse is within a pixel of node i: the nearest node is i or a neighbour (a pixel
    # of this map is ~7 m, nodes are 2 m apart) - unless the track passes there twice
    assert cur["s"][0] == pytest.approx(ref.s[i], abs=25.0)
    assert _model(page, "span_speed", "location") == pytest.approx(cur["s"][0], abs=1e-6)


def test_map_colour_follows_the_chosen_channel(page):
    before = _model(page, "map_colour")["c"]
    page.evaluate("() => { const s = Bokeh.documents[0].get_model_by_name('map_channel'); "
                  "s.value = s.options.find(o => o.startsWith('lateral')); }")
    page.wait_for_timeout(200)
    after = _model(page, "map_colour")["c"]
    assert len(after) == len(before) and min(after) < -0.5 < 0.5 < max(after)  # ay in g
    assert max(before) > 100  # it was the speed in km/h


def test_the_readout_never_moves_the_traces(browser, default_report):
    """Its space is reserved: the first hover fills the readout in, the traces below stay
    where they were (they had moved ~50 px down under the mouse). A fresh page: its first
    hover. The viewport holds the summary table (with the energy balance's rows) and the
    speed trace, so that the mouse reaches it without a scroll."""
    pg = browser.new_page(viewport={"width": 1250, "height": 1600})
    try:
        pg.goto((default_report / "lap.html").as_uri())
        pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                             "Bokeh.index.find_one(Bokeh.documents[0].get_model_by_name("
                             "'speed'))", timeout=30000)
        pg.wait_for_timeout(500)

        def top(name):  # the plot's top on the page (not the viewport)
            return pg.evaluate("(n) => Bokeh.index.find_one(Bokeh.documents[0]"
                               ".get_model_by_name(n)).el.getBoundingClientRect().top + "
                               "window.scrollY", name)

        before = {n: top(n) for n in ("speed", "delta", "rpm")}
        assert "cursor at" not in _model(pg, "readout", "text")
        b = _box(pg, "speed")
        pg.mouse.move(b["left"] + 0.4 * b["width"] - 4, b["top"] + 0.5 * b["height"])
        pg.mouse.move(b["left"] + 0.4 * b["width"], b["top"] + 0.5 * b["height"])
        pg.wait_for_timeout(300)
        assert "cursor at" in _model(pg, "readout", "text")  # it filled in
        after = {n: top(n) for n in before}
        assert after == pytest.approx(before, abs=0.5)
    finally:
        pg.close()
