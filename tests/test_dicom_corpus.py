"""Our DICOM reading against SimpleITK over pydicom's test corpus (tests/dicom_corpus.py).

A fixed sample of the corpus, covering its transfer syntaxes and modalities, runs always;
`DICOM_CORPUS_ALL=1` runs every entry. Each entry must agree with SimpleITK, or be in
`DELIBERATE` (a deliberate difference, with its reason and the class it must keep).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("data_store", reason="the pydicom-data package (data_store) is not installed")

from tests import dicom_corpus as corpus  # noqa: E402 - after the skips

ALL = os.environ.get("DICOM_CORPUS_ALL") == "1"

#: entries chosen to cover the corpus: transfer syntaxes (implicit, explicit little and
#: big endian, deflate, RLE, JPEG baseline, extended, lossless, JPEG-LS, JPEG 2000),
#: modalities (CT, MR, NM, CR, US, OT, RT Dose, SEG), multi-frame kinds, colour, broken
#: files and series folders
SAMPLE = (
    "CT_small.dcm",                       # CT, explicit VR little endian
    "MR_small_implicit.dcm",              # MR, implicit VR (one slice: its thickness, deliberate)
    "MR_small_bigendian.dcm",             # explicit VR big endian
    "MR_small_RLE.dcm",                   # RLE lossless
    "MR_small_jpeg_ls_lossless.dcm",      # JPEG-LS lossless
    "MR_small_jp2klossless.dcm",          # JPEG 2000 lossless
    "693_J2KI.dcm",                       # JPEG 2000 lossy, CT with SpacingBetweenSlices
    "JPEG2000.dcm",                       # NM, JPEG 2000
    "JPEG-LL.dcm",                        # JPEG lossless process 14
    "JPGExtended.dcm",                    # JPEG extended 12-bit (refused without jpeg-gpl)
    "image_dfl.dcm",                      # deflated explicit VR
    "MR2_UNCI.dcm",                       # MR, rescaled 12-bit
    "dicomdirtests/77654033/CR1/6154",    # CR, MONOCHROME1, ImagerPixelSpacing only
    "mlut_18.dcm",                        # modality LUT sequence
    "explicit_VR-UN.dcm",                 # UN elements
    "rtdose.dcm",                         # RT Dose, 15 frames (DoseGridScaling)
    "rtdose_1frame.dcm",                  # RT Dose, one frame (SimpleITK refuses)
    "emri_small.dcm",                     # Enhanced MR without groups (stacking: deliberate)
    "eCT_Supplemental.dcm",               # enhanced CT, functional groups
    "liver.dcm",                          # SEG
    "SC_rgb.dcm",                         # colour RGB
    "SC_ybr_full_uncompressed.dcm",       # colour YBR
    "OBXXXX1A.dcm",                       # PALETTE COLOR (refused as colour)
    "MR_truncated.dcm",                   # broken: both refuse
    "dicomdirtests/98892001/CT5N",        # series folder, 5 CT slices
    "dicomdirtests/77654033/CT2",         # series folder with missing slices
    "dicomdirtests/TINY_ALPHA",           # a DICOMDIR with its images in subfolders
)


def _entries() -> list[str]:
    return [corpus.name_of(p) for p in corpus.corpus_files()] if ALL else list(SAMPLE)


@pytest.mark.parametrize("name", _entries())
def test_agrees_with_simpleitk(name):
    result = corpus.compare(corpus.path_of(name))
    assert not (result.ours.error or "").startswith("CRASH"), result.line()
    if result.cls == "agree":
        return
    if name in corpus.DELIBERATE:
        assert result.cls == corpus.deliberate_class(name), result.line()
        if corpus.DELIBERATE[name] in (corpus.COLOUR_REASON, corpus.PALETTE_REASON):
            assert result.ours.error and "colour images" in result.ours.error, result.line()
        return
    pytest.fail(result.line())


def test_the_tables_name_corpus_entries():
    names = {corpus.name_of(p) for p in corpus.corpus_files()}
    assert not set(corpus.DELIBERATE) - names
    assert set(SAMPLE) <= names


def test_skipped_files_are_no_images():
    for path, reason in corpus.skipped():
        assert reason.startswith(("not DICOM", "no PixelData")), (path, reason)
    skipped = {corpus.name_of(p) for p, _ in corpus.skipped()}
    assert {"rtplan.dcm", "test-SR.dcm", "dicomdirtests/DICOMDIR", "README.txt"} <= skipped


def test_the_command_line_summary(capsys):
    assert corpus.main(["CT_small.dcm", "SC_rgb.dcm"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("agree") and "CT_small.dcm" in out[0]
    assert out[1].startswith("we refuse") and "(deliberate)" in out[1]
    assert out[-1].startswith("summary: 1 agree, 0 differ, 1 we refuse")


def test_shadie_info():
    """`shadie info` over the entries: a description of each we read, one error line for
    each we refuse, and no traceback."""
    names = _entries() if ALL else ["CT_small.dcm", "SC_rgb.dcm", "rtdose.dcm",
                                     "dicomdirtests/TINY_ALPHA"]
    paths = [str(corpus.path_of(name)) for name in names]
    shadie = Path(sys.executable).with_name("shadie")
    done = subprocess.run([str(shadie), "info", *paths], capture_output=True, text=True,
                          timeout=600)
    assert "Traceback" not in done.stdout + done.stderr, done.stderr[-2000:]
    assert done.returncode in (0, 1), done.stderr[-2000:]
    errors = [line for line in done.stderr.splitlines() if ": error: " in line]
    described = [line for line in done.stdout.splitlines() if line in paths]
    answered = sorted([line.split(": error: ")[0] for line in errors] + described)
    assert answered == sorted(paths), (done.stdout[-2000:], done.stderr[-2000:])
    if not ALL:
        assert described == [paths[0], paths[2]]
        assert "colour images" in errors[0] and "DICOMDIR" in errors[1]


#: (compressed, its uncompressed twin, the largest difference a decoder may make as a share
#: of the value range): 0 throughout, the lossy JPEG 2000 files' twins (`_UNCI`) included,
#: since those hold the lossy file's decoded pixels
TWINS = [
    ("MR_small_RLE.dcm", "MR_small.dcm", 0.0),
    ("MR_small_jp2klossless.dcm", "MR_small.dcm", 0.0),
    ("MR_small_jpeg_ls_lossless.dcm", "MR_small.dcm", 0.0),
    ("MR_small_bigendian.dcm", "MR_small.dcm", 0.0),
    ("emri_small_RLE.dcm", "emri_small.dcm", 0.0),
    ("emri_small_jpeg_2k_lossless.dcm", "emri_small.dcm", 0.0),
    ("emri_small_jpeg_ls_lossless.dcm", "emri_small.dcm", 0.0),
    ("693_J2KR.dcm", "693_UNCR.dcm", 0.0),
    ("MR2_J2KR.dcm", "MR2_UNCR.dcm", 0.0),
    ("RG3_J2KR.dcm", "RG3_UNCR.dcm", 0.0),
    ("MR2_J2KI.dcm", "MR2_UNCI.dcm", 0.0),
    ("RG3_J2KI.dcm", "RG3_UNCI.dcm", 0.0),
]


@pytest.mark.parametrize("compressed, plain, share", TWINS, ids=[t[0] for t in TWINS])
def test_a_compressed_file_reads_as_its_uncompressed_twin(compressed, plain, share):
    """Each decoder against the corpus's uncompressed twin of its file, voxel for voxel,
    geometry equal."""
    from shadie_ti.volumes4d import read_dataset

    ours = read_dataset(corpus.path_of(compressed), "data3d", {})
    twin = read_dataset(corpus.path_of(plain), "data3d", {})
    a, b = np.asarray(ours.values, np.float64), np.asarray(twin.values, np.float64)
    assert a.shape == b.shape
    np.testing.assert_allclose(ours.affine, twin.affine, atol=1e-6)
    tolerance = share * float(np.ptp(b))
    assert np.abs(a - b).max() <= tolerance, (np.abs(a - b).max(), tolerance)
