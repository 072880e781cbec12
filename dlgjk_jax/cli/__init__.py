"""The `dlgjk` command line: `main` (callable from Python with an argument list) and
`build_parser`; `python -m dlgjk_jax.cli ARGS` runs it.

The public names of `dlgjk_jax._src.cli`, re-exported.
"""

from .._src.cli import *  # noqa: F403
from .._src.cli import __all__ as __all__
