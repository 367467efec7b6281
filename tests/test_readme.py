"""Every `olap ...` command of the README's own shell blocks runs as written (issue 29).

The commands are read from the README's ```sh blocks (```text blocks hold the synopses, with
their [OPTIONS]), in order, and each is run as a user would run it from the repository's
folder: in a fresh folder that holds the repository's problems/, tracks/, tests/ and bench/
(links) and ../shared beside it, so that the files a command writes (olap_out/, sweep.csv,
report.html, ...) land there and later commands find them, as the Quickstart's `olap solve`
writes the olap_out/lap_ocp.csv that `olap report` reads. The track catalogue is seeded from
../shared/tracks with `olap tracks seed` and the network is a closed port. Commands that need
../shared (a path into it, or a catalogue track) skip when it is absent; every other command
must exit 0.
"""
from __future__ import annotations

import os
import re
import shlex
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from conftest import ROOT, shared_dir

README = ROOT / "README.md"
LINKED = ("problems", "tracks", "tests", "bench")  # what the commands name, from the repository
TIMEOUT = 900  # s a command may take at most (the slowest, a stint plan, takes ~20 s)


def readme_commands(text: str) -> list:
    """The olap commands of ``text``'s ```sh blocks, in order, as argument lists without the
    program (``.venv/bin/olap`` counts as ``olap``; ``a && b`` are two commands; a trailing
    comment is dropped)."""
    out = []
    for block in re.findall(r"^```sh\n(.*?)^```", text, flags=re.S | re.M):
        for line in block.splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words and words[0] in ("olap", ".venv/bin/olap"):
                    out.append(words[1:])
    return out


COMMANDS = readme_commands(README.read_text(encoding="utf-8"))


def _closed_port_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def _needs_shared(args, cwd: Path) -> bool:
    """A command that reads ../shared: a path into it, or a catalogue track (seeded from it)."""
    if any("../shared" in a for a in args):
        return True
    if args[:2] == ["tracks", "get"]:
        return True
    for flag, value in zip(args, args[1:]):
        if flag == "--track" and not (cwd / value).exists():
            return True  # a catalogue name
    for a in args:
        if a.endswith(".toml") and (cwd / a).is_file():
            data = tomllib.loads((cwd / a).read_text(encoding="utf-8"))
            if "catalogue" in data.get("track", {}):
                return True
    return False


class Workspace:
    """The folder the README's commands run in, and the results of those run so far."""

    def __init__(self, root: Path):
        self.root = root
        self.cwd = root / "repo"
        self.cwd.mkdir()
        for name in LINKED:
            (self.cwd / name).symlink_to(ROOT / name, target_is_directory=True)
        shared = shared_dir()
        self.shared = (shared / "tracks").is_dir()
        if self.shared:
            (root / "shared").symlink_to(shared, target_is_directory=True)
        self.env = dict(os.environ, OLAP_DATA_DIR=str(root / "data"),
                        OLAP_DATA_URL=_closed_port_url())
        self.env.pop("CI", None)  # nothing here asks for a browser
        self.done = {}  # index -> (returncode, stdout, stderr, seconds)
        if self.shared:
            res = self.olap(["tracks", "seed", "../shared/tracks"])
            assert res[0] == 0, res[2]

    def olap(self, args):
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "olap.cli", *args], cwd=self.cwd,
                             env=self.env, capture_output=True, text=True, timeout=TIMEOUT)
        return res.returncode, res.stdout, res.stderr, time.perf_counter() - t0

    def run_upto(self, k):
        """Run commands 0..k (those not run yet, in order: a later one may read what an
        earlier one wrote), skipping those that need ../shared when it is absent."""
        for j in range(k + 1):
            if j in self.done:
                continue
            if not self.shared and _needs_shared(COMMANDS[j], self.cwd):
                self.done[j] = None
                continue
            self.done[j] = self.olap(COMMANDS[j])
        return self.done[k]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return Workspace(tmp_path_factory.mktemp("readme"))


def test_the_readme_has_its_commands():
    """The reader finds the README's commands: the Quickstart's first, every subcommand, and
    no synopsis (a [OPTION] or an a|b choice is no command)."""
    assert COMMANDS[0] == ["solve"]  # the Quickstart
    assert len(COMMANDS) >= 20
    subs = {c[0] for c in COMMANDS}
    assert {"solve", "pareto", "sweep", "gradients", "validate", "fit", "report", "tracks",
            "stint"} <= subs
    for c in COMMANDS:
        assert not any(re.search(r"^\[|\|", a) for a in c), c


def _id(args):
    return " ".join(args)[:70]


@pytest.mark.parametrize("k", range(len(COMMANDS)), ids=[_id(c) for c in COMMANDS])
def test_readme_command_runs_as_written(workspace, k, request):
    args = COMMANDS[k]
    res = workspace.run_upto(k)
    if res is None:
        pytest.skip(f"needs ../shared (absent): olap {' '.join(args)}")
    rc, out, err, seconds = res
    assert rc == 0, (f"olap {' '.join(args)} exited {rc} after {seconds:.1f} s:\n"
                     f"{err[-3000:]}\n{out[-2000:]}")
    request.node.user_properties.append(("seconds", seconds))
