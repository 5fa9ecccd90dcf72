"""The Shadie type lattice (docs/language.md): values, one coercion table, one `join`.

Types are immutable values compared by value. Coercion `a ⊑ b` ("an a is
accepted where a b is wanted") is the reflexive-transitive closure of four
kinds of edge, computed once into `COERCIONS`:

    int ⊑ float      int ⊑ intN      float ⊑ floatN      intN ⊑ floatN

Nothing else: no boolean ⊑ int, no float3 ⊑ float4, no narrowing.
`join(a, b)` is the least upper bound under ⊑ (None when there is none); for
comparable types it is simply the higher one.

This module imports nothing of the rest of the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product


@dataclass(frozen=True, slots=True)
class Scalar:
    """`boolean`, `int` or `float`."""

    name: str

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, slots=True)
class Vec:
    """`intN` or `floatN`, N in 2..4."""

    elem: str
    size: int

    def __str__(self) -> str:
        return f"{self.elem}{self.size}"


@dataclass(frozen=True, slots=True)
class DataType:
    """A dataset: `data1d`, `data1d_rgba`, `data2d`, `data2d_rgba`, `data3d`, `data4d`."""

    name: str

    @property
    def dims(self) -> int:
        return int(self.name[4])

    @property
    def rgba(self) -> bool:
        return self.name.endswith("_rgba")

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, slots=True)
class Untyped:
    """The type of an expression before inference types it (what the parser makes), and
    of a variable whose first assignment had an error (reported already): a type of no
    value, which coerces to nothing and joins with nothing, so no check passes on it."""

    def __str__(self) -> str:
        return "untyped"


Type = Scalar | Vec | DataType | Untyped

UNTYPED = Untyped()

BOOLEAN = Scalar("boolean")
INT = Scalar("int")
FLOAT = Scalar("float")
INT2, INT3, INT4 = (Vec("int", n) for n in (2, 3, 4))
FLOAT2, FLOAT3, FLOAT4 = (Vec("float", n) for n in (2, 3, 4))
DATA1D = DataType("data1d")
DATA1D_RGBA = DataType("data1d_rgba")
DATA2D = DataType("data2d")
DATA2D_RGBA = DataType("data2d_rgba")
DATA3D = DataType("data3d")
DATA4D = DataType("data4d")

VALUE_TYPES: tuple[Scalar | Vec, ...] = (
    BOOLEAN, INT, FLOAT, INT2, INT3, INT4, FLOAT2, FLOAT3, FLOAT4,
)
DATA_TYPES: tuple[DataType, ...] = (DATA1D, DATA1D_RGBA, DATA2D, DATA2D_RGBA, DATA3D, DATA4D)
ALL_TYPES: tuple[Type, ...] = VALUE_TYPES + DATA_TYPES
BY_NAME: dict[str, Type] = {str(t): t for t in ALL_TYPES}

# The four kinds of edge of docs/language.md; everything else follows by closure.
_EDGES: frozenset[tuple[Type, Type]] = frozenset(
    [(INT, FLOAT)]
    + [(INT, Vec("int", n)) for n in (2, 3, 4)]
    + [(FLOAT, Vec("float", n)) for n in (2, 3, 4)]
    + [(Vec("int", n), Vec("float", n)) for n in (2, 3, 4)]
)


def _closure(edges: frozenset[tuple[Type, Type]]) -> frozenset[tuple[Type, Type]]:
    pairs = set(edges) | {(t, t) for t in ALL_TYPES}
    changed = True
    while changed:
        changed = False
        for (a, b), (c, d) in product(list(pairs), repeat=2):
            if b == c and (a, d) not in pairs:
                pairs.add((a, d))
                changed = True
    return frozenset(pairs)


#: The coercion table: (a, b) is in it exactly when a ⊑ b.
COERCIONS: frozenset[tuple[Type, Type]] = _closure(_EDGES)


def coerces(a: Type, b: Type) -> bool:
    """a ⊑ b: a value of type `a` is accepted where a `b` is wanted."""
    return (a, b) in COERCIONS


def comparable(a: Type, b: Type) -> bool:
    """One of the two coerces to the other (what operators require)."""
    return coerces(a, b) or coerces(b, a)


def join(a: Type, b: Type) -> Type | None:
    """The least upper bound of `a` and `b` under ⊑, or None if there is none."""
    uppers = [t for t in ALL_TYPES if coerces(a, t) and coerces(b, t)]
    least = [u for u in uppers if all(coerces(u, v) for v in uppers)]
    return least[0] if least else None


def is_numeric(t: Type) -> bool:
    return t in (INT, FLOAT) or isinstance(t, Vec)


def is_vector(t: Type) -> bool:
    return isinstance(t, Vec)


def float_of(t: Type) -> Type:
    """The float type of the same shape: int -> float, int3 -> float3."""
    if t == INT:
        return FLOAT
    if isinstance(t, Vec):
        return Vec("float", t.size)
    return t


def components(t: Type) -> int:
    """Number of scalar components: 1 for scalars, N for vectors."""
    return t.size if isinstance(t, Vec) else 1


def element(t: Type) -> Scalar:
    """The scalar type of a vector's components (a scalar is its own element)."""
    if isinstance(t, Vec):
        return Scalar(t.elem)
    assert isinstance(t, Scalar)
    return t
