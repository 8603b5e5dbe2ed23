"""A study killed twice, a worker (SIGKILL) and then the scheduler and client process
(SIGKILL), resumes to every case stored exactly once with the numbers of an uninterrupted run:
the small version of ``benchmarks/study_interrupts.py`` (1,000 cases there)."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "study_interrupts.py"


@pytest.mark.slow
def test_a_study_killed_twice_completes_once_with_the_same_numbers(tmp_path, capsys):
    pytest.importorskip("psutil")
    spec = importlib.util.spec_from_file_location("study_interrupts", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    figures = bench.main(["--records", "3", "--samples", "2", "--duration", "8", "--keep", str(tmp_path)])
    killed = figures["interrupted"]
    assert figures["cases"] == 48
    # both kills land mid-study, the worker's first; on a loaded host no case may finish between
    # the two kills, so the counts can be equal
    assert 0 < killed["worker_killed_at_cases"] <= killed["scheduler_killed_at_cases"] < 48
    assert killed["workers_left_behind"] == 0
    assert figures["resume"]["reused"] == killed["stored_after_kill"]
    assert figures["resume"]["computed"] == 48 - killed["stored_after_kill"]
    assert figures["each_case_once"] and figures["identical_numbers"] and figures["max_abs_difference"] == 0.0
