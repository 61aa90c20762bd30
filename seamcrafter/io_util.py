"""File output: atomic where the target is a file, written through where it is not.

A regular file (or one a symbolic link points at) is written to a temporary file beside it,
then renamed over it: a crash, a kill or a full disk never leaves a half-written output under
the final name. A target that is not a file -- ``-`` (standard output), ``/dev/stdout`` and
``/dev/fd/N``, a character device such as ``/dev/null``, a FIFO -- is written into directly:
renaming a file over it would replace the device or the pipe with a plain file. A symbolic
link is left in place: the file it points at is the one written (atomically).

Temporary files are named ``.<name>.<pid>@<host>.<random>.part``; a run killed with SIGKILL
leaves them behind, and :func:`remove_stale_temps` removes those whose process is gone.
"""

from __future__ import annotations

import os
import re
import socket
import stat
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError

STDOUT = "-"  # the output path that means standard output


class _Target:
    """Where an output path really goes: ``path`` to write (the given one, or the file a
    symbolic link leads to) and ``how``: "file" (atomically), "through" (open and write into:
    a device, a FIFO) or "fd" (file descriptor ``fd`` of this process: ``-``, /dev/stdout)."""

    def __init__(self, path: Path, how: str, fd: int | None = None):
        self.path, self.how, self.fd = path, how, fd


def _target(path) -> _Target:
    """Resolve ``path`` (see :class:`_Target`). Raises OutputError for a folder or a loop of links."""
    if str(path) == STDOUT:
        return _Target(Path(STDOUT), "fd", 1)
    q = Path(path)
    for _ in range(40):  # the kernel's own limit on links followed
        if not q.is_symlink():
            break
        folder = os.path.realpath(q.parent)
        if folder == f"/proc/{os.getpid()}/fd" and q.name.isdigit():
            # /dev/stdout, /dev/fd/1, /proc/self/fd/1: the descriptor itself, not what it was
            # opened on (a pipe has no path; a file redirected to with >> must stay appended to)
            return _Target(q, "fd", int(q.name))
        if folder.startswith("/proc/"):
            return _Target(q, "through")  # another process's descriptor: only opening it reaches it
        q = q.parent / os.readlink(q)
    else:
        raise OutputError(path, "too many levels of symbolic links")
    try:
        st = os.stat(q)
    except FileNotFoundError:
        return _Target(q, "file")
    except OSError as exc:
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(path, "is a folder, not a file")
    return _Target(q, "file" if stat.S_ISREG(st.st_mode) else "through")


def ensure_writable(path) -> Path:
    """Create the parent folder if needed and check a file can be created there (or, for a
    device or pipe, that it can be written).

    Call it before expensive work so an unwritable output fails fast. Raises OutputError.
    """
    _checked(path)
    return Path(path)


def _checked(path) -> _Target:
    t = _target(path)
    if t.how == "fd":
        return t
    if t.how == "through":
        if not os.access(t.path, os.W_OK):
            raise OutputError(path, "is not writable")
        return t
    p = t.path
    parent = p.parent if str(p.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (OSError, FileExistsError) as exc:
        raise OutputError(path, f"can't create its folder ({exc.strerror or exc})") from None
    if not os.access(parent, os.W_OK):
        raise OutputError(path, "its folder is not writable")
    return t


# this host as temp file names spell it (no dots: they split the name's parts)
_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:40]


def _owner() -> str:
    """``<pid>@<host>`` for temp file names: whose they are, for :func:`remove_stale_temps`."""
    return f"{os.getpid()}@{_HOST}"


def _mkstemp(path, p: Path):
    try:
        return tempfile.mkstemp(prefix=f".{p.name}.{_owner()}.", suffix=".part", dir=str(p.parent))
    except OSError as exc:
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None


@contextmanager
def _through(path, t: _Target, mode: str):
    """A file object writing straight into ``t`` (a device, a pipe, a descriptor of ours)."""
    try:
        if t.how == "fd":
            if t.fd == 1 and str(t.path) == STDOUT:  # sys.stdout, as click.echo writes it (a test may have replaced it)
                if "b" in mode:
                    sys.stdout.flush()  # what was printed before comes first
                    fh = sys.stdout.buffer
                else:
                    fh = sys.stdout
                close = False
            else:
                sys.stdout.flush()  # what was printed before comes first
                fh = os.fdopen(os.dup(t.fd), mode)
                close = True
        else:
            fh = open(t.path, mode)  # noqa: SIM115 -- closed below
            close = True
    except OSError as exc:
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
    try:
        yield fh
        fh.flush()  # (no fsync: pipes and terminals have none, and there is nothing to rename after)
    except OSError as exc:
        raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
    finally:
        if close:
            try:
                fh.close()
            except OSError:  # the flush above already failed and said why
                pass


