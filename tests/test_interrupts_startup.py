"""A Ctrl-C while a command is still starting (loading numpy, CasADi, cvxpy; some of their
imports swallow a KeyboardInterrupt or turn it into an ImportError) is answered like one later:
one line on stderr and exit status 130, never a traceback nor death by SIGINT. (Before the
command line's own code runs, the interpreter's start-up is Python's, as for any program.)"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
COMMANDS = {
    "simulate": ["simulate", "--record", "el-centro", "--pga", "0.2", "--controller", "passive:4", "--json"],
    "design": ["design", "lpv", "--grid", "11", "--json"],
}


@pytest.fixture(scope="module")
def start_up_s():
    """How long the interpreter takes to reach the command line's code, on this machine now."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import studio.cli"], env=ENV, check=True)
    return time.perf_counter() - t0


def before_the_command_line(returncode: int, err: str) -> bool:
    """The signal landed in the interpreter's own start-up, before the command line's ``entry``:
    before Python handles SIGINT at all (killed by it, no output), or in site or runpy importing
    the packages (Python's traceback), as for any program."""
    if returncode == -signal.SIGINT and err == "":
        return True
    ours = re.search(r'studio/cli/__init__\.py", line \d+, in (entry|main|_run)\n', err) is not None
    return ("<frozen site>" in err or "<frozen runpy>" in err) and not ours


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("after_s", [0.02, 0.15, 0.35, 0.7, 1.2])
def test_ctrl_c_while_starting_is_one_line_and_130(command, after_s, start_up_s, tmp_path):
    delay = start_up_s + after_s
    for _ in range(10):  # on a loaded machine the start-up can take longer than measured: later
        proc = subprocess.Popen([sys.executable, "-m", "studio.cli", *COMMANDS[command]], env=ENV, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        if not before_the_command_line(proc.returncode, err):
            break
        delay += 0.1
    if proc.returncode == 0:  # it finished before the signal (a fast, warm machine): nothing to check
        pytest.skip(f"the command finished within {delay:.2f} s")
    assert proc.returncode == 130, err
    # the command's own progress lines may come first; the Ctrl-C adds one line and no traceback
    assert err.endswith(("studio: interrupted\n", f"studio {command}: interrupted\n")), err
    assert err.count("interrupted") == 1 and "Traceback" not in err, err
