//! Shapes fixed on model frames, and the distance between two of them with
//! its Jacobian.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};

use super::closest::{Closest, Piece, Plane, closest_between, closest_to_plane};
use super::solid::{self, ConvexHull, Core, SolidRef};
use super::{FramePoint, GeometryError};
use crate::model::{Collision, CollisionGeometry, FrameId, KinematicState, Model};

/// A convex shape fixed on the model, for distance constraints.
///
/// Every point is a [`FramePoint`] (any frame, coordinates in that frame
/// \[m\]); the two ends of a capsule may sit on different frames (a shaft
/// from the flange to a tool frame). Radii are in \[m\]. Solids (boxes,
/// cylinders, convex hulls) sit on one frame at a fixed `origin`
/// (`frame_from_shape`, as a URDF `<collision><origin>`).
///
/// Pairs of spheres, capsules, lines and planes are solved in closed form;
/// any pair with a solid goes through parry's GJK (EPA when they overlap,
/// so the distance is signed).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A ball of radius `radius` about `center` (a point when the radius is
    /// 0).
    Sphere {
        /// The centre.
        center: FramePoint,
        /// Radius (>= 0) \[m\].
        radius: f64,
    },
    /// The segment from `a` to `b` swept by a ball of radius `radius` (a
    /// plain segment when the radius is 0): a link, a shaft.
    Capsule {
        /// One end of the axis.
        a: FramePoint,
        /// The other end of the axis.
        b: FramePoint,
        /// Radius (>= 0) \[m\].
        radius: f64,
    },
    /// The infinite line through `a` and `b` (`a != b` at every
    /// configuration): an instrument's axis beyond its tip.
    Line {
        /// A point of the line.
        a: FramePoint,
        /// A second point of the line.
        b: FramePoint,
    },
    /// The half-space on the normal's side of a plane fixed on `frame`: the
    /// plane through `point` with unit normal `normal` (both in frame
    /// coordinates), free side towards the normal. Tissue, a table, a wall.
    Plane {
        /// The frame carrying the plane.
        frame: FrameId,
        /// A point of the plane, frame coordinates \[m\].
        point: Vector3<f64>,
        /// Unit normal towards the free side, frame axes.
        normal: Vector3<f64>,
    },
    /// A box centred on `origin`, edges along its axes (URDF `<box>`).
    Box {
        /// The frame carrying the box.
        frame: FrameId,
        /// `frame_from_box`.
        origin: Isometry3<f64>,
        /// Half the edge lengths along the box's x, y, z \[m\] (> 0).
        half_extents: Vector3<f64>,
    },
    /// A cylinder along `origin`'s z axis, centred on it (URDF
    /// `<cylinder>`), with flat ends: exact, not the capsule around it.
    Cylinder {
        /// The frame carrying the cylinder.
        frame: FrameId,
        /// `frame_from_cylinder`.
        origin: Isometry3<f64>,
        /// Radius \[m\] (> 0).
        radius: f64,
        /// Half the length along z \[m\] (> 0).
        half_length: f64,
    },
    /// The convex hull of a point set (a collision mesh's vertices, see
    /// [`collision_shapes`](super::collision_shapes)), points in `origin`
    /// coordinates.
    Convex {
        /// The frame carrying the hull.
        frame: FrameId,
        /// `frame_from_hull`.
        origin: Isometry3<f64>,
        /// The hull, shared between copies of the shape.
        hull: Arc<ConvexHull>,
    },
}

impl Shape {
    /// A point (a sphere of radius 0).
    pub fn point(p: FramePoint) -> Self {
        Shape::Sphere {
            center: p,
            radius: 0.0,
        }
    }

    /// A sphere.
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a negative or non-finite radius
    /// or a non-finite centre.
    pub fn sphere(center: FramePoint, radius: f64) -> Result<Self, GeometryError> {
        check_point(&center)?;
        check_radius(radius)?;
        Ok(Shape::Sphere { center, radius })
    }

    /// A segment (a capsule of radius 0).
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite end.
    pub fn segment(a: FramePoint, b: FramePoint) -> Result<Self, GeometryError> {
        Self::capsule(a, b, 0.0)
    }

    /// A capsule.
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a negative or non-finite radius
    /// or a non-finite end.
    pub fn capsule(a: FramePoint, b: FramePoint, radius: f64) -> Result<Self, GeometryError> {
        check_point(&a)?;
        check_point(&b)?;
        check_radius(radius)?;
        Ok(Shape::Capsule { a, b, radius })
    }

