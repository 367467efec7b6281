"""Mutation testing: plant each bug of a catalogue alone in a scratch copy of the repository and
run the tests that should kill it (docs/testing.md).

    python tools/mutants.py                   # every mutant of tools/mutants.toml
    python tools/mutants.py --list            # the catalogue, and whether each snippet matches
    python tools/mutants.py ID [ID ...]       # some of them
    python tools/mutants.py --catalogue FILE  # another catalogue

A mutant is a file, an exact snippet that must occur in it exactly once, its replacement and
the test files (or test ids) that must fail with it. Before anything runs every snippet is
checked against the working tree: one that does not occur exactly once is an error (code
moves; re-anchor it). Then the tests of all mutants run once on the unmutated copy (a mutant
"killed" by a test that fails anyway proves nothing; ``--no-baseline`` skips this), and each
mutant runs its own tests (``pytest -x``: the first failure kills it) with that one file
changed. The copy is made from the working tree (uncommitted changes included) in a temporary
folder, beside a link to ``../shared`` when there is one, and imported from there
(PYTHONPATH), never from the installed package; the working tree is never changed.

Prints a table (mutant, file, killed by, time) and exits 0 only when every mutant is killed
(1: a mutant survived or could not run; 2: a snippet does not match, or the baseline fails).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = ROOT / "tools" / "mutants.toml"
SKIP = {".git", ".venv", "venv", "__pycache__", ".pytest_cache", ".hypothesis", "build",
        "dist", ".ipynb_checkpoints"}  # not copied into the scratch tree
KEYS = {"id", "area", "file", "find", "replace", "tests", "why"}


@dataclass(frozen=True)
class Mutant:
    id: str
    area: str
    file: str
    find: str
    replace: str
    tests: tuple
    why: str


def load(path: Path) -> list:
    """The catalogue's mutants, checked for their keys and unique ids."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    out, seen = [], set()
    for k, m in enumerate(data.get("mutant", []), 1):
        where = f"{path.name}: mutant #{k} ({m.get('id', '?')})"
        unknown, missing = set(m) - KEYS, KEYS - set(m)
        if unknown or missing:
            raise SystemExit(f"{where}: unknown keys {sorted(unknown)}, missing {sorted(missing)}")
        if m["id"] in seen:
            raise SystemExit(f"{where}: id {m['id']!r} twice")
        if m["find"] == m["replace"]:
            raise SystemExit(f"{where}: the replacement is the snippet itself")
        seen.add(m["id"])
        out.append(Mutant(**{**m, "tests": tuple(m["tests"])}))
    return out


def anchor_errors(mutants, root: Path) -> dict:
    """{id: why} for every mutant whose file is missing or whose snippet does not occur in it
    exactly once."""
    errors = {}
    for m in mutants:
        path = root / m.file
        if not path.is_file():
            errors[m.id] = f"{m.file} does not exist"
            continue
        n = path.read_text(encoding="utf-8").count(m.find)
        if n != 1:
            errors[m.id] = f"the snippet occurs {n} times in {m.file} (must be once): re-anchor it"
        for t in m.tests:
            if not (root / t.split("::")[0]).is_file():
                errors[m.id] = f"test file {t.split('::')[0]} does not exist"
    return errors


def scratch_copy(root: Path) -> Path:
    """A copy of the working tree in a new temporary folder (``SKIP`` left out), with
    ``shared`` beside it linking to the repository's ``../shared`` when that exists; returns the
    copy's root."""
    base = Path(tempfile.mkdtemp(prefix="olap-mutants-"))
    dest = base / root.name
    shutil.copytree(root, dest, ignore=shutil.ignore_patterns(*SKIP, "*.egg-info"),
                    symlinks=True)
    shared = root.parent / "shared"
    if shared.exists():
        (base / "shared").symlink_to(shared.resolve(), target_is_directory=True)
    return dest


