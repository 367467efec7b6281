"""The track catalogue: real circuits by name, downloaded on first use.

``names()`` lists the catalogue, ``get("Spa", ds=2.0)`` is the ``olap.track.Track`` of one of
them, ``path("Spa")`` its file, ``entry("Spa")`` where it comes from and under which licence.
The data are not part of olap: they are downloaded from their public repositories, pinned to
one commit, the first time they are asked for, and checked against the SHA-256 digests of the
registry shipped in the package (``olap/data/tracks_registry.toml``):

* ``racetrack-database``: the 25 circuits of TUMFTM's racetrack-database (centre lines and
  track widths; LGPL-3.0), e.g. ``Spa``, ``Monza``, ``Norisring``;
* ``global-racetrajectory-optimization``: the four example tracks of TUMFTM's
  global_racetrajectory_optimization (LGPL-3.0): ``berlin_2018`` (Formula E Berlin),
  ``modena_2019``, ``handling_track``, ``rounded_rectangle``;
* ``fastest-lap``: its ten 3D roads (XML) and the circuits it ships only as KML edge pairs
  (``olap.track.kml``; MIT);
* ``f1-circuits``: the 40 GeoJSON outlines of bacinger/f1-circuits (MIT; no widths: a constant
  width, 12 m by default), by their id (``pt-1972``) or, for the circuits the first source does
  not have, by a short alias (``Estoril``, ``Monaco``, ...).

Names are matched ignoring case. A file's URL is ``{base}/{repository}/{commit}/{path}`` with
``base`` = ``DEFAULT_URL`` (GitHub's raw file host) or the ``OLAP_DATA_URL`` environment
variable (a mirror with the same layout). Files are cached in ``{data_dir}/tracks/`` under the
same relative path, with each source's licence file beside its tracks; ``data_dir()`` is the
user's cache folder (``~/.cache/olap`` on Linux) or ``OLAP_DATA_DIR``. A download is written
to a temporary file and moved into the cache only when its digest is the registry's: a
corrupt or interrupted download leaves nothing behind (``pooch``). Offline, the error names
the URL, the cache file and how to pre-seed it (``olap tracks get --all`` on a machine with a
network, then copy the cache folder; or ``seed(folder)``, ``olap tracks seed DIR``, from local
copies of the source repositories, checked by digest).
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

from .errors import TrackError, did_you_mean

DEFAULT_URL = "https://raw.githubusercontent.com"
URL_ENV = "OLAP_DATA_URL"  # base URL of a mirror: {base}/{repository}/{commit}/{path}
DIR_ENV = "OLAP_DATA_DIR"  # where the cache goes (default: the user's cache folder)
TIMEOUT = 30.0  # s: a server that sends nothing for this long has failed
RETRIES = 1  # another attempt after a failed download (network hiccups), 1 s later
DEFAULT_WIDTH = 12.0  # m, an outline's width when none is given (olap.Track.from_geojson's)


class CatalogueError(TrackError):
    """A catalogue name that is not in the catalogue, or a track that cannot be downloaded."""


@dataclass(frozen=True)
class Source:
    """A public repository the catalogue takes tracks from, pinned to one commit."""

    key: str
    repository: str  # owner/name on GitHub
    commit: str
    licence: str  # SPDX identifier
    licence_file: str
    licence_sha256: str
    description: str

    @property
    def page(self) -> str:
        """The repository at the pinned commit, on GitHub."""
        return f"https://github.com/{self.repository}/tree/{self.commit}"

    @property
    def licence_key(self) -> str:
        return f"{self.repository}/{self.commit}/{self.licence_file}"


@dataclass(frozen=True)
class Entry:
    """One track of the catalogue: its name, aliases, title, source, path in the source's
    repository and SHA-256 digest; ``allow_crossing``: the loader's option this track needs
    (None: the default), ``note``: why."""

    name: str
    title: str
    source: Source
    path: str
    sha256: str
    aliases: tuple = ()
    allow_crossing: bool | None = None
    note: str = ""
    # a banked oval from a flat centre line: the turns' banking [deg] from a published figure
    # (``note`` cites it), and the curvatures [1/m] below which a point has none of it and
    # from which it has all of it (``banking_profile``); None: the file's own road
    banking_deg: float | None = None
    banking_curvature: tuple | None = None
    # a pair of KML edges (``olap.track.kml``): ``path`` / ``sha256`` are the left edge's, these
    # the right edge's; None: one file
    right_path: str | None = None
    right_sha256: str | None = None

    @property
    def kml(self) -> bool:
        """A pair of KML edge files (left: ``path``, right: ``right_path``)."""
        return self.right_path is not None

    def files(self) -> list:
        """(key below the base URL, SHA-256) of each of the track's files (two for a KML
        pair)."""
        out = [(self.key, self.sha256)]
        if self.kml:
            out.append((f"{self.source.repository}/{self.source.commit}/{self.right_path}",
                        self.right_sha256))
        return out

    @property
    def key(self) -> str:
        """The file's path below the base URL and in the cache."""
        return f"{self.source.repository}/{self.source.commit}/{self.path}"

    @property
    def outline(self) -> bool:
        """A GeoJSON outline (no widths) rather than a centre line with widths."""
        return self.path.endswith((".geojson", ".json"))

    @property
    def road_3d(self) -> bool:
        """A 3D road (a fastest-lap circuit: banking, slope, crests; a banked oval;
        ``olap.track.road``)."""
        return self.path.endswith(".xml") or self.banking_deg is not None or self.three_d_kml

    three_d_kml: bool = False  # a KML pair with altitudes (a 3D road)

    @property
    def kind(self) -> str:
        if self.kml:
            return ("left and right edges (KML), " + ("with altitudes (a 3D road)"
                                                      if self.three_d_kml else "flat"))
        if self.banking_deg is not None:
            return (f"centre line with track widths, its turns banked {self.banking_deg:g} deg "
                    f"(a 3D road)")
        if self.road_3d:
            return "3D road (banking, slope, crests) with track widths"
        return (f"outline, no widths (width {DEFAULT_WIDTH:g} m unless given)" if self.outline
                else "centre line with track widths")

    def url(self, base: str | None = None) -> str:
        return f"{(base or base_url()).rstrip('/')}/{self.key}"

    def cache_path(self) -> Path:
        """Where the file is (or will be) cached."""
        return cache_dir() / self.key

    def load_options(self) -> dict:
        """The loader options this track needs (``olap.track.Track.from_file`` keywords)."""
        return {} if self.allow_crossing is None else {"allow_crossing": self.allow_crossing}


