# ruff: noqa: I001  (imports in layer order, bottom to top)
"""dlgjk_jax: JAX-vectorised self-collision checking of multi-manipulator robots.

Implements and extends the DLGJK method of Sensors 23(1):523 (2023): forward
kinematics, a fixed-iteration differentiable GJK, an exact batched checker, and the
learned first level (DLNet) in front of it. The layers, bottom to top: `geometry`,
`robots`, `checking`, `learning`, and the faces in `tools` (CLI, benchmarks, plots);
`judges` holds the independent judges (coal, Pinocchio), for tests and benchmarks.
The names below are the public API; everything else may change.
"""

from ._version import __version__ as __version__

from .compilation_cache import enable_compilation_cache as enable_compilation_cache

# geometry
from .geometry.gjk_distance import GJKResult as GJKResult
from .geometry.gjk_distance import gjk as gjk
from .geometry.gjk_distance import gjk_batch as gjk_batch
from .geometry.hull import bounded_hull as bounded_hull

# robots
from .checking.loading import load_robot as load_robot
from .robots.kinematics import forward_kinematics as forward_kinematics
from .robots.types import Collider as Collider
from .robots.types import Link as Link
from .robots.types import Robot as Robot
from .robots.types import RobotFileError as RobotFileError
from .robots.examples import example_robot as example_robot
from .robots.examples import example_urdf as example_urdf
from .robots.urdf_reader import robot_from_urdf as robot_from_urdf

# checking
from .checking.exact import CheckResult as CheckResult
from .checking.backend import backend_info as backend_info
from .checking.exact import check_state as check_state
from .checking.pair_distances import ColliderPairDistances as ColliderPairDistances
from .checking.pair_distances import collider_pair_distances as collider_pair_distances
from .checking.pair_distances import collider_pair_table as collider_pair_table
from .checking.exact import exact_check as exact_check
from .checking.verdicts import exact_collides as exact_collides
from .checking.scene_files import read_scene as read_scene
from .robots.scene import Attached as Attached
from .robots.scene import Obstacle as Obstacle
from .robots.scene import Scene as Scene
from .robots.scene import pose_matrix as pose_matrix
from .robots.scene import shape_points as shape_points
from .robots.scene import with_scene as with_scene
from .checking.limits import validate_q as validate_q
from .checking.motions import MotionResult as MotionResult
from .checking.motions import check_motions as check_motions
from .checking.motions import discrete_motion_states as discrete_motion_states
from .checking.motions import joint_box_extent as joint_box_extent
from .checking.path_files import Trajectory as Trajectory
from .checking.path_files import read_path_file as read_path_file
from .checking.path_files import save_trajectory as save_trajectory
from .checking.paths import PathResult as PathResult
from .checking.paths import PathsResult as PathsResult
from .checking.paths import check_path as check_path
from .checking.paths import check_paths as check_paths
from .checking.paths import demo_path as demo_path
from .checking.paths import resample_path as resample_path
from .checking.repair import RepairResult as RepairResult
from .checking.repair import repair_path as repair_path

# learning
from .learning.cascade import DLGJK as DLGJK
from .learning.cascade import CascadeResult as CascadeResult
from .learning.dataset import Dataset as Dataset
from .learning.dataset import DatasetError as DatasetError
from .learning.dataset import build_dataset as build_dataset
from .learning.dataset import load_dataset as load_dataset
from .learning.reduction import ReductionError as ReductionError
from .learning.grids import ReductionReport as ReductionReport
from .learning.grids import check_reduction as check_reduction
from .learning.reduction import configuration_from_reduced as configuration_from_reduced
from .learning.grids import dl_train_grid as dl_train_grid
from .learning.reduction import reduced_coordinates as reduced_coordinates
from .learning.grids import space_col_grid as space_col_grid
from .learning.guard import Guard as Guard
from .learning.model_file import ModelError as ModelError
from .learning.model_file import PairModel as PairModel
from .learning.model_fit import fit_pair_model as fit_pair_model
from .learning.model_file import load_model as load_model
from .learning.model_file import save_model as save_model
from .learning.model_fit import VerifyReport as VerifyReport
from .learning.model_fit import verify_model as verify_model
from .learning.sampled import StatisticalResult as StatisticalResult
from .learning.sampled import check_statistical as check_statistical
from .learning.sampled import fit_sampled_model as fit_sampled_model

__all__ = [
    "__version__",
    "enable_compilation_cache",
    "GJKResult",
    "gjk",
    "gjk_batch",
    "bounded_hull",
    "load_robot",
    "forward_kinematics",
    "Collider",
    "Link",
    "Robot",
    "RobotFileError",
    "example_robot",
    "example_urdf",
    "robot_from_urdf",
    "CheckResult",
    "backend_info",
    "check_state",
    "ColliderPairDistances",
    "collider_pair_distances",
    "collider_pair_table",
    "exact_check",
    "exact_collides",
    "read_scene",
    "Attached",
    "Obstacle",
    "Scene",
    "pose_matrix",
    "shape_points",
    "with_scene",
    "validate_q",
    "MotionResult",
    "check_motions",
    "discrete_motion_states",
    "joint_box_extent",
    "Trajectory",
    "read_path_file",
    "save_trajectory",
    "PathResult",
    "PathsResult",
    "check_path",
    "check_paths",
    "demo_path",
    "resample_path",
    "RepairResult",
    "repair_path",
    "DLGJK",
    "CascadeResult",
    "Dataset",
    "DatasetError",
    "build_dataset",
    "load_dataset",
    "ReductionError",
    "ReductionReport",
    "check_reduction",
    "configuration_from_reduced",
    "dl_train_grid",
    "reduced_coordinates",
    "space_col_grid",
    "Guard",
    "ModelError",
    "PairModel",
    "fit_pair_model",
    "load_model",
    "save_model",
    "VerifyReport",
    "verify_model",
    "check_statistical",
    "StatisticalResult",
    "fit_sampled_model",
]
"""The public names (explicit re-exports above), for `import *` and the API reference."""
