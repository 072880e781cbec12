"""The `dlgjk` command line: one module per command (`demo`, `bench`, `dataset`,
`train`, `verify`, `check`, `view`, `figure`, `robot`), each with its own flags and
`set_defaults(func=...)`, assembled by `main.build_parser`; the options every command
shares in `options.py`, the flags' types in `arg_types.py`. Nothing in the package
imports it.

Public names: `main` (the `dlgjk` command line, callable from Python with an argument
list) and `build_parser`.
"""

from .main import build_parser as build_parser
from .main import main as main

__all__ = ["main", "build_parser"]
"""The public names, for `import *` and the API reference."""
