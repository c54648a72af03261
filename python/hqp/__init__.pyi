"""Type stubs of hqp (the native module ``hqp._hqp``, re-exported).

Units are SI (m, rad, s) unless a docstring says [px]. Poses are 4 x 4
homogeneous transforms ``base_from_frame``; rotations 3 x 3 matrices;
Jacobians ``6 x nv`` with the linear rows first. Levels are 0-based.
Array arguments take anything ``numpy.asarray`` takes; contiguous float64
arrays are read in place (no copy, no allocation). Tasks take ``FrameId``s
(``model.frame_id(name)``), as in Rust; state queries also take names.
Gains are rates [1/s] (pink's are per tick: pink's ``gain`` is hqp's
``gain * dt``).
"""

from __future__ import annotations

from os import PathLike
from typing import Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = npt.ArrayLike
Vector = npt.NDArray[np.float64]
Matrix = npt.NDArray[np.float64]
Frame = Union["FrameId", str]

# Exceptions: misuse and bad input only, never an honest solver failure.
class HqpError(Exception):
    """Base of every exception hqp raises."""

class ModelError(HqpError):
    """A URDF that cannot be loaded, a configuration of the wrong length or outside the model, an unknown frame."""

class TaskError(HqpError):
    """A task or constraint parameter out of range (a NaN target, a negative gain, a matrix that is not a rotation)."""

class GeometryError(HqpError):
    """A shape that cannot be built, an unreadable SRDF."""

class SolveError(HqpError):
    """Misuse of the solver: a state of another model, a wrong-length array, an empty level, a task used twice."""

class BatchError(HqpError):
    """A batch that cannot run: settings out of range or a malformed problem."""

class FrameId:
    """A frame of a model; valid only with the model that gave it."""
    @property
    def index(self) -> int: ...

class Model:
    """A kinematic tree from URDF, in Pinocchio's joint order."""
    @staticmethod
    def from_urdf_file(
        path: Union[str, PathLike[str]],
        *,
        root_joint: str = "fixed",
        mimic: str = "follow",
        base: Optional[str] = None,
        tip: Optional[str] = None,
    ) -> Model:
        """Loads a URDF. root_joint: 'fixed', 'free_flyer' or 'planar'; mimic: 'follow' or 'independent'; base/tip: a sub-model."""
    @staticmethod
    def from_urdf_string(
        xml: str,
        *,
        root_joint: str = "fixed",
        mimic: str = "follow",
        base: Optional[str] = None,
        tip: Optional[str] = None,
    ) -> Model: ...
    @property
    def name(self) -> str: ...
    @property
    def nq(self) -> int:
        """Configuration size."""
    @property
    def nv(self) -> int:
        """Velocity size (degrees of freedom)."""
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def warnings(self) -> list[str]:
        """What the URDF reader tolerated, one line each."""
    @property
    def lower_limits(self) -> Vector:
        """Lower position limit of each entry of v (nv) [rad, m]; -inf for free-flyer, planar, continuous entries."""
    @property
    def upper_limits(self) -> Vector:
        """Upper position limit of each entry of v (nv) [rad, m]."""
    @property
    def q_index_of_v(self) -> list[Optional[int]]:
        """For each entry of v, the entry of q it moves one to one, or None."""
    @property
    def velocity_limits(self) -> Vector:
        """Velocity limits (nv) [rad/s, m/s]."""
    @property
    def total_mass(self) -> float:
        """Total mass of the inertials [kg]."""
    @property
    def base(self) -> FrameId: ...
    def neutral(self) -> Vector:
        """The neutral configuration (nq)."""
    def frame_id(self, name: str) -> FrameId: ...
    def frame_name(self, frame: Frame) -> str: ...
    def integrate(self, q: ArrayLike, v: ArrayLike, dt: float) -> Vector:
        """q (+) v dt on the configuration manifold (nq)."""
    def integrate_into(self, q: ArrayLike, v: ArrayLike, dt: float, out: Vector) -> None:
        """As integrate, into out (float64, nq; not q or v itself); allocates nothing."""
    def with_frame(self, name: str, parent: Frame, parent_from_frame: ArrayLike) -> tuple[Model, FrameId]:
        """A copy with a frame fixed on parent at parent_from_frame (4 x 4): a tool tip, a camera."""
    def difference(self, q0: ArrayLike, q1: ArrayLike) -> Vector:
        """q1 (-) q0: the velocity (nv) taking q0 to q1 in 1 s."""
    def check_configuration(self, q: ArrayLike) -> None:
        """Raises ModelError unless q is valid (length, finite, limits, unit quaternions)."""
    def clamp_to_limits(self, q: ArrayLike) -> Vector: ...

