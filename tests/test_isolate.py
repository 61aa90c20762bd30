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
