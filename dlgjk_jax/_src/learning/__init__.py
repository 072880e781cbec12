"""The learned first level (paper section 4): grids and reduced coordinates, datasets,
DLNet, the threshold K and its certified margin, model files, sampled models, the
two-level checker and the real-time guard.

The package root re-exports the checkers and the model files' API; the names below
are the public ones of the learned level for notebooks and scripts that look inside
it (the network's logits, the threshold rules).
"""

from .dlnet import evaluate as evaluate
from .dlnet import logit_free as logit_free
from .model_file import model_path as model_path
from .model_file import pair_logits as pair_logits
from .threshold import certified_margin as certified_margin
from .threshold import k_is_safe as k_is_safe
from .threshold import rounding_slack as rounding_slack
from .threshold import select_threshold as select_threshold

__all__ = [
    "evaluate",
    "logit_free",
    "model_path",
    "pair_logits",
    "certified_margin",
    "k_is_safe",
    "rounding_slack",
    "select_threshold",
]
"""The public names (explicit re-exports above), for `import *` and the API reference."""