class KinematicState:
    """Forward kinematics of one model at one configuration."""
    def __init__(self, model: Model) -> None:
        """The state at the neutral configuration."""
    @property
    def model(self) -> Model: ...
    @property
    def q(self) -> Vector: ...
    def update(self, q: ArrayLike) -> None:
        """Computes every frame's pose at q (nq). No allocation."""
    def frame_pose(self, frame: Frame) -> Matrix:
        """4 x 4 base_from_frame [m]."""
    def relative_pose(self, a: Frame, b: Frame) -> Matrix:
        """4 x 4 b_from_a."""
    def point_position(self, frame: Frame, point: ArrayLike) -> Vector:
        """The base-frame position [m] of point [m] given in frame."""
    def frame_jacobian(self, frame: Frame, axes: str = "world") -> Matrix:
        """6 x nv, [v; w]. axes 'world' (Pinocchio's LOCAL_WORLD_ALIGNED) or 'local' (LOCAL)."""
    def point_jacobian(self, frame: Frame, point: ArrayLike) -> Matrix:
        """3 x nv: the base-frame velocity of point (in frame)."""
    def center_of_mass(self) -> Vector:
        """The whole robot's centre of mass [m], base frame."""
    def center_of_mass_jacobian(self) -> Matrix:
        """3 x nv (Pinocchio's jacobianCenterOfMass)."""

class FramePoint:
    """A point [m] fixed in a frame."""
    def __init__(self, frame: FrameId, point: Optional[ArrayLike] = None) -> None: ...
    @property
    def frame(self) -> FrameId: ...
    @property
    def point(self) -> Vector: ...

class Shape:
    """A shape fixed on a model frame; sizes [m], origin a 4 x 4 pose in the frame."""
    @staticmethod
    def point(p: FramePoint) -> Shape: ...
    @staticmethod
    def sphere(center: FramePoint, radius: float) -> Shape: ...
    @staticmethod
    def segment(a: FramePoint, b: FramePoint) -> Shape: ...
    @staticmethod
    def capsule(a: FramePoint, b: FramePoint, radius: float) -> Shape: ...
    @staticmethod
    def line(a: FramePoint, b: FramePoint) -> Shape: ...
    @staticmethod
    def plane(frame: FrameId, point: ArrayLike, normal: ArrayLike) -> Shape:
        """The half-space below the plane (normal outward)."""
    @staticmethod
    def box(frame: FrameId, size: ArrayLike, origin: Optional[ArrayLike] = None) -> Shape:
        """Edge lengths size [m], centred at origin."""
    @staticmethod
    def cylinder(
        frame: FrameId, radius: float, length: float, origin: Optional[ArrayLike] = None
    ) -> Shape:
        """Along origin's z axis."""

class NamedShape:
    def __init__(self, name: str, shape: Shape) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def shape(self) -> Shape: ...

def collision_shapes(
    model: Model,
    *,
    packages: Optional[Mapping[str, Union[str, PathLike[str]]]] = None,
    search_dirs: Optional[Sequence[Union[str, PathLike[str]]]] = None,
    relative_to: Optional[Union[str, PathLike[str]]] = None,
) -> tuple[list[NamedShape], list[str]]:
    """The URDF's <collision> elements as shapes (meshes as convex hulls), and a warning per element skipped."""

class AllowedCollisions:
    def __init__(self, pairs: Optional[Sequence[tuple[str, str]]] = None) -> None: ...
    @staticmethod
    def from_srdf_file(path: Union[str, PathLike[str]]) -> AllowedCollisions: ...
    @staticmethod
    def from_srdf_string(srdf: str) -> AllowedCollisions: ...
    def allows(self, a: str, b: str) -> bool: ...
    def __len__(self) -> int: ...

class Shaft:
    """A straight shaft from pre (its base) to post (its tip)."""
    def __init__(self, pre: FramePoint, post: FramePoint) -> None: ...

