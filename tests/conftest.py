import os
import tempfile

import pytest

# compiled simulators are cached per test session unless the user points STUDIO_CACHE elsewhere
os.environ.setdefault("STUDIO_CACHE", os.path.join(tempfile.gettempdir(), "studio-test-cache"))


@pytest.fixture(scope="session")
def problem():
    from studio.problem import default_problem

    return default_problem()


@pytest.fixture(scope="session")
def el_centro():
    """The packaged El Centro record [m/s^2], read once per session (GroundMotion is immutable)."""
    from studio.excitation import load_record

    return load_record("el-centro")
