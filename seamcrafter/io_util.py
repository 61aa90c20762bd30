"""Atomic file output: write to a temporary file beside the target, then rename.

A crash, a kill or a full disk never leaves a half-written output under the final name.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError


def ensure_writable(path) -> Path:
    """Create the parent folder if needed and check a file can be created there.

    Call it before expensive work so an unwritable output fails fast. Raises OutputError.
    """
    p = Path(path)
    if p.exists() and p.is_dir():
        raise OutputError(path, "is a folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (OSError, FileExistsError) as exc:
        raise OutputError(path, f"can't create its folder ({exc.strerror or exc})") from None
    if not os.access(parent, os.W_OK):
        raise OutputError(path, "its folder is not writable")
    return p


@contextmanager
def atomic_open(path, mode: str = "w"):
    """Open a temp file next to ``path``; on success rename it over ``path``, else delete it."""
    p = ensure_writable(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=str(p.parent))
    except OSError as exc:
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _default_mode())
        os.replace(tmp, p)
    except OSError as exc:
        _unlink(tmp)
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
    except BaseException:
        _unlink(tmp)
        raise


def _default_mode() -> int:
    """The mode a plain open() would give a new file (mkstemp makes them 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _unlink(tmp):
    try:
        os.unlink(tmp)
    except OSError:
        pass


def atomic_write_text(path, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_bytes(path, data: bytes) -> None:
    with atomic_open(path, "wb") as fh:
        fh.write(data)


def atomic_write_all(items) -> None:
    """Write several files all-or-nothing: items is [(path, bytes)].

    Every file is first written to a temp file beside its target; only when all succeeded are
    they renamed into place. If any write fails, no target is touched and the temps are removed.
    """
    temps = []
    try:
        for path, data in items:
            p = ensure_writable(path)
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=str(p.parent))
            except OSError as exc:
                raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
            temps.append((tmp, p))
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
        mode = _default_mode()
        for tmp, p in temps:
            os.chmod(tmp, mode)
            os.replace(tmp, p)
        temps = []
    finally:
        for tmp, _ in temps:
            _unlink(tmp)


def parquet_meta(path, key: bytes, newest: int, what: str, error=None) -> dict:
    """The JSON seamcraft metadata stored under ``key`` in a Parquet file's footer.

    Raises ``error`` (a SeamcraftError class; SeamcraftError by default) naming the file when it
    can't be read, isn't ``what`` (no such key) or has a schema_version newer than ``newest``.
    """
    import json

    import pyarrow.parquet as pq

    from .errors import SeamcraftError

    error = error or SeamcraftError
    try:
        kv = pq.read_metadata(str(path)).metadata or {}
    except Exception as exc:  # noqa: BLE001 -- pyarrow raises several types on a damaged file
        raise error(path, f"not a readable Parquet file ({str(exc).splitlines()[0][:200]})") from None
    if key not in kv:
        raise error(path, f"not a {what} (no {key.decode()} metadata)")
    meta = json.loads(kv[key])
    if meta.get("schema_version", 0) > newest:
        raise error(path, f"schema_version {meta['schema_version']} is newer than this seamcraft reads "
                          f"({newest}); upgrade seamcraft")
    return meta


def read_text(path, error, what: str, missing: str = "no such file") -> str:
    """The text of a UTF-8 file. Raises ``error(path, problem)`` (a SeamcraftError class) when
    it is missing (``missing``), a folder ("is a folder, not a <what>") or unreadable."""
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except FileNotFoundError:
        raise error(path, missing) from None
    except IsADirectoryError:
        raise error(path, f"is a folder, not a {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(path, f"can't read ({getattr(exc, 'strerror', None) or exc})") from None


def file_sha256(path) -> str:
    """Hex SHA-256 of a file's bytes, read in 4 MiB blocks."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 22):
            h.update(block)
    return h.hexdigest()