class PinholeCamera:
    """A pinhole camera on a frame (z forward); fx, fy, cx, cy, width, height [px]."""
    def __init__(
        self, frame: FrameId, fx: float, fy: float, cx: float, cy: float, width: float, height: float
    ) -> None: ...

class _Task:
    """What every task has."""
    gain: float
    """[1/s]: the error decays as exp(-gain t)."""
    weight: float
    """Among the tasks of its level."""
    enabled: bool
    """Switching allocates nothing and keeps the hierarchy's shape."""
    @property
    def level(self) -> Optional[int]:
        """0-based, once built."""
    def error(self) -> Vector:
        """The error the last solve saw (raises SolveError before build)."""
    def error_norm(self) -> float: ...

class FramePoseTask(_Task):
    """One SE(3) task: e = log(T_target^-1 T(q)), 6 rows [m, rad]. gain drives all six rows unless orientation_gain is set."""
    orientation_gain: float
    @property
    def axis_weights(self) -> list[float]: ...
    def __init__(
        self,
        frame: FrameId,
        target: ArrayLike,
        *,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
        orientation_gain: Optional[float] = None,
        axis_weights: Optional[Sequence[float]] = None,
        axes: str = "target",
    ) -> None: ...
    @property
    def target(self) -> Matrix: ...
    def set_target(self, target: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class RelativeFramePoseTask(_Task):
    def __init__(
        self,
        a: FrameId,
        b: FrameId,
        target_in_b: ArrayLike,
        *,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
        orientation_gain: Optional[float] = None,
        axis_weights: Optional[Sequence[float]] = None,
        axes: str = "target",
    ) -> None: ...
    @property
    def target(self) -> Matrix: ...
    def set_target(self, target_in_b: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class FramePositionTask(_Task):
    def __init__(
        self,
        frame: FrameId,
        target: ArrayLike,
        *,
        point: Optional[ArrayLike] = None,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...
    @property
    def target(self) -> Vector: ...
    def set_target(self, target: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class FrameOrientationTask(_Task):
    def __init__(
        self, frame: FrameId, target: ArrayLike, *, gain: Optional[float] = None, weight: Optional[float] = None
    ) -> None: ...
    @property
    def target(self) -> Matrix: ...
    def set_target(self, target: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class PostureTask(_Task):
    def __init__(self, target: ArrayLike, *, gain: Optional[float] = None, weight: Optional[float] = None) -> None: ...
    @property
    def target(self) -> Vector: ...
    def set_target(self, target: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class RelativePositionTask(_Task):
    def __init__(
        self,
        a: FrameId,
        b: FrameId,
        target_in_b: ArrayLike,
        *,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...
    def set_target(self, target_in_b: ArrayLike) -> None: ...

class CenterOfMassTask(_Task):
    def __init__(
        self,
        target: ArrayLike,
        *,
        axes: Optional[Sequence[bool]] = None,
        horizontal: bool = False,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...
    @property
    def target(self) -> Vector: ...
    def set_target(self, target: ArrayLike) -> None: ...
    def set_target_from(self, state: KinematicState) -> None: ...

class DistanceTask(_Task):
    def __init__(
        self, a: Shape, b: Shape, target: float, *, gain: Optional[float] = None, weight: Optional[float] = None
    ) -> None: ...
    @property
    def target(self) -> float: ...
    def set_target(self, target: float) -> None: ...

class RcmTask(_Task):
    def __init__(
        self,
        shaft: Shaft,
        trocar: ArrayLike,
        *,
        form: str = "scalar",
        step_correction: bool = False,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...
    def set_trocar(self, trocar: ArrayLike) -> None: ...
    def rcm_error(self, state: KinematicState) -> float: ...

class InsertionDepthTask(_Task):
    def __init__(
        self,
        shaft: Shaft,
        trocar: ArrayLike,
        target: float,
        *,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...

class ImagePointTask(_Task):
    def __init__(
        self,
        camera: PinholeCamera,
        *,
        world: Optional[ArrayLike] = None,
        pixel: Optional[ArrayLike] = None,
        depth: Optional[float] = None,
        desired: Optional[ArrayLike] = None,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...
    def set_target(
        self, *, world: Optional[ArrayLike] = None, pixel: Optional[ArrayLike] = None, depth: Optional[float] = None
    ) -> None: ...
    def pixel_error(self, state: KinematicState) -> float: ...

class ImageCentroidTask(_Task):
    def __init__(
        self,
        camera: PinholeCamera,
        points: Sequence[FramePoint],
        *,
        desired: Optional[ArrayLike] = None,
        tracked: bool = True,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...

class ImageSpreadTask(_Task):
    def __init__(
        self,
        camera: PinholeCamera,
        points: Sequence[FramePoint],
        fraction: float,
        *,
        tracked: bool = True,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...

class HorizonTask(_Task):
    def __init__(
        self,
        camera: PinholeCamera,
        reference: ArrayLike,
        *,
        roll_target: Optional[float] = None,
        singular_angle: Optional[float] = None,
        gain: Optional[float] = None,
        weight: Optional[float] = None,
    ) -> None: ...

Task = Union[
    FramePoseTask,
    RelativeFramePoseTask,
    FramePositionTask,
    FrameOrientationTask,
    PostureTask,
    RelativePositionTask,
    CenterOfMassTask,
    DistanceTask,
    RcmTask,
    InsertionDepthTask,
    ImagePointTask,
    ImageCentroidTask,
    ImageSpreadTask,
    HorizonTask,
]

class _Constraint:
    enabled: bool
    @property
    def level(self) -> Optional[int]: ...

class JointPositionLimit(_Constraint):
    def __init__(self, model: Model, *, soft: Optional[float] = None) -> None: ...

class JointVelocityLimit(_Constraint):
    def __init__(
        self, model: Optional[Model] = None, *, max: Optional[ArrayLike] = None, scale: Optional[float] = None
    ) -> None: ...

class JointAccelerationLimit(_Constraint):
    def __init__(self, max: ArrayLike) -> None: ...

class DistanceConstraint(_Constraint):
    def __init__(
        self,
        a: Shape,
        b: Shape,
        d_safe: float,
        *,
        influence: Optional[float] = None,
        gain: Optional[float] = None,
        soft: Optional[float] = None,
    ) -> None: ...

class CollisionConstraint(_Constraint):
    def __init__(
        self,
        model: Model,
        shapes: Sequence[NamedShape],
        *,
        obstacles: Optional[Sequence[NamedShape]] = None,
        self_collision: bool = True,
        allowed: Optional[AllowedCollisions] = None,
        rows: int = 16,
        d_safe: float = 0.01,
        detection_distance: Optional[float] = None,
        gain: Optional[float] = None,
        soft: Optional[float] = None,
    ) -> None: ...
    @property
    def min_distance(self) -> Optional[float]: ...
    @property
    def considered(self) -> int: ...

class InsertionDepthConstraint(_Constraint):
    def __init__(
        self,
        shaft: Shaft,
        trocar: ArrayLike,
        min: float,
        max: float,
        *,
        gain: Optional[float] = None,
        soft: Optional[float] = None,
    ) -> None: ...

class KeepInViewConstraint(_Constraint):
    def __init__(
        self,
        camera: PinholeCamera,
        point: FramePoint,
        margin: float,
        *,
        gain: Optional[float] = None,
        soft: Optional[float] = None,
    ) -> None: ...

class ImageDeadBandConstraint(_Constraint):
    def __init__(
        self,
        camera: PinholeCamera,
        point: FramePoint,
        *,
        half_width: Optional[float] = None,
        half_height: Optional[float] = None,
        radius: Optional[float] = None,
        centre: Optional[ArrayLike] = None,
        activation: Optional[float] = None,
        gain: Optional[float] = None,
        soft: Optional[float] = None,
    ) -> None: ...

Constraint = Union[
    JointPositionLimit,
    JointVelocityLimit,
    JointAccelerationLimit,
    DistanceConstraint,
    CollisionConstraint,
    InsertionDepthConstraint,
    KeepInViewConstraint,
    ImageDeadBandConstraint,
]

class HqpSettings:
    def __init__(
        self,
        *,
        damping: Optional[float] = None,
        rank_tolerance: Optional[float] = None,
        rank_floor: Optional[float] = None,
        relaxation_weight: Optional[float] = None,
        active_tolerance: Optional[float] = None,
        hard_row_tolerance: Optional[float] = None,
        active_set_shortcut: Optional[bool] = None,
        freeze_blocking_rows: Optional[bool] = None,
        joint_space_vertex: Optional[bool] = None,
        after_failure: Optional[str] = None,
    ) -> None:
        """Raises SolveError for a value out of range. after_failure: 'skip_lower' or 'solve_lower'."""
    @property
    def damping(self) -> float: ...
    @property
    def hard_row_tolerance(self) -> float: ...

class Status:
    """What happened at a level (compare with ==; ``name`` gives the variant)."""
    Optimal: Status
    ReducedAccuracy: Status
    Recovering: Status
    InfeasibleRelaxed: Status
    IterationLimit: Status
    Failed: Status
    Skipped: Status
    NotSolved: Status
    @property
    def name(self) -> str: ...

class LevelStatus:
    """A level's outcome; compares equal to its Status."""
    @property
    def status(self) -> Status: ...
    @property
    def name(self) -> str:
        """The status's name ('Optimal', 'Failed', ...)."""
    @property
    def reason(self) -> Optional[str]:
        """Why the level failed (None unless Failed)."""
    @property
    def culprit(self) -> Optional[str]:
        """The task or constraint that made it fail."""
    @property
    def is_solved(self) -> bool: ...

class LevelInfo:
    @property
    def status(self) -> LevelStatus: ...
    @property
    def residual(self) -> float: ...
    @property
    def slack(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def used_backend(self) -> bool: ...
    @property
    def joint_space(self) -> bool:
        """The level's QP was solved in joint space, its joint bounds as bounds."""
    @property
    def joint_space_descent(self) -> bool:
        """That joint-space solve started from the vertex the level above ended at."""
    @property
    def rank(self) -> int: ...
    @property
    def free_directions(self) -> int: ...
    @property
    def frozen_rows(self) -> int:
        """Rows this level held at their bounds for the levels below."""
    @property
    def active_count(self) -> int: ...
    @property
    def time(self) -> float:
        """Wall time of the level [s]."""

class HqpBuilder:
    def __init__(self, model: Model) -> None: ...
    def task(self, level: int, task: Task) -> Task:
        """Adds task at level (0-based); returns it."""
    def constraint(self, level: int, constraint: Constraint) -> Constraint:
        """Adds constraint at level: it holds there and below. Returns it."""
    def build(self, settings: Optional[HqpSettings] = None) -> Hqp:
        """Raises SolveError for an empty level, a task of another model, a builder built twice."""

class Hqp:
    @staticmethod
    def builder(model: Model) -> HqpBuilder: ...
    def solve(self, state: KinematicState, dt: float) -> Vector:
        """qdot (nv) [rad/s, m/s] for a tick of dt [s]; failures are statuses."""
    def solve_into(self, state: KinematicState, dt: float, out: Vector) -> None:
        """As solve, into out (contiguous float64, nv); allocates nothing."""
    @property
    def info(self) -> list[LevelInfo]: ...
    @property
    def statuses(self) -> list[LevelStatus]: ...
    @property
    def level_count(self) -> int: ...
    @property
    def dof(self) -> int: ...
    @property
    def model(self) -> Model: ...
    def reset_previous_qdot(self, qdot: ArrayLike) -> None: ...
    def reset_warm_start(self) -> None:
        """Forget what solves carry over (previous qdot, working sets): the next solve answers as a new hierarchy would."""

def reach_batch(
    model: Model,
    frame: Frame,
    starts: npt.NDArray[np.float64],
    targets: npt.NDArray[np.float64],
    *,
    position_tolerance: float = 1e-5,
    orientation_tolerance: float = 1e-4,
    max_iterations: int = 50,
    threads: Optional[int] = None,
) -> dict[str, np.ndarray]:
    """N reach problems (starts N x nq, targets N x 4 x 4) across cores, the GIL released.

    Returns q (N x nq), converged (N, bool), iterations, position_error [m], orientation_error [rad].
    """

def _rust_loop(
    hqp: Hqp, state: KinematicState, q: ArrayLike, dt: float, ticks: int
) -> tuple[Vector, float]:
    """ticks Rust ticks (update, solve, integrate); returns (q, seconds per tick)."""

def _rust_allocations() -> int:
    """Heap allocations made by the extension's Rust code so far."""
