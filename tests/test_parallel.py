"""studio.parallel: forked workers give the serial loop's results, raise its errors, leave no
process behind; the verification split over two workers equals one worker's."""

import multiprocessing
import os
import signal
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from studio.errors import StudioInputError
from studio.parallel import WORKERS_ENV, fork_map, usable_workers


@pytest.fixture
def forked(monkeypatch):
    """The pids of the children ``fork_map`` starts during the test."""
    import studio.parallel as parallel

    pids = []
    fork_child = parallel._fork_child

    def recording(fn, chunk):
        pid, fd = fork_child(fn, chunk)
        pids.append(pid)
        return pid, fd

    monkeypatch.setattr(parallel, "_fork_child", recording)
    return pids


def _all_reaped(pids) -> bool:
    """Every one of ``pids`` has ended and been waited for (none is left as a child of ours)."""
    for pid in pids:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            continue
        return False
    return True


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(-1000, 1000), max_size=9), st.integers(1, 4))
def test_results_are_the_serial_loops_in_order(items, workers):
    got = fork_map(lambda x: x * x - 3, items, workers)
    assert got == [x * x - 3 for x in items]


def test_work_really_runs_in_other_processes(forked):
    pids = fork_map(lambda _: os.getpid(), range(4), workers=2)
    assert pids[0] == pids[1] == os.getpid()
    assert pids[2] == pids[3] == forked[0] != os.getpid()
    assert _all_reaped(forked)


def test_large_numpy_results_travel_back_whole(forked):
    out = fork_map(lambda k: np.full((300, 300), float(k)), range(6), workers=3)
    assert [a[-1, -1] for a in out] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert len(forked) == 2 and _all_reaped(forked)


def test_an_error_in_a_child_is_raised_here_as_itself(forked):
    def f(x):
        if x == 5:
            raise StudioInputError(f"item {x} is bad")
        return x

    with pytest.raises(StudioInputError, match="item 5 is bad"):
        fork_map(f, range(8), workers=3)
    assert len(forked) == 2 and _all_reaped(forked)


def test_an_error_here_ends_the_children_at_once(forked):
    def f(x):
        if x == 0:
            raise ValueError("the parent's chunk fails first")
        time.sleep(30)  # a child that would otherwise run on
        return x

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="parent's chunk"):
        fork_map(f, range(4), workers=2)
    assert time.perf_counter() - t0 < 10
    assert len(forked) == 1 and _all_reaped(forked)


def test_worker_count_follows_affinity_environment_and_daemons(monkeypatch):
    n = len(os.sched_getaffinity(0))
    assert usable_workers() == n
    assert usable_workers(limit=1) == 1
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert usable_workers() == 1
    monkeypatch.setenv(WORKERS_ENV, "two")
    with pytest.raises(StudioInputError, match=WORKERS_ENV):
        usable_workers()
    monkeypatch.setenv(WORKERS_ENV, "0")  # the same rule as $STUDIO_THREADS: at least 1
    with pytest.raises(StudioInputError, match="at least 1"):
        usable_workers()
    monkeypatch.setenv(WORKERS_ENV, " ")
    assert usable_workers() == n
    monkeypatch.delenv(WORKERS_ENV)
    monkeypatch.setattr(multiprocessing.current_process(), "daemon", True, raising=False)
    assert usable_workers() == 1


def test_a_child_ignores_ctrl_c_and_the_parent_still_collects():
    def f(x):
        if x >= 2:
            os.kill(os.getpid(), signal.SIGINT)  # what a terminal's Ctrl-C does to the whole group
        return x + 1

    assert fork_map(f, range(4), workers=2) == [1, 2, 3, 4]


def test_verification_on_two_workers_equals_one_worker(studio_default_problem):
    from studio.synthesis import design_lpv
    from studio.synthesis.verify import verify_design

    d = design_lpv(studio_default_problem, grid_points=11, verify=False)
    one, two = verify_design(d, workers=1), verify_design(d, workers=2)
    for key, a in one.__dict__.items():
        b = two.__dict__[key]
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), key
        elif key != "seconds":
            assert a == b or (a != a and b != b), key
    assert one.points > 11 and one.mirrored  # (a coarse grid: the figures, verified or not, must agree)
