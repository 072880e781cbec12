"""dlgjk_jax: JAX-vectorised self-collision checking of multi-manipulator robots.

Implements and extends the DLGJK method of Sensors 23(1):523 (2023): forward
kinematics, a fixed-iteration differentiable GJK and an exact batched checker.
Public API below; everything else is private.
"""

from .collision import CheckResult as CheckResult
from .collision import check_state as check_state
from .collision import exact_check as exact_check
from .gjk import GJKResult as GJKResult
from .gjk import gjk as gjk
from .kinematics import forward_kinematics as forward_kinematics
from .robot import Collider as Collider
from .robot import Robot as Robot
from .robot import RobotFileError as RobotFileError
from .robot import load_robot as load_robot
from .workspace import configuration_from_reduced as configuration_from_reduced
from .workspace import reduced_coordinates as reduced_coordinates

__version__ = "0.1.0"
