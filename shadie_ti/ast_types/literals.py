"""Literals as the front end checks and quotes them: the int and float ranges, and how a
value is shown in a message (`parse.py`, `declarations.py`)."""

from __future__ import annotations

import math
import struct

INT_MIN, INT_MAX = -(2**31), 2**31 - 1
#: a declaration's argument
LiteralValue = bool | int | float | str
#: powers of literals are computed exactly up to this size (`10 ** 400` is 1329 bits)
EXACT_BITS = 4096


def literal_text(value: object) -> str:
    return repr(value)


def short(text: str, limit: int = 40) -> str:
    """`text` for a message: a 10,000-digit literal is shown by its two ends."""
    return text if len(text) <= limit else f"{text[:limit // 2]}...{text[-(limit // 4):]}"


def int_text(value: int | float) -> str:
    """An int for a message; one too long to print (Python refuses str() of an int of
    over 4300 digits) by its size, and infinity (`_folded_int`) as too large to compute."""
    if isinstance(value, float):
        return f"a number of more than {EXACT_BITS} bits"
    if value.bit_length() <= 128:
        return str(value)
    return f"about {'-' if value < 0 else ''}10^{int(math.log10(abs(value)))}"


def fits_float32(value: float) -> bool:
    """`value` is a finite number a 32-bit float holds (3.4028235e38 rounds to the largest)."""
    if math.isinf(value):
        return False
    try:
        struct.pack("<f", value)
    except OverflowError:
        return False
    return True
