"""The type lattice of docs/language.md: the coercion table and `join`."""

from itertools import product

import pytest

from shadie_ti.ast_types.types import (
    ALL_TYPES,
    BOOLEAN,
    COERCIONS,
    FLOAT,
    FLOAT2,
    FLOAT3,
    FLOAT4,
    INT,
    INT2,
    INT3,
    INT4,
    VALUE_TYPES,
    coerces,
    comparable,
    join,
)

# The coercions of docs/language.md written out by hand, every pair a ⊑ b with a != b:
# the table must be exactly this.
EXPECTED_STRICT = {
    (INT, FLOAT), (INT, INT2), (INT, INT3), (INT, INT4), (INT, FLOAT2), (INT, FLOAT3),
    (INT, FLOAT4), (FLOAT, FLOAT2), (FLOAT, FLOAT3), (FLOAT, FLOAT4), (INT2, FLOAT2),
    (INT3, FLOAT3), (INT4, FLOAT4),
}


def test_coercion_table_is_exactly_spec3():
    strict = {(a, b) for a, b in COERCIONS if a != b}
    assert strict == EXPECTED_STRICT
    assert all((t, t) in COERCIONS for t in ALL_TYPES)


@pytest.mark.parametrize("a, b", [
    (BOOLEAN, INT), (BOOLEAN, FLOAT), (FLOAT3, FLOAT4), (FLOAT, INT), (FLOAT3, FLOAT),
    (FLOAT2, INT2), (INT2, INT3), (FLOAT, INT3),
])
def test_no_other_coercion(a, b):
    assert not coerces(a, b)


def test_join_is_order_independent():
    for a, b in product(VALUE_TYPES, repeat=2):
        assert join(a, b) == join(b, a), (a, b)
    for a, b, c in product(VALUE_TYPES, repeat=3):
        ab = join(a, b)
        bc = join(b, c)
        left = join(ab, c) if ab is not None else None
        right = join(a, bc) if bc is not None else None
        if left is not None and right is not None:
            assert left == right, (a, b, c)


def test_join_is_the_least_upper_bound():
    for a, b in product(VALUE_TYPES, repeat=2):
        uppers = [t for t in ALL_TYPES if (a, t) in COERCIONS and (b, t) in COERCIONS]
        j = join(a, b)
        if not uppers:
            assert j is None
        else:
            assert j in uppers and all((j, u) in COERCIONS for u in uppers)


@pytest.mark.parametrize("a, b, expected", [
    (INT, FLOAT, FLOAT), (INT, FLOAT3, FLOAT3), (INT3, FLOAT3, FLOAT3), (FLOAT, FLOAT4, FLOAT4),
    (INT2, FLOAT, FLOAT2), (FLOAT3, FLOAT4, None), (BOOLEAN, INT, None),
    (BOOLEAN, BOOLEAN, BOOLEAN),
])
def test_join_examples(a, b, expected):
    assert join(a, b) == expected


def test_comparable_means_one_coerces_to_the_other():
    assert comparable(INT, FLOAT3)
    # int2 and float share an upper bound (float2) but neither coerces to the other
    assert not comparable(INT2, FLOAT)
