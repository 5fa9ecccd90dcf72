"""Work in a forked child (`shadie_ti/forking.py`): a large DICOM folder's headers read by
two processes are the headers one process reads, in order, with the same first error;
a child that dies leaves its work to the parent; a fork is refused while another thread
runs or once Taichi has started; work the parent does meanwhile (`forking.meanwhile`:
a first load's imports) runs once, in the parent, after the first fork.

Each case forks in a fresh process of its own (a pytest worker runs threads of its own,
where `fork_safe` is false by design): a short script, no Taichi but in two cases.
The oracle is the same folder read by one process (`dicom._scan_part`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from shadie_ti.volumes4d.writers import uid, write_dicom_series

SLICES = 300  # above dicom.SPLIT_FILES


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A series of 300 small slices."""
    where = tmp_path_factory.mktemp("forking") / "ct"
    values = np.arange(6 * 5 * SLICES, dtype=np.float32).reshape(6, 5, SLICES) % 97
    write_dicom_series(where, values, np.diag([1.0, 1.0, 2.0, 1.0]), study=uid(41),
                       series=uid(41, 1), frame_of_reference=uid(41, 2), description="CT")
    return where


def run(code: str, *args: str, **env: str) -> dict:
    """`code` in a fresh process; the JSON it printed last."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, **env))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


SCAN = """
    import json, sys
    from pathlib import Path
    from shadie_ti import forking
    from shadie_ti.volumes4d import dicom

    forks = []
    made = forking.Forked.__init__
    def counted(self, *args):
        forks.append(1)
        made(self, *args)
    forking.Forked.__init__ = counted

    files = dicom.folder_files(Path(sys.argv[1]))
    def read(scan):
        try:
            return repr(scan(files))
        except Exception as err:
            return f"{type(err).__name__}: {err}"
    split = read(dicom._scan)
    print(json.dumps({"forks": len(forks), "safe": forking.fork_safe(), "split": split,
                      "one": read(dicom._scan_part), "files": len(files)}))
