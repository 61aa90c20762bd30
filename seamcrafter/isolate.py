"""Run a function in a child process with a time limit.

For work that may crash the interpreter (a native library's SIGSEGV) or stall: the parent
records the failure and goes on. Used by the corpus checks and benchmarks.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any


@dataclass
class Outcome:
    status: str  # "ok", "error" (raised), "crashed" (died, e.g. SIGSEGV), "timeout"
    value: Any = None
    error: str | None = None
    exitcode: int | None = None


def _child(conn, fn, args, kwargs):
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # report, never hang the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"))
    finally:
        conn.close()


# Callers run children from several threads (bench --workers). A child forked while another
# thread's pipe is still open in the parent inherits its write end, and that pipe then never
# reports EOF when its own child dies: a crash would read as a timeout. Forks are serialised
# until the parent has closed its copy; the wait below also watches the child itself.
_FORK_LOCK = threading.Lock()


def run_isolated(fn, *args, timeout: float = 60.0, **kwargs) -> Outcome:
    """Call ``fn(*args, **kwargs)`` in a forked child; return its result or how it failed."""
    ctx = mp.get_context("fork")
    with _FORK_LOCK:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child, args=(send, fn, args, kwargs), daemon=True)
        proc.start()
        send.close()
    try:
        status, value = "timeout", None
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if recv.poll(max(0.0, min(left, 0.2))):
                try:
                    status, value = recv.recv()
                except EOFError:
                    status, value = "crashed", None
                break
            if not proc.is_alive() and not recv.poll(0):
                status, value = "crashed", None  # died without a word (SIGSEGV, os._exit)
                break
            if left <= 0:
                break
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        recv.close()
    if status == "ok":
        return Outcome("ok", value=value, exitcode=proc.exitcode)
    if status == "error":
        return Outcome("error", error=value, exitcode=proc.exitcode)
    if status == "timeout":
        return Outcome("timeout", error=f"no result within {timeout:g} s", exitcode=proc.exitcode)
    return Outcome("crashed", error=f"child died (exit code {proc.exitcode})", exitcode=proc.exitcode)
