"""Output paths are checked before any work starts (one line, exit 2), files are replaced
atomically, and a staged run folder holds one complete run or says it is incomplete."""

import time

import pytest

from studio.cli import main
from studio.errors import StudioInputError
from studio.fileio import INCOMPLETE, check_output_dir, check_output_file, staged_dir, write_text_atomic


def test_output_file_checks(tmp_path):
    assert check_output_file(tmp_path / "a.json", "--out") == tmp_path / "a.json"
    (tmp_path / "a.json").write_text("old")
    assert check_output_file(tmp_path / "a.json")  # an existing file may be replaced
    for path, message in ((tmp_path / "missing" / "a.json", "the folder .* does not exist"),
                          (tmp_path, "is a folder, not a file"),
                          (tmp_path / "a.json" / "b.png", "is not a folder"),
                          ("/proc/nope/x.json", "the folder /proc/nope does not exist"),
                          ("/proc/x.json", "cannot write into /proc"),
                          ("", "not a file name")):
        with pytest.raises(StudioInputError, match=message):
            check_output_file(path, "--out")
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # the probes left nothing behind


def test_output_dir_checks(tmp_path):
    assert check_output_dir(tmp_path / "new") == tmp_path / "new" and not (tmp_path / "new").exists()
    (tmp_path / "file").write_text("x")
    for path, message in ((tmp_path / "file", "is an existing file, not a folder"),
                          (tmp_path / "missing" / "new", "does not exist"),
                          ("/proc/new", "cannot write into /proc")):
        with pytest.raises(StudioInputError, match=message):
            check_output_dir(path, "--out")


def test_atomic_write_replaces_whole_files(tmp_path):
    p = tmp_path / "r.json"
    write_text_atomic(p, "one")
    write_text_atomic(p, "two")
    assert p.read_text() == "two" and [f.name for f in tmp_path.iterdir()] == ["r.json"]


def test_staged_dir_moves_a_complete_run_into_place(tmp_path):
    target = tmp_path / "results"
    target.mkdir()
    (target / "old.txt").write_text("an earlier run")
    with staged_dir(target) as work:
        assert work.parent == tmp_path and work.name.startswith("results.incomplete-")
        assert (work / INCOMPLETE).exists() and not (target / "new.txt").exists()
        (work / "new.txt").write_text("new")
        (work / "results.json").write_text(f'{{"figure": "{work}/fig.png"}}')
    assert sorted(p.name for p in target.iterdir()) == ["new.txt", "results.json"]
    assert (target / "results.json").read_text() == f'{{"figure": "{target}/fig.png"}}'
    assert [p.name for p in tmp_path.iterdir()] == ["results"]


def test_an_interrupted_run_leaves_the_target_and_says_it_is_incomplete(tmp_path):
    target = tmp_path / "results"
    target.mkdir()
    (target / "results.json").write_text("complete")
    with pytest.raises(KeyboardInterrupt):
        with staged_dir(target) as work:
            (work / "half.json").write_text("{")
            raise KeyboardInterrupt
    assert (target / "results.json").read_text() == "complete" and not (target / "half.json").exists()
    assert "did not finish" in (work / INCOMPLETE).read_text() and "left unchanged" in (work / INCOMPLETE).read_text()
    # the next run clears the unfinished one and completes
    time.sleep(0.01)
    with staged_dir(target) as again:
        (again / "results.json").write_text("second")
    assert not work.exists() and (target / "results.json").read_text() == "second"


@pytest.mark.parametrize("argv", [
    ["simulate", "--record", "el-centro", "--pga", "0.2", "--plot", "/nonexistent/x.png"],
    ["identify", "DATA", "--out", "/proc/nope/x.json"],
    ["identify-experiment", "/nonexistent/x.csv"],
    ["design", "lpv", "--out", "MISSING/lpv.json"],
    ["design", "lpv", "--figure", "MISSING/f.png"],
    ["codegen", "passive:4", "--out", "FILE"],
    ["reproduce", "--out", "FILE"],
    ["reproduce", "--out", "MISSING/results"],
    ["sweep", "SPEC", "--out", "FILE"],
    ["bound", "--record", "el-centro", "--pga", "0.2", "--voltage-csv", "MISSING/v.csv"],
])
def test_every_command_checks_its_outputs_before_working(argv, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("an existing file")
    spec = tmp_path / "spec.toml"
    spec.write_text("[study]\ncontrollers = ['passive:4']\n[records]\nnames = ['el-centro']\n[intensity]\npga_g = [0.2]\n")
    subs = {"FILE": str(tmp_path / "file.txt"), "DATA": str(tmp_path / "nothere.csv"), "SPEC": str(spec)}
    argv = [subs.get(a, a.replace("MISSING", str(tmp_path / "missing"))) for a in argv]
    t0 = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("studio ") and (": error: --" in err or ": error: OUT.csv" in err), err
    assert time.perf_counter() - t0 < 5.0  # refused before any computation
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "spec.toml"]