"""


def test_a_large_folders_headers_read_by_two_processes_are_one_processs(folder):
    got = run(SCAN, str(folder))
    assert got["files"] == SLICES and got["safe"] and got["forks"] == 1
    assert got["split"] == got["one"] and got["one"].count("DicomImage(") == SLICES


def test_a_child_that_dies_leaves_its_half_to_the_parent(folder):
    got = run(SCAN, str(folder), SHADIE_FORK_FAIL="1")
    assert got["forks"] == 1 and got["split"] == got["one"]


@pytest.mark.parametrize("bad", [(40, 260), (200, 260), (270, 290)])
def test_the_first_error_in_file_order_is_the_one_raised(folder, tmp_path, bad):
    """Two truncated files, wherever the two readers meet (the parent reads from the
    front, the child from the back, and the child stops at the first bad file it meets,
    the later one): the first in file order is said, as by one process."""
    copy = tmp_path / "ct"
    copy.mkdir()
    files = sorted(folder.iterdir())
    for path in files:
        (copy / path.name).write_bytes(path.read_bytes())
    for k in bad:
        (copy / files[k].name).write_bytes(files[k].read_bytes()[:180])
    got = run(SCAN, str(copy))
    assert got["forks"] == 1 and got["split"] == got["one"]
    assert got["one"].startswith("DataError: ") and files[bad[0]].name in got["one"]


def test_a_fork_is_refused_with_another_thread_or_taichi_running():
    got = run("""
        import json, threading
        from shadie_ti import forking
        alone = forking.fork_safe()
        stop = threading.Event()
        other = threading.Thread(target=stop.wait)
        other.start()
        with_thread = forking.fork_safe()
        stop.set()
        other.join()
        after_thread = forking.fork_safe()
        off = None
        import os
        os.environ["SHADIE_FORK"] = "0"
        off = forking.fork_safe()
        del os.environ["SHADIE_FORK"]
        from shadie_ti.runtime import init_taichi
        init_taichi("cpu")
        print(json.dumps([alone, with_thread, after_thread, off, forking.fork_safe()]))
    """)
    assert got == [True, False, True, False, False]


def test_a_childs_exception_is_raised_and_a_killed_child_is_lost():
    got = run("""
        import json, os, signal
        from shadie_ti.forking import ChildLost, Forked

        def fails():
            raise KeyError("in the child")

        said = []
        try:
            Forked(fails).result()
        except KeyError as err:
            said.append(str(err))
        child = Forked(signal.pause)
        os.kill(child.pid, signal.SIGKILL)
        try:
            child.result()
        except ChildLost:
            said.append("lost")
        said.append(Forked(sum, [1, 2, 3]).result())
        print(json.dumps(said))
    """)
    assert got == ["'in the child'", "lost", 6]


def test_meanwhile_work_runs_in_the_parent_once_the_first_child_is_forked():
    """`forking.meanwhile`: nothing before the first fork, then each step once, in the
    parent (its pid), while the children run their own function; a second fork runs
    nothing again; a step that fails leaves the others to run; what no fork ran is
    dropped at the end of its block."""
    got = run("""
        import json, os
        from shadie_ti import forking

        done = []
        def step(name):
            def run():
                if name == "fails":
                    raise ImportError("no such module")
                done.append((name, os.getpid()))
            return run

        def child_started():
            return os.getpid() != parent

        parent = os.getpid()
        with forking.meanwhile(step("a"), step("fails"), step("b")):
            before = list(done)
            first = forking.Forked(child_started)
            after_first = list(done)
            second = forking.Forked(child_started)
            in_child = [first.result(), second.result()]
        with forking.meanwhile(step("never")):
            pass
        print(json.dumps({"before": before, "after": after_first, "end": done,
                          "child": in_child, "parent": parent}))
    """)
    parent = got["parent"]
    assert got["before"] == [] and got["child"] == [True, True]
    assert got["after"] == [["a", parent], ["b", parent]] == got["end"]


def test_a_first_load_imports_taichi_while_the_headers_are_read(folder, tmp_path):
    """A shader of a large DICOM folder: when the parent starts on its part of the
    headers, Taichi and the query library are imported (`runtime._bind`, meanwhile), and
    the picture is the one a load that imported them first makes."""
    shader = tmp_path / "mip.py"
    shader.write_text(f"ct = data3d({str(folder)!r})\n"
                      "m = 0.0\n"
                      "for t in linspace(0.0, 1.0, 64):\n"
                      "    m = max(m, linear_query_3d(ct, (1 - t) * S + t * E))\n"
                      "return m / 97\n")
    code = """
        import json, sys
        import numpy as np
        from shadie_ti.volumes4d import dicom
        seen = []
        taking = dicom._scan_taking
        def watched(files, take, front):
            if front:
                seen.append(sorted(m for m in ("taichi", "shadie_ti.to_taichi.lib")
                                   if m in sys.modules))
            return taking(files, take, front)
        dicom._scan_taking = watched
        if sys.argv[2] == "first":  # as the load did before: imported, then read
            from shadie_ti.taichi_start import import_taichi
            import_taichi()
            import shadie_ti.to_taichi.lib
        import shadie_ti
        frame = shadie_ti.load(sys.argv[1]).render(24, 16, yaw=30)
        np.save(sys.argv[3], frame.rgba)
        print(json.dumps(seen))
    """
    # caches of their own: the second would find the first one's index of the headers
    meanwhile = run(code, str(shader), "meanwhile", str(tmp_path / "a.npy"),
                    SHADIE_CACHE_DIR=str(tmp_path / "a"))
    first = run(code, str(shader), "first", str(tmp_path / "b.npy"),
                SHADIE_CACHE_DIR=str(tmp_path / "b"))
    assert meanwhile == first == [["shadie_ti.to_taichi.lib", "taichi"]]
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))
