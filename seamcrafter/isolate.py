"""Run a function in a child process with a time limit.

For work that may crash the interpreter (a native library's SIGSEGV) or stall: the parent
records the failure and goes on. Used by the corpus checks and benchmarks.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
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
        _one_torch_thread()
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


def map_isolated(fn, items, workers: int = 1, timeout: float = float("inf"), on_done=None) -> list[Outcome]:
    """``run_isolated(fn, item)`` for every item, ``workers`` children at once: the Outcomes in
    the order of ``items``. ``on_done(index, outcome)`` is called in this thread as each ends."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    items = list(items)
    out: list = [None] * len(items)
    with ThreadPoolExecutor(max(1, int(workers))) as pool:
        futures = {pool.submit(run_isolated, fn, item, timeout=timeout): i for i, item in enumerate(items)}
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = fut.result()
            if on_done is not None:
                on_done(i, out[i])
    return out


def can_fork() -> bool:
    """Whether children can be forked here (not on Windows)."""
    return "fork" in mp.get_all_start_methods()


def failure_reason(outcome: Outcome, limit_s: float | None = None) -> str:
    """One line saying why an isolated call gave no result (an Outcome that isn't ok)."""
    if outcome.status == "timeout":
        return f"no result within {limit_s:g} s (--limit-s)" if limit_s else (outcome.error or "timeout")
    if outcome.status == "crashed":
        code = outcome.exitcode
        if code is not None and code < 0:
            import signal

            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"the process died ({name})" + (" (out of memory?)" if name == "SIGKILL" else "")
        return f"the process died (exit code {code})"
    first = (outcome.error or "unknown error").splitlines()[0]  # a raised bug: its last line, no traceback
    return "out of memory" if first.startswith("MemoryError") else f"internal error ({first})"


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _die_with_parent(parent: int) -> None:
    """In a forked child: be killed when ``parent`` dies, however it dies (Linux; elsewhere the
    child finishes its task and its write to the closed pipe ends it). A predict killed at its
    time limit (``run_isolated``'s SIGKILL) must not leave its workers computing on."""
    import sys

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # it died before that took hold
        os._exit(1)


def _become_worker(parent: int) -> None:
    """In a child just forked to compute: die with ``parent`` (:func:`_die_with_parent`), and
    write nothing to the terminal -- another thread of the parent (a progress bar) may have held
    a stream's lock at the fork, and a warning written to that stream would wait for it forever."""
    import warnings

    _die_with_parent(parent)
    warnings.simplefilter("ignore")
    _one_torch_thread()


