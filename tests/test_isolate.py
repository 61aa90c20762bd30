"""run_isolated: results, errors, crashes and stalls of a child process, also from threads."""

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

from seamcrafter.isolate import run_isolated


def _square(x):
    return x * x


def _raise():
    raise ValueError("bad input")


def _segfault():
    import faulthandler

    faulthandler.disable()  # pytest's handler would print a traceback dump into the test log
    os.kill(os.getpid(), signal.SIGSEGV)


def _sleep(s):
    time.sleep(s)
    return s


def test_value_comes_back():
    out = run_isolated(_square, 7, timeout=20)
    assert out.status == "ok" and out.value == 49


def test_an_exception_is_an_error_with_its_message():
    out = run_isolated(_raise, timeout=20)
    assert out.status == "error" and "ValueError: bad input" in out.error


def test_a_segfault_is_a_crash():
    out = run_isolated(_segfault, timeout=20)
    assert out.status == "crashed" and out.exitcode == -signal.SIGSEGV


def test_a_stall_is_a_timeout():
    t = time.perf_counter()
    out = run_isolated(_sleep, 30, timeout=0.5)
    assert out.status == "timeout" and time.perf_counter() - t < 10


def test_a_crash_beside_a_stalling_sibling_is_still_a_crash():
    # a child forked while the other's pipe is open must not keep that pipe from closing
    with ThreadPoolExecutor(2) as pool:
        slow = pool.submit(run_isolated, _sleep, 4, timeout=20)
        time.sleep(0.05)
        t = time.perf_counter()
        crash = pool.submit(run_isolated, _segfault, timeout=20).result()
        crash_s = time.perf_counter() - t
        assert slow.result().status == "ok"
    assert crash.status == "crashed" and crash_s < 3.5


# -- fork_map: one job's tasks spread over forked workers ------------------------------------

from seamcrafter.isolate import fork_map  # noqa: E402

_PARENT = os.getpid()


def _slow_pid(i):
    time.sleep(0.05)
    return i, i * i, os.getpid()


def _fail_in_child(i):
    time.sleep(0.02)
    if os.getpid() != _PARENT:
        raise ValueError(f"task {i} is bad")
    return i


def _die_in_child(i):
    time.sleep(0.02)
    if os.getpid() != _PARENT:
        import faulthandler

        faulthandler.disable()
        os.kill(os.getpid(), signal.SIGSEGV)
    return i


def _fail(i):
    if i == 3:
        raise ValueError("task 3 is bad")
    return i


def test_fork_map_returns_every_result_in_task_order_for_any_number_of_workers():
    # results come from other processes (their pids differ) yet in task order; tasks that
    # each take a while spread over every worker
    want = [(i, i * i) for i in range(7)]
    for workers in (1, 2, 3, 8):
        out = fork_map(_slow_pid, 7, workers, cost=[1, 5, 2, 2, 9, 1, 3])
        assert [o[:2] for o in out] == want
        assert len({o[2] for o in out}) == min(workers, 7)
    assert fork_map(_square, 0, 4) == []
    # more tasks than a pipe's buffer holds ids of
    assert fork_map(_square, 20_000, 2) == [i * i for i in range(20_000)]


def _slower_pid(i):
    time.sleep(0.5)
    return os.getpid()


def test_fork_map_takes_the_longest_task_first():
    # one worker here and one child: the two costliest tasks start at once, one in each
    out = fork_map(_slower_pid, 4, 2, cost=[1, 9, 1, 8])
    assert out[1] != out[3]


def test_fork_map_a_child_that_raises_or_dies_is_an_error_here():
    import pytest

    with pytest.raises(RuntimeError, match=r"a worker process failed: ValueError: task \d+ is bad"):
        fork_map(_fail_in_child, 10, 2)
    with pytest.raises(RuntimeError, match="died"):
        fork_map(_die_in_child, 10, 2)
    with pytest.raises(ValueError, match="task 3 is bad"):
        fork_map(_fail, 6, 1)  # one worker: a plain loop, the error as raised


def _fork_map_inside():
    return fork_map(lambda i: i + 1, 4, 2)


def test_fork_map_works_inside_a_daemonic_run_isolated_child():
    # multiprocessing refuses to start children in a daemonic process; bench and predict's
    # per-mesh isolation run their work in one
    out = run_isolated(_fork_map_inside, timeout=30)
    assert out.status == "ok" and out.value == [1, 2, 3, 4]


def _grandchild_pid_then_hang(path):
    def task(i):
        if os.getpid() != parent:
            with open(path, "w") as fh:
                fh.write(str(os.getpid()))
            time.sleep(60)
        time.sleep(0.5)  # here: long enough for the child to take the other task
        return i

    parent = os.getpid()
    return fork_map(task, 2, 2, cost=[2, 1])


def _assert_the_worker_dies_with_its_killed_parent(hang, tmp_path):
    """``hang(path)``, run in a run_isolated child with a 3 s limit, starts a worker that writes
    its pid to path and hangs: once the child is killed at its limit, the worker must be gone."""
    import sys

    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    path = tmp_path / "pid"
    out = run_isolated(hang, str(path), timeout=3)
    assert out.status == "timeout"
    pid = int(path.read_text())
    for _ in range(50):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.kill(pid, signal.SIGKILL)
    raise AssertionError("the worker outlived its parent")


def test_fork_map_workers_die_with_a_run_isolated_child_killed_at_its_limit(tmp_path):
    # predict's workers inside a mesh's process: killed at --limit-s, the process must not
    # leave them computing on
    _assert_the_worker_dies_with_its_killed_parent(_grandchild_pid_then_hang, tmp_path)