# ---------------------------------------------------------------------------- the registry
REGISTRY = "tracks_registry.toml"


@lru_cache(maxsize=1)
def _catalogue() -> tuple:
    """(entries by name, lower-cased names and aliases -> name) of the package's registry."""
    text = resources.files("olap").joinpath("data", REGISTRY).read_text(encoding="utf-8")
    data = tomllib.loads(text)
    sources = {k: Source(key=k, **v) for k, v in data["source"].items()}
    entries, lookup = {}, {}
    for t in data["track"]:
        e = Entry(name=t["name"], title=t["title"], source=sources[t["source"]], path=t["path"],
                  sha256=t["sha256"], aliases=tuple(t.get("aliases", ())),
                  allow_crossing=t.get("allow_crossing"), note=t.get("note", ""),
                  banking_deg=t.get("banking_deg"),
                  banking_curvature=tuple(t["banking_curvature"]) if "banking_curvature" in t
                  else None, right_path=t.get("right_path"),
                  right_sha256=t.get("right_sha256"), three_d_kml=t.get("three_d", False))
        entries[e.name] = e
        for alias in (e.name, *e.aliases):
            lookup[alias.lower()] = e.name
    return entries, lookup


def names(source: str | None = None) -> list:
    """The catalogue's track names (in registry order: the racetrack-database, the extra
    tracks, the outlines), or those of one ``source`` (a ``Source.key``)."""
    entries, _ = _catalogue()
    if source is not None and source not in sources():
        raise CatalogueError(f"unknown catalogue source '{source}'{did_you_mean(source, sources())}"
                             f"; allowed: {', '.join(sources())}")
    return [n for n, e in entries.items() if source is None or e.source.key == source]


