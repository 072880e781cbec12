# ruff: noqa: I001  (imports in layer order, bottom to top)
"""dlgjk_jax: JAX-vectorised self-collision checking of multi-manipulator robots.

Implements and extends the DLGJK method of Sensors 23(1):523 (2023): forward
kinematics, a fixed-iteration differentiable GJK, an exact batched checker, and the
learned first level (DLNet) in front of it. The names below are the public API, with
the public subpackages `dlgjk_jax.learning` (the learned level's rules), `planning`
(OMPL), `tools` (the viewer), `cli` (the `dlgjk` command line) and `judges` (the
independent judges: coal, Pinocchio, for tests and benchmarks). The implementation
lives in `dlgjk_jax._src` (layers, bottom to top: `geometry`, `robots`, `checking`,
`learning`, `planning`, and the faces `bench`, `cli`, `tools`); it may change.
"""

from ._src._version import __version__ as __version__

from ._src.compilation_cache import enable_compilation_cache as enable_compilation_cache

# geometry
from ._src.geometry.gjk_distance import GJKResult as GJKResult
from ._src.geometry.gjk_distance import gjk as gjk
from ._src.geometry.gjk_distance import gjk_batch as gjk_batch
from ._src.geometry.hull import bounded_hull as bounded_hull
from ._src.geometry.signed_distance import SignedDistance as SignedDistance
from ._src.geometry.signed_distance import signed_distance as signed_distance

# robots
from ._src.checking.loading import load_robot as load_robot
from ._src.robots.kinematics import forward_kinematics as forward_kinematics
from ._src.robots.types import Collider as Collider
from ._src.robots.types import Link as Link
from ._src.robots.types import Robot as Robot
from ._src.robots.types import RobotFileError as RobotFileError
from ._src.robots.examples import example_robot as example_robot
from ._src.robots.examples import example_urdf as example_urdf
from ._src.robots.mjcf_models import robosuite_mjcf as robosuite_mjcf
from ._src.robots.mjcf_reader import robot_from_mjcf as robot_from_mjcf
from ._src.robots.urdf_reader import robot_from_urdf as robot_from_urdf

# checking
from ._src.checking.exact import CheckResult as CheckResult
from ._src.checking.backend import backend_info as backend_info
from ._src.checking.exact import check_state as check_state
from ._src.checking.pair_distances import ColliderPairDistances as ColliderPairDistances
from ._src.checking.pair_distances import collider_pair_distances as collider_pair_distances
from ._src.checking.pair_distances import collider_pair_table as collider_pair_table
from ._src.checking.pair_distances import SignedDistances as SignedDistances
from ._src.checking.pair_distances import signed_distances as signed_distances
from ._src.checking.exact import exact_check as exact_check
from ._src.checking.verdicts import exact_collides as exact_collides
from ._src.checking.scene_files import read_scene as read_scene
from ._src.robots.scene import Attached as Attached
from ._src.robots.scene import Obstacle as Obstacle
from ._src.robots.scene import Scene as Scene
from ._src.robots.scene import pose_matrix as pose_matrix
from ._src.robots.scene import shape_points as shape_points
from ._src.robots.scene import with_scene as with_scene
from ._src.checking.limits import validate_q as validate_q
from ._src.checking.motions import MotionResult as MotionResult
from ._src.checking.motions import check_motions as check_motions
from ._src.checking.motions import discrete_motion_states as discrete_motion_states
from ._src.checking.motions import joint_box_extent as joint_box_extent
from ._src.checking.path_files import Trajectory as Trajectory
from ._src.checking.path_files import read_path_file as read_path_file
from ._src.checking.path_files import save_trajectory as save_trajectory
from ._src.checking.paths import PathResult as PathResult
from ._src.checking.paths import PathsResult as PathsResult
from ._src.checking.paths import check_path as check_path
from ._src.checking.paths import check_paths as check_paths
from ._src.checking.paths import demo_path as demo_path
from ._src.checking.paths import resample_path as resample_path
from ._src.checking.repair import RepairResult as RepairResult
from ._src.checking.repair import repair_path as repair_path
from ._src.checking.path_cost import PathCost as PathCost
from ._src.checking.path_cost import path_cost as path_cost
from ._src.checking.optimize import OptimizeResult as OptimizeResult
from ._src.checking.optimize import optimize_paths as optimize_paths

# learning
from ._src.learning.cascade import DLGJK as DLGJK
from ._src.learning.cascade import CascadeResult as CascadeResult
from ._src.learning.dataset import Dataset as Dataset
from ._src.learning.dataset import DatasetError as DatasetError
from ._src.learning.dataset import build_dataset as build_dataset
from ._src.learning.dataset import load_dataset as load_dataset
from ._src.learning.reduction import ReductionError as ReductionError
from ._src.learning.grids import ReductionReport as ReductionReport
from ._src.learning.grids import check_reduction as check_reduction
from ._src.learning.reduction import configuration_from_reduced as configuration_from_reduced
from ._src.learning.grids import dl_train_grid as dl_train_grid
from ._src.learning.reduction import reduced_coordinates as reduced_coordinates
from ._src.learning.grids import space_col_grid as space_col_grid
from ._src.learning.guard import Guard as Guard
from ._src.learning.model_file import ModelError as ModelError
from ._src.learning.model_file import PairModel as PairModel
from ._src.learning.model_fit import fit_pair_model as fit_pair_model
from ._src.learning.model_file import load_model as load_model
from ._src.learning.model_file import save_model as save_model
from ._src.learning.model_fit import VerifyReport as VerifyReport
from ._src.learning.model_fit import verify_model as verify_model
from ._src.learning.sampled import StatisticalResult as StatisticalResult
from ._src.learning.sampled import check_statistical as check_statistical
from ._src.learning.sampled import fit_sampled_model as fit_sampled_model

__all__ = [
    "__version__",
    "enable_compilation_cache",
    "GJKResult",
    "gjk",
    "gjk_batch",
    "bounded_hull",
    "SignedDistance",
    "signed_distance",
    "load_robot",
    "forward_kinematics",
    "Collider",
    "Link",
    "Robot",
    "RobotFileError",
    "example_robot",
    "example_urdf",
    "robot_from_urdf",
    "robot_from_mjcf",
    "robosuite_mjcf",
    "CheckResult",
    "backend_info",
    "check_state",
    "ColliderPairDistances",
    "collider_pair_distances",
    "collider_pair_table",
    "SignedDistances",
    "signed_distances",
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
    "PathCost",
    "path_cost",
    "OptimizeResult",
    "optimize_paths",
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
