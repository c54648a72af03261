//! Convex solids (boxes, cylinders, convex hulls) and the distance between
//! any two convex shapes, through parry's GJK and EPA.
//!
//! Every query goes through the shapes' *cores*: a sphere is its centre, a
//! capsule its axis segment, a solid itself. The signed distance of two
//! convex sets swept by balls of radii `r_a`, `r_b` is the signed distance
//! of their cores minus `r_a + r_b` (the Minkowski sum with a ball moves
//! every supporting plane out by the radius, inside or outside), so the
//! witness points stay on the axes, as for the closed-form pairs.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose, Rot3, Vector};
use parry3d_f64::shape::{Ball, ConvexPolyhedron, Cuboid, Cylinder, HalfSpace, Segment};

use super::GeometryError;

/// Most points a hull is built from (a mesh's vertices): beyond this the
/// hull is refused rather than computed for seconds.
pub const MAX_HULL_POINTS: usize = 2_000_000;

/// The convex hull of a point set, in the coordinates of the shape's
/// origin \[m\]: a mesh's collision hull.
///
/// Its distance to other shapes is GJK's (EPA's when they overlap): exact
/// for the hull, which contains the mesh (a conservative distance for a
/// non-convex mesh, as coal computes it on the hull when told to).
#[derive(Clone)]
pub struct ConvexHull {
    poly: ConvexPolyhedron,
    center: Vector3<f64>,
    radius: f64,
}

impl std::fmt::Debug for ConvexHull {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConvexHull")
            .field("vertices", &self.poly.points().len())
            .field("center", &self.center)
            .field("radius", &self.radius)
            .finish()
    }
}

impl PartialEq for ConvexHull {
    fn eq(&self, other: &Self) -> bool {
        self.poly.points() == other.poly.points()
    }
}

