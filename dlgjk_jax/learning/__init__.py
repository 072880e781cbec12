"""The learned first level's public rules (paper section 4): the network's logits, the
threshold K and its certified margin, model paths. The checkers and model files are at
the package root.

The public names of `dlgjk_jax._src.learning`, re-exported.
"""

from .._src.learning import *  # noqa: F403
from .._src.learning import __all__ as __all__
