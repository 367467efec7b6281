#!/usr/bin/env python3
"""Digests of the flat-track NLP's segment expressions (its rows and objective as CasADi prints
them, SHA-1, 12 hex digits) for each bundled car model, line and planning mode: the same on two
checkouts means the same NLP, bit for bit (issue 32: a 2D track's NLP is unchanged by the 3D
road). Run it in each checkout (OLAP_NATIVE=0 skips the C compiler) and compare.

Usage:  OLAP_NATIVE=0 python bench/flat_nlp_digest.py [--cars lmp3 lmp3_two_track lmp3_dynamic]
"""
from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olap import Track, load_vehicle  # noqa: E402
from olap.ocp.nlp import NLPKey, build  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cars", nargs="+", default=["lmp3", "lmp3_two_track", "lmp3_dynamic"])
    args = ap.parse_args()
    track = Track.from_xml(ROOT.parent / "shared" / "tracks" / "fastest-lap" / "catalunya.xml",
                           ds=20.0)
    for name in args.cars:
        car = load_vehicle(ROOT / "problems" / "vehicles" / f"{name}.toml")
        for line in ("fixed", "free"):
            for planning in (None, "budget"):
                seg = build(NLPKey.of(track, car, line, 1e-3, planning)).segment
                digest = hashlib.sha1((str(seg.g) + str(seg.obj)).encode()).hexdigest()[:12]
                print(f"{name:<16}{line:<6}{str(planning):<8}{digest}")


if __name__ == "__main__":
    main()