impl ConvexHull {
    /// The convex hull of `points` (coordinates of the shape's origin
    /// \[m\]).
    ///
    /// # Errors
    /// [`GeometryError::InvalidParameter`] for a non-finite point, fewer
    /// than 4 points or more than [`MAX_HULL_POINTS`];
    /// [`GeometryError::Degenerate`] for points that span no volume (all
    /// on one plane, line or point).
    pub fn from_points(points: &[Vector3<f64>]) -> Result<Self, GeometryError> {
        if points.len() < 4 {
            return Err(GeometryError::InvalidParameter {
                name: "hull points",
                reason: "a hull needs at least 4 points",
            });
        }
        if points.len() > MAX_HULL_POINTS {
            return Err(GeometryError::InvalidParameter {
                name: "hull points",
                reason: "more points than MAX_HULL_POINTS",
            });
        }
        if !points.iter().all(|p| p.iter().all(|v| v.is_finite())) {
            return Err(GeometryError::InvalidParameter {
                name: "hull points",
                reason: "must be finite",
            });
        }
        let (lo, hi) = points.iter().fold(
            (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let extent = (hi - lo).amax();
        if !(extent > 0.0 && extent < 1e12) {
            return Err(GeometryError::Degenerate {
                reason: "the hull's points are one point or span more than 1e12 m",
            });
        }
        // Flat point sets: parry's hull of coplanar points has no volume.
        if !spans_volume(points, extent) {
            return Err(GeometryError::Degenerate {
                reason: "the hull's points lie on one plane (no volume)",
            });
        }
        let converted: Vec<Vector> = points.iter().map(to_parry).collect();
        let poly =
            ConvexPolyhedron::from_convex_hull(&converted).ok_or(GeometryError::Degenerate {
                reason: "no convex hull: the points span no volume",
            })?;
        let center = 0.5 * (lo + hi);
        let radius = poly
            .points()
            .iter()
            .map(|p| (from_parry(*p) - center).norm())
            .fold(0.0, f64::max);
        Ok(Self {
            poly,
            center,
            radius,
        })
    }

    /// The hull's vertices (origin coordinates \[m\]).
    pub fn vertices(&self) -> impl ExactSizeIterator<Item = Vector3<f64>> + '_ {
        self.poly.points().iter().map(|p| from_parry(*p))
    }

    /// Centre of a sphere that contains the hull (origin coordinates
    /// \[m\]).
    pub fn bounding_center(&self) -> Vector3<f64> {
        self.center
    }

    /// Radius of that sphere \[m\].
    pub fn bounding_radius(&self) -> f64 {
        self.radius
    }

    pub(crate) fn polyhedron(&self) -> &ConvexPolyhedron {
        &self.poly
    }
}

/// Whether the points span a volume: some point lies off the plane of
/// three well-spread ones by more than a relative 1e-9.
fn spans_volume(points: &[Vector3<f64>], extent: f64) -> bool {
    let p0 = points[0];
    let Some(p1) = points.iter().max_by(|a, b| {
        (*a - p0)
            .norm_squared()
            .total_cmp(&(*b - p0).norm_squared())
    }) else {
        return false;
    };
    let d = p1 - p0;
    let Some(p2) = points.iter().max_by(|a, b| {
        (*a - p0)
            .cross(&d)
            .norm()
            .total_cmp(&(*b - p0).cross(&d).norm())
    }) else {
        return false;
    };
    let n = d.cross(&(p2 - p0));
    let nn = n.norm();
    if nn.is_nan() || nn <= 1e-18 * extent * extent {
        return false;
    }
    let n = n / nn;
    points
        .iter()
        .any(|p| (p - p0).dot(&n).abs() > 1e-9 * extent)
}

pub(crate) fn to_parry(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

pub(crate) fn from_parry(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

pub(crate) fn pose_to_parry(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation.quaternion();
    Pose::from_parts(
        to_parry(&p.translation.vector),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// A shape's core at one configuration, in base coordinates, ready for
/// parry.
pub(crate) enum Core<'a> {
    /// A sphere's centre.
    Point(Vector3<f64>),
    /// A capsule's axis.
    Segment(Vector3<f64>, Vector3<f64>),
    /// A box, cylinder or hull at a base-frame pose.
    Solid(Pose, SolidRef<'a>),
    /// A half-space: plane point and unit normal towards the free side.
    HalfSpace(Vector3<f64>, Vector3<f64>),
}

impl Core<'_> {
    /// Whether the core has a curved face (GJK converges slowly on it).
    fn is_curved(&self) -> bool {
        matches!(self, Core::Solid(_, SolidRef::Cylinder(_)))
    }
}

/// The solid of a [`Core::Solid`].
pub(crate) enum SolidRef<'a> {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Hull(&'a Arc<ConvexHull>),
}

/// parry's cylinders run along their y axis, URDF's along z: the rotation
/// that takes parry's frame to the URDF cylinder's (`x` by +90 degrees
/// maps `y` to `z`).
pub(crate) fn cylinder_axis_fix() -> Isometry3<f64> {
    Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
}

pub(crate) fn cuboid(half_extents: &Vector3<f64>) -> Cuboid {
    Cuboid::new(to_parry(half_extents))
}

pub(crate) fn cylinder(radius: f64, half_length: f64) -> Cylinder {
    Cylinder::new(half_length, radius)
}

/// The closest points of two cores, base frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CoreContact {
    /// Signed distance (negative when the cores overlap, from EPA) \[m\].
    pub(crate) distance: f64,
    /// The witness point on A.
    pub(crate) on_a: Vector3<f64>,
    /// The witness point on B.
    pub(crate) on_b: Vector3<f64>,
    /// Unit normal from B towards A.
    pub(crate) normal: Vector3<f64>,
}

/// The closest points of two cores.
///
/// # Errors
/// [`GeometryError::Degenerate`] where parry finds no answer (both cores
/// half-spaces, or GJK and EPA both failing on a degenerate pose).
pub(crate) fn closest_cores(a: &Core<'_>, b: &Core<'_>) -> Result<CoreContact, GeometryError> {
    // parry 0.31's contact of (support map, half-space) passes the pose of
    // the half-space in the support map's frame where the pose the other
    // way round is needed (wrong points off the identity): ask with the
    // half-space first, and swap.
    if matches!(b, Core::HalfSpace(..)) && !matches!(a, Core::HalfSpace(..)) {
        let c = closest_cores(b, a)?;
        return Ok(CoreContact {
            distance: c.distance,
            on_a: c.on_b,
            on_b: c.on_a,
            normal: -c.normal,
        });
    }
    let none = GeometryError::Degenerate {
        reason: "no closest points between the shapes (parry's GJK/EPA gave none)",
    };
    with_parry(a, |pa, ga| {
        with_parry(b, |pb, gb| {
            match (ga.as_support_map(), gb.as_support_map()) {
                (Some(sa), Some(sb)) => {
                    refined(pa, sa, pb, sb, a.is_curved() || b.is_curved()).ok_or(none)
                }
                _ => match parry3d_f64::query::contact(pa, ga, pb, gb, f64::MAX) {
                    Ok(Some(c)) => Ok(CoreContact {
                        distance: c.dist,
                        on_a: from_parry(c.point1),
                        on_b: from_parry(c.point2),
                        normal: -from_parry(c.normal1),
                    }),
                    _ => Err(none),
                },
            }
        })
    })
}

/// GJK (EPA past contact) between two support maps. parry's GJK can stop
/// on a curved shape (a cylinder) with the distance a few micrometres
/// high (its simplex stalls); [`RESTARTS`] runs, each from the last one's
/// normal, bring it to about 1e-9 m (not monotonically: the lowest is
/// kept, GJK's distance being an upper bound). Pairs of polytopes and axes
/// converge in one run.
fn refined(
    pa: &Pose,
    sa: &dyn parry3d_f64::shape::SupportMap,
    pb: &Pose,
    sb: &dyn parry3d_f64::shape::SupportMap,
    curved: bool,
) -> Option<CoreContact> {
    use parry3d_f64::query::details::contact_support_map_support_map_with_params;
    use parry3d_f64::query::gjk::{GJKResult, VoronoiSimplex};
    let pos12 = pa.inv_mul(pb);
    let mut simplex = VoronoiSimplex::new();
    let mut best: Option<(f64, Vector, Vector, Vector)> = None;
    let mut dir = None;
    for _ in 0..if curved { RESTARTS } else { 1 } {
        let GJKResult::ClosestPoints(p1, p2_1, n1) = contact_support_map_support_map_with_params(
            &pos12,
            sa,
            sb,
            f64::MAX,
            &mut simplex,
            dir,
        ) else {
            break;
        };
        let dist = (p2_1 - p1).dot(n1);
        if best.is_none_or(|(d, ..)| dist < d) {
            best = Some((dist, p1, p2_1, n1));
        }
        // Penetration (EPA) has no restart.
        if dist <= 0.0 {
            break;
        }
        dir = Some(n1);
    }
    let (dist, p1, p2_1, n1) = best?;
    Some(CoreContact {
        distance: dist,
        on_a: from_parry(pa.transform_point(p1)),
        on_b: from_parry(pa.transform_point(p2_1)),
        normal: -from_parry(pa.rotation * n1),
    })
}

/// GJK runs per query with a cylinder in [`refined`].
const RESTARTS: usize = 8;

fn with_parry<R>(core: &Core<'_>, f: impl FnOnce(&Pose, &dyn parry3d_f64::shape::Shape) -> R) -> R {
    match core {
        Core::Point(p) => f(&Pose::from_translation(to_parry(p)), &Ball::new(0.0)),
        Core::Segment(a, b) => f(&Pose::IDENTITY, &Segment::new(to_parry(a), to_parry(b))),
        Core::Solid(pose, SolidRef::Cuboid(c)) => f(pose, c),
        Core::Solid(pose, SolidRef::Cylinder(c)) => f(pose, c),
        Core::Solid(pose, SolidRef::Hull(h)) => f(pose, h.polyhedron()),
        Core::HalfSpace(point, normal) => {
            // parry's half-space is solid below its outward normal: the
            // plane's free side is outside it.
            f(
                &Pose::from_translation(to_parry(point)),
                &HalfSpace::new(to_parry(normal)),
            )
        }
    }
}

/// `p` transformed by `pose` (base coordinates).
pub(crate) fn transform(pose: &Isometry3<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    (pose * Point3::from(*p)).coords
}
