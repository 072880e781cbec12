"""Motion planning with OMPL, checked by the package (optional extra `planning`).

`checkers` holds the package's answers (one state, exact; one motion, certified),
`problems` the problems of `bench plan` (`swap_problems`), and `ompl_problem` the
OMPL classes,
`make_problem` and `plan`. Importing this package needs OMPL >= 2
(`pip install 'dlgjk_jax[planning]'`).
"""

from .checkers import MotionChecker as MotionChecker
from .checkers import StateChecker as StateChecker
from .ompl_problem import DLGJKMotionValidator as DLGJKMotionValidator
from .ompl_problem import DLGJKValidityChecker as DLGJKValidityChecker
from .ompl_problem import PlanResult as PlanResult
from .ompl_problem import Problem as Problem
from .ompl_problem import ReferenceValidityChecker as ReferenceValidityChecker
from .ompl_problem import make_problem as make_problem
from .ompl_problem import plan as plan
from .ompl_problem import planner_names as planner_names
from .ompl_problem import seed_ompl as seed_ompl
from .problems import BLOCKED_FRACTION as BLOCKED_FRACTION
from .problems import swap_problems as swap_problems

__all__ = [
    "MotionChecker",
    "StateChecker",
    "DLGJKMotionValidator",
    "DLGJKValidityChecker",
    "PlanResult",
    "Problem",
    "ReferenceValidityChecker",
    "make_problem",
    "plan",
    "planner_names",
    "seed_ompl",
    "BLOCKED_FRACTION",
    "swap_problems",
]
"""The public names (explicit re-exports above), for `import *` and the API reference."""
