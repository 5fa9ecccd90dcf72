"""Damaged RT Plans and Structure Sets (tests/dicom_mutants.py's mutations applied to a
planning export's RP.dcm and RS.dcm): `shadie info` of the file and of its folder, and
`shadie dvh` of the folder, in a sandboxed subprocess each, answer with a description or
one error line, never a traceback, a leaked warning or a timeout; a file cut short is
refused.

pydicom reads a sequence's elements when they are first used, so a damaged beam or ROI
raises long after the file opened, and a file cut inside its sequences reads as the
items that are there; these files are all sequences. A normal run takes `SAMPLE`
mutants (each kind once a file); EXPORT_FUZZ_COUNT=N (as `make fuzz` runs it) takes N.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import sys
from pathlib import Path

import pytest

from tests.dicom_mutants import MUTATIONS, Doc, sandboxed
from tests.test_clinical_exports import export  # noqa: F401 - the fixture

#: the mutations of tests/dicom_mutants.py that apply to any file, and two of elements
#: inside the sequences (which its mutations, made for images, do not reach)
KINDS = ("truncate", "byteflip", "length", "vr_swap", "deep_nesting", "nested_vr",
         "nested_cut")
FILES = ("RP.dcm", "RS.dcm")
#: an explicit VR element's head: group, element, a VR these files use inside sequences
_NESTED = re.compile(rb"[\x00-\xff]{2}[\x00-\xff]{2}(DS|IS|CS|LO|SH|UI)")


def nested(data: bytes, kind: str, rng: random.Random) -> bytes:
    """An element inside the file's sequences (after its first sequence begins, past the
    top-level elements) given an unknown VR, or the file cut inside that element."""
    first = data.index(b"SQ\x00\x00", 132)
    heads = [m.start() for m in _NESTED.finditer(data, first)]
    at = rng.choice(heads)
    if kind == "nested_vr":
        return data[:at + 4] + b"ZZ" + data[at + 6:]
    return data[:at + rng.randrange(1, 8)]


def mutated(path: Path, kind: str, rng: random.Random) -> bytes:
    if kind.startswith("nested"):
        return nested(path.read_bytes(), kind, rng)
    return MUTATIONS[kind](Doc.load(path), rng)[1]
SAMPLE = len(KINDS) * len(FILES)
COUNT = int(os.environ.get("EXPORT_FUZZ_COUNT", SAMPLE))


def _shadie() -> list[str]:
    script = Path(sys.executable).parent / "shadie"
    return [str(script)] if script.exists() else [sys.executable, "-m", "shadie_ti"]


def _answered(done, path: Path) -> None:
    assert done is not None, f"{path}: over the time limit"
    assert "Traceback" not in done.stderr, done.stderr[-2000:]
    assert "Warning:" not in done.stderr, done.stderr[-2000:]  # a Python warning leaked
    assert done.returncode in (0, 1), (done.returncode, done.stderr[-500:])
    if done.returncode == 1:
        errors = [line for line in done.stderr.splitlines() if ": error: " in line]
        assert len(errors) == 1 and errors == done.stderr.splitlines()[-1:], done.stderr


@pytest.mark.parametrize("index", range(COUNT),
                         ids=lambda i: f"{i}-{FILES[i % 2]}-{KINDS[i // 2 % len(KINDS)]}")
def test_a_damaged_plan_or_structure_set_is_read_or_refused_in_one_line(export,  # noqa: F811
                                                                        tmp_path, index):
    name, kind = FILES[index % 2], KINDS[index // 2 % len(KINDS)]
    folder = tmp_path / "export"
    shutil.copytree(export, folder)
    (folder / name).write_bytes(mutated(folder / name, kind, random.Random(f"export:{index}")))
    for command in (["info", str(folder / name)], ["info", str(folder)],
                    ["dvh", str(folder)]):
        done = sandboxed([*_shadie(), *command])
        _answered(done, folder / name)
        if kind in ("truncate", "nested_cut") and command[1] == str(folder / name):
            # a file cut short is refused, never read as the beams or contours left
            assert done.returncode == 1, done.stdout[-1000:]