def sources() -> dict:
    """The catalogue's sources by key."""
    entries, _ = _catalogue()
    return {e.source.key: e.source for e in entries.values()}


def is_name(text: str) -> bool:
    """Whether ``text`` is a catalogue name or alias (ignoring case)."""
    return isinstance(text, str) and text.lower() in _catalogue()[1]


def entry(name: str) -> Entry:
    """The catalogue entry of ``name`` (a name or alias, ignoring case); an unknown name is a
    ``CatalogueError`` with the closest names."""
    entries, lookup = _catalogue()
    if not isinstance(name, str) or not name:
        raise CatalogueError(f"track name {name!r}: must be a non-empty string (one of "
                             f"olap.tracks.names())")
    found = lookup.get(name.lower())
    if found is None:
        raise CatalogueError(f"'{name}' is not a track of the catalogue{_closest(name)}; "
                             f"`olap tracks list` lists the {len(entries)} tracks")
    return entries[found]


def _closest(name: str) -> str:
    """' (did you mean 'X'?)' with X the registry's spelling of the closest name or alias."""
    import difflib

    entries, lookup = _catalogue()
    close = difflib.get_close_matches(name.lower(), list(lookup), n=1, cutoff=0.6)
    if not close:
        return ""
    e = entries[lookup[close[0]]]
    spelled = next((a for a in (e.name, *e.aliases) if a.lower() == close[0]), e.name)
    return f" (did you mean '{spelled}'?)"


# ---------------------------------------------------------------------------- locations
def base_url() -> str:
    """The base URL files are downloaded from: ``OLAP_DATA_URL`` or ``DEFAULT_URL``."""
    return (os.environ.get(URL_ENV) or DEFAULT_URL).rstrip("/")


def data_dir() -> Path:
    """olap's data folder: ``OLAP_DATA_DIR``, else the user's cache folder for olap."""
    env = os.environ.get(DIR_ENV)
    if env:
        return Path(env).expanduser()
    import pooch

    return Path(pooch.os_cache("olap"))


def cache_dir() -> Path:
    """Where catalogue tracks are cached: ``data_dir() / "tracks"``."""
    return data_dir() / "tracks"


def is_cached(name: str) -> bool:
    """Whether the track's file is in the cache with the registry's digest."""
    e = entry(name)
    return all(_sha256(cache_dir() / key) == digest for key, digest in e.files())


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


# ---------------------------------------------------------------------------- downloads
def path(name: str, *, retries: int = RETRIES, timeout: float = TIMEOUT,
         on_download=None) -> Path:
    """The cached file of track ``name``, downloaded (with its source's licence file) if it is
    not in the cache yet or its cached copy is not the registry's. ``on_download(what, url)``
    is called before each download (``what``: the track's name, or "the licence of
    OWNER/REPO"; the CLI says what it fetches). A failed download is a
    ``CatalogueError`` naming the URL, the cache file and how to pre-seed the cache; nothing is
    left in the cache then."""
    e = entry(name)
    src = e.source
    _fetch(src.licence_key, src.licence_sha256, retries, timeout, on_download, e,
           f"the licence of {src.repository}")
    if e.kml:
        _fetch(e.files()[1][0], e.right_sha256, retries, timeout, on_download, e,
               f"{e.name} (its right edge)")
    return _fetch(e.key, e.sha256, retries, timeout, on_download, e, e.name)


def kml_paths(name: str, **kw) -> tuple:
    """(left, right): the cached edge files of a KML pair ``name`` (``path``'s downloads and
    errors; ``kw`` its keywords)."""
    e = entry(name)
    if not e.kml:
        raise CatalogueError(f"track '{e.name}' is one file, not a pair of KML edges")
    left = path(name, **kw)
    return left, cache_dir() / e.files()[1][0]


