"""Motion planning with OMPL, checked by the package (optional extra `planning`):
`plan`, `make_problem`, the OMPL checkers and the benchmark's problems. Importing this
package needs OMPL >= 2 (`pip install 'dlgjk_jax[planning]'`).

The public names of `dlgjk_jax._src.planning`, re-exported.
"""

from .._src.planning import *  # noqa: F403
from .._src.planning import __all__ as __all__