def run_tests(copy: Path, tests, first_failure=True):
    """pytest on ``tests`` in the copy, importing olap from it: (exit code, output)."""
    env = dict(os.environ, PYTHONPATH=str(copy) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PYTHONDONTWRITEBYTECODE="1")
    # one process (-n 0): under pytest-xdist a -x stop is an interruption (exit 2), not a failure
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-n", "0", "-p", "no:randomly",
           "-p", "no:cacheprovider", *(["-x"] if first_failure else []), *tests]
    proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True)
    return proc.returncode, proc.stdout + proc.stderr


def first_failure(output: str) -> str:
    """The first failing test's id in pytest's ``-rf`` summary (or the error's first line)."""
    m = re.search(r"^(?:FAILED|ERROR) (\S+)", output, re.M)
    if m:
        return m.group(1)
    m = re.search(r"^E\s+(.+)$", output, re.M)
    return m.group(1)[:70] if m else "?"


def failures(output: str) -> list:
    """Every failing test's id in pytest's ``-rf`` summary."""
    return re.findall(r"^FAILED (\S+)", output, re.M)


def table(rows) -> str:
    w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ids", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--catalogue", type=Path, default=CATALOGUE)
    ap.add_argument("--list", action="store_true", help="list the catalogue and its anchors")
    ap.add_argument("--no-baseline", action="store_true",
                    help="do not run the mapped tests on the unmutated copy first")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copy")
    ap.add_argument("--every-failure", action="store_true",
                    help="run each mutant's tests to the end (no -x) and list every failure")
    args = ap.parse_args(argv)
    mutants = load(args.catalogue)
    if args.ids:
        unknown = set(args.ids) - {m.id for m in mutants}
        if unknown:
            print(f"unknown mutants: {', '.join(sorted(unknown))}", file=sys.stderr)
            return 2
        mutants = [m for m in mutants if m.id in args.ids]
    errors = anchor_errors(mutants, ROOT)
    if args.list:
        rows = [("mutant", "area", "file", "tests", "anchor")]
        rows += [(m.id, m.area, m.file, " ".join(m.tests), errors.get(m.id, "ok"))
                 for m in mutants]
        print(table(rows))
        return 2 if errors else 0
    if errors:
        for k, why in errors.items():
            print(f"ERROR {k}: {why}", file=sys.stderr)
        return 2
    copy = scratch_copy(ROOT)
    print(f"scratch copy: {copy}", flush=True)
    try:
        if not args.no_baseline:
            tests = sorted({t for m in mutants for t in m.tests})
            t0 = time.perf_counter()
            rc, out = run_tests(copy, tests, first_failure=False)
            print(f"baseline: {len(tests)} test file(s), exit {rc}, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
            if rc != 0:
                print(out[-3000:], file=sys.stderr)
                print("ERROR: the mapped tests fail without any mutant", file=sys.stderr)
                return 2
        rows = [("mutant", "area", "file", "killed by", "time")]
        survived = 0
        for m in mutants:
            path = copy / m.file
            original, stat = path.read_text(encoding="utf-8"), path.stat()
            path.write_text(original.replace(m.find, m.replace), encoding="utf-8")
            t0 = time.perf_counter()
            try:
                rc, out = run_tests(copy, m.tests, first_failure=not args.every_failure)
            finally:  # the original back, with its time stamp (numba's cache keys on it)
                path.write_text(original, encoding="utf-8")
                os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
            dt = time.perf_counter() - t0
            if rc == 1:
                killed = first_failure(out)
                if args.every_failure:
                    killed = ", ".join(failures(out))
            elif rc == 0:
                killed, survived = "SURVIVED", survived + 1
            else:  # 2: interrupted or a collection error, 3-5: pytest's own trouble
                killed, survived = f"ERROR (pytest exit {rc}): {first_failure(out)}", \
                    survived + 1
            rows.append((m.id, m.area, m.file, killed, f"{dt:.0f} s"))
            print(f"{m.id}: {killed} ({dt:.0f} s)", flush=True)
        print()
        print(table(rows))
        n = len(mutants)
        print(f"\n{n - survived} of {n} mutants killed")
        return 1 if survived else 0
    finally:
        if args.keep:
            print(f"kept: {copy}")
        else:
            shutil.rmtree(copy.parent, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
