"""Threads that each run one isolated child at a time, and stop whole on Ctrl-C.

A terminal's Ctrl-C sends SIGINT to every process of the foreground group: each forked child
would raise KeyboardInterrupt wherever it was (multiprocessing then prints "Process
ForkProcess-1:" and a traceback), and a SIGINT sent to the parent alone would leave it waiting
for children that go on writing outputs the run no longer records. Here the threads, and so
every process they fork, have SIGINT blocked; it reaches only the waiting main thread, which
stops the threads, kills the children and raises KeyboardInterrupt once all have ended.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading

from .isolate import run_isolated


def run_workers(work, workers: int) -> None:
    """``work(stop)`` in ``workers`` threads at once; returns when all have returned.

    ``stop`` is a threading.Event set on Ctrl-C: ``work`` then takes no more items and records
    nothing more (what it is recording, it finishes). The children of run_isolated are then
    killed (their own workers die with them: isolate's PR_SET_PDEATHSIG) and KeyboardInterrupt
    is raised here once every thread has ended. An exception of a thread is raised here too.
    """
    stop = threading.Event()
    errors: list = []

    def body():
        try:
            work(stop)
        except BaseException as exc:  # noqa: BLE001 -- raised again in the caller's thread
            errors.append(exc)
            stop.set()

    can_mask = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    threads: list = []
    try:
        if can_mask:  # threads inherit the mask of the thread that starts them, children that of the thread forking
            old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            for k in range(max(1, int(workers))):
                threads.append(threading.Thread(target=body, daemon=True, name=f"seamcraft-worker-{k}"))
                threads[-1].start()
        finally:
            if can_mask:  # (a Ctrl-C meanwhile is raised here, and handled below like any other)
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for t in threads:
            while t.is_alive():
                t.join(0.5)
    except KeyboardInterrupt:
        stop.set()
        _end(threads)
        raise
    if errors:
        raise errors[0]


def _end(threads) -> None:
    """Kill the children until every thread has seen ``stop`` and ended (a thread may fork once
    more before it looks); a second Ctrl-C meanwhile is ignored, not a traceback."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        previous = None
    try:
        while any(t.is_alive() for t in threads):
            for child in mp.active_children():
                child.kill()
            for t in threads:
                t.join(0.05)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def map_isolated_interruptibly(fn, items, workers: int = 1, timeout: float = float("inf"), on_done=None) -> list:
    """isolate.map_isolated (``run_isolated(fn, item)`` for every item, ``workers`` at once:
    the Outcomes in the order of ``items``), stopped whole on Ctrl-C (:func:`run_workers`).
    ``on_done(index, outcome)`` is called as each ends, one call at a time."""
    items = list(items)
    out: list = [None] * len(items)
    queue = iter(range(len(items)))
    lock = threading.Lock()

    def work(stop):
        while not stop.is_set():
            with lock:
                i = next(queue, None)
            if i is None:
                return
            o = run_isolated(fn, items[i], timeout=timeout)
            if stop.is_set():
                return
            out[i] = o
            if on_done is not None:
                with lock:
                    on_done(i, o)

    if items:
        run_workers(work, min(max(1, int(workers)), len(items)))
    return out
