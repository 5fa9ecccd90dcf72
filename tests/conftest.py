"""pytest options: `--update-golden` rewrites the golden generated modules."""


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite tests/golden/*.ti.py from the current code generator "
                          "(then review the diff)")
