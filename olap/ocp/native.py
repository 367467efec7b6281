"""Native code of a segment's functions: the SX functions of ``olap.ocp.assembly`` compiled by
the machine's C compiler and loaded in their place, so that IPOPT's function evaluations run
compiled code instead of CasADi's SX virtual machine (the same arithmetic: the laps agree to
the last bits; Spa at 2 m, point mass, free line: 0.47 -> 0.25 s of a solve's evaluations; the
two-track car 1.11 -> 0.30 s; ``bench/bench_ocp.py``, with ``OLAP_NATIVE=0`` for the virtual
machine).

The C source of a segment (CasADi's code generator) does not depend on the track, only on the
car's structure, the line and the planning mode: it is compiled once and kept in the cache
folder (``olap.util.diskcache.cache_dir() / "native"``, named by a hash of the source, the compiler
and its flags), written atomically, so that later processes load it in milliseconds. With the
cache off (``OLAP_CACHE_DIR=0``) each process compiles into a temporary folder of its own.

``OLAP_NATIVE``: ``0`` / ``off`` runs the virtual machine (the reference); the default uses
native code when a C compiler is found (``CC``, else ``cc``, ``gcc`` or ``clang`` on the
PATH) and falls back to the virtual machine, with one warning, if compiling or loading fails.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from functools import lru_cache
from pathlib import Path

NATIVE_ENV = "OLAP_NATIVE"
# -O2: once per shape, cached (a free line's derivatives, gcc 12: point mass 0.41 s, two-track
# 0.92 s, dynamic 1.69 s; -O1 0.36, 0.72, 1.27 s and a few per cent slower to run)
FLAGS = ("-O2", "-fPIC", "-shared")
_OFF = ("0", "off", "no", "false", "none")
_warned: set = set()


def enabled() -> bool:
    """Whether native code is asked for (``OLAP_NATIVE`` not 0 / off) and a compiler exists."""
    if os.environ.get(NATIVE_ENV, "").strip().lower() in _OFF:
        return False
    return compiler() is not None


@lru_cache(maxsize=None)
def _compiler(cc_env: str | None):
    names = [cc_env] if cc_env else ["cc", "gcc", "clang"]
    for name in names:
        path = shutil.which(name)
        if path:
            try:
                version = subprocess.run([path, "--version"], capture_output=True, text=True,
                                         timeout=30).stdout.splitlines()[:1]
            except (OSError, subprocess.SubprocessError):
                continue
            return path, (version[0] if version else "")
    return None


def compiler():
    """(path, version line) of the C compiler, or None."""
    return _compiler(os.environ.get("CC") or None)


def functions(fns: dict) -> dict:
    """``fns`` ({key: SX Function}) as native Functions of the same names, inputs and outputs
    (``casadi.external`` of one compiled library, which holds no derivatives of them: CasADi
    must not differentiate these, ``olap.ocp.ipopt.solver``); ``fns`` itself when native code
    is off or cannot be had (warned once per reason). A cached library that does not load
    (damaged) is compiled again."""
    if not enabled():
        return fns
    import casadi as ca

    for attempt in (0, 1):
        try:
            library = _library(fns)
        except _Failure as exc:
            _warn(str(exc))
            return fns
        try:
            return {k: ca.external(f.name(), str(library)) for k, f in fns.items()}
        except RuntimeError as exc:
            library.unlink(missing_ok=True)
            if attempt:
                detail = (str(exc).strip().splitlines() or ["no message"])[-1]
                _warn(f"{library}: cannot load ({detail})")
    return fns


class _Failure(Exception):
    pass


def _source(fns: dict) -> str:
    """The C source (CasADi's code generator) of ``fns``, one translation unit."""
    import casadi as ca

    gen = ca.CodeGenerator("olap_segment", {"with_header": False})
    for f in fns.values():
        gen.add(f)
    return gen.dump()


def _library(fns: dict) -> Path:
    """The compiled library of ``fns``: from the cache folder, else compiled into it."""
    import casadi as ca

    source = _source(fns)
    cc, version = compiler()
    digest = hashlib.blake2b(digest_size=20)
    for part in (source, cc, version, " ".join(FLAGS), ca.__version__):
        digest.update(part.encode())
        digest.update(b"\0")
    path = _folder() / f"segment-{digest.hexdigest()}.so"
    if not path.is_file():
        _compile(cc, source, path)
    return path


def _folder() -> Path:
    from ..util.diskcache import cache_dir

    base = cache_dir()
    if base is not None:
        folder = base / "native"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            pass
    return _private_folder()


@lru_cache(maxsize=1)
def _private_folder() -> Path:
    """A temporary folder of this process (the cache off or not writable), removed at exit."""
    folder = Path(tempfile.mkdtemp(prefix="olap-native-"))
    atexit.register(shutil.rmtree, folder, True)
    return folder


def _compile(cc, source, path: Path):
    """Compile ``source`` into the library ``path``, atomically (``olap.util.fileio.atomic_path``: a
    concurrent process sees no library or a whole one). A timeout or a Ctrl-C kills the
    compiler (``subprocess.run``) and leaves no file."""
    from ..util.fileio import atomic_path
    from ..errors import OlapError

    try:
        with atomic_path(path, suffix=".so") as tmp:
            src = tmp.with_suffix(".c")
            try:
                src.write_text(source)
                run = subprocess.run([cc, *FLAGS, "-o", str(tmp), str(src), "-lm"],
                                     capture_output=True, text=True, timeout=600)
            except (OSError, subprocess.SubprocessError) as exc:
                raise _Failure(f"{cc}: {exc}") from None
            finally:
                src.unlink(missing_ok=True)
            if run.returncode != 0:
                detail = (run.stderr.strip().splitlines() or ["no message"])[-1]
                raise _Failure(f"{cc} failed on the segment code ({detail})")
    except OlapError as exc:  # the cache folder cannot be written after all
        raise _Failure(str(exc)) from None


def _warn(message):
    if message not in _warned:
        _warned.add(message)
        from ..errors import OlapWarning

        warnings.warn(f"native code of the OCP unavailable, CasADi's virtual machine evaluates "
                      f"it instead: {message} (OLAP_NATIVE=0 silences this)", OlapWarning,
                      stacklevel=3)