@contextmanager
def atomic_open(path, mode: str = "w"):
    """Open a temp file next to ``path``; on success rename it over ``path``, else delete it.
    ``path`` a symbolic link: the file it points at is replaced, the link kept; ``-``, a
    device or a FIFO: written into directly (see the module's note)."""
    t = _checked(path)
    if t.how != "file":
        with _through(path, t, mode) as fh:
            yield fh
        return
    p = t.path
    fd, tmp = _mkstemp(path, p)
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
    Targets that are not files (``-``, a device, a FIFO: see the module's note) are written
    into after every temp file is complete and before the renames: a failure there (a full
    /dev/full) still leaves the files untouched.
    """
    temps, through = [], []
    try:
        for path, data in items:
            t = _checked(path)
            if t.how != "file":
                through.append((path, t, data))
                continue
            fd, tmp = _mkstemp(path, t.path)
            temps.append((path, tmp, t.path))
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as exc:
                raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
        for path, t, data in through:
            with _through(path, t, "wb") as fh:
                fh.write(data)
        mode = _default_mode()
        while temps:
            path, tmp, p = temps[0]
            try:
                os.chmod(tmp, mode)
                os.replace(tmp, p)
            except OSError as exc:
                raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
            temps.pop(0)
    finally:
        for _, tmp, _ in temps:
            _unlink(tmp)


# a temp file's writer is gone if its process is (same host), or if it is older than this:
# a temp file lives only while its one output is written (seconds), so one an hour old was left
# by a process on another host sharing the folder, of an older seamcraft that didn't name its
# writer, or whose pid has since been taken by another process
STALE_TEMP_S = 3600.0

# ".<name>.<pid>@<host>.<random>.part", or an older seamcraft's ".<name>.<random>.part" (the
# name taken as short as it can be: a name's own dots are no random part)
_TEMP = re.compile(r"^\.(?P<name>.+?)\.(?:(?P<pid>\d+)@(?P<host>[A-Za-z0-9-]*)\.)?[^.]+\.part$")


def remove_stale_temps(paths) -> int:
    """Delete the temp files a killed run left beside ``paths`` (outputs it would write): those
    of a process of this host that is no longer running, and any older than STALE_TEMP_S.
    Another live run's temp files stay. One listing per folder. Returns how many went."""
    by_folder: dict = {}
    for p in paths:
        try:
            t = _target(p)  # (a symbolic link's temp files are beside the file it points at)
        except OutputError:  # a folder: its writer will say so
            continue
        if t.how == "file":
            by_folder.setdefault(t.path.parent, set()).add(t.path.name)
    gone = 0
    now = time.time()
    for folder, names in by_folder.items():
        try:
            entries = list(os.scandir(folder))
        except OSError:  # no folder yet: nothing left in it
            continue
        for e in entries:
            m = _TEMP.match(e.name)
            if m is None or m["name"] not in names:
                continue
            try:
                old = now - e.stat(follow_symlinks=False).st_mtime > STALE_TEMP_S
                if old or (m["pid"] and m["host"] == _HOST and not _alive(int(m["pid"]))):
                    os.unlink(e.path)
                    gone += 1
            except OSError:  # gone already (another run cleaning too)
                continue
    return gone


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except OSError:
        return True
    return True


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


def try_claim(path):
    """Claim the work a claim file stands for: a handle (for :func:`release_claim`) if this
    process now holds it, None if a live process does.

    The claim is an exclusive lock (flock) on ``path``, which holds the holder's pid and host
    for a person to read. The kernel drops a lock when its holder dies however it dies, so a
    claim of a killed run is free at once: no pid to check (and none reused since) and no age
    to guess. A claim is held by the processes forked while it is, too: a worker still
    computing keeps it. Where there is no flock (Windows), every claim succeeds. Raises
    OutputError if the claim file can't be made."""
    try:
        import fcntl
    except ImportError:
        return (None, -1)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(path, f"can't write ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except OSError:  # no locks on this file system: no claims, every run does all its work
            os.close(fd)
            return (None, -1)
        # the holder before may have removed the file (release_claim) between our open and
        # our lock: the lock is then on a file no other run finds; take the one at the path
        try:
            st, now = os.fstat(fd), os.stat(path)
            same = (st.st_dev, st.st_ino) == (now.st_dev, now.st_ino)
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{_owner()}\n".encode())
            return (path, fd)
        os.close(fd)


def release_claim(handle) -> None:
    """Give a claim of :func:`try_claim` back: its file removed, then its lock dropped (in that
    order: a run waiting for it never locks a file that is about to go)."""
    path, fd = handle
    if fd < 0:
        return
    try:
        os.unlink(path)
    except OSError:
        pass
    os.close(fd)
