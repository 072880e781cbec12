"""dlgjk_jax: JAX-vectorised self-collision checking of multi-manipulator robots.

Implements and extends the DLGJK method of Sensors 23(1):523 (2023): forward
kinematics, a fixed-iteration differentiable GJK and an exact batched checker.
Public API below; everything else is private.
"""

from .cascade import DLGJK as DLGJK
from .cascade import CascadeResult as CascadeResult
from .cascade import Guard as Guard
from .collision import CheckResult as CheckResult
from .collision import check_state as check_state
from .collision import exact_check as exact_check
from .dataset import Dataset as Dataset
from .dataset import DatasetError as DatasetError
from .dataset import build_dataset as build_dataset
from .dataset import load_dataset as load_dataset
from .gjk import GJKResult as GJKResult
from .gjk import gjk as gjk
from .gjk import gjk_batch as gjk_batch
from .hull import bounded_hull as bounded_hull
from .kinematics import chain_frames as chain_frames
from .kinematics import forward_kinematics as forward_kinematics
from .model import ModelError as ModelError
from .model import PairModel as PairModel
from .model import load_model as load_model
from .model import save_model as save_model
from .paths import PathResult as PathResult
from .paths import check_path as check_path
from .repair import RepairResult as RepairResult
from .repair import repair_path as repair_path
from .robot import Collider as Collider
from .robot import Link as Link
from .robot import Robot as Robot
from .robot import RobotFileError as RobotFileError
from .robot import load_robot as load_robot
from .sampled import check_statistical as check_statistical
from .sampled import fit_sampled_model as fit_sampled_model
from .urdf import ChainJoint as ChainJoint
from .urdf import LinkCollider as LinkCollider
from .urdf import chain_arrays as chain_arrays
from .urdf import example_robot as example_robot
from .urdf import robot_from_urdf as robot_from_urdf
from .urdf import urdf_chain as urdf_chain
from .urdf import urdf_colliders as urdf_colliders
from .workspace import ReductionError as ReductionError
from .workspace import check_reduction as check_reduction
from .workspace import configuration_from_reduced as configuration_from_reduced
from .workspace import dl_train_grid as dl_train_grid
from .workspace import reduced_coordinates as reduced_coordinates
from .workspace import space_col_grid as space_col_grid

__version__ = "0.1.0"
