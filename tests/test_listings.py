"""The paper's section 4.1-4.4 listings, as shaders of our own that use the same
constructs in the same way (the project does not copy the paper's listings), and
the shipped shaders in shaders/.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from shadie_ti.ast_types import CompileError
from shadie_ti.pipeline import compile

from .helpers import check_source

SHADERS = Path(__file__).parent.parent / "shaders"

# shader -> its expected result type
SHIPPED = {
    "mip.py": "float", "position.py": "float3", "implicit_phong.py": "float3",
    "tf.py": "float3", "tf_phong.py": "float3", "dose4d_cut.py": "float3",
    "mip_tumour.py": "float3", "lung_phases.py": "float3", "dose_std.py": "float3",
    "lq_survival.py": "float3", "dose_margin.py": "float3",
}


def test_every_shipped_shader_is_listed():
    assert {p.name for p in SHADERS.glob("*.py")} == set(SHIPPED)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_shader_checks_clean(name):
    compiled = compile(SHADERS / name)
    assert compiled.diagnostics == []
    assert str(compiled.typed.result) == SHIPPED[name]


# 4.1: a MIP with a float step count, linspace, max as an operator and a cubic query.
MIP = """\
volume = data3d('scans/head')

n = length(E - S) / 0.0025
brightest = 0.0

for s in linspace(0.0, 1.0, n):
    # point along the ray
    X = (1-s) * S + s * E
    brightest = max(brightest, cubic_query_3d(volume, X))

return brightest
"""

# 4.2: a threshold hit returning its position, with the listing's reversed range and
# its typo: the loop computes X but the return names a variable that does not exist.
POSITION = """\
volume = data3d('scans/head')

# slider parameters
level = float_param(120, -300, 500, 'L')
dt = float_param(0.002, 0.01, 0.005, 'S')

n = length(E - S) / dt

for s in linspace(0.0, 1.0, n):
    X = (1-s) * S + s * E
    if cubic_query_3d(volume, X) * 32768 > level:
        return position

return 0
"""

# 4.3: the implicit surface with Phong: a key-less float3_param used as the colour,
# a negated normalized gradient, returns of float3 and int joined to float3.
IMPLICIT = """\
volume = data3d('scans/head')
level = float_param(120, -300, 500, 'L')
dt = float_param(0.002, 0.01, 0.005, 'S')
lamp = float3_param(5, -8, 12)
diffuse = float3_param(0.1, 0.6, 0.1)

n = length(E - S) / dt
toward_eye = normalize(S - E)

for s in linspace(0.0, 1.0, n):
    X = (1-s) * S + s * E

    if cubic_query_3d(volume, X) * 32768 > level:
        normal = -normalize(cubic_gradient_3d(volume, X))
        to_lamp = normalize(lamp - X)
        return phong(to_lamp, normal, toward_eye, diffuse, 1, 20, 0.1)

return 0
"""

# 4.4: transfer-function compositing; the typeset listing breaks one expression
# over two lines, leaving the division on a line of its own.
TF_BROKEN = """\
volume = data3d('scans/head')
dt = float_param(0.002, 0.01, 0.005, 'S')

# transfer function
table = data1d_rgba('ramp.png')
centre = float_param(140, 0, 200, 'C')
half_width = float_param(90, 10, 400, 'W')

n = length(E - S) / dt
colour = float3(0)
transmittance = 1.0

for s in linspace(0.0, 1.0, n):
    X = (1-s) * S + s * E

    # density in HU
    hu = cubic_query_3d(volume, X) * 32768

    # position in the table
    u = (hu - centre + half_width)
            / (2 * half_width)
    if u < 0: continue
    rgba = linear_query_1d_rgba(table, u)

    # front-to-back accumulation
    colour += transmittance * rgba.w * rgba.xyz
    transmittance *= 1 - rgba.w

    # stop when nearly opaque
    if transmittance < 0.01: break

return colour
"""


def diagnostics(source: str):
    try:
        return check_source(source).diagnostics
    except CompileError as err:
        return err.diagnostics


def test_mip_listing_checks_clean():
    compiled = check_source(MIP)
    assert compiled.diagnostics == [] and str(compiled.typed.result) == "float"


def test_position_listing_reports_its_typo_and_the_range_warning():
    found = diagnostics(POSITION)
    by_code = {d.code: d for d in found}
    assert sorted(by_code) == ["param-range", "undefined-name"]
    typo = by_code["undefined-name"]
    assert typo.span.line == POSITION.splitlines().index("        return position") + 1
    assert typo.message == "undefined name 'position'"
    warning = by_code["param-range"]
    assert warning.severity == "warning" and warning.span.line == 5
    assert warning.message == "float_param range widened to [0.002, 0.01]"


def test_implicit_listing_checks_clean_but_for_the_range_warning():
    compiled = check_source(IMPLICIT)
    assert [d.code for d in compiled.diagnostics] == ["param-range"]
    assert str(compiled.typed.result) == "float3"


def test_tf_listing_as_typeset_is_a_syntax_error_on_the_broken_line():
    [error] = diagnostics(TF_BROKEN)
    assert error.code == "syntax"
    assert error.span.line == TF_BROKEN.splitlines().index(
        "            / (2 * half_width)") + 1
    assert any("join the two lines" in note and "parentheses" in note for note in error.notes)


def test_tf_listing_checks_clean_once_joined():
    joined = TF_BROKEN.replace("half_width)\n            /", "half_width) /")
    compiled = check_source(joined)
    assert [d.code for d in compiled.diagnostics] == ["param-range"]
    assert str(compiled.typed.result) == "float3"


def test_tf_listing_checks_clean_once_parenthesised():
    wrapped = TF_BROKEN.replace("u = (hu - centre + half_width)\n            / (2 * half_width)",
                                "u = ((hu - centre + half_width)\n            / (2 * half_width))")
    assert [d.code for d in diagnostics(wrapped)] == ["param-range"]

