"""The package's version, in a module of its own: modules that name it (generated modules,
movie settings, the gallery's footer) import it from here, not from the package, whose
`load` imports the runtime (a cycle through every module that names the version)."""

__version__ = "0.1.0"
