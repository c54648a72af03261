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
use std::sync::atomic::{AtomicU32, Ordering};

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
pub struct ConvexHull {
    poly: ConvexPolyhedron,
    /// The hull's edge graph: vertex `i`'s neighbours are
    /// `neighbours[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
    /// Where the last support query ended: the next one climbs from there
    /// (successive GJK directions are close, so a climb is a few steps).
    start: AtomicU32,
    center: Vector3<f64>,
    half_extents: Vector3<f64>,
    radius: f64,
}

impl Clone for ConvexHull {
    fn clone(&self) -> Self {
        Self {
            poly: self.poly.clone(),
            offsets: self.offsets.clone(),
            neighbours: self.neighbours.clone(),
            start: AtomicU32::new(self.start.load(Ordering::Relaxed)),
            center: self.center,
            half_extents: self.half_extents,
            radius: self.radius,
        }
    }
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
        let n = poly.points().len();
        let mut adjacent = vec![Vec::new(); n];
        for e in poly.edges() {
            let [i, j] = e.vertices;
            if i != j {
                adjacent[i as usize].push(j);
                adjacent[j as usize].push(i);
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::new();
        offsets.push(0);
        for mut list in adjacent {
            list.sort_unstable();
            list.dedup();
            neighbours.extend(list);
            offsets.push(neighbours.len() as u32);
        }
        Ok(Self {
            poly,
            offsets,
            neighbours,
            start: AtomicU32::new(0),
            center,
            half_extents: 0.5 * (hi - lo),
            radius,
        })
    }

    /// The index of a vertex farthest along `dir` (hull coordinates): a
    /// climb along the edge graph from where the last query ended, to a
    /// vertex no neighbour beats. On a convex polytope that local maximum
    /// is the global one (linear objective), so the answer is the
    /// vertex scan's, in a few steps instead of one per vertex.
    fn support_index(&self, dir: Vector) -> usize {
        let points = self.poly.points();
        let mut best = (self.start.load(Ordering::Relaxed) as usize).min(points.len() - 1);
        let mut best_dot = points[best].dot(dir);
        loop {
            let from = best;
            let range = self.offsets[from] as usize..self.offsets[from + 1] as usize;
            for &n in &self.neighbours[range] {
                let d = points[n as usize].dot(dir);
                if d > best_dot {
                    best_dot = d;
                    best = n as usize;
                }
            }
            if best == from {
                break;
            }
        }
        self.start.store(best as u32, Ordering::Relaxed);
        best
    }

    /// [`support_index`](Self::support_index) by a scan of every vertex
    /// (the reference the climb is tested against).
    #[cfg(test)]
    fn support_index_by_scan(&self, dir: Vector) -> usize {
        let points = self.poly.points();
        (0..points.len())
            .max_by(|&i, &j| points[i].dot(dir).total_cmp(&points[j].dot(dir)))
            .unwrap_or(0)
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

    /// Half the edges of the hull's bounding box, centred on
    /// [`bounding_center`](Self::bounding_center) along the origin's axes
    /// \[m\].
    pub fn bounding_half_extents(&self) -> Vector3<f64> {
        self.half_extents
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
    let curved = a.is_curved() || b.is_curved();
    match (a, b) {
        (Core::HalfSpace(..), Core::HalfSpace(..)) => Err(none),
        (Core::HalfSpace(point, normal), _) => {
            let (pb, mb) = support_map(b).ok_or(none)?;
            let pa = Pose::from_translation(to_parry(point));
            // parry's half-space is solid below its outward normal: the
            // plane's free side is outside it.
            let half = HalfSpace::new(to_parry(normal));
            let c = parry3d_f64::query::details::contact_halfspace_support_map(
                &pa.inv_mul(&pb),
                &half,
                &mb,
                f64::MAX,
            )
            .ok_or(none)?;
            Ok(CoreContact {
                distance: c.dist,
                on_a: from_parry(pa * c.point1),
                on_b: from_parry(pb * c.point2),
                normal: -from_parry(pa.rotation * c.normal1),
            })
        }
        _ => {
            let (pa, ma) = support_map(a).ok_or(none)?;
            let (pb, mb) = support_map(b).ok_or(none)?;
            refined(&pa, &ma, &pb, &mb, curved).ok_or(none)
        }
    }
}

/// A core as a parry support map at its base-frame pose (`None` for a
/// half-space).
fn support_map<'a>(core: &Core<'a>) -> Option<(Pose, Support<'a>)> {
    Some(match core {
        Core::Point(p) => (
            Pose::from_translation(to_parry(p)),
            Support::Ball(Ball::new(0.0)),
        ),
        Core::Segment(a, b) => (
            Pose::IDENTITY,
            Support::Segment(Segment::new(to_parry(a), to_parry(b))),
        ),
        Core::Solid(pose, SolidRef::Cuboid(c)) => (*pose, Support::Cuboid(*c)),
        Core::Solid(pose, SolidRef::Cylinder(c)) => (*pose, Support::Cylinder(*c)),
        Core::Solid(pose, SolidRef::Hull(h)) => (*pose, Support::Hull(h)),
        Core::HalfSpace(..) => return None,
    })
}

/// The support maps of the cores (a hull's by hill climbing, see
/// [`ConvexHull::support_index`]).
enum Support<'a> {
    Ball(Ball),
    Segment(Segment),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Hull(&'a ConvexHull),
}

impl parry3d_f64::shape::SupportMap for Support<'_> {
    fn local_support_point(&self, dir: Vector) -> Vector {
        match self {
            Support::Ball(b) => b.local_support_point(dir),
            Support::Segment(s) => s.local_support_point(dir),
            Support::Cuboid(c) => c.local_support_point(dir),
            Support::Cylinder(c) => c.local_support_point(dir),
            Support::Hull(h) => h.poly.points()[h.support_index(dir)],
        }
    }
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

/// `p` transformed by `pose` (base coordinates).
pub(crate) fn transform(pose: &Isometry3<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    (pose * Point3::from(*p)).coords
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The climb finds the scan's support value on random hulls, from
    /// every start, in random directions (ties: the same dot product).
    #[test]
    fn the_support_climb_finds_the_farthest_vertex() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut rand = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for trial in 0..200 {
            let n = 4 + trial % 60;
            let points: Vec<Vector3<f64>> = (0..n)
                .map(|_| Vector3::new(rand(), rand() * 0.3, rand() * 2.0))
                .collect();
            let Ok(hull) = ConvexHull::from_points(&points) else {
                continue;
            };
            for _ in 0..50 {
                let dir = Vector::new(rand(), rand(), rand());
                let pts = hull.poly.points();
                let (climb, scan) = (hull.support_index(dir), hull.support_index_by_scan(dir));
                assert!(
                    (pts[climb].dot(dir) - pts[scan].dot(dir)).abs() <= 1e-15,
                    "trial {trial}"
                );
            }
        }
    }
}
