"""``olap tracks``: the catalogue of real circuits (list, info, get, seed)."""
from __future__ import annotations

import argparse

from .. import progress
from ..errors import OlapError


def add_tracks(sub):
    """The parser of ``olap tracks``: the catalogue of real circuits."""
    tk = sub.add_parser("tracks", help="the catalogue of real circuits, downloaded on first "
                        "use: list, info NAME, get NAME")
    tk.add_argument("action", choices=("list", "info", "get", "seed"),
                    help="list the catalogue; info NAME: its source, licence and cache; get "
                    "NAME...: download (if not cached) and print the cached file; seed DIR: "
                    "fill the cache from local copies of the source repositories (by digest)")
    tk.add_argument("names", nargs="*", metavar="NAME", help="catalogue track name(s)")
    tk.add_argument("--all", action="store_true", help="get: every track of the catalogue "
                    "(to pre-seed a machine without a network)")
    tk.add_argument("--source", default=None, help="list/get --all: one source only")
    tk.add_argument("--quiet", action="store_true", help="no download notes on stderr")
    tk.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                    help=argparse.SUPPRESS)
    tk.set_defaults(func=cmd_tracks)


def cmd_tracks(args) -> int:
    """olap tracks list | info NAME | get NAME... | get --all."""
    from .. import tracks

    if args.action == "list":
        if args.names or args.all:
            raise OlapError("olap tracks list takes no names (nor --all); `olap tracks info "
                            "NAME` describes one")
        srcs = tracks.sources()
        if args.source is not None:
            tracks.names(args.source)  # an unknown source is an error naming the known ones
        for key, src in srcs.items():
            if args.source not in (None, key):
                continue
            print(f"{key}: {src.repository} at {src.commit[:12]}, {src.licence}")
            print(f"  {src.description}")
            for name in tracks.names(key):
                e = tracks.entry(name)
                alias = f" ({', '.join(e.aliases)})" if e.aliases else ""
                mark = " ".join(m for m, on in (("3D", e.road_3d),
                                                 ("cached", tracks.is_cached(name))) if on)
                print(f"  {name + alias:<28}{e.title:<64}{mark}".rstrip())
        print(f"cache: {tracks.cache_dir()}; `olap tracks info NAME` for a track's source and "
              f"licence; `olap solve --track NAME` to drive it")
        return 0
    if args.source is not None and not ((args.action == "get" and args.all)
                                        or args.action == "seed"):
        raise OlapError("--source goes with `olap tracks list`, `olap tracks get --all` or "
                        "`olap tracks seed`")
    if args.action == "info":
        if len(args.names) != 1 or args.all:
            raise OlapError("olap tracks info takes one NAME (`olap tracks list` lists them)")
        e = tracks.entry(args.names[0])
        src = e.source
        lic = src.licence_key
        print(f"{e.name}: {e.title}")
        if e.aliases:
            print(f"  aliases: {', '.join(e.aliases)}")
        print(f"  kind: {e.kind}")
        print(f"  source: {src.repository} at commit {src.commit} ({src.page})")
        print(f"    {src.description}")
        print(f"  licence: {src.licence} (https://github.com/{src.repository}/blob/{src.commit}/"
              f"{src.licence_file}); the data are not part of olap and keep their licence")
        print(f"  file: {e.path}, SHA-256 {e.sha256}")
        if e.kml:
            print(f"  right edge: {e.right_path}, SHA-256 {e.right_sha256}")
        print(f"  url: {e.url()}")
        cached = tracks.is_cached(e.name)
        state = "cached" if cached else f"not downloaded yet: `olap tracks get {e.name}`"
        print(f"  cache: {e.cache_path()} ({state})")
        if cached:
            print(f"  licence file: {tracks.cache_dir() / lic}")
        if e.note:
            print(f"  note: {e.note}")
        print(f"  use: olap solve --track {e.name}, or [track] catalogue = \"{e.name}\" in a "
              f"problem file")
        return 0
    if args.action == "seed":
        if len(args.names) != 1 or args.all:
            raise OlapError("olap tracks seed takes one DIR: a folder with copies of the "
                            "catalogue's files (a clone of a source repository, a cache)")
        got = tracks.seed(args.names[0], source=args.source)
        print(f"{len(got)} of {len(tracks.names(args.source))} catalogue tracks cached in "
              f"{tracks.cache_dir()}" + (f": {', '.join(got)}" if got else ""))
        return 0
    # get
    if args.all == bool(args.names):
        raise OlapError("olap tracks get: give NAME(s) or --all")
    names = tracks.names(args.source) if args.all else [tracks.entry(n).name for n in args.names]

    def said(what, url):
        progress.note(f"olap: downloading {what} from {url}")

    for name in names:
        files = tracks.kml_paths(name, on_download=said) if tracks.entry(name).kml else \
            (tracks.path(name, on_download=said),)
        print(f"{name}: {', '.join(str(f) for f in files)}", flush=True)
    return 0
