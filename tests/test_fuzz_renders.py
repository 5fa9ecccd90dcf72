"""The second half of the fuzz renders of tests/test_fuzz.py (`FUZZ_RENDERS`, 60 by
default): in a file of its own, so the two pytest workers share the renders (each
compiles a kernel of its own)."""

from .test_fuzz import fuzz_data, render_clean_cases  # noqa: F401 - fuzz_data: a fixture


def test_clean_cases_render_second_half(fuzz_data):  # noqa: F811 - the fixture
    render_clean_cases(fuzz_data, 1)
