"""Small I/O helpers: TOML reading with line-numbered errors, atomic writes."""
from __future__ import annotations

import contextlib
import os
import tempfile
import tomllib
from pathlib import Path

from .errors import OlapError


def read_toml(path, error=OlapError) -> dict:
    """Parse a TOML file; syntax errors name the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: TOML syntax error: {exc}") from None


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    An exception (or Ctrl-C) inside the block removes the temporary file, so ``path`` is either
    the old file or the complete new one, never half a file.
    An ``OSError`` (folder not writable, a file where the folder should be, disk full) becomes
    an ``OlapError`` naming ``path``.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.",
                                   suffix=suffix or path.suffix or ".tmp", dir=path.parent)
    except (FileExistsError, NotADirectoryError) as exc:  # a file where a folder should be
        blocker = next((p for p in (path.parent, *path.parent.parents) if p.is_file()),
                       path.parent)
        raise OlapError(f"{path}: cannot write ({blocker} is a file, not a folder)") from exc
    except OSError as exc:
        raise OlapError(f"{path}: cannot write ({_reason(exc)})") from exc
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it owner-only; give the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OlapError(f"{path}: cannot write ({_reason(exc)})") from exc
        raise


def _reason(exc: OSError) -> str:
    if exc.strerror and exc.filename:
        return f"{exc.strerror}: {exc.filename}"
    return exc.strerror or str(exc)


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def check_writable(folder) -> None:
    """Raise ``OlapError`` now if files cannot be written into ``folder``, so that a long
    solve does not end on an unwritable output. Nothing is created: the folder, or the first
    of its parents that exists, must be a writable folder."""
    folder = Path(folder)
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise OlapError(f"{folder}: cannot write ({probe} is a file, not a folder)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OlapError(f"{folder}: cannot write (Permission denied: {probe})")
