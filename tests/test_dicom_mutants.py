"""The DICOM mutation fuzzer (tests/dicom_mutants.py) as tests: each mutant of pydicom's
test files, read by `shadie info` in a sandboxed subprocess, is a clean one-line error
or a read that agrees with pydicom, never a traceback, leaked warning, memory blow-up,
timeout or misread.

A normal run takes a fixed sample (`SAMPLE` mutants of seed 0: each mutation kind
twice); DICOM_FUZZ_ALL=1 runs all DICOM_FUZZ_COUNT (default 400) of DICOM_FUZZ_SEED
(default 0): `python -m tests.dicom_mutants` runs them faster, in parallel, with a
summary.
"""

from __future__ import annotations

import os

import pytest

from tests.dicom_mutants import KINDS, mutant, run_one, seed_files

SAMPLE = 2 * len(KINDS)  # indices take the kinds in turn
ALL = os.environ.get("DICOM_FUZZ_ALL") == "1"
COUNT = int(os.environ.get("DICOM_FUZZ_COUNT", "400")) if ALL else SAMPLE
SEED = int(os.environ.get("DICOM_FUZZ_SEED", "0")) if ALL else 0

pytestmark = pytest.mark.skipif(not seed_files(), reason="pydicom's test files are missing")


def test_the_sample_covers_every_kind():
    assert {mutant(i).kind for i in range(SAMPLE)} == set(KINDS)


def test_mutants_are_deterministic():
    for i in range(len(KINDS)):
        a, b = mutant(i, seed=7), mutant(i, seed=7)
        assert (a.source, a.recipe, a.data) == (b.source, b.recipe, b.data)


@pytest.mark.parametrize("index", range(COUNT), ids=lambda i: f"{i}-{KINDS[i % len(KINDS)]}")
def test_mutant_is_a_clean_error_or_a_read(index, tmp_path):
    m = mutant(index, SEED)
    result = run_one(m, tmp_path.resolve())
    assert result.klass != "finding", (
        f"mutant {m.ident} ({m.source} {m.kind}: {m.recipe}): {result.cause}"
        + (f" [{result.detail}]" if result.detail else ""))