    /// A line through two points.
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite point or two equal
    /// points on one frame.
    pub fn line(a: FramePoint, b: FramePoint) -> Result<Self, GeometryError> {
        check_point(&a)?;
        check_point(&b)?;
        if a == b {
            return Err(GeometryError::InvalidParameter {
                name: "line",
                reason: "needs two distinct points",
            });
        }
        Ok(Shape::Line { a, b })
    }

    /// A half-space bounded by the plane through `point` (frame
    /// coordinates \[m\]) with normal `normal` (frame axes, normalised
    /// here), free side towards the normal.
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite point or a zero or
    /// non-finite normal.
    pub fn plane(
        frame: FrameId,
        point: Vector3<f64>,
        normal: Vector3<f64>,
    ) -> Result<Self, GeometryError> {
        super::error::check_finite3(&point, "plane point")?;
        let norm = normal.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(GeometryError::InvalidParameter {
                name: "plane normal",
                reason: "must be finite and nonzero",
            });
        }
        Ok(Shape::Plane {
            frame,
            point,
            normal: normal / norm,
        })
    }

    /// A box on `frame` at `origin` (`frame_from_box`) with edge lengths
    /// `size` \[m\].
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite origin or an
    /// edge that is not finite and > 0.
    pub fn cuboid(
        frame: FrameId,
        origin: Isometry3<f64>,
        size: Vector3<f64>,
    ) -> Result<Self, GeometryError> {
        check_origin(&origin)?;
        if !size.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(GeometryError::InvalidParameter {
                name: "box size",
                reason: "every edge must be finite and > 0 [m]",
            });
        }
        Ok(Shape::Box {
            frame,
            origin,
            half_extents: size * 0.5,
        })
    }

    /// A cylinder on `frame` at `origin` (`frame_from_cylinder`, axis
    /// along its z) with `radius` and `length` \[m\].
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite origin or a
    /// radius or length that is not finite and > 0.
    pub fn cylinder(
        frame: FrameId,
        origin: Isometry3<f64>,
        radius: f64,
        length: f64,
    ) -> Result<Self, GeometryError> {
        check_origin(&origin)?;
        if !(radius.is_finite() && radius > 0.0 && length.is_finite() && length > 0.0) {
            return Err(GeometryError::InvalidParameter {
                name: "cylinder",
                reason: "radius and length must be finite and > 0 [m]",
            });
        }
        Ok(Shape::Cylinder {
            frame,
            origin,
            radius,
            half_length: 0.5 * length,
        })
    }

    /// The convex hull `hull` on `frame` at `origin` (`frame_from_hull`).
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite origin.
    pub fn convex(
        frame: FrameId,
        origin: Isometry3<f64>,
        hull: Arc<ConvexHull>,
    ) -> Result<Self, GeometryError> {
        check_origin(&origin)?;
        Ok(Shape::Convex {
            frame,
            origin,
            hull,
        })
    }

    /// Whether the shape is a box, cylinder or hull.
    pub fn is_solid(&self) -> bool {
        matches!(
            self,
            Shape::Box { .. } | Shape::Cylinder { .. } | Shape::Convex { .. }
        )
    }

    /// The shape as its constructor would have made it (a plane's normal
    /// normalised), or the constructor's error: shapes built from the
    /// enum's fields skip the constructors, so whatever stores a shape
    /// stores this.
    pub(crate) fn checked(self) -> Result<Shape, GeometryError> {
        match self {
            Shape::Box {
                frame,
                origin,
                half_extents,
            } => Shape::cuboid(frame, origin, half_extents * 2.0),
            Shape::Cylinder {
                frame,
                origin,
                radius,
                half_length,
            } => Shape::cylinder(frame, origin, radius, 2.0 * half_length),
            Shape::Convex {
                frame,
                origin,
                hull,
            } => Shape::convex(frame, origin, hull),
            Shape::Sphere { center, radius } => Shape::sphere(center, radius),
            Shape::Capsule { a, b, radius } => Shape::capsule(a, b, radius),
            Shape::Line { a, b } => Shape::line(a, b),
            Shape::Plane {
                frame,
                point,
                normal,
            } => Shape::plane(frame, point, normal),
        }
    }

    /// The radius swept about the shape's axis \[m\] (0 for lines,
    /// planes and solids).
    pub fn radius(&self) -> f64 {
        match *self {
            Shape::Sphere { radius, .. } | Shape::Capsule { radius, .. } => radius,
            _ => 0.0,
        }
    }

    /// A sphere containing the shape at the configuration of `state`:
    /// `(centre, radius)`, base frame \[m\]; the radius is infinite for
    /// lines and planes.
    ///
    /// # Errors
    /// [`GeometryError::Model`] for a frame of another model.
    pub fn bounding_sphere(
        &self,
        state: &KinematicState,
    ) -> Result<(Vector3<f64>, f64), GeometryError> {
        Ok(match self {
            Shape::Sphere { center, radius } => {
                (state.point_position(center.frame, &center.point)?, *radius)
            }
            Shape::Capsule { a, b, radius } => {
                let pa = state.point_position(a.frame, &a.point)?;
                let pb = state.point_position(b.frame, &b.point)?;
                (0.5 * (pa + pb), 0.5 * (pb - pa).norm() + radius)
            }
            Shape::Line { a, .. } => (state.point_position(a.frame, &a.point)?, f64::INFINITY),
            Shape::Plane { frame, point, .. } => (
                solid::transform(state.frame_pose(*frame)?, point),
                f64::INFINITY,
            ),
            Shape::Box {
                frame,
                origin,
                half_extents,
            } => (
                solid::transform(state.frame_pose(*frame)?, &origin.translation.vector),
                half_extents.norm(),
            ),
            Shape::Cylinder {
                frame,
                origin,
                radius,
                half_length,
            } => (
                solid::transform(state.frame_pose(*frame)?, &origin.translation.vector),
                radius.hypot(*half_length),
            ),
            Shape::Convex {
                frame,
                origin,
                hull,
            } => (
                solid::transform(
                    &(state.frame_pose(*frame)? * origin),
                    &hull.bounding_center(),
                ),
                hull.bounding_radius(),
            ),
        })
    }

    /// The distance shape of a link's URDF collision primitive: a sphere,
    /// capsule, box or cylinder as itself (exact). `None` for a mesh (its
    /// hull needs the file: [`collision_shapes`](super::collision_shapes)
    /// loads it) and for a primitive with a zero size (a box, cylinder
    /// with no volume: [`collision_shapes`](super::collision_shapes) warns
    /// about it).
    pub fn from_collision(c: &Collision) -> Option<Shape> {
        let at = |z: f64| FramePoint::new(c.link, (c.origin * Point3::new(0.0, 0.0, z)).coords);
        match c.geometry {
            CollisionGeometry::Sphere { radius } => Some(Shape::Sphere {
                center: at(0.0),
                radius,
            }),
            CollisionGeometry::Capsule { radius, length } => Some(Shape::Capsule {
                a: at(-0.5 * length),
                b: at(0.5 * length),
                radius,
            }),
            CollisionGeometry::Cylinder { radius, length } => {
                Shape::cylinder(c.link, c.origin, radius, length).ok()
            }
            CollisionGeometry::Box { size } => {
                Shape::cuboid(c.link, c.origin, Vector3::from(size)).ok()
            }
            _ => None,
        }
    }

    /// A box containing a solid, fixed on its frame; `None` for the shapes
    /// whose bounding sphere is already tight (spheres, capsules) or
    /// unbounded.
    pub(crate) fn bounding_box(&self) -> Option<SolidBounds> {
        let bounds = |frame: FrameId, offset, half: Vector3<f64>, radius| SolidBounds {
            frame,
            offset,
            half,
            radius,
        };
        match self {
            Shape::Box {
                frame,
                origin,
                half_extents,
            } => Some(bounds(*frame, *origin, *half_extents, half_extents.norm())),
            Shape::Cylinder {
                frame,
                origin,
                radius,
                half_length,
            } => Some(bounds(
                *frame,
                *origin,
                Vector3::new(*radius, *radius, *half_length),
                radius.hypot(*half_length),
            )),
            Shape::Convex {
                frame,
                origin,
                hull,
            } => Some(bounds(
                *frame,
                origin * nalgebra::Translation3::from(hull.bounding_center()),
                hull.bounding_half_extents(),
                hull.bounding_radius(),
            )),
            _ => None,
        }
    }

    /// The frames the shape is fixed on (one frame twice for a shape on
    /// one frame).
    pub fn frames(&self) -> [FrameId; 2] {
        match *self {
            Shape::Sphere { center, .. } => [center.frame, center.frame],
            Shape::Capsule { a, b, .. } | Shape::Line { a, b } => [a.frame, b.frame],
            Shape::Plane { frame, .. }
            | Shape::Box { frame, .. }
            | Shape::Cylinder { frame, .. }
            | Shape::Convex { frame, .. } => [frame, frame],
        }
    }

    /// Whether the shape's frames sit on one rigid body (then one point
    /// Jacobian serves for any of its points).
    ///
    /// # Errors
    /// [`GeometryError::Model`] for a frame of another model.
    pub(crate) fn is_rigid(&self, model: &Model) -> Result<bool, GeometryError> {
        let [f0, f1] = self.frames();
        Ok(super::pairs::body(model, f0)? == super::pairs::body(model, f1)?)
    }

    /// The shape's core at the configuration of `state` (see
    /// [`solid`]).
    fn core(&self, state: &KinematicState) -> Result<Core<'_>, GeometryError> {
        let solid_pose = |frame: FrameId, origin: &Isometry3<f64>| -> Result<_, GeometryError> {
            Ok(state.frame_pose(frame)? * origin)
        };
        Ok(match self {
            Shape::Sphere { center, .. } => {
                Core::Point(state.point_position(center.frame, &center.point)?)
            }
            Shape::Capsule { a, b, .. } | Shape::Line { a, b } => Core::Segment(
                state.point_position(a.frame, &a.point)?,
                state.point_position(b.frame, &b.point)?,
            ),
            Shape::Plane {
                frame,
                point,
                normal,
            } => {
                let pose = state.frame_pose(*frame)?;
                Core::HalfSpace(solid::transform(pose, point), pose.rotation * normal)
            }
            Shape::Box {
                frame,
                origin,
                half_extents,
            } => Core::Solid(
                solid::pose_to_parry(&solid_pose(*frame, origin)?),
                SolidRef::Cuboid(solid::cuboid(half_extents)),
            ),
            Shape::Cylinder {
                frame,
                origin,
                radius,
                half_length,
            } => Core::Solid(
                solid::pose_to_parry(&(solid_pose(*frame, origin)? * solid::cylinder_axis_fix())),
                SolidRef::Cylinder(solid::cylinder(*radius, *half_length)),
            ),
            Shape::Convex {
                frame,
                origin,
                hull,
            } => Core::Solid(
                solid::pose_to_parry(&solid_pose(*frame, origin)?),
                SolidRef::Hull(hull),
            ),
        })
    }

    /// The axis ends `(start, end)` of a sphere, capsule or line.
    fn ends(&self) -> Option<(FramePoint, FramePoint)> {
        match *self {
            Shape::Sphere { center, .. } => Some((center, center)),
            Shape::Capsule { a, b, .. } | Shape::Line { a, b } => Some((a, b)),
            _ => None,
        }
    }

    /// The shape's axis in base coordinates.
    fn piece(&self, state: &KinematicState) -> Result<Piece, GeometryError> {
        let (a, b) = self.ends().ok_or(GeometryError::InvalidParameter {
            name: "shape",
            reason: "a plane has no axis",
        })?;
        let pa = state.point_position(a.frame, &a.point)?;
        let pb = state.point_position(b.frame, &b.point)?;
        Ok(match self {
            Shape::Line { .. } => Piece::line(pa, pb),
            _ => Piece::segment(pa, pb),
        })
    }
}