def _fetch(key, sha256, retries, timeout, on_download, e, what) -> Path:
    cache = cache_dir()
    dest = cache / key
    if _sha256(dest) == sha256:
        return dest
    try:
        import pooch
    except ImportError:  # pragma: no cover - a core dependency
        raise CatalogueError("the track catalogue needs pooch: pip install pooch") from None
    import requests

    base = base_url()
    url = f"{base}/{key}"
    if on_download is not None:
        on_download(what, url)
    store = pooch.create(path=cache, base_url=base + "/", registry={key: f"sha256:{sha256}"},
                         retry_if_failed=retries)
    try:
        with _quiet(pooch.get_logger()):
            return Path(store.fetch(key, downloader=pooch.HTTPDownloader(timeout=timeout)))
    except ValueError as exc:  # pooch: the digest of the downloaded file is not the registry's
        if "hash" not in str(exc).lower():
            raise
        raise CatalogueError(
            f"track '{e.name}': the file downloaded from {url} is not the catalogue's (its "
            f"SHA-256 differs from {sha256}); nothing was cached. A mirror ({URL_ENV}) must "
            f"serve {_src_text(e)} unchanged") from None
    except requests.exceptions.RequestException as exc:
        raise CatalogueError(_offline(e, url, key, _reason(exc))) from None
    except OSError as exc:
        raise CatalogueError(
            f"track '{e.name}': cannot write the track cache {cache} "
            f"({exc.strerror or exc}); set {DIR_ENV} to a writable folder") from None


def _offline(e: Entry, url: str, key: str, reason: str) -> str:
    """The error of a download that failed (offline, a server down): the track, the URL of its
    file (and of its licence, when that is what failed), the cache file, and the two ways to
    fill the cache without a network."""
    track_url = e.url()
    what = track_url if key == e.key else f"{track_url} (and its source's licence, {url})"
    if e.kml and key == e.files()[1][0]:
        what = f"{url} (the right edge of {track_url})"
    elif key != e.key and is_cached(e.name):
        what = f"the licence of {e.source.repository}, {url}, which the data keep beside them"
    return (f"track '{e.name}': cannot download {what} ({reason}); nothing was cached. "
            f"Offline: `olap tracks seed DIR` with a local copy of {e.source.repository} (a "
            f"clone, an archive, or ../shared/tracks), or `olap tracks get --all` on a machine "
            f"with a network and copy its cache folder to {cache_dir()}; the track's file is "
            f"{e.cache_path()} (SHA-256 {e.sha256}). {DIR_ENV} moves the cache, {URL_ENV} "
            f"names a mirror")


def _src_text(e: Entry) -> str:
    return f"the files of {e.source.repository} at commit {e.source.commit[:12]}"


def _reason(exc) -> str:
    """A short reason of a requests error."""
    import requests

    if isinstance(exc, requests.exceptions.HTTPError) and exc.response is not None:
        return f"HTTP {exc.response.status_code} {exc.response.reason}"
    if isinstance(exc, requests.exceptions.Timeout):
        return "timed out"
    if isinstance(exc, requests.exceptions.ChunkedEncodingError):
        return "the connection broke off during the download"
    if isinstance(exc, requests.exceptions.ConnectionError):
        return "no connection"
    text = " ".join(str(exc).split())
    return text[:120] or type(exc).__name__


@contextlib.contextmanager
def _quiet(logger: logging.Logger):
    """pooch logs every download at INFO on stderr; olap says it itself (``on_download``)."""
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(level)


def fetch_all(*, source: str | None = None, retries: int = RETRIES, timeout: float = TIMEOUT,
              on_download=None) -> list:
    """Download every track of the catalogue (or of one ``source``) that is not cached yet;
    returns their cached files (e.g. to pre-seed a machine without a network)."""
    return [path(n, retries=retries, timeout=timeout, on_download=on_download)
            for n in names(source)]