def _one_torch_thread() -> None:
    """In a forked child: torch on one thread, if this process had imported it. torch's OpenMP
    thread pool does not survive a fork -- a child whose parent had run a parallel torch op
    waits forever in its own first one (bench's model child loading a checkpoint, after the
    parent had sampled) -- and one thread never enters the pool."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def fork_map(fn, n_tasks: int, workers: int, cost=None) -> list:
    """``[fn(0), ..., fn(n_tasks - 1)]``, computed by up to ``workers`` processes: this one and
    forked children (which see everything this process holds, so nothing is pickled on the
    way in; only the results come back, through pipes).

    The tasks wait in a queue, longest first by ``cost`` (n_tasks,), e.g. faces; each process
    takes the next as it becomes free. Which process computes a task never changes its
    result, so the output is the same for any ``workers``. Without fork, or with one worker or
    task, it is a plain loop. Raises RuntimeError if a child dies or raises (its error in the
    message).

    Uses os.fork directly, not multiprocessing: it also works inside a daemonic process (each
    ``run_isolated`` child), where multiprocessing refuses to start children. For tasks that
    depend on others' results: :class:`TaskPool`.
    """
    import pickle
    import signal

    workers = max(1, min(int(workers), n_tasks))
    if workers <= 1 or not can_fork():
        return [fn(i) for i in range(n_tasks)]
    cost = [1.0] * n_tasks if cost is None else [float(c) for c in cost]
    order = sorted(range(n_tasks), key=lambda i: (-cost[i], i))
    queue_r, queue_w = os.pipe()  # task ids, 4 bytes each: a read of 4 bytes takes one whole

    def drain():
        out = {}
        while True:
            b = os.read(queue_r, 4)
            if len(b) < 4:
                return out
            i = int.from_bytes(b, "little")
            out[i] = fn(i)

    children = []
    try:
        for _ in range(workers - 1):
            r, w = os.pipe()
            parent = os.getpid()
            pid = os.fork()
            if pid == 0:  # the child: compute, send, and leave without running any cleanup
                code = 0
                try:
                    _become_worker(parent)
                    os.close(r)
                    os.close(queue_w)
                    try:
                        data = pickle.dumps(("ok", drain()), protocol=pickle.HIGHEST_PROTOCOL)
                    except BaseException as exc:
                        data = pickle.dumps(("error", f"{type(exc).__name__}: {exc}"))
                    with os.fdopen(w, "wb") as fh:
                        fh.write(data)
                except BaseException:
                    code = 1
                finally:
                    os._exit(code)
            os.close(w)
            children.append((pid, r))
        ids = b"".join(i.to_bytes(4, "little") for i in order)
        for k in range(0, len(ids), 4096):  # in writes of at most PIPE_BUF: whole records only
            os.write(queue_w, ids[k:k + 4096])
        os.close(queue_w)
        queue_w = -1
        out = drain()
        while children:
            pid, r = children[0]
            with os.fdopen(r, "rb") as fh:
                data = fh.read()
            _, status = os.waitpid(pid, 0)
            children.pop(0)
            if not data:
                sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
                raise RuntimeError(f"a worker process died ({'signal ' + str(sig) if sig else 'exit code ' + str(os.WEXITSTATUS(status))})")
            kind, value = pickle.loads(data)
            if kind != "ok":
                raise RuntimeError(f"a worker process failed: {value}")
            out.update(value)
    finally:
        for fd in (queue_r, queue_w):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        for pid, r in children:  # on an error: don't leave children behind
            try:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            except OSError:
                pass
            try:
                os.close(r)
            except OSError:
                pass
    return [out[i] for i in range(n_tasks)]


def _send(fd: int, data: bytes) -> None:
    """One message on a pipe: its length (8 bytes), then the bytes, all of them."""
    view = memoryview(len(data).to_bytes(8, "little") + data)
    while len(view):
        view = view[os.write(fd, view):]


def _receive(fd: int) -> bytes | None:
    """The next message :func:`_send` put on a pipe, or None at its end (the writer is gone)."""
    head = _read_exactly(fd, 8)
    if head is None:
        return None
    body = _read_exactly(fd, int.from_bytes(head, "little"))
    return body


def _read_exactly(fd: int, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return None
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def _widen(fd: int) -> int:
    """A pipe's buffer made 1 MiB where the system allows (Linux; 64 KiB by default): a chunk's
    payload (its faces, proxy and creases, a few hundred KiB) is then written at once, not in
    turns with the process reading it while the other CPU is busy. Returns the bytes it now
    holds for certain (16 KiB where the system doesn't say)."""
    try:
        import fcntl

        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        return int(fcntl.fcntl(fd, getattr(fcntl, "F_GETPIPE_SZ", 1032)))
    except (ImportError, OSError):
        return 16 * 1024


class TaskPool:
    """``fn(payload)`` for payloads submitted while earlier tasks run, by up to ``workers``
    forked processes: each payload is pickled to the process that takes it, each result
    pickled back as soon as it is done, so a task can wait for what earlier ones found (predict:
    a chunk of a mesh starts once its half of the mesh is decimated, not the whole mesh)::

        with TaskPool(fn, workers) as pool:
            pool.submit(key, payload, cost)
            while (done := pool.next()) is not None:
                key, value = done  # (submit more here)

    Queued tasks are taken highest ``cost`` first (then in the order submitted) by whichever
    process is free. The processes are forked when the pool opens: ``fn`` and what it reads
    are those of that moment; this process only hands out tasks and waits. Which process runs
    a task never changes its result. Without fork, or with one worker, ``next`` runs the task
    here, in the same queue order. Raises RuntimeError from ``next`` if a worker raises or dies
    (its error in the message); the other workers are killed when the pool closes.

    Uses os.fork directly, not multiprocessing: it also works inside a daemonic process (each
    ``run_isolated`` child), where multiprocessing refuses to start children.
    """

    def __init__(self, fn, workers: int):
        self.fn = fn
        self.workers = max(1, int(workers))
        self._queue: list = []  # heap of (-cost, order submitted, key, payload)
        self._submitted = 0
        self._idle: list = []  # workers (pid, task pipe's write end, result pipe's read end)
        self._busy: dict = {}  # result fd -> (worker, keys of the tasks it was sent, in order)
        self._children: list = []
        self._room: dict = {}  # task pipe -> the bytes it holds for certain

    def __enter__(self):
        if self.workers > 1 and can_fork():
            try:
                for _ in range(self.workers):
                    self._fork()
            except BaseException:
                self._close(kill=True)
                raise
        return self

    def __exit__(self, exc_type, exc, tb):
        self._close(kill=exc_type is not None or bool(self._busy))
        return False

    def submit(self, key, payload, cost: float = 0.0) -> None:
        """Queue ``fn(payload)``; :meth:`next` returns (key, its result) once it is done."""
        import heapq

        heapq.heappush(self._queue, (-float(cost), self._submitted, key, payload))
        self._submitted += 1

    def next(self):
        """(key, result) of the next task to finish -- the free processes given queued tasks
        first -- or None when no task is queued or running."""
        import heapq
        import pickle
        import select

        if not self._children:  # here, one at a time
            if not self._queue:
                return None
            _, _, key, payload = heapq.heappop(self._queue)
            return key, self.fn(payload)
        while self._idle and self._queue:
            worker = self._idle.pop()
            self._busy[worker[2]] = (worker, [])
            self._give(worker)
        if not self._busy:
            return None
        ready, _, _ = select.select(sorted(self._busy), [], [])
        fd = ready[0]
        worker, keys = self._busy[fd]
        if len(keys) == 1 and self._queue:
            # it is sending its result: its next task goes now, and waits in its pipe while
            # this process reads and unpickles the result (a round trip less per task: on a
            # mesh of 32 chunks, 10-20 ms) -- if it fits the pipe: the worker reads it only
            # once its result is all written, and this process would wait for that forever
            self._give(worker, ahead=True)
        data = _receive(fd)
        if data is None:
            del self._busy[fd]
            status = 0
            try:
                _, status = os.waitpid(worker[0], 0)
            except ChildProcessError:
                pass
            self._children.remove(worker)
            for end in worker[1:]:
                os.close(end)
            sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
            raise RuntimeError(f"a worker process died ({'signal ' + str(sig) if sig else 'exit code ' + str(os.WEXITSTATUS(status))})")
        key = keys.pop(0)
        if not keys:
            del self._busy[fd]
            self._idle.append(worker)
        kind, value = pickle.loads(data)
        if kind != "ok":
            raise RuntimeError(f"a worker process failed: {value}")
        return key, value

    def _give(self, worker, ahead: bool = False) -> None:
        """The queued task of the highest cost sent to ``worker`` (busy, in ``_busy``); with
        ``ahead`` (the worker is still on its task, its pipe empty) only if it fits the pipe."""
        import heapq
        import pickle

        cost, order, key, payload = heapq.heappop(self._queue)
        data = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
        if ahead and len(data) + 8 > self._room[worker[1]]:
            heapq.heappush(self._queue, (cost, order, key, payload))
            return
        try:
            _send(worker[1], data)
        except BrokenPipeError:  # it died while waiting for work (killed from outside)
            raise RuntimeError("a worker process died (its task pipe closed)") from None
        self._busy[worker[2]][1].append(key)

    def _fork(self) -> None:
        import pickle

        task_r, task_w = os.pipe()
        result_r, result_w = os.pipe()
        room = _widen(task_w)
        _widen(result_w)
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the child: take tasks until the pipe closes, and leave without any cleanup
            code = 0
            try:
                _become_worker(parent)
                os.close(task_w)
                os.close(result_r)
                for _, w, r in self._children:  # the other workers' pipes: theirs alone
                    os.close(w)
                    os.close(r)
                while (msg := _receive(task_r)) is not None:
                    try:
                        out = ("ok", self.fn(pickle.loads(msg)))
                        data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
                    except BaseException as exc:
                        data = pickle.dumps(("error", f"{type(exc).__name__}: {exc}"))
                    _send(result_w, data)
            except BaseException:
                code = 1
            finally:
                os._exit(code)
        os.close(task_r)
        os.close(result_w)
        worker = (pid, task_w, result_r)
        self._room[task_w] = room
        self._children.append(worker)
        self._idle.append(worker)

    def _close(self, kill: bool) -> None:
        import signal

        for pid, w, r in self._children:
            if kill:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            for fd in (w, r):  # an idle worker's task pipe closing ends it
                try:
                    os.close(fd)
                except OSError:
                    pass
        for pid, _, _ in self._children:
            try:
                os.waitpid(pid, 0)
            except OSError:
                pass
        self._children, self._idle, self._busy = [], [], {}
