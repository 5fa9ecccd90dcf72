"""`shadie info`, and the memory check's message (docs/data.md)."""

from __future__ import annotations

import numpy as np
import pytest

from shadie_ti.cli import main
from shadie_ti.volumes4d import DataError, read_dataset
from shadie_ti.volumes4d import dataset as dataset_module
from shadie_ti.volumes4d.sample_data import write_sample_data


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    folder = tmp_path_factory.mktemp("info")
    write_sample_data(folder, small=True, progress=lambda line: None)
    return folder


def info(capsys, *paths) -> tuple[int, str, str]:
    status = main(["info", *map(str, paths)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_info_of_a_dicom_ct_series(sample, capsys):
    status, out, _ = info(capsys, sample / "head_ct")
    assert status == 0
    lines = dict(line.strip().split(None, 1) for line in out.splitlines()[1:])
    assert lines["format"].startswith("DICOM series")
    assert lines["shape"] == "32 x 32 x 32"
    assert lines["spacing"] == "7.5 x 7.5 x 7.5 mm"
    assert lines["origin"] == "(-116.25, -116.25, -116.25) mm, LPS"
    assert lines["orientation"].startswith("LPS")
    assert lines["values"].startswith("-1000 to ") and lines["values"].endswith(" HU")
    assert lines["memory"] == "128.0 KiB as float32, 64.0 KiB as float16"


def test_info_of_4d_data_and_a_dose(sample, capsys):
    status, out, _ = info(capsys, sample / "thorax_4dct.mha", sample / "thorax_dose.dcm")
    assert status == 0
    assert "32 x 24 x 16 x 10 frames" in out
    assert "frames       10, times 0, 0.4, 0.8" in out
    assert " Gy" in out and "DICOM file" in out


def test_info_errors_are_one_line(tmp_path, capsys):
    status, out, err = info(capsys, tmp_path / "nothing.mha")
    assert status == 1 and out == ""
    assert err.strip() == f"{tmp_path / 'nothing.mha'}: error: no such file or folder"


def test_too_large_for_memory_names_both_figures_and_the_float16_hint(tmp_path, monkeypatch):
    np.save(tmp_path / "big.npy", np.zeros((64, 64, 64), np.float32))
    monkeypatch.setattr(dataset_module, "available_memory", lambda: 1_000_000)
    with pytest.raises(DataError) as err:
        read_dataset(tmp_path / "big.npy", "data3d")
    message = str(err.value)
    assert message == (f"{tmp_path / 'big.npy'}: error: 64x64x64 as float32 needs about "
                       "1.0 MiB, but only 976.6 KiB is available "
                       "(dtype='float16' keeps it in half the memory)")
    # values stream into the field (docs/data.md, "Memory"): the estimate is the field
    monkeypatch.setattr(dataset_module, "available_memory", lambda: 500_000)
    with pytest.raises(DataError, match=r"as float16 needs about 512\.0 KiB, but only"):
        read_dataset(tmp_path / "big.npy", "data3d", {"dtype": "float16"})


def test_device_memory_is_checked_on_cuda_only():
    from shadie_ti.binding import check_device_memory

    check_device_memory("ct", "s.py", 10 * 2**30, "cpu", free=2**30)  # the CPU: not a GPU
    check_device_memory("ct", "s.py", 2**20, "cuda", free=2**30)
    with pytest.raises(DataError) as err:
        check_device_memory("ct", "s.py", 10 * 2**30, "cuda", free=2**30)
    assert str(err.value) == ("s.py: error: the datasets need about 10.0 GiB on the GPU, but "
                              "only 1.0 GiB is free (dtype='float16' on 'ct' keeps it in half "
                              "the memory)")