# -- TaskPool: tasks submitted as earlier ones finish ----------------------------------------

from seamcrafter.isolate import TaskPool  # noqa: E402


def _square_or_fail(payload):
    kind, x = payload
    if kind == "fail" and os.getpid() != _PARENT:
        raise ValueError(f"bad {x}")
    if kind == "die" and os.getpid() != _PARENT:
        import faulthandler

        faulthandler.disable()
        os.kill(os.getpid(), signal.SIGSEGV)
    time.sleep(0.01)
    return x * x, os.getpid()


def _chain(workers):
    """Tasks 0-3 at first; each result r < 100 submits r + 100 (a task that needs it)."""
    got = {}
    with TaskPool(_square_or_fail, workers) as pool:
        for x in range(4):
            pool.submit(x, ("ok", x), cost=x)
        while (done := pool.next()) is not None:
            key, (value, pid) = done
            got[key] = (value, pid)
            if key < 100:
                pool.submit(key + 100, ("ok", value + 100), cost=0)
    return got


def test_a_task_pool_runs_tasks_submitted_from_earlier_results_for_any_number_of_workers():
    for workers in (1, 2, 3):
        got = _chain(workers)
        assert {k: v for k, (v, _) in got.items()} == {**{x: x * x for x in range(4)},
                                                     **{x + 100: (x * x + 100) ** 2 for x in range(4)}}
        pids = {pid for _, pid in got.values()}
        # one worker: here; else forked workers only (this process hands out the tasks)
        assert pids == {_PARENT} if workers == 1 else (_PARENT not in pids and 1 <= len(pids) <= workers)


def test_a_task_pool_gives_the_costliest_queued_task_first(monkeypatch):
    # the order tasks are handed out, read off the pipe writes of this process (a worker's
    # writes are its results, in its own memory): which worker *finishes* first is a race
    import pickle

    import seamcrafter.isolate as isolate

    handed_out, send = [], isolate._send

    def record(fd, data):
        handed_out.append(pickle.loads(data)[1])
        send(fd, data)

    monkeypatch.setattr(isolate, "_send", record)
    finished = []
    with TaskPool(_square_or_fail, 2) as pool:
        for x, cost in [(1, 1), (2, 5), (3, 3), (4, 9), (5, 0), (6, 3)]:
            pool.submit(x, ("ok", x), cost=cost)
        while (done := pool.next()) is not None:
            finished.append(done[0])
    # costliest first, equal costs in the order submitted
    assert handed_out == [4, 2, 3, 6, 1, 5]
    assert sorted(finished) == [1, 2, 3, 4, 5, 6]


def test_a_task_pool_worker_that_raises_or_dies_is_an_error_here_and_nothing_is_left_behind():
    import pytest

    for kind, match in (("fail", r"a worker process failed: ValueError: bad 3"), ("die", "died")):
        pids = []
        with pytest.raises(RuntimeError, match=match):
            with TaskPool(_square_or_fail, 2) as pool:
                pids = [w[0] for w in pool._children]
                for x in range(6):
                    pool.submit(x, (kind if x == 3 else "ok", x), cost=-x)
                while pool.next() is not None:
                    pass
        for pid in pids:  # every worker reaped
            with pytest.raises(ChildProcessError):
                os.waitpid(pid, os.WNOHANG)
    with pytest.raises(ValueError, match="bad 3"):  # one worker: here, the error as raised
        with TaskPool(lambda p: (_ for _ in ()).throw(ValueError("bad 3")), 1) as pool:
            pool.submit(0, 0)
            pool.next()


def test_a_task_pool_sends_payloads_bigger_than_a_pipe_both_ways():
    import numpy as np

    big = np.arange(3_000_000, dtype=np.int64)  # 24 MB: many times a pipe's buffer
    with TaskPool(lambda a: a[::-1].copy(), 2) as pool:
        for k in range(4):
            pool.submit(k, big + k, cost=k)
        out = {}
        while (done := pool.next()) is not None:
            out[done[0]] = done[1]
    assert all(np.array_equal(out[k], (big + k)[::-1]) for k in range(4))


def _pool_worker_pid_then_hang(path):
    def task(_):
        with open(path, "w") as fh:
            fh.write(str(os.getpid()))
        time.sleep(60)

    with TaskPool(task, 2) as pool:
        pool.submit(0, 0)
        pool.next()


def test_task_pool_workers_die_with_a_run_isolated_child_killed_at_its_limit(tmp_path):
    # as fork_map's (above): a big mesh's pool inside a mesh's process killed at --limit-s
    _assert_the_worker_dies_with_its_killed_parent(_pool_worker_pid_then_hang, tmp_path)


def _torch_work():
    import torch

    x = torch.ones(4_000_000)
    return float(x.mul(3).sum())


def test_a_child_forked_after_torch_ran_parallel_ops_here_does_not_hang():
    # torch's OpenMP pool does not survive a fork: without one thread in the child, its first
    # parallel op waited forever (bench's model method, after a sampler ran in this process)
    import torch

    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert float(torch.ones(4_000_000).mul(2).sum()) == 8e6  # the pool, started here
        out = run_isolated(_torch_work, timeout=60)
        assert out.status == "ok" and out.value == 12e6, out
        assert fork_map(lambda i: _torch_work() + i, 2, 2) == [12e6, 12e6 + 1]
    finally:
        torch.set_num_threads(threads)
