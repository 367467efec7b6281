"""The track catalogue (olap.tracks): the registry, and the real download path (pooch) against
a local HTTP server on 127.0.0.1 that serves a temporary mirror of ../shared/tracks in the
upstream layout ({repository}/{commit}/{path}); a corrupt file, an interrupted download, no
server at all, a pre-seeded cache; the CLI (`olap tracks`, `olap solve --track NAME`) and
problem files with [track] catalogue = NAME."""
from __future__ import annotations

import contextlib
import hashlib
import http.server
import os
import shutil
import socket
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import numpy as np
import pytest

from olap import tracks
from olap.cli import main
from olap.errors import OlapError, ProblemError
from olap.problem import Problem

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "tracks"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/tracks is absent")

# where each source's files are in ../shared/tracks (the same bytes as upstream: the registry's
# digests were computed from the files at the pinned commits, and match these)
SHARED_LAYOUT = {
    "racetrack-database": {"tracks/": "", "LICENSE": "LICENSE"},
    "global-racetrajectory-optimization": {"inputs/tracks/": "extra/", "LICENSE": "LICENSE"},
    "f1-circuits": {"circuits/": "geojson/", "LICENSE.md": "geojson/LICENSE.md"},
    "fastest-lap": {"LICENSE": "fastest-lap/LICENSE"},  # its tracks: fastest-lap/<file name>
}


def shared_file(entry_source: str, path: str) -> Path:
    """The file of ../shared/tracks that holds a source's ``path``."""
    if entry_source == "fastest-lap" and path.startswith("database/tracks/"):
        return SHARED / "fastest-lap" / Path(path).name
    for prefix, local in SHARED_LAYOUT[entry_source].items():
        if path == prefix:
            return SHARED / local
        if prefix.endswith("/") and path.startswith(prefix):
            return SHARED / (local + path[len(prefix):])
    raise KeyError(path)


def build_mirror(root: Path, names=None) -> Path:
    """A mirror of the catalogue's files (``names``: those tracks only) in the upstream layout
    {repository}/{commit}/{path}, copied from ../shared/tracks."""
    for name in names or tracks.names():
        e = tracks.entry(name)
        for path in (e.path, e.source.licence_file):
            dest = root / e.source.repository / e.source.commit / path
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shared_file(e.source.key, path), dest)
    return root


class _Handler(http.server.SimpleHTTPRequestHandler):
    """Serves the mirror; ``server.mode``: "ok", "corrupt" (one byte changed), "truncate"
    (the full Content-Length announced, half the body sent, then the connection closed),
    "truncate_once" (truncate the first request, then ok)."""

    def do_GET(self):  # noqa: N802 (http.server's name)
        srv = self.server
        srv.requests.append(self.path)
        target = Path(self.translate_path(self.path))
        if not target.is_file():
            self.send_error(404)
            return
        body = target.read_bytes()
        mode = srv.mode
        if mode == "truncate_once":
            mode, srv.mode = "truncate", "ok"
        if mode == "corrupt":
            body = bytes([body[0] ^ 0x01]) + body[1:]
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if mode == "truncate":
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.close_connection = True
            with contextlib.suppress(OSError):
                self.connection.shutdown(socket.SHUT_RDWR)
            return
        self.wfile.write(body)

    def log_message(self, *args):  # quiet
        pass


@contextlib.contextmanager
def serve(root: Path):
    """An HTTP server on 127.0.0.1 (a free port) serving ``root`` in a thread."""
    handler = lambda *a, **kw: _Handler(*a, directory=str(root), **kw)  # noqa: E731
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    srv.mode, srv.requests = "ok", []
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    try:
        yield srv, f"http://127.0.0.1:{srv.server_address[1]}"
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join(timeout=5)


