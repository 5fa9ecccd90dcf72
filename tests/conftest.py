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

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


#: the test files that take longest (worker seconds in `pytest --durations` runs), which
#: run first, so that the two workers finish together: with --no-loadscope-reorder
#: (Makefile) xdist hands out whole files in collection order, two ahead per worker; by
#: default it would order them by their number of tests, leaving the single-test fuzz
#: file of 80 s for last
SLOWEST_FIRST = ("test_fuzz.py", "test_fuzz_renders.py", "test_skipping.py", "test_movies.py",
                 "test_memory.py", "test_benchmarks.py", "test_shaders_render.py",
                 "test_hostile.py", "test_gallery.py", "test_codegen_properties.py",
                 "test_viewer_window.py", "test_python_data.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files kept whole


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
