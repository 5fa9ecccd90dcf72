"""The one table of Shadie's builtins: operators, functions, elementwise maths,
queries and constructors (docs/language.md, docs/rendering.md).

Inference reads the kinds and signatures from here, the code generator maps
each name to its Taichi implementation, and `docs/language.md` is generated
from it, so the three cannot drift. The kinds, and the rule inference applies
to each:

- ``operator``: two *comparable* arguments (one ⊑ the other); the result is the
  higher type (`/` then lifts to float; `==` and `!=` give one boolean).
- ``function``: one signature; every argument is coerced to it.
- ``elementwise``: float or floatN; all arguments coerce to the join T of their
  types lifted to float, and the result is T.
- ``query``: a function whose first argument is a dataset.
- ``constructor``: `float(x)`, `int(x)`, `float3(a)` (broadcast),
  `float3(x, y, z)`, `float3(v2, z)`, `float4(v3, w)`, ...
"""

from __future__ import annotations

from dataclasses import dataclass

from .types import (
    BOOLEAN,
    DATA1D,
    DATA1D_RGBA,
    DATA2D,
    DATA2D_RGBA,
    DATA3D,
    DATA4D,
    FLOAT,
    FLOAT2,
    FLOAT3,
    FLOAT4,
    INT,
    Type,
    Vec,
)


@dataclass(frozen=True, slots=True)
class Builtin:
    name: str
    kind: str  # 'operator', 'function', 'elementwise', 'query', 'constructor'
    #: (argument name, type) for 'function' and 'query'; names only for the others
    params: tuple[tuple[str, Type | None], ...]
    result: Type | None
    doc: str

    @property
    def arity(self) -> int:
        return len(self.params)

    @property
    def arg_types(self) -> tuple[Type, ...]:
        return tuple(t for _, t in self.params if t is not None)

    def signature(self) -> str:
        """The signature as the docs print it."""
        if self.kind == "operator":
            a, b = (n for n, _ in self.params)
            if self.name.isidentifier():
                return f"{self.name}({a}, {b})"
            return f"{a} {self.name} {b}"
        if self.kind == "elementwise":
            args = ", ".join(f"{n}: T" for n, _ in self.params)
            return f"{self.name}({args}) -> T"
        if self.kind == "constructor":
            return f"{self.name}(...) -> {self.name}"
        args = ", ".join(f"{n}: {t}" for n, t in self.params)
        if self.name == "not":
            return f"not a -> {self.result}"
        if self.name in ORDERING or self.name in LOGIC:
            a, b = (n for n, _ in self.params)
            return f"{a} {self.name} {b} -> {self.result}"
        return f"{self.name}({args}) -> {self.result}"


BUILTINS: dict[str, Builtin] = {}


def _add(name: str, kind: str, params: list[tuple[str, Type | None]], result: Type | None,
         doc: str) -> None:
    assert name not in BUILTINS, name
    BUILTINS[name] = Builtin(name, kind, tuple(params), result, doc)


def _untyped(*names: str) -> list[tuple[str, Type | None]]:
    return [(n, None) for n in names]


# Operators: the result is the higher of two comparable types.
ARITHMETIC = ("+", "-", "*", "/", "//", "%", "**")
_OPERATOR_DOCS = {
    "+": "Addition, elementwise on vectors.",
    "-": "Subtraction, elementwise on vectors.",
    "*": "Multiplication, elementwise on vectors (`0.5 * v` scales v).",
    "/": "True division: int / int is float.",
    "//": "Floor division: int // int is int, floats are floored.",
    "%": "Remainder with the sign of the divisor, as in Python.",
    "**": "Power; same as `pow(a, b)`.",
    "min": "The smaller of two values, elementwise; an operator written as a call.",
    "max": "The larger of two values, elementwise; an operator written as a call.",
    "pow": "a to the power b, elementwise; an operator written as a call.",
    "==": "Equal: one boolean, all components equal for vectors.",
    "!=": "Not equal: one boolean, some component differs for vectors.",
}
for _op in ARITHMETIC + ("min", "max", "pow", "==", "!="):
    _add(_op, "operator", _untyped("a", "b"), None, _OPERATOR_DOCS[_op])

# Ordering is a *function* of two floats (ints coerce): vectors cannot be ordered.
ORDERING = ("<", "<=", ">", ">=")
for _op, _word in zip(ORDERING, ("less than", "less than or equal", "greater than",
                                 "greater than or equal")):
    _add(_op, "function", [("a", FLOAT), ("b", FLOAT)], BOOLEAN, f"Scalar comparison: {_word}.")

LOGIC = ("and", "or")
_add("and", "function", [("a", BOOLEAN), ("b", BOOLEAN)], BOOLEAN,
     "Both conditions hold; the right one is evaluated only when needed.")
_add("or", "function", [("a", BOOLEAN), ("b", BOOLEAN)], BOOLEAN,
     "Either condition holds; the right one is evaluated only when needed.")