fn check_origin(origin: &Isometry3<f64>) -> Result<(), GeometryError> {
    let finite = origin.translation.vector.iter().all(|v| v.is_finite())
        && origin.rotation.coords.iter().all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter {
            name: "shape origin",
            reason: "must be finite",
        })
    }
}

fn check_point(p: &FramePoint) -> Result<(), GeometryError> {
    super::error::check_finite3(&p.point, "shape point")
}

fn check_radius(radius: f64) -> Result<(), GeometryError> {
    if radius.is_finite() && radius >= 0.0 {
        Ok(())
    } else {
        Err(GeometryError::InvalidParameter {
            name: "radius",
            reason: "must be finite and >= 0 [m]",
        })
    }
}

/// A box containing a solid, fixed on the solid's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SolidBounds {
    /// The frame.
    pub(crate) frame: FrameId,
    /// `frame_from_box`.
    pub(crate) offset: Isometry3<f64>,
    /// Half the box's edges \[m\].
    pub(crate) half: Vector3<f64>,
    /// Radius of the sphere about the box's centre that contains the solid
    /// \[m\].
    pub(crate) radius: f64,
}

/// The distance between two shapes at one configuration, and where it is
/// taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Separation {
    /// Distance between the surfaces \[m\]: the axes' distance minus both
    /// radii, so negative when two capsules overlap; for a plane, the
    /// signed distance of the other shape's lowest point minus its radius
    /// (negative below the plane).
    pub distance: f64,
    /// Unit normal from shape B towards shape A, base axes: `d` grows when
    /// A moves along it.
    pub normal: Vector3<f64>,
    /// The witness point on A's axis (centre, axis point or line point)
    /// \[m\], base frame; the surface point is `axis_a - radius_a normal`.
    pub axis_a: Vector3<f64>,
    /// The witness point on B's axis, or B's plane point under `axis_a`
    /// \[m\], base frame.
    pub axis_b: Vector3<f64>,
    /// Parameter of `axis_a` along A's axis (0 at its first point, 1 at its
    /// second).
    pub s_a: f64,
    /// Parameter of `axis_b` along B's axis (0 for a sphere or plane).
    pub s_b: f64,
    /// `false` where the closest pair is not unique (parallel overlapping
    /// axes, an axis parallel to the plane): the distance is right, its
    /// gradient is one valid one-sided gradient.
    pub unique: bool,
    /// `true` where the axes touch (axis distance at rounding level, see
    /// [`ShapePair`]): the normal is then not the direction between the
    /// witness points but the last valid one.
    pub touching: bool,
}

