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


def _task_or_fail(i):
    if i == 3:
        raise ValueError("task 3 is bad")
    return i * i


def _task_or_die(i):
    if i == 2:
        import faulthandler

        faulthandler.disable()
        os.kill(os.getpid(), signal.SIGSEGV)
    return i


def test_fork_map_returns_every_result_in_task_order_for_any_number_of_workers():
    # results come from other processes (their pids differ) yet in task order
    want = [(i, i * i) for i in range(7)]
    for workers in (1, 2, 3, 8):
        out = fork_map(lambda i: (i, i * i, os.getpid()), 7, workers, cost=[1, 5, 2, 2, 9, 1, 3])
        assert [o[:2] for o in out] == want
        assert len({o[2] for o in out}) == min(workers, 7)
    assert fork_map(_square, 0, 4) == []


def test_fork_map_longest_tasks_go_first_to_the_least_loaded_worker():
    # costs 9, 5, 3, 2, 2, 1, 1 over 2 workers: 9 | 5 3 2 ... -> the parent (worker 0) takes
    # task 4 (9), the child 1 (5), then 6 (3) and 2 (2) and 3 (2) to the lighter one, ...
    out = fork_map(lambda i: os.getpid(), 7, 2, cost=[1, 5, 2, 2, 9, 1, 3])
    mine = {i for i, pid in enumerate(out) if pid == os.getpid()}
    assert 4 in mine and 1 not in mine
    load = sum([1, 5, 2, 2, 9, 1, 3][i] for i in mine)
    assert load in (11, 12)  # 23 in all: as even as it gets


def test_fork_map_a_child_that_raises_or_dies_is_an_error_here():
    import pytest

    with pytest.raises(RuntimeError, match="task 3 is bad"):
        fork_map(_task_or_fail, 6, 3, cost=[10, 1, 1, 1, 1, 1])  # task 0 here, task 3 in a child
    with pytest.raises(ValueError, match="task 3 is bad"):
        fork_map(_task_or_fail, 6, 1)  # one worker: a plain loop, the error as raised
    with pytest.raises(RuntimeError, match="died"):
        fork_map(_task_or_die, 4, 2, cost=[10, 1, 1, 1])  # task 0 here; 1, 2, 3 in the child


def _fork_map_inside():
    return fork_map(lambda i: i + 1, 4, 2)


def test_fork_map_works_inside_a_daemonic_run_isolated_child():
    # multiprocessing refuses to start children in a daemonic process; bench and predict's
    # per-mesh isolation run their work in one
    out = run_isolated(_fork_map_inside, timeout=30)
    assert out.status == "ok" and out.value == [1, 2, 3, 4]
