"""The errors a user meets, one family: each says in one line what is wrong and where, and
carries the exit status `shadie` returns for it. Only the CLI adds `shadie COMMAND:` to a
message that names no file; the API raises them as they are.

| error | raised for | exit status |
| --- | --- | --- |
| `ShaderError` | a shader that does not compile, or cannot be read | 1 |
| `DataError` | a data file or folder that cannot be used (`volumes4d`) | 1 |
| `RunError` | a shader that fails while it runs, no window, a cluster that fails | 1 |
| `OutputError` | an output that cannot be made as asked (movies) | 1, or 2 for options |
| `WriteError` (an `OutputError`, an `OSError`) | an output file not writable (atomic.py) | 1 |
| `UsageError` | a value the shader or command cannot take (a parameter, a camera) | 2 |

Ctrl-C is 130, SIGTERM 143, an interrupted movie 128 + the signal (cli.py). Imports
nothing: every room may use it.
"""

from __future__ import annotations


class ShadieError(Exception):
    """Any error of ours a user can act on; `exit_status` is what `shadie` returns."""

    exit_status = 1


class ShaderError(ShadieError):
    """The shader's text or file."""


class DataError(ShadieError):
    """A data file or folder that cannot be used: `PATH: error: why` (`volumes4d`)."""


class RunError(ShadieError):
    """Running: a Taichi error at a shader line, no window, a failed cluster."""


class ShaderRuntimeError(RunError):
    """A shader that checked but could not be built or run: one line for the user."""


class OutputError(ShadieError):
    """An output that cannot be made as asked."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message)
        self.exit_status = status


class WriteError(OutputError, OSError):
    """An output file that cannot be written (`atomic.write_with`): its path and the
    system's reason, in one line (`cannot write out/a.png (Permission denied)`)."""

    def __init__(self, message: str):
        OutputError.__init__(self, message)


class UsageError(ShadieError, ValueError):
    """A value the shader or the command cannot take (also a ValueError, as before)."""

    exit_status = 2