_add("not", "function", [("a", BOOLEAN)], BOOLEAN, "Negation of a condition.")

# Vector maths: fixed float3 signatures (so `length(1)` is sqrt(3)).
_add("length", "function", [("v", FLOAT3)], FLOAT, "Euclidean length of v.")
_add("normalize", "function", [("v", FLOAT3)], FLOAT3, "v scaled to length 1.")
_add("dot", "function", [("a", FLOAT3), ("b", FLOAT3)], FLOAT, "Dot product.")
_add("cross", "function", [("a", FLOAT3), ("b", FLOAT3)], FLOAT3, "Cross product.")
_add("distance", "function", [("a", FLOAT3), ("b", FLOAT3)], FLOAT, "length(a - b).")
_add("reflect", "function", [("i", FLOAT3), ("n", FLOAT3)], FLOAT3,
     "i reflected about the unit normal n: i - 2*dot(n, i)*n.")
_add("phong", "function",
     [("L", FLOAT3), ("N", FLOAT3), ("V", FLOAT3), ("color", FLOAT3), ("kd", FLOAT),
      ("shininess", FLOAT), ("ks", FLOAT)], FLOAT3,
     "kd*color*max(dot(N,L),0) + ks*max(dot(reflect(-L,N),V),0)**shininess, "
     "N flipped towards V first (two-sided).")
_add("frame_count", "function", [("data", DATA4D)], INT, "Number of frames of a 4D dataset.")

# Elementwise maths on float or floatN.
_ELEMENTWISE = {
    "abs": (("x",), "Absolute value."),
    "floor": (("x",), "Largest whole number <= x."),
    "ceil": (("x",), "Smallest whole number >= x."),
    "fract": (("x",), "x - floor(x)."),
    "sqrt": (("x",), "Square root."),
    "exp": (("x",), "e to the power x."),
    "log": (("x",), "Natural logarithm."),
    "sin": (("x",), "Sine (radians)."),
    "cos": (("x",), "Cosine (radians)."),
    "tan": (("x",), "Tangent (radians)."),
    "asin": (("x",), "Arc sine, in radians."),
    "acos": (("x",), "Arc cosine, in radians."),
    "atan": (("x",), "Arc tangent, in radians."),
    "sign": (("x",), "-1, 0 or 1."),
    "clamp": (("x", "lo", "hi"), "min(max(x, lo), hi)."),
    "mix": (("a", "b", "t"), "Linear blend a*(1-t) + b*t."),
    "step": (("edge", "x"), "0 where x < edge, else 1."),
    "smoothstep": (("e0", "e1", "x"), "Hermite step from 0 at e0 to 1 at e1."),
    "fmod": (("a", "b"), "Remainder of a / b with the sign of a, as C's fmod."),
}
for _name, (_params, _doc) in _ELEMENTWISE.items():
    _add(_name, "elementwise", _untyped(*_params), None, _doc)

# Queries (docs/rendering.md). P is a point in scene units, x a position in [0,1] along a table.
_add("linear_query_1d", "query", [("data", DATA1D), ("x", FLOAT)], FLOAT,
     "Linear lookup in a 1D table, x in [0, 1].")
_add("linear_query_1d_rgba", "query", [("data", DATA1D_RGBA), ("x", FLOAT)], FLOAT4,
     "Linear RGBA lookup in a 1D table (a transfer function or colormap), x in [0, 1].")
_add("linear_query_2d", "query", [("data", DATA2D), ("uv", FLOAT2)], FLOAT,
     "Bilinear lookup in a 2D image, uv in [0, 1]^2.")
_add("linear_query_2d_rgba", "query", [("data", DATA2D_RGBA), ("uv", FLOAT2)], FLOAT4,
     "Bilinear RGBA lookup in a 2D image, uv in [0, 1]^2.")
for _interp, _what in (("nearest", "Nearest-voxel"), ("linear", "Trilinear"),
                       ("cubic", "Cubic B-spline")):
    _add(f"{_interp}_query_3d", "query", [("data", DATA3D), ("P", FLOAT3)], FLOAT,
         f"{_what} value of a 3D dataset at scene point P.")
    _add(f"{_interp}_query_3d_cut", "query",
         [("data", DATA3D), ("P", FLOAT3), ("N", FLOAT3), ("d", FLOAT)], FLOAT,
         f"{_what} value, or the dataset's `outside` value where the plane (N, d) cuts P away.")
