"""pytest options and the hypothesis profiles.

`--update-golden` rewrites the golden generated modules. Under CI (CI=true)
hypothesis runs derandomized, so a run is reproducible; locally it explores new
examples each time.
"""

import os

import pytest
from hypothesis import settings

# With pytest-xdist (`make test` runs two workers), each worker keeps its own Taichi
# offline cache: two processes sharing one fail to take its lock and stop caching.
if os.environ.get("PYTEST_XDIST_WORKER") and "TI_OFFLINE_CACHE_FILE_PATH" not in os.environ:
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = os.path.join(
        os.path.expanduser("~"), ".cache", "taichi", f"ticache-{os.environ['PYTEST_XDIST_WORKER']}")

# Kernels compile with Taichi's advanced optimisations off: half the compile time, which
# is most of the suite's. Users run with them on; tests/test_optimised.py checks in a
# subprocess that the shipped shaders then render the same (to float32 rounding), and
# tests/test_memory.py measures its subprocesses on the default configuration.
os.environ.setdefault("TI_ADVANCED_OPTIMIZATION", "0")

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite tests/golden/*.ti.py from the current code generator "
                          "(then review the diff)")


@pytest.fixture(scope="session")
def sample_data(tmp_path_factory):
    """The small sample data (shadie sample-data --small), written once per session."""
    from shadie_ti.volumes4d.sample_data import write_sample_data

    folder = tmp_path_factory.mktemp("sample")
    write_sample_data(folder, small=True, progress=lambda line: None)
    return folder
