"""`shadie check`: exit codes, stderr diagnostics, `--json`, and no Taichi import."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
ERRORS = Path(__file__).parent / "errors"


def shadie(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shadie_ti", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=60)


@pytest.fixture
def shader_dir(tmp_path):
    (tmp_path / "good.py").write_text("ct = data3d('ct')\nreturn linear_query_3d(ct, S)\n")
    (tmp_path / "warn.py").write_text("k = float_param(5, 0, 1, 'K')\nreturn k\n")
    (tmp_path / "bad.py").write_text("x = 1\nx = S\nreturn y\n")
    return tmp_path


def test_clean_shaders_exit_0_and_print_nothing(shader_dir):
    result = shadie("check", str(shader_dir / "good.py"))
    assert (result.returncode, result.stdout, result.stderr) == (0, "", "")


def test_warnings_exit_0_with_the_warning_on_stderr(shader_dir):
    result = shadie("check", str(shader_dir / "warn.py"))
    assert result.returncode == 0
    assert "warning[param-range]: float_param range widened to [0, 5]" in result.stderr


def test_errors_exit_1_all_reported_on_stderr(shader_dir):
    result = shadie("check", str(shader_dir / "good.py"), str(shader_dir / "bad.py"))
    assert result.returncode == 1
    assert result.stdout == ""
    assert "bad.py:2:1: error[assign-type]" in result.stderr
    assert "bad.py:3:8: error[undefined-name]" in result.stderr


def test_usage_errors_exit_2():
    assert shadie("check").returncode == 2
    assert shadie("check", "--no-such-flag", "x.py").returncode == 2
    assert shadie().returncode == 2


def test_missing_file_is_one_line_naming_it(tmp_path):
    missing = tmp_path / "nope.py"
    result = shadie("check", str(missing))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [f"{missing}: error: no such file"]


def test_not_utf8_is_one_line(tmp_path):
    path = tmp_path / "latin1.py"
    path.write_bytes("x = 1  # dosé\n".encode("latin-1"))
    result = shadie("check", str(path))
    assert result.returncode == 1 and len(result.stderr.strip().splitlines()) == 1
    assert "not UTF-8" in result.stderr


def test_json_lists_declarations_result_and_diagnostics(tmp_path):
    path = tmp_path / "s.py"
    path.write_text(
        "ct = data4d('lung/ct', periodic=False, outside=-1000)\n"
        "tf = data1d_rgba('bone.png')\n"
        "thr = float_param(0.5, 1, 2, 'T')\n"
        "n = int_param(4, 1, 10)\n"
        "light = float3_param(1, 2, 3, key='L')\n"
        "on = bool_param(True, 'O')\n"
        "return float3(linear_query_4d(ct, S, T)) * thr\n")
    result = shadie("check", "--json", str(path))
    assert result.returncode == 0
    [report] = json.loads(result.stdout)["files"]
    assert report["ok"] is True and report["result"] == "float3"
    assert report["datasets"] == [
        {"name": "ct", "kind": "data4d", "path": "lung/ct",
         "options": {"periodic": False, "outside": -1000}, "line": 1},
        {"name": "tf", "kind": "data1d_rgba", "path": "bone.png", "options": {}, "line": 2},
    ]
    params = {p["name"]: p for p in report["params"]}
    assert params["thr"] == {"name": "thr", "kind": "float_param", "type": "float",
                             "default": 0.5, "min": 0.5, "max": 2, "key": "T", "line": 3}
    assert params["n"]["type"] == "int" and params["n"]["key"] is None
    assert params["light"]["default"] == [1.0, 2.0, 3.0] and params["light"]["key"] == "L"
    assert params["light"]["min"] == 0 and params["light"]["max"] == 6
    assert params["on"]["default"] is True
    [warning] = report["diagnostics"]
    assert warning["code"] == "param-range" and warning["line"] == 3 and warning["col"] == 7
    # the module table the kernels will take: the one `load` checks (ModuleTable.read)
    from shadie_ti.to_taichi.module_table import FORMAT_VERSION, ModuleTable

    table = ModuleTable.read(report["module"])
    assert table.format == FORMAT_VERSION and table.result == "float3" and table.time
    assert [(d.name, d.kind, d.options) for d in table.datasets] == [
        ("ct", "data4d", {"periodic": False, "outside": -1000}), ("tf", "data1d_rgba", {})]
    assert [p.name for p in table.params] == ["thr", "n", "light", "on"]
    assert {p.name: p.field for p in table.params} == {"thr": "_u", "n": "_i", "light": "_u",
                                                        "on": "_i"}


def test_json_of_a_failing_shader(shader_dir):
    result = shadie("check", "--json", str(shader_dir / "bad.py"))
    assert result.returncode == 1
    [report] = json.loads(result.stdout)["files"]
    assert report["ok"] is False and report["result"] is None
    assert [(d["code"], d["line"], d["col"]) for d in report["diagnostics"]] == [
        ("assign-type", 2, 1), ("undefined-name", 3, 8)]


def test_summary_prints_declarations():
    result = shadie("check", "--summary", "shaders/tf.py")
    assert result.returncode == 0
    assert "shaders/tf.py: ok, returns float3" in result.stdout
    assert "dataset    tf = tf_param('ct_bone', -1000, 2000, 'F')" in result.stdout


def test_check_does_not_import_taichi():
    code = ("import sys\nfrom shadie_ti.cli import main\n"
            "rc = main(['check', 'shaders/dose4d_cut.py', 'tests/errors/types.py'])\n"
            "print(rc, 'taichi' in sys.modules, 'numpy' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, timeout=60)
    assert result.stdout.split() == ["1", "False", "False"]