for _interp, _what in (("linear", "Linear"), ("cubic", "Cubic B-spline")):
    _add(f"{_interp}_gradient_3d", "query", [("data", DATA3D), ("P", FLOAT3)], FLOAT3,
         f"{_what} gradient at P, in value per scene unit.")
    _add(f"{_interp}_query_4d", "query", [("data", DATA4D), ("P", FLOAT3), ("frame", FLOAT)],
         FLOAT, f"{_what} value of a 4D dataset at P, interpolated linearly between frames.")
    _add(f"{_interp}_query_4d_cut", "query",
         [("data", DATA4D), ("P", FLOAT3), ("N", FLOAT3), ("d", FLOAT), ("frame", FLOAT)], FLOAT,
         f"{_what} 4D value, or `outside` where the plane (N, d) cuts P away.")
    _add(f"{_interp}_gradient_4d", "query", [("data", DATA4D), ("P", FLOAT3), ("frame", FLOAT)],
         FLOAT3, f"{_what} gradient of a 4D dataset at P and frame.")

# Constructors.
_add("float", "constructor", _untyped("x"), FLOAT, "A float from an int, float or boolean.")
_add("int", "constructor", _untyped("x"), INT,
     "An int from a float (truncated towards zero), int or boolean.")
for _n in (2, 3, 4):
    _add(f"float{_n}", "constructor", _untyped("..."), {2: FLOAT2, 3: FLOAT3, 4: FLOAT4}[_n],
         f"A float{_n}: one number broadcast, {_n} components, or vectors and numbers "
         f"adding up to {_n} components.")
    _add(f"int{_n}", "constructor", _untyped("..."), Vec("int", _n),
         f"An int{_n}, built like float{_n}; floats are truncated.")

#: the names that can be called in an expression (operators written as symbols excluded)
CALLABLE = frozenset(name for name in BUILTINS if name.isidentifier()
                     and name not in ("and", "or", "not"))

# Declarations: handled by `parse`, listed here for the docs and for `decl-place`.
DATASET_KINDS = ("data1d", "data1d_rgba", "data2d", "data2d_rgba", "data3d", "data4d",
                 "tf_param")
#: the presets a `tf_param` may start from (their points: `shadie_ti.transfer.PRESETS`)
TF_PRESETS = ("ct_bone", "ct_soft_tissue", "ct_lung", "ct_vessels", "dose", "mr")
#: the type of each dataset kind (a transfer function is queried as a 1D RGBA table)
DATASET_TYPES = {**{kind: kind for kind in DATASET_KINDS[:-1]}, "tf_param": "data1d_rgba"}
PARAM_KINDS = ("float_param", "int_param", "bool_param", "float2_param", "float3_param",
               "float4_param")
DATASET_OPTIONS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "scale": ((int, float), "value = stored * scale + offset"),
    "offset": ((int, float), "value = stored * scale + offset"),
    "units": (str, "'raw' (default) or 'normalized': int16 to [-1, 1], uint8 to [0, 1]"),
    "outside": ((int, float), "value outside the dataset's box and where a cut removes it "
                              "(default: the dataset's minimum)"),
    "dtype": (str, "'float32' (default), 'float16' to halve memory, or 'int16' for whole "
                   "numbers in -32768..32767 (CT in HU: exact, half the memory)"),
    "prefilter": (bool, "cubic queries interpolate (B-spline prefilter) instead of smoothing"),
    "periodic": (bool, "4D only: frames wrap around (default True) or clamp"),
    "series": ((str, int), "DICOM: the series to read where a folder holds several: its "
                           "SeriesNumber, SeriesDescription or SeriesInstanceUID (an RT "
                           "Dose: also its file name)"),
    "modality": (str, "DICOM: the modality to read where a folder holds several ('CT', "
                      "'MR', 'PT', 'RTDOSE': a planning export's dose)"),
    "roi": (str, "an RT Structure Set's ROI, by name or number (data3d): its signed "
                 "distance in mm, negative inside, on the grid of the image it was drawn on"),
    "mask": ((bool, str), "with roi=: the ROI as 0 outside and 1 inside, not a distance; "
                          "'fraction': the share of each voxel inside (8 x 8 points a "
                          "voxel in plane), for smooth edges and dose statistics"),
    "segment": ((str, int), "a DICOM SEG's segment, by number or label (data3d): 1 inside "
                            "and 0 outside, or the fraction of a FRACTIONAL segmentation"),
    "spacing": ((int, float), "with roi= and no image the contours were drawn on: the "
                              "in-plane spacing (mm) of a grid made around the ROI"),
}
DATASET_OPTION_VALUES = {"units": ("raw", "normalized"), "dtype": ("float32", "float16", "int16"),
                         "mask": (True, False, "fraction")}
PREDEFINED: dict[str, tuple[Type, str]] = {
    "S": (FLOAT3, "where the ray enters the scene box (scene units)"),
    "E": (FLOAT3, "where the ray leaves the scene box"),
    "T": (FLOAT, "time in seconds"),
    "jitter": (FLOAT, "a per-pixel offset in [0, 1), the same in every frame: start a march "
                      "at linspace(jitter * h, ...) and fixed-step rings disappear"),
    "pi": (FLOAT, "3.14159..."),
}