/// Axes closer than this times the scale of the coordinates (>= 1 m)
/// "touch": the direction between the witness points is rounding noise.
pub const TOUCHING: f64 = 1e-12;

/// Two shapes and the scratch to differentiate their distance.
///
/// # Distance and Jacobian
///
/// With witness points `p_A`, `p_B` (the closest points of the two axes,
/// see [`closest`](super::closest)) and `n = (p_A - p_B) / |p_A - p_B|`:
///
/// * `d = |p_A - p_B| - r_A - r_B`; for a plane B with unit normal `n_B`:
///   `d = n_B . (p_A - x_B) - r_A` and `n = n_B`;
/// * `J_d = n^T (J_A(p_A) - J_B(p_B))` (`1 x nv`), where `J_X(p)` is the
///   Jacobian of the material point of shape X at `p`: for an axis point at
///   parameter `s` between ends on frames `F0`, `F1`,
///   `(1 - s) J(p0) + s J(p1)` (exact for a rigid body, whose velocity field
///   is affine); for a plane, the point Jacobian of the plane's frame at
///   `p_B`. The witness points' sliding along the shapes adds nothing to
///   first order (the pair is a minimum), and the radii add nothing (a
///   rotation moves a surface point orthogonally to `n`).
///
/// Both shapes may move: two arms in one model give the self-collision row
/// of both arms at once.
///
/// # Degenerate cases
///
/// * **Touching axes** (`|p_A - p_B| <= TOUCHING * scale`): the gradient of
///   `d` does not exist. The pair keeps the normal of its previous
///   evaluation (the one-sided limit along the path it came from); before
///   any, it takes `d1 x d2` of two crossing axes, else a direction
///   orthogonal to the axis, else base +z. [`Separation::touching`] says
///   so. (The same care as the scalar RCM at zero error.)
/// * **Parallel axes**: one closest pair is chosen (middle of the overlap),
///   [`Separation::unique`] is `false`.
/// * **Zero-length axes** are points.
#[derive(Debug, Clone)]
pub struct ShapePair {
    a: Shape,
    b: Shape,
    /// Whether `a` is the plane (the pair is evaluated as (b, a)).
    swapped: bool,
    last_normal: Option<Vector3<f64>>,
    /// Whether each shape's two ends sit on one rigid body (then one point
    /// Jacobian serves for any axis point).
    rigid: [bool; 2],
    ja: Vec<Vector3<f64>>,
    jb: Vec<Vector3<f64>>,
    scratch: Vec<Vector3<f64>>,
    row: Vec<f64>,
}

