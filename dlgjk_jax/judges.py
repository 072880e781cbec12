"""Independent judges for tests and benchmarks (coal is in the `test` extra;
`PinocchioReference` needs the `robots` extra): coal's float64 distances between
convex point sets, coal on our hulls (`HullJudge`), and Pinocchio + coal on a URDF's
original geometry (`PinocchioReference`, `reference_checker`). The product never
imports them.

The public names of `dlgjk_jax._src.judges`, re-exported.
"""

from ._src.judges import *  # noqa: F403
from ._src.judges import __all__ as __all__
