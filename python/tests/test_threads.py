"""The GIL is released during engine work, and Ctrl-C stops a long solve promptly."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

import adf


def test_other_python_threads_run_during_a_solve(sphere6):
    V, F = sphere6
    counts: list[tuple[float, int]] = []
    stop = threading.Event()

    def count():
        n = 0
        while not stop.is_set():
            n += 1
            if n % 1000 == 0:
                counts.append((time.perf_counter(), n))

    worker = threading.Thread(target=count)
    worker.start()
    time.sleep(0.05)
    start = time.perf_counter()
    w, _ = adf.eigen(V, F, 60, threads=1)
    end = time.perf_counter()
    stop.set()
    worker.join()
    assert abs(w[1] - 2.0) < 1e-2
    during = [n for t, n in counts if start <= t <= end]
    assert end - start > 0.3, "the solve must be long enough to tell"
    # Had the GIL been held, the counter would have stood still for the whole solve.
    assert len(during) >= 100, (len(during), end - start)
    gaps = np.diff([t for t, _ in counts if start <= t <= end])
    assert gaps.max() < 0.5 * (end - start)


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT to itself")
def test_ctrl_c_interrupts_a_long_solve_promptly(sphere6):
    V, F = sphere6
    sent: list[float] = []

    # A real SIGINT 0.7 s into the solve, sent by a timer signal's handler rather than by a
    # thread: a thread can be kept from the GIL or a core for seconds on a loaded machine.
    def interrupt(signum, frame):
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    previous = signal.signal(signal.SIGALRM, interrupt)
    # Python's own Ctrl-C handler, which a process started in the background (SIGINT
    # ignored, as `cmd &` in a script does) would not have installed.
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    start = time.perf_counter()
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.7)
        with pytest.raises(KeyboardInterrupt):
            adf.eigen(V, F, 600)  # tens of seconds uninterrupted on a 2-core machine
        stopped = time.perf_counter()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        signal.signal(signal.SIGINT, previous_int)
    assert sent, "the interrupt must arrive during the solve"
    assert stopped - sent[0] < 1.5, f"took {stopped - sent[0]:.2f} s to stop"
    assert stopped - start < 5
    # The engine is usable again afterwards.
    w, _ = adf.eigen(V, F, 4)
    assert abs(w[1] - 2.0) < 1e-2