def seed(folder, *, source: str | None = None) -> list:
    """Fill the cache from local copies instead of downloads: every file below ``folder``
    (a clone of a source repository, an unpacked archive, a colleague's cache) whose SHA-256 is
    that of a catalogue track (or of a source's licence) is copied into the cache, atomically;
    names do not matter, digests do, so nothing but the catalogue's own files gets in. Returns
    the names of the tracks now cached from it (of one ``source`` if given). A track whose
    licence file is not found stays uncached: the data keep their licence beside them."""
    import shutil
    import tempfile

    folder = Path(folder)
    if not folder.is_dir():
        raise CatalogueError(f"olap tracks seed: {folder} is not a folder")
    wanted = {}
    for name in names(source):
        e = entry(name)
        for key, digest in e.files():
            wanted.setdefault(digest, []).append(key)
        wanted.setdefault(e.source.licence_sha256, []).append(e.source.licence_key)
    found = {}
    for f in sorted(folder.rglob("*")):
        if f.is_file() and f.suffix.lower() in (".csv", ".geojson", ".json", ".xml", ".kml", "",
                                                ".md", ".txt"):
            digest = _sha256(f)
            if digest in wanted and digest not in found:
                found[digest] = f
    cache = cache_dir()
    for digest, f in found.items():
        for key in wanted[digest]:
            dest = cache / key
            if _sha256(dest) == digest:
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=dest.parent, delete=False) as tmp:
                shutil.copyfile(f, tmp.name)
            os.replace(tmp.name, dest)
    return [n for n in names(source) if is_cached(n)
            and _sha256(cache / entry(n).source.licence_key) == entry(n).source.licence_sha256]


# ---------------------------------------------------------------------------- tracks
def get(name: str, ds: float | None = None, **options):
    """The ``olap.track.Track`` of catalogue track ``name`` at step ``ds`` [m] (default
    ``olap.track.DEFAULT_DS``); ``options``: the loader's keywords (``smoothing``, ``closed``,
    ``start_speed``, ``allow_crossing``, an outline's ``width``), over the entry's own
    (``Entry.load_options``). Downloaded on first use (``path``)."""
    from .track import DEFAULT_DS, Track

    e = entry(name)
    kw = {**e.load_options(), **options}
    if "width" in kw and not e.outline:
        raise CatalogueError(f"track '{e.name}': width = {kw['width']!r}: this track has its "
                             f"own widths; allowed: width for outlines only")
    ds = DEFAULT_DS if ds is None else ds
    if e.banking_deg is not None:
        return banked_track(e, path(e.name), ds, kw)
    if e.kml:
        return Track.from_kml(*kml_paths(e.name), ds=ds, name=e.name, **kw)
    return Track.from_file(path(e.name), ds=ds, **kw)


def banking_profile(kappa, banking_deg: float, curvatures: tuple):
    """The banking [rad] of an oval at points of curvature ``kappa`` [1/m]: none where
    |kappa| <= curvatures[0] (a straight, its centre line's wiggles), ``banking_deg`` where
    |kappa| >= curvatures[1] (a turn), in proportion between (the spiral transitions:
    superelevation follows curvature, as in road design), the outer edge up
    (``olap.track.road``'s sign: phi < 0 in a left-hand turn, kappa > 0)."""
    import numpy as np

    lo, hi = curvatures
    share = np.clip((np.abs(kappa) - lo) / (hi - lo), 0.0, 1.0)
    return -np.sign(kappa) * np.radians(banking_deg) * share


def banked_track(e: "Entry", file, ds: float, kw: dict):
    """The catalogue's banked oval ``e``: its file's centre line and widths (a racetrack-
    database CSV) with the banking of ``banking_profile`` at each of its points, from the
    curvature of its flat track at the point (``Track.from_csv``'s own smoothing): a 3D road."""
    import numpy as np

    from .track import Track
    from .track.readers import read_csv

    flat = Track.from_file(file, ds=min(ds, 2.0), **kw)
    cols = read_csv(Path(file))
    x, y = cols["x_m"], cols["y_m"]
    near = np.argmin((x[:, None] - flat.x[None, :]) ** 2 + (y[:, None] - flat.y[None, :]) ** 2,
                     axis=1)
    bank = banking_profile(flat.kappa[near], e.banking_deg, e.banking_curvature)
    opts = {k: v for k, v in kw.items() if k in ("smoothing", "closed", "start_speed",
                                                  "allow_crossing")}
    return Track.from_points(x, y, cols["w_tr_left_m"], cols["w_tr_right_m"], cols.get("z_m"),
                             ds=ds, name=e.name, source=str(file), banking=bank, **opts)
