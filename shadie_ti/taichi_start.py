"""Taichi's start in this process: once, on the arch asked for, with the settings our
kernels are exact under (float32, int32, IEEE arithmetic), or the caller's runtime where
it started one (`init_taichi`). A change to how Taichi is started goes here.
"""

from __future__ import annotations

import contextlib
import io
import os

from .errors import ShaderRuntimeError

ARCHS = ("cpu", "cuda", "vulkan", "auto")
_taichi_arch: str | None = None


def init_taichi(arch: str = "cpu", threads: int | None = None) -> str:
    """Initialise Taichi once per process; the arch it got ('cpu', 'cuda', 'vulkan').
    `threads` caps the CPU threads of a kernel (Dask workers sharing a machine). When
    the caller has initialised Taichi already, its runtime is used as it is (same arch),
    never reset: the caller's fields live on (`_adopt_callers_runtime`)."""
    global _taichi_arch
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, not {arch!r}")
    ti = import_taichi()

    from .to_taichi.frontend_speedups import install

    install()  # Taichi's front end without three of its costs (frontend_speedups.py)
    if _taichi_arch is None and ti.lang.impl.get_runtime().prog is not None:
        _taichi_arch = _adopt_callers_runtime(ti, arch)
    if _taichi_arch is not None:
        if arch not in ("auto", _taichi_arch):
            raise ShaderRuntimeError(
                f"Taichi already runs on {_taichi_arch} in this process; it cannot switch to "
                f"{arch} (start a new process, or load every shader with the same arch)")
        return _taichi_arch
    wanted = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "auto": ti.gpu}[arch]
    options = {"cpu_max_num_threads": threads} if threads else {}
    if not os.environ.get("TI_ADVANCED_OPTIMIZATION"):
        # Taichi's advanced optimisations off: kernels compile in a third to a half of the
        # time and render as fast on the CPU (docs/compiled.md, measured); the variable
        # TI_ADVANCED_OPTIMIZATION=1 turns them on
        options["advanced_optimization"] = False
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # "[Taichi] Starting on arch=..."
            # fast_math off: IEEE arithmetic, so NaN tests and the interval bounds of
            # empty-space skipping hold (it made no measurable difference to speed)
            ti.init(arch=wanted, default_fp=ti.f32, default_ip=ti.i32, offline_cache=True,
                    log_level=ti.WARN, enable_fallback=arch == "auto", fast_math=False,
                    **options)
    except Exception as err:
        raise ShaderRuntimeError(f"error: arch {arch} is not available here ({err})") from None
    got = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    got = {"x64": "cpu", "arm64": "cpu"}.get(got, got)
    if arch not in ("auto", got):
        raise ShaderRuntimeError(f"arch {arch} is not available here (Taichi fell back to {got})")
    _taichi_arch = got
    return got


def import_taichi():
    """Taichi imported quietly: no banner on stdout, no request to the network. Every
    import of Taichi of ours before it starts comes through here (a generated module
    imports it: `runtime.load` calls this first)."""
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")  # keep stdout for the user
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # no request to the network
    from .to_taichi.frontend_speedups import before_import

    before_import()
    import taichi as ti

    return ti


def _adopt_callers_runtime(ti, arch: str) -> str:
    """The caller called `ti.init` before us: use its runtime (initialising again would
    free every field it made), if it runs on the arch asked for. Its settings stay; the
    ones our kernels are exact under (float32, int32, IEEE arithmetic) are checked and a
    difference is a warning, since the images may then differ slightly."""
    import warnings

    cfg = ti.lang.impl.current_cfg()
    got = str(cfg.arch).split(".")[-1]
    got = {"x64": "cpu", "arm64": "cpu"}.get(got, got)
    if arch not in ("auto", got):
        raise ShaderRuntimeError(
            f"error: Taichi was initialised in this process for {got} (ti.init), and "
            f"arch={arch} would initialise it again, freeing the fields already made: load "
            f"with arch={got!r}, or call ti.init(arch=ti.{arch}) instead")
    differences = []
    if cfg.fast_math:
        differences.append("fast_math=True (NaN tests and the bounds of empty-space "
                           "skipping assume IEEE arithmetic: ti.init(..., fast_math=False))")
    if cfg.default_fp != ti.f32 or cfg.default_ip != ti.i32:
        differences.append(f"default_fp={cfg.default_fp}, default_ip={cfg.default_ip} "
                           "(shaders compute in float32 and int32)")
    if differences:
        warnings.warn("shadie_ti uses the Taichi runtime this process initialised, with "
                      + "; ".join(differences), RuntimeWarning, stacklevel=4)
    return got
