"""The back end: typed Shadie AST -> a Taichi module (`emit`), the query library
(`lib`), the footer that turns a shader into an image (`footer`), the Taichi side of
datasets and uniforms (`fields`) and the cache that writes and imports generated
modules (`loader`). Importing this package does not import Taichi; `lib`, `footer`
and `fields` do. It knows nothing of windows.
"""

from .emit import emit

__all__ = ["emit"]