impl ShapePair {
    /// The pair (A, B).
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for two planes or a line and a plane
    /// (their distance is unbounded below), and for a shape its
    /// constructor would refuse (built from the enum's fields: a negative
    /// radius, a non-finite point, a zero normal).
    pub fn new(a: Shape, b: Shape) -> Result<Self, GeometryError> {
        // Shapes built from the enum's fields skip the constructors' checks.
        let (a, b) = (a.checked()?, b.checked()?);
        let plane = |s: &Shape| matches!(s, Shape::Plane { .. });
        let line = |s: &Shape| matches!(s, Shape::Line { .. });
        if plane(&a) && plane(&b) {
            return Err(GeometryError::InvalidParameter {
                name: "shape pair",
                reason: "two planes have no finite distance",
            });
        }
        if (plane(&a) && line(&b)) || (line(&a) && plane(&b)) {
            return Err(GeometryError::InvalidParameter {
                name: "shape pair",
                reason: "a line crosses a plane without bound: use a capsule",
            });
        }
        if (line(&a) && b.is_solid()) || (a.is_solid() && line(&b)) {
            return Err(GeometryError::InvalidParameter {
                name: "shape pair",
                reason: "a line has no closest point to a solid: use a capsule",
            });
        }
        let swapped = plane(&a);
        Ok(Self {
            a,
            b,
            swapped,
            last_normal: None,
            rigid: [false; 2],
            ja: Vec::new(),
            jb: Vec::new(),
            scratch: Vec::new(),
            row: Vec::new(),
        })
    }

