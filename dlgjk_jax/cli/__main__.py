"""`python -m dlgjk_jax.cli ARGS`: the `dlgjk` command line."""

import sys

from .._src.cli.main import main

sys.exit(main())
