"""The registry of diagnostic codes: every message the compiler can print.

Each `Code` has a stable name (the `[code]` users see and may search for), a
severity, a message template filled with `str.format`, a one-line summary and
an example shader that triggers it. The docs page of diagnostics is generated
from this table and a test checks that every example really produces its code,
so the two cannot drift. Codes are never renamed; retire one by leaving it here.

A code whose wording depends on the mistake (`decl-option`, `swizzle`, ...) has the
template `VARIES` and one `Message` per wording, each a constant below its code, so
every text the compiler prints is here. Only `syntax` is also reported with a message
of its own: Python's, for text Python cannot parse.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Code:
    name: str
    severity: str  # 'error' or 'warning'
    template: str
    summary: str
    example: str


@dataclass(frozen=True, slots=True)
class Message:
    """One wording of a code whose text varies: the code users see, its own template."""

    code: Code
    template: str

    @property
    def name(self) -> str:
        return self.code.name

    @property
    def severity(self) -> str:
        return self.code.severity


#: the template of a code whose wordings are `Message`s (or, for `syntax`, Python's text)
VARIES = "{message}"
CODES: dict[str, Code] = {}
MESSAGES: list[Message] = []


def _code(name: str, severity: str, template: str, summary: str, example: str) -> Code:
    code = Code(name, severity, template, summary, example)
    assert name not in CODES, name
    CODES[name] = code
    return code


def _message(code: Code, template: str) -> Message:
    assert code.template == VARIES, code.name
    message = Message(code, template)
    MESSAGES.append(message)
    return message


SYNTAX = _code(
    "syntax", "error", VARIES,
    "The file is not valid Python syntax.",
    "tf_query = (density - tf_pos + tf_width)\n    / (2 * tf_width)\n",
)
NOT_A_CHARACTER = _message(SYNTAX, "the text contains {char!r}, which is not a character")
NUL_CHARACTER = _message(SYNTAX, "the file contains a NUL character (\\x00)")
UNSUPPORTED = _code(
    "unsupported", "error", "{what} is not part of the Shadie language",
    "Python syntax outside the Shadie subset (import, lambda, class, strings, ...).",
    "import numpy\n",
)
UNDEFINED_NAME = _code(
    "undefined-name", "error", "undefined name '{name}'",
    "A name that is neither a variable, a declaration nor predefined.",
    "for t in linspace(0, 1, 10):\n    P = (1 - t) * S + t * E\nreturn pos\n",
)
BLOCK_LOCAL = _code(
    "block-local", "error",
    "'{name}' is local to the {block} on line {line} and does not exist here",
    "A variable first assigned inside a block (if, loop) is used after that block.",
    "if T > 1:\n    c = 1.0\nreturn c\n",
)
ASSIGN_TYPE = _code(
    "assign-type", "error", "cannot assign {got} to '{name}', {want} since line {line}",
    "An assignment that does not fit the type the variable got at its first assignment.",
    "m = 0.0\nm = S\nreturn m\n",
)
READ_ONLY = _code(
    "read-only", "error", "cannot assign to '{name}': {what} is read-only",
    "Assigning to a predefined name, a parameter, a dataset or a function.",
    "S = float3(0)\nreturn 0\n",
)
OPERAND_TYPE = _code(
    "operand-type", "error", "'{op}' cannot combine {left} and {right}",
    "An operator whose two operands are not comparable (neither coerces to the other).",
    "v = float3(1, 2, 3) + float4(0)\nreturn v\n",
)
VECTOR_ORDER = _code(
    "vector-order", "error", "'{op}' orders numbers only, not {left} and {right}",
    "Ordering comparisons (< <= > >=) on vectors or booleans.",
    "if S < E:\n    return 1\nreturn 0\n",
)
ARG_TYPE = _code(
    "arg-type", "error", "argument {index} of '{func}' must be {want}, not {got}",
    "A function argument that does not coerce to the function's signature.",
    "x = length(True)\nreturn x\n",
)
ARG_COUNT = _code(
    "arg-count", "error", "'{func}' takes {want}, got {got}",
    "A call with the wrong number of arguments.",
    "x = dot(S)\nreturn x\n",
)
KEYWORD_ARG = _code(
    "keyword-arg", "error", "'{func}' takes no keyword arguments",
    "Keyword arguments outside declarations.",
    "x = clamp(T, lo=0, hi=1)\nreturn x\n",
)
CONDITION_TYPE = _code(
    "condition-type", "error", "a condition must be a boolean, not {got}",
    "`if`, `while`, `and`, `or`, `not` and `a if c else b` need booleans: no truthiness.",
    "x = T\nif x:\n    return 1\nreturn 0\n",
)
NOT_NUMERIC = _code(
    "not-numeric", "error", "'{op}' needs numbers, not {got}",
    "Arithmetic on booleans or datasets.",
    "x = -True\nreturn 0\n",
)
SWIZZLE = _code(
    "swizzle", "error", VARIES,
    "A swizzle with letters the type does not have, mixed sets, or a repeat in a store.",
    "c = float2(1, 2)\nreturn c.z\n",
)
SWIZZLE_MIXED = _message(SWIZZLE, "'.{components}' mixes the letter sets xyzw and rgba")
SWIZZLE_REPEAT = _message(
    SWIZZLE, "'.{components}' repeats a component, so it cannot be assigned to")
SWIZZLE_NOT_VECTOR = _message(SWIZZLE, "'.{components}' needs a vector, and this is {got}")
SWIZZLE_NO_COMPONENT = _message(SWIZZLE, "{got} has no component '{letter}' (it has {have})")
INDEX = _code(
    "index", "error", VARIES,
    "Indexing that is not a constant in range on a vector.",
    "c = float3(1, 2, 3)\nreturn c[3]\n",
)
INDEX_NOT_CONSTANT = _message(INDEX, "a vector index must be a constant int, as in v[0]")
INDEX_NOT_VECTOR = _message(INDEX, "{got} cannot be indexed")
INDEX_RANGE = _message(INDEX, "index {index} is out of range for {got} (0 to {last})")
RESULT_TYPE = _code(
    "result-type", "error", VARIES,
    "The shader's returns do not join to one of float, float3 or float4.",
    "if T > 1:\n    return float3(1)\nreturn float4(1)\n",
)
RESULT_NOT_COLOUR = _message(
    RESULT_TYPE, "a shader returns float (grey), float3 (RGB) or float4 (RGBA), not {got}")
RESULT_SHADER_JOIN = _message(
    RESULT_TYPE, "the shader returns {other} on line {line} and {got} here; all returns must "
    "join to one of float, float3 or float4")
RESULT_FUNCTION_JOIN = _message(
    RESULT_TYPE, "function '{name}' returns {first} on line {line} and {got} here; its "
    "returns must join to one type")
RETURN_VALUE = _code(
    "return-value", "error", "'return' needs a value",
    "A bare `return` (the shader and every function return a value).",
    "return\n",
)
NO_RETURN = _code(
    "no-return", "error", "function '{name}' never returns a value",
    "A user function without any `return expr`.",
    "def f(x):\n    y = x\nreturn f(1)\n",
)
RECURSION = _code(
    "recursion", "error",
    "'{name}' calls itself ({chain}); functions are inlined, so recursion is not possible",
    "A user function that calls itself, directly or through others.",
    "def f(x):\n    return f(x - 1)\nreturn f(1)\n",
)
NOT_CALLABLE = _code(
    "not-callable", "error", "'{name}' is {what}, not a function",
    "Calling a variable, a parameter or a dataset.",
    "step = float_param(0.005, 0.001, 0.01, 'S')\nreturn step(1, 2)\n",
)
UNKNOWN_FUNCTION = _code(
    "unknown-function", "error", "unknown function '{name}'",
    "A call of a name that is not a builtin or a user function.",
    "return sqr(T)\n",
)
DATA_VALUE = _code(
    "data-value", "error", "dataset '{name}' can only be passed to queries and functions",
    "A dataset used as a value (assigned, added, returned).",
    "ct = data3d('ct')\nv = ct\nreturn 0\n",
)
DECL_PLACE = _code(
    "decl-place", "error",
    "'{func}' declares a {what}: write it at top level as `name = {func}(...)`",
    "A dataset or parameter declaration inside the body, a function or an expression.",
    "if T > 1:\n    thr = float_param(1, 0, 2, 'T')\nreturn 0\n",
)
DECL_ARGS = _code(
    "decl-args", "error", VARIES,
    "Wrong arguments in a declaration: not literals, missing, or of the wrong kind.",
    "thr = float_param(T, 0, 1, 'T')\nreturn thr\n",
)
DECL_ARGS_NOT_LITERAL = _message(
    DECL_ARGS, "arguments of {func} must be literals (numbers, strings, True or False)")
DECL_ARGS_PATH = _message(
    DECL_ARGS, "{kind} takes one path string, as in {name} = {kind}('data/ct'), then keyword "
    "options")
DECL_ARGS_TOO_MANY = _message(DECL_ARGS, "{kind} takes at most {most} arguments ({names}), "
                                         "got {got}")
DECL_ARGS_KEYWORD = _message(DECL_ARGS, "'{key}' is {why} of {kind} (it takes {names})")
DECL_ARGS_MISSING = _message(DECL_ARGS, "{kind} needs {missing}")
DECL_ARGS_BOOL_DEFAULT = _message(
    DECL_ARGS, "bool_param's default must be True or False, not {value!r}")
DECL_ARGS_VALUE_TYPE = _message(DECL_ARGS, "{field} of {kind} must be {want}, not {value!r}")
DECL_OPTION = _code(
    "decl-option", "error", VARIES,
    "An unknown dataset option, or an option value of the wrong kind.",
    "ct = data3d('ct', scale=2, smooth=True)\nreturn 0\n",
)
DECL_OPTION_UNKNOWN = _message(DECL_OPTION, "unknown option '{key}' for {kind}")
DECL_OPTION_TYPE = _message(DECL_OPTION, "option '{key}' must be {want}, not {value!r}")
DECL_OPTION_VALUE = _message(DECL_OPTION, "option '{key}' must be one of {allowed}, "
                                          "not {value!r}")
DECL_OPTION_PERIODIC = _message(DECL_OPTION, "option 'periodic' applies to data4d only, "
                                             "not {kind}")
DECL_OPTION_PREFILTER = _message(DECL_OPTION, "option 'prefilter' applies to data3d and data4d "
                                              "only, not {kind}")
DECL_OPTION_ROI = _message(DECL_OPTION, "option '{key}' applies to data3d only (an ROI or a "
                                        "segment is a 3D structure), not {kind}")
DECL_OPTION_NEEDS_ROI = _message(DECL_OPTION, "option '{key}' applies with roi= only")
DECL_OPTION_INT16_PREFILTER = _message(
    DECL_OPTION, "dtype='int16' holds whole numbers, and prefilter=True stores B-spline "
    "coefficients, which are not: use 'float32' or 'float16'")
DECL_KEY = _code(
    "decl-key", "error", VARIES,
    "A parameter key that is not one character, or that another parameter already uses.",
    "a = float_param(1, 0, 2, 'A')\nb = float_param(1, 0, 2, 'A')\nreturn a + b\n",
)
DECL_KEY_LENGTH = _message(
    DECL_KEY, "the key of '{name}' must be one character, as in 'T', not {key!r}")
DECL_KEY_PRINTABLE = _message(
    DECL_KEY, "the key of '{name}' must be a printable character, not {key!r}")
DECL_KEY_TAKEN = _message(DECL_KEY, "key '{key}' is already used by parameter '{other}'")
TF_PARAM = _code(
    "tf-param", "error", VARIES,
    "A transfer function whose value range is empty, or whose source is neither a preset "
    "nor a .json, .png or .npy file.",
    "tf = tf_param('ct_bone', 2000, -1000)\nreturn linear_query_1d_rgba(tf, 0.5)\n",
)
TF_RANGE = _message(TF_PARAM, "tf_param's range needs lo < hi, not [{lo}, {hi}]")
TF_SOURCE = _message(TF_PARAM, "{source!r} is no transfer-function preset ({presets}) and "
                               "no .json, .png or .npy file")
DUPLICATE = _code(
    "duplicate", "error", "'{name}' is already defined on line {line}",
    "Two declarations or functions with the same name.",
    "a = float_param(1, 0, 2)\na = float_param(2, 0, 2)\nreturn a\n",
)
PARAM_RANGE = _code(
    "param-range", "warning", "{func} range widened to [{lo}, {hi}]",
    "A parameter whose default lies outside [min, max], or min > max: the range is widened.",
    "step = float_param(0.002, 0.01, 0.005, 'S')\nreturn step\n",
)
LOOP_CONTROL = _code(
    "loop-control", "error", "'{what}' outside a loop",
    "`break` or `continue` that is not inside a `for` or `while` loop.",
    "break\n",
)
LOOP_VAR = _code(
    "loop-var", "error",
    "loop variable '{name}' is already a variable (line {line}); "
    "a loop variable is local to its loop",
    "A loop variable that reuses the name of a variable of an enclosing block.",
    "t = 0.5\nfor t in linspace(0, 1, 10):\n    pass\nreturn t\n",
)
LOOP_FORM = _code(
    "loop-form", "error", VARIES,
    "A `for` loop over anything but `linspace(a, b, n)` or `range(...)`.",
    "for t in [0, 1]:\n    pass\nreturn 0\n",
)
LOOP_FORM_TARGET = _message(
    LOOP_FORM, "a for loop has one loop variable, as in 'for t in ...'")
LOOP_FORM_ITERABLE = _message(LOOP_FORM, "a for loop runs over linspace(a, b, n) or range(...)")
LOOP_FORM_OUTSIDE = _message(LOOP_FORM, "{name}(...) may only be used as the range of a for loop")
INT_RANGE = _code(
    "int-range", "error", "int literal {value} does not fit in 32 bits",
    "An integer literal outside the 32-bit range the kernels use.",
    "return 10000000000\n",
)
UNUSED_VALUE = _code(
    "unused-value", "warning", "this expression's value is not used",
    "An expression statement: it computes a value and drops it.",
    "length(S)\nreturn 0\n",
)
BUILTIN_NAME = _code(
    "builtin-name", "error", "'{name}' is {what}; give the {kind} another name",
    "A function or declaration that would hide a builtin function or a predefined name.",
    "def length(v):\n    return 1.0\nreturn length(S)\n",
)
TOO_DEEP = _code(
    "too-deep", "error",
    "this expression is nested more than {limit} levels deep",
    "An expression too deeply nested to compile; split it over several assignments.",
    "x = " + "-" * 201 + "T\nreturn x\n",
)
LONG_LOOP = _code(
    "long-loop", "warning",
    "this loop can run {count} times per ray ({why}): {total} steps for a 512x512 image",
    "A loop whose count (a literal, or a parameter within its declared range) can exceed "
    "100,000 iterations per ray, nested loops multiplied: hours of work on a CPU.",
    "for t in linspace(0, 1, 1e8):\n    pass\nreturn 0\n",
)
UNREACHABLE = _code(
    "unreachable", "warning", "this code is never run: it follows a '{after}'",
    "Statements after `return`, `break` or `continue` in the same block.",
    "return 1\nx = 2\n",
)
DATA_PATH = _code(
    "data-path", "error", VARIES,
    "A dataset path that names no data file: empty, with control characters, too long, or "
    "in the folders of devices and system state (/dev, /proc, /sys).",
    "ct = data3d('/dev/zero')\nreturn 0\n",
)
DATA_PATH_EMPTY = _message(DATA_PATH, "a dataset path cannot be empty")
DATA_PATH_CONTROL = _message(
    DATA_PATH, "a dataset path cannot contain the control character {char!r}")
DATA_PATH_TOO_LONG = _message(
    DATA_PATH, "this dataset path has {length} characters; a path has at most {limit}")
DATA_PATH_SYSTEM = _message(
    DATA_PATH, "{path!r} is in {folder}, which holds devices and system state, not data")
FLOAT_RANGE = _code(
    "float-range", "error", "float literal {value} does not fit in a 32-bit float",
    "A float literal beyond the 32-bit range the kernels use (about 3.4e38).",
    "return 1e999\n",
)
INT_OVERFLOW = _code(
    "int-overflow", "error", "'{expr}' is {value}, which does not fit in 32 bits",
    "Arithmetic on int literals (`+ - * **`) whose exact value the 32-bit ints of the "
    "kernels cannot hold: it would wrap around.",
    "x = 2 ** 31\nreturn x\n",
)
NESTING = _code(
    "nesting", "error", "{what} nested more than {limit} deep",
    "Code nested too deep to compile: 24 blocks (if, for, while), 8 loops, an elif chain "
    "of 100, or a chain of 16 function calls.",
    "".join(f"{'    ' * i}for i{i} in range(2):\n" for i in range(9)) + "    " * 9 + "pass\n"
    "return 0\n",
)