    /// Shape A.
    pub fn a(&self) -> &Shape {
        &self.a
    }

    /// Shape B.
    pub fn b(&self) -> &Shape {
        &self.b
    }

    /// Checks the frames against `model` and sizes the scratch (called by
    /// the constraint's or task's `prepare`).
    ///
    /// # Errors
    /// [`GeometryError::Model`] for a frame of another model.
    pub fn prepare(&mut self, model: &Model) -> Result<(), GeometryError> {
        super::error::check_frames(model, &self.a.frames())?;
        super::error::check_frames(model, &self.b.frames())?;
        self.rigid = [self.a.is_rigid(model)?, self.b.is_rigid(model)?];
        let nv = model.nv();
        self.ja = vec![Vector3::zeros(); nv];
        self.jb = vec![Vector3::zeros(); nv];
        self.scratch = vec![Vector3::zeros(); nv];
        self.row = vec![0.0; nv];
        Ok(())
    }

    /// The separation at the configuration of `state` (remembers its
    /// normal for the touching case).
    ///
    /// The distance is computed without overflow for any finite poses (two
    /// points 2e300 m apart are 2e300 m apart, with a unit normal).
    ///
    /// # Errors
    /// [`GeometryError::Model`] for a frame of another model;
    /// [`GeometryError::Degenerate`] for a line whose two points coincide, or
    /// for shapes whose distance does not fit in `f64` (past 1.8e308 m).
    pub fn separation(&mut self, state: &KinematicState) -> Result<Separation, GeometryError> {
        let sep = separation_between(&self.a, &self.b, self.swapped, self.last_normal, state)?;
        self.last_normal = Some(sep.normal);
        Ok(sep)
    }

    /// Writes `J_d = n^T (J_A(p_A) - J_B(p_B))` (`nv` entries, \[m/rad\]
    /// or \[m/m\] per joint) for the separation `sep` returned by
    /// [`separation`](Self::separation) at the same state.
    ///
    /// # Errors
    /// [`GeometryError::WrongLength`] for an unprepared pair or `out` of the
    /// wrong length; [`GeometryError::Model`] for a frame of another model.
    pub fn jacobian(
        &mut self,
        state: &KinematicState,
        sep: &Separation,
        out: &mut [f64],
    ) -> Result<(), GeometryError> {
        super::error::check_length(
            "shape pair scratch (call prepare with the model)",
            state.dof(),
            self.ja.len(),
        )?;
        super::error::check_length("distance Jacobian row", state.dof(), out.len())?;
        let mut scratch = JacobianScratch {
            ja: &mut self.ja,
            jb: &mut self.jb,
            other: &mut self.scratch,
        };
        distance_jacobian(
            state,
            [(&self.a, self.rigid[0]), (&self.b, self.rigid[1])],
            sep,
            &mut scratch,
            |j, v| out[j] = v,
        )
    }
}