def closed_port_url() -> str:
    """A URL on 127.0.0.1 where nothing listens (a port bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def files_under(folder: Path) -> list:
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


@pytest.fixture
def mirror(tmp_path, monkeypatch):
    """(server, cache folder): a served mirror of Spa, berlin_2018 and pt-1972, the cache in
    a fresh folder, the environment pointing olap at both."""
    if not SHARED.is_dir():
        pytest.skip("../shared/tracks is absent")
    root = build_mirror(tmp_path / "mirror", ["Spa", "berlin_2018", "pt-1972"])
    data = tmp_path / "data"
    with serve(root) as (srv, url):
        monkeypatch.setenv(tracks.URL_ENV, url)
        monkeypatch.setenv(tracks.DIR_ENV, str(data))
        yield srv, data


# ---------------------------------------------------------------------------- the registry
def test_registry_is_complete_and_unambiguous():
    names = tracks.names()
    assert len(tracks.names("racetrack-database")) == 26  # 25 circuits + IMS's banked oval
    assert tracks.names("global-racetrajectory-optimization") == [
        "berlin_2018", "handling_track", "modena_2019", "rounded_rectangle"]
    assert len(tracks.names("f1-circuits")) == 40
    xml = [n for n in tracks.names("fastest-lap") if not tracks.entry(n).kml]
    assert len(xml) == 10 and len(tracks.names("fastest-lap")) == 23  # + 13 KML edge pairs
    assert all(tracks.entry(n).road_3d for n in xml)
    assert len(names) == 93
    spelled = [a.lower() for n in names for a in (n, *tracks.entry(n).aliases)]
    assert len(spelled) == len(set(spelled))  # no name or alias means two tracks
    for n in names:
        e = tracks.entry(n)
        assert len(e.sha256) == 64 and int(e.sha256, 16) >= 0
        assert len(e.source.commit) == 40 and int(e.source.commit, 16) >= 0
        assert e.url().startswith(tracks.DEFAULT_URL + "/") or os.environ.get(tracks.URL_ENV)
    for src in tracks.sources().values():
        assert src.licence in ("LGPL-3.0-only", "MIT")


def test_the_banked_oval_is_ims_with_its_published_banking(tmp_path, monkeypatch):
    # IMSBanked: IMS.csv's centre line with the speedway's 9 deg 12' in its four turns, flat
    # straights: a 3D road, marked so; its banking at the turns' apexes (|kappa| >= 1/286 m)
    # is the published figure to round-off, none where the line is straight; a car laps it
    # faster than the flat IMS (banking's g sin(phi) helps the tyres in every turn)
    if not SHARED.is_dir():
        pytest.skip("../shared/tracks is absent")
    root = build_mirror(tmp_path / "mirror", ["IMS"])
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    with serve(root) as (_, url):
        monkeypatch.setenv(tracks.URL_ENV, url)
        e = tracks.entry("ims3d")
        assert e.name == "IMSBanked" and e.road_3d and "9 deg 12'" in e.note
        banked, flat = tracks.get("IMSBanked", ds=10.0), tracks.get("IMS", ds=10.0)
    assert banked.is_3d and not flat.is_3d and banked.length == pytest.approx(flat.length)
    phi = np.degrees(banked.banking)
    turn, straight = np.abs(flat.kappa) >= 0.0035, np.abs(flat.kappa) <= 0.001
    assert turn.sum() > 0.2 * len(phi) and straight.sum() > 0.2 * len(phi)
    # (the track's spline through its points' banking, and a node's curvature against its
    # nearest point's at a transition's ends: 0.08 and 0.13 deg at most measured, 0.2 allowed;
    # a sign error, a missing turn or a degree taken as a radian is far outside it)
    assert phi[turn] == pytest.approx(-9.2, abs=0.2)  # left turns: the right edge up
    assert np.abs(phi[straight]).max() < 0.2
    import olap

    car = olap.load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    assert olap.solve_qss(banked, car).time < olap.solve_qss(flat, car).time - 1.0


def test_registry_is_package_data_of_the_wheel():
    """The registry is a file of the package, and the wheel build takes olap/ whole."""
    assert (ROOT / "olap" / "data" / tracks.REGISTRY).is_file()
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "olap" in conf["tool"]["hatch"]["build"]["targets"]["wheel"]["packages"]


@needs_shared
def test_registry_digests_are_those_of_the_shared_files():
    for n in tracks.names():
        e = tracks.entry(n)
        if e.kml:  # not in ../shared: tests/test_kml.py checks them against the mirror
            continue
        data = shared_file(e.source.key, e.path).read_bytes()
        assert hashlib.sha256(data).hexdigest() == e.sha256, n
        lic = shared_file(e.source.key, e.source.licence_file).read_bytes()
        assert hashlib.sha256(lic).hexdigest() == e.source.licence_sha256


@pytest.mark.parametrize("typed, meant", [("spa", "Spa"), ("SPA", "Spa"), ("estoril", "pt-1972"),
                                          ("Berlin_2018", "berlin_2018"), ("PT-1972", "pt-1972")])
def test_names_ignore_case_and_aliases_resolve(typed, meant):
    assert tracks.is_name(typed)
    assert tracks.entry(typed).name == meant


@pytest.mark.parametrize("typed, hint", [("Spaa", "Spa"), ("Monzza", "Monza"),
                                         ("estorill", "Estoril"), ("berlin", "berlin_2018")])
def test_unknown_name_says_did_you_mean(typed, hint):
    with pytest.raises(tracks.CatalogueError, match=f"did you mean '{hint}'"):
        tracks.entry(typed)
    assert not tracks.is_name(typed)


def test_import_olap_does_not_import_pooch():
    code = ("import sys, olap, olap.tracks; olap.tracks.names(); "
            "print('pooch' in sys.modules, 'requests' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------------- downloads
def test_download_caches_track_and_licence_then_reads_the_cache(mirror):
    srv, data = mirror
    path = tracks.path("spa")
    e = tracks.entry("Spa")
    assert path == data / "tracks" / e.key
    assert hashlib.sha256(path.read_bytes()).hexdigest() == e.sha256
    assert (data / "tracks" / e.source.licence_key).is_file()  # the licence beside the data
    assert len(srv.requests) == 2 and tracks.is_cached("Spa")
    again = tracks.path("Spa")  # from the cache: no request
    assert again == path and len(srv.requests) == 2


def test_get_is_the_track_of_the_file(mirror):
    """tracks.get is Track.from_csv of the same bytes: the same geometry exactly."""
    from olap.track import Track

    got = tracks.get("Spa", ds=5.0)
    ref = Track.from_csv(SHARED / "Spa.csv", ds=5.0)
    assert got.name == "Spa"
    np.testing.assert_array_equal(got.s, ref.s)
    np.testing.assert_array_equal(got.kappa, ref.kappa)
    outline = tracks.get("Estoril", ds=5.0, width=10.0)  # GeoJSON: a constant width
    np.testing.assert_array_equal(outline.w_left, 5.0)
    with pytest.raises(tracks.CatalogueError, match="own widths"):
        tracks.get("Spa", width=10.0)


def test_corrupt_download_is_an_error_and_caches_nothing(mirror):
    srv, data = mirror
    srv.mode = "corrupt"
    with pytest.raises(tracks.CatalogueError) as err:
        tracks.path("berlin_2018", retries=0)
    msg = str(err.value)
    assert "not the catalogue's" in msg and "nothing was cached" in msg
    assert os.environ[tracks.URL_ENV] in msg
    assert files_under(data) == []


def test_interrupted_download_caches_nothing_and_a_retry_works(mirror):
    srv, data = mirror
    srv.mode = "truncate"
    with pytest.raises(tracks.CatalogueError, match="broke off") as err:
        tracks.path("berlin_2018", retries=0)
    assert "nothing was cached" in str(err.value)
    assert files_under(data) == []
    srv.mode = "ok"  # the network is back: the same call works
    path = tracks.path("berlin_2018", retries=0)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == tracks.entry("berlin_2018").sha256


def test_one_failed_attempt_is_retried(mirror):
    """With retries (the default, RETRIES = 1) an interrupted download is tried again."""
    srv, data = mirror
    srv.mode = "truncate_once"
    path = tracks.path("pt-1972", retries=1)
    assert tracks.is_cached("pt-1972") and path.is_file()
    assert len(srv.requests) == 3  # licence broken, licence again, track


def test_offline_error_names_url_cache_and_how_to_preseed(tmp_path, monkeypatch):
    monkeypatch.setenv(tracks.URL_ENV, closed_port_url())
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    with pytest.raises(tracks.CatalogueError) as err:
        tracks.path("Monza", retries=0)
    msg = str(err.value)
    e = tracks.entry("Monza")
    assert e.source.licence_key in msg or e.key in msg  # the URL of the file it tried
    assert str(tmp_path / "data" / "tracks") in msg  # where the cache is
    assert "olap tracks get --all" in msg and tracks.DIR_ENV in msg and tracks.URL_ENV in msg
    assert files_under(tmp_path / "data") == []


@needs_shared
def test_preseeded_cache_needs_no_network(tmp_path, monkeypatch):
    """A cache copied from another machine (the mirror layout under tracks/) is used as is."""
    build_mirror(tmp_path / "data" / "tracks", ["Norisring"])
    monkeypatch.setenv(tracks.URL_ENV, closed_port_url())
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    assert tracks.get("Norisring", ds=5.0).length > 2000


def test_a_corrupt_cached_file_is_downloaded_again(mirror):
    srv, data = mirror
    path = tracks.path("Spa")
    path.write_bytes(b"x,y\n1,2\n")
    assert not tracks.is_cached("Spa")
    assert hashlib.sha256(tracks.path("Spa").read_bytes()).hexdigest() == \
        tracks.entry("Spa").sha256


# ---------------------------------------------------------------------------- problems
def _problem(tmp_path, track_table: str) -> Path:
    p = tmp_path / "p.toml"
    car = ROOT / "problems" / "vehicles" / "lmp3.toml"
    p.write_text(f'[track]\n{track_table}\n[vehicle]\nfile = "{car}"\n')
    return p


def test_problem_file_takes_a_catalogue_track(mirror, tmp_path):
    pb = Problem.from_toml(_problem(tmp_path, 'catalogue = "Spa"\nds = 5.0'))
    assert pb.track.name == "Spa" and pb.track.ds == pytest.approx(5.0, rel=0.01)
    assert pb.track_spec["catalogue"] == "Spa"
    assert pb.with_ds(4.0).track.name == "Spa"  # rebuilt from the catalogue


@pytest.mark.parametrize("table, match", [
    ('catalogue = "Spaa"', "did you mean 'Spa'"),
    ('catalogue = 3', "must be a string"),
    ('catalogue = "Spa"\nfile = "x.csv"', "both 'catalogue' and 'file'"),
    ('catalogue = "Spa"\nwidth = 10.0', "has its own widths"),
    ('catalogu = "Spa"', "did you mean 'catalogue'"),
])
def test_problem_catalogue_errors(tmp_path, table, match):
    with pytest.raises(ProblemError, match=match):
        Problem.from_toml(_problem(tmp_path, table))


def test_track_argument_is_a_file_first_then_a_name(mirror, tmp_path, monkeypatch):
    """--track: an existing path is a file, even when it is also a catalogue name."""
    monkeypatch.chdir(tmp_path)
    shutil.copyfile(SHARED / "Norisring.csv", tmp_path / "Spa")  # a file named like a track
    problem = ROOT / "problems" / "lmp3_estoril.toml"
    with pytest.raises(OlapError, match="Spa"):  # read as a file (no .csv: not a track file)
        Problem.from_toml(problem, track="Spa")
    os.remove(tmp_path / "Spa")
    assert Problem.from_toml(problem, track="Spa", ds=5.0).track.name == "Spa"
    with pytest.raises(ProblemError, match="no such file, and 'Spaa' is not a track.*'Spa'"):
        Problem.from_toml(problem, track="Spaa")
    with pytest.raises(OlapError, match="file not found"):
        Problem.from_toml(problem, track="missing.csv")


# ---------------------------------------------------------------------------- the CLI
def test_cli_tracks_list_info_get(mirror, capsys):
    srv, data = mirror
    assert main(["tracks", "list"]) == 0
    out = capsys.readouterr().out
    assert "racetrack-database: TUMFTM/racetrack-database" in out and "LGPL-3.0" in out
    assert "berlin_2018" in out and "pt-1972 (Estoril)" in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("LagunaSeca3D"))
    assert line.split()[-1] == "3D"  # a 3D road is marked
    assert main(["tracks", "get", "Spa", "Estoril"]) == 0
    out = capsys.readouterr().out
    assert f"Spa: {data / 'tracks' / tracks.entry('Spa').key}" in out
    assert main(["tracks", "info", "spa"]) == 0
    out = capsys.readouterr().out
    assert "licence: LGPL-3.0-only" in out and tracks.entry("Spa").source.commit in out
    assert "(cached)" in out and "licence file:" in out
    assert main(["tracks", "info", "my-1999"]) == 0
    assert "allow_crossing" in capsys.readouterr().out  # the note of a track that needs it


@pytest.mark.parametrize("argv, match", [
    (["tracks", "info", "Spaa"], "did you mean 'Spa'"),
    (["tracks", "info"], "takes one NAME"),
    (["tracks", "get"], "give NAME"),
    (["tracks", "list", "--source", "tumftm"], "unknown catalogue source"),
])
def test_cli_tracks_errors_are_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("olap: error:") and match in err and err.count("\n") == 1


def test_cli_offline_error_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(tracks.URL_ENV, closed_port_url())
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "data"))
    assert main(["solve", "--track", "Monza", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("olap: error:") and err.count("\n") == 1 and "cannot download" in err
    assert not (tmp_path / "out").exists()


def test_cli_solve_track_by_name_both_methods_with_report(mirror, tmp_path):
    """The issue's end-to-end path: a catalogue track, QSS and OCP, the HTML report; in a
    subprocess from a folder without ../shared, the data only from the local server."""
    pytest.importorskip("bokeh")
    env = dict(os.environ)
    work = tmp_path / "work"
    work.mkdir()
    cmd = [sys.executable, "-m", "olap.cli", "solve", "--track", "Spa", "--method", "both",
           "--ds", "4", "--report", "spa.html", "--out", "out"]
    run = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "Spa" in run.stdout and "OCP" in run.stdout
    assert (work / "out" / "lap_qss.csv").is_file() and (work / "out" / "lap_ocp.csv").is_file()
    text = (work / "spa.html").read_text()
    assert "<script" in text and "cdn.bokeh.org" not in text
    assert run.stderr == ""  # stderr is no terminal here: no progress, no download note


def test_seed_from_local_copies_by_digest(tmp_path, monkeypatch, capsys):
    """``olap tracks seed DIR``: local copies (any names, any layout) fill the cache when their
    SHA-256 is the registry's; a changed copy is not taken; a track needs its licence too."""
    shared = Path(__file__).resolve().parents[2] / "shared" / "tracks"
    if not (shared / "Spa.csv").is_file():
        pytest.skip("../shared/tracks not present")
    monkeypatch.setenv(tracks.DIR_ENV, str(tmp_path / "cache"))
    src = tmp_path / "copies"
    (src / "deep" / "er").mkdir(parents=True)
    shutil.copy(shared / "Spa.csv", src / "deep" / "er" / "renamed.csv")
    (src / "Monza.csv").write_bytes((shared / "Monza.csv").read_bytes() + b"\n")  # changed
    assert tracks.seed(src) == []  # no licence file yet: nothing counts as cached
    shutil.copy(shared / "LICENSE", src / "LICENSE")
    assert tracks.seed(src) == ["Spa"]
    assert tracks.is_cached("Spa") and not tracks.is_cached("Monza")
    assert main(["tracks", "seed", str(src)]) == 0
    assert f"1 of {len(tracks.names())} catalogue tracks cached" in capsys.readouterr().out
    assert main(["tracks", "seed", str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err
