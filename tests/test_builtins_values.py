"""Each builtin function computes what its one-line doc says, against NumPy.

One shader holds every case behind an `int_param` selector, so a single kernel is
built and each case is one launch; the float4 result comes back as RGBA over a
black background, which leaves it unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest

from .render_helpers import load_shader, probe

A = np.array([0.3, -1.7, 2.5, -0.5])
B = np.array([1.25, 0.75, -2.0, 3.0])
C = np.array([-0.4, 2.2, 0.9, 0.1])


def smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0, 1)
    return t * t * (3 - 2 * t)


def reflect(i, n):
    return i - 2 * np.dot(n, i) * n


def phong(L, N, V, color, kd, shininess, ks):
    N = -N if np.dot(N, V) < 0 else N
    return (kd * color * max(np.dot(N, L), 0)
            + ks * max(np.dot(reflect(-L, N), V), 0) ** shininess)


def unit(v):
    return v / np.linalg.norm(v)


# (shader expression of a float4 or float3 result, the NumPy value)
CASES = [
    ("abs(a)", np.abs(A)),
    ("floor(a)", np.floor(A)),
    ("ceil(a)", np.ceil(A)),
    ("fract(a)", A - np.floor(A)),
    ("sqrt(abs(a))", np.sqrt(np.abs(A))),
    ("exp(a)", np.exp(A)),
    ("log(abs(a))", np.log(np.abs(A))),
    ("sin(a)", np.sin(A)),
    ("cos(a)", np.cos(A)),
    ("tan(a)", np.tan(A)),
    ("asin(clamp(c, -1, 1))", np.arcsin(np.clip(C, -1, 1))),
    ("acos(clamp(c, -1, 1))", np.arccos(np.clip(C, -1, 1))),
    ("atan(a)", np.arctan(A)),
    ("sign(a)", np.sign(A)),
    ("clamp(a, -1, 1)", np.clip(A, -1, 1)),
    ("clamp(a, c, b)", np.minimum(np.maximum(A, C), B)),
    ("mix(a, b, 0.25)", A * 0.75 + B * 0.25),
    ("mix(a, b, c)", A * (1 - C) + B * C),
    ("step(c, a)", np.where(A < C, 0.0, 1.0)),
    ("smoothstep(-1, 2, a)", smoothstep(-1, 2, A)),
    ("fmod(a, b)", np.fmod(A, B)),
    ("a % b", np.mod(A, B)),
    ("a // b", np.floor_divide(A, B)),
    ("min(a, b)", np.minimum(A, B)),
    ("max(a, 0)", np.maximum(A, 0)),
    ("pow(abs(a), b)", np.abs(A) ** B),
    ("abs(a) ** 2", np.abs(A) ** 2),
    ("a / b", A / B),
    ("-a + b * c - 1", -A + B * C - 1),
    ("float4(length(a.xyz), dot(a.xyz, b.xyz), distance(a.xyz, c.xyz), 0)",
     [np.linalg.norm(A[:3]), np.dot(A[:3], B[:3]), np.linalg.norm(A[:3] - C[:3]), 0]),
    ("float4(normalize(a.xyz), 0)", [*unit(A[:3]), 0]),
    ("float4(cross(a.xyz, b.xyz), 0)", [*np.cross(A[:3], B[:3]), 0]),
    ("float4(reflect(a.xyz, normalize(b.xyz)), 0)", [*reflect(A[:3], unit(B[:3])), 0]),
    ("float4(phong(normalize(a.xyz), normalize(b.xyz), normalize(c.xyz), float3(0.8, 0.5, 0.2),"
     " 0.9, 20, 0.5), 0)",
     [*phong(unit(A[:3]), unit(B[:3]), unit(C[:3]), np.array([0.8, 0.5, 0.2]), 0.9, 20, 0.5), 0]),
    ("float4(phong(normalize(a.xyz), -normalize(b.xyz), normalize(c.xyz), float3(1), 1, 5, 1),"
     " 0)", [*phong(unit(A[:3]), -unit(B[:3]), unit(C[:3]), np.ones(3), 1, 5, 1), 0]),
    ("a.wzyx * 2", A[::-1] * 2),
    ("float4(a.xy, b.zw)", [A[0], A[1], B[2], B[3]]),
    ("float4(float2(a.x, b.y).yx, c.x, a[3])", [B[1], A[0], C[0], A[3]]),
    ("float4(int4(a))", np.trunc(A)),
    ("float4(int(b.z), int(-2.7), float(True), float(int(a.w)))", [-2, -2, 1, 0]),
    ("float4(float(a.x > b.x), float(a == a), float(a != b), float(float3(0) == float3(0, 0, 0)))",
     [0, 1, 1, 1]),
    ("a if a.x < 0 else b", B),
    ("float4(pi, T, 0, 0)", [np.pi, 0, 0, 0]),
]


@pytest.fixture(scope="module")
def shader(tmp_path_factory):
    def declared(name, values):
        numbers = ", ".join(repr(float(v)) for v in values)
        return f"{name} = float4_param({numbers}, min=-10, max=10)"

    lines = [declared("a", A), declared("b", B), declared("c", C),
             f"case = int_param(0, 0, {len(CASES)})"]
    for i, (expression, _) in enumerate(CASES):
        lines.append(f"if case == {i}:\n    return {expression}")
    source = "\n".join(lines) + "\nreturn float4(-99)\n"
    return load_shader(tmp_path_factory.mktemp("builtins"), source)


@pytest.mark.parametrize("case", range(len(CASES)), ids=[c[0] for c in CASES])
def test_builtin_value(shader, case):
    _, expected = CASES[case]
    got = probe(shader, case=case)
    np.testing.assert_allclose(got, np.asarray(expected, dtype=np.float64), rtol=2e-5,
                               atol=2e-6)