/// The three `nv`-long buffers [`distance_jacobian`] works in.
pub(crate) struct JacobianScratch<'a> {
    pub(crate) ja: &'a mut [Vector3<f64>],
    pub(crate) jb: &'a mut [Vector3<f64>],
    pub(crate) other: &'a mut [Vector3<f64>],
}

/// `J_d = n^T (J_A(p_A) - J_B(p_B))` for the separation `sep` of shapes A
/// and B (each with whether its ends sit on one rigid body), entry by entry
/// into `out(column, value)`: the one formula [`ShapePair::jacobian`] and
/// the collision set's rows use.
pub(crate) fn distance_jacobian(
    state: &KinematicState,
    [(a, rigid_a), (b, rigid_b)]: [(&Shape, bool); 2],
    sep: &Separation,
    scratch: &mut JacobianScratch<'_>,
    mut out: impl FnMut(usize, f64),
) -> Result<(), GeometryError> {
    material_jacobian(
        state,
        a,
        rigid_a,
        sep.s_a,
        &sep.axis_a,
        scratch.ja,
        scratch.other,
    )?;
    material_jacobian(
        state,
        b,
        rigid_b,
        sep.s_b,
        &sep.axis_b,
        scratch.jb,
        scratch.other,
    )?;
    for (j, (ja, jb)) in scratch.ja.iter().zip(scratch.jb.iter()).enumerate() {
        out(j, sep.normal.dot(&(ja - jb)));
    }
    Ok(())
}

impl ShapePair {
    /// [`jacobian`](Self::jacobian) into the pair's own buffer: `J_d`
    /// (`nv` entries) for `sep`, valid until the next call.
    ///
    /// # Errors
    /// As [`jacobian`](Self::jacobian).
    pub fn jacobian_row(
        &mut self,
        state: &KinematicState,
        sep: &Separation,
    ) -> Result<&[f64], GeometryError> {
        let mut row = std::mem::take(&mut self.row);
        let result = self.jacobian(state, sep, &mut row);
        self.row = row;
        result.map(|()| &self.row[..])
    }
}

pub(crate) fn separation_between(
    a: &Shape,
    b: &Shape,
    swapped: bool,
    last_normal: Option<Vector3<f64>>,
    state: &KinematicState,
) -> Result<Separation, GeometryError> {
    if a.is_solid() || b.is_solid() {
        return solid_separation(a, b, state);
    }
    let (first, second) = if swapped { (b, a) } else { (a, b) };
    let p = first.piece(state)?;
    check_line(first, &p)?;
    let (c, normal, touching) = match *second {
        Shape::Plane {
            frame,
            point,
            normal,
        } => {
            let pose = state.frame_pose(frame)?;
            let n = pose.rotation * normal;
            let x = (pose * Point3::from(point)).coords;
            let c = closest_to_plane(&p, &Plane::through(&x, n));
            (c, n, false)
        }
        _ => {
            let q = second.piece(state)?;
            check_line(second, &q)?;
            let c = closest_between(&p, &q);
            let scale = scale(&c);
            if c.distance > TOUCHING * scale {
                (c, (c.a - c.b) / c.distance, false)
            } else {
                let fallback = last_normal.unwrap_or_else(|| fallback_normal(&p, &q));
                (c, fallback, true)
            }
        }
    };
    let distance = if matches!(second, Shape::Plane { .. }) {
        c.distance - first.radius()
    } else {
        c.distance - first.radius() - second.radius()
    };
    // Finite poses can still be farther apart than f64 holds (points at
    // +-1e308 m): no distance and no normal then, rather than `inf` and
    // a zero normal.
    if !(distance.is_finite() && normal.iter().all(|v| v.is_finite())) {
        return Err(GeometryError::Degenerate {
            reason: "the shapes are farther apart than f64 can express (the distance overflows)",
        });
    }
    let sep = if swapped {
        Separation {
            distance,
            normal: -normal,
            axis_a: c.b,
            axis_b: c.a,
            s_a: c.t,
            s_b: c.s,
            unique: c.unique,
            touching,
        }
    } else {
        Separation {
            distance,
            normal,
            axis_a: c.a,
            axis_b: c.b,
            s_a: c.s,
            s_b: c.t,
            unique: c.unique,
            touching,
        }
    };
    Ok(sep)
}

