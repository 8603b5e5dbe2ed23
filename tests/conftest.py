import os
import signal
import tempfile

import pytest

# A test run started in the background of a non-interactive shell (``cmd &``) inherits SIGINT
# ignored, and so would every ``studio`` process the Ctrl-C tests start: give the tests the
# terminal's default instead.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# compiled simulators are cached per test session unless the user points STUDIO_CACHE elsewhere
os.environ.setdefault("STUDIO_CACHE", os.path.join(tempfile.gettempdir(), "studio-test-cache"))


@pytest.fixture(scope="session")
def problem():
    from studio.problem import default_problem

    return default_problem()


@pytest.fixture(scope="session")
def studio_default_problem(problem):
    """The testbed with the studio's default ``[design.lpv]`` (:class:`~studio.settings.LPVSettings`
    defaults: the paper's weights, the accelerometer alone); the testbed's own table is tuned."""
    import dataclasses

    from studio.settings import LPVSettings

    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, lpv=LPVSettings()))


@pytest.fixture(scope="session")
def el_centro():
    """The packaged El Centro record [m/s^2], read once per session (GroundMotion is immutable)."""
    from studio.excitation import load_record

    return load_record("el-centro")