/// The separation of a pair with a box, cylinder or hull (GJK/EPA on the
/// cores, see [`solid`]).
fn solid_separation(
    a: &Shape,
    b: &Shape,
    state: &KinematicState,
) -> Result<Separation, GeometryError> {
    let (ca, cb) = (a.core(state)?, b.core(state)?);
    let solid::CoreContact {
        distance: d,
        on_a: wa,
        on_b: wb,
        normal,
    } = solid::closest_cores(&ca, &cb)?;
    let distance = d - a.radius() - b.radius();
    if !(distance.is_finite() && normal.iter().all(|v| v.is_finite())) {
        return Err(GeometryError::Degenerate {
            reason: "the shapes are farther apart than f64 can express (the distance overflows)",
        });
    }
    Ok(Separation {
        distance,
        normal,
        axis_a: wa,
        axis_b: wb,
        s_a: axis_parameter(&ca, &wa),
        s_b: axis_parameter(&cb, &wb),
        unique: true,
        touching: false,
    })
}

/// The parameter of `w` along a segment core (0 for other cores).
fn axis_parameter(core: &Core<'_>, w: &Vector3<f64>) -> f64 {
    match core {
        Core::Segment(a, b) => {
            let d = b - a;
            let dd = d.norm_squared();
            if dd > 0.0 {
                ((w - a).dot(&d) / dd).clamp(0.0, 1.0)
            } else {
                0.0
            }
        }
        _ => 0.0,
    }
}

fn check_line(shape: &Shape, p: &Piece) -> Result<(), GeometryError> {
    if matches!(shape, Shape::Line { .. }) && p.start == p.end {
        return Err(GeometryError::Degenerate {
            reason: "the two points of a line coincide",
        });
    }
    Ok(())
}

fn scale(c: &Closest) -> f64 {
    c.a.amax().max(c.b.amax()).max(1.0)
}

/// A normal for touching axes with no history: the common normal of two
/// crossing axes, else one orthogonal to an axis, else +z.
fn fallback_normal(p: &Piece, q: &Piece) -> Vector3<f64> {
    let (d1, d2) = (p.end - p.start, q.end - q.start);
    let cross = d1.cross(&d2);
    if cross.norm() > 1e-9 * d1.norm() * d2.norm() && cross.norm() > 0.0 {
        return cross.normalize();
    }
    let d = if d1.norm() >= d2.norm() { d1 } else { d2 };
    if d.norm() > 0.0 {
        let w = Vector3::ith(d.iamin(), 1.0);
        return (w - d * (d.dot(&w) / d.norm_squared())).normalize();
    }
    Vector3::z()
}

/// Columns of the Jacobian of the material point of `shape` at `at` (base
/// frame), at axis parameter `s`; `rigid` when both ends are on one rigid
/// body (the point is then a point of that body).
fn material_jacobian(
    state: &KinematicState,
    shape: &Shape,
    rigid: bool,
    s: f64,
    at: &Vector3<f64>,
    out: &mut [Vector3<f64>],
    scratch: &mut [Vector3<f64>],
) -> Result<(), GeometryError> {
    if let Shape::Plane { frame, .. }
    | Shape::Box { frame, .. }
    | Shape::Cylinder { frame, .. }
    | Shape::Convex { frame, .. } = *shape
    {
        let local = state
            .frame_pose(frame)?
            .inverse_transform_point(&Point3::from(*at))
            .coords;
        state.point_jacobian_columns(frame, &local, out)?;
        return Ok(());
    }
    match shape.ends() {
        None => {}
        Some((a, b)) if a.frame == b.frame => {
            // One frame: the point itself, in frame coordinates.
            let local = a.point * (1.0 - s) + b.point * s;
            state.point_jacobian_columns(a.frame, &local, out)?;
        }
        Some((a, _)) if rigid => {
            // Two frames of one rigid body: the point in a's coordinates.
            let local = state
                .frame_pose(a.frame)?
                .inverse_transform_point(&Point3::from(*at))
                .coords;
            state.point_jacobian_columns(a.frame, &local, out)?;
        }
        Some((a, b)) => {
            state.point_jacobian_columns(a.frame, &a.point, out)?;
            state.point_jacobian_columns(b.frame, &b.point, scratch)?;
            for (o, j1) in out.iter_mut().zip(scratch.iter()) {
                *o = *o * (1.0 - s) + j1 * s;
            }
        }
    }
    Ok(())
}
