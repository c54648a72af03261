//! Closest points between points, segments, lines and planes, in one frame
//! (any frame: the functions only see coordinates \[m\]).
//!
//! Sources: C. Ericson, *Real-Time Collision Detection* (Morgan Kaufmann,
//! 2005), sec. 5.1.1 (point-plane), 5.1.2 (point-segment), 5.1.9
//! (segment-segment, after V. J. Lumelsky, *On fast computation of distance
//! between line segments*, IPL 21(2), 1985).
//!
//! Every routine here treats a point as a segment of zero length and a line
//! as a segment whose parameter is not clamped, so one routine,
//! [`closest_between`], covers point-point, point-segment, point-line,
//! segment-segment, segment-line and line-line.

use nalgebra::Vector3;

/// The parameter range of a [`Piece`]: `[0, 1]` for a segment (or a point),
/// all of the reals for a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    /// `s` in `[0, 1]`: the segment from `start` to `end` (a point when they
    /// coincide).
    Segment,
    /// `s` unbounded: the line through `start` and `end`.
    Line,
}

/// A point, segment or line: `x(s) = start + s (end - start)` for `s` in
/// the range of `extent` \[m\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// `x(0)` \[m\].
    pub start: Vector3<f64>,
    /// `x(1)` \[m\].
    pub end: Vector3<f64>,
    /// Segment or line.
    pub extent: Extent,
}

impl Piece {
    /// The point `p` (a segment of zero length).
    pub fn point(p: Vector3<f64>) -> Self {
        Self::segment(p, p)
    }

    /// The segment from `a` to `b`.
    pub fn segment(a: Vector3<f64>, b: Vector3<f64>) -> Self {
        Self {
            start: a,
            end: b,
            extent: Extent::Segment,
        }
    }

    /// The line through `a` and `b` (`a != b`).
    pub fn line(a: Vector3<f64>, b: Vector3<f64>) -> Self {
        Self {
            start: a,
            end: b,
            extent: Extent::Line,
        }
    }

    /// `x(s)` \[m\].
    pub fn at(&self, s: f64) -> Vector3<f64> {
        self.start + (self.end - self.start) * s
    }

    fn clamp(&self, s: f64) -> f64 {
        match self.extent {
            Extent::Segment => s.clamp(0.0, 1.0),
            Extent::Line => s,
        }
    }
}

/// Closest points of two pieces (or a piece and a plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Parameter of the closest point on the first piece.
    pub s: f64,
    /// Parameter of the closest point on the second piece (0 for a plane).
    pub t: f64,
    /// The closest point of the first piece \[m\].
    pub a: Vector3<f64>,
    /// The closest point of the second piece, or the foot of `a` on the
    /// plane \[m\].
    pub b: Vector3<f64>,
    /// `|a - b|` \[m\]; for a plane, the *signed* distance (negative below
    /// the plane).
    pub distance: f64,
    /// Whether the closest pair is unique. `false` for parallel overlapping
    /// segments or lines, a segment parallel to a plane, and a zero-length
    /// line (then the pair returned is one valid choice, see
    /// [`closest_between`]).
    pub unique: bool,
}

/// Two directions count as parallel when `sin^2` of their angle is below
/// this (an angle below 1e-7 rad): relative to the lengths, as Ericson and
/// Eberly recommend, not an absolute threshold.
pub const PARALLEL_SIN2: f64 = 1e-14;

/// A piece is a point when its squared length is below this fraction of
/// the squared scale of the problem (the largest coordinate magnitude, or
/// 1 m), i.e. a length below about 1e-12 of that scale.
pub const POINT_LENGTH2: f64 = 1e-24;

/// The closest points of `p` and `q` (Ericson sec. 5.1.9, with lines).
///
/// With `d1 = p.end - p.start`, `d2 = q.end - q.start`,
/// `r = p.start - q.start`, `a = d1.d1`, `e = d2.d2`, `b = d1.d2`,
/// `c = d1.r`, `f = d2.r`, `D = a e - b^2`:
///
/// * both pieces points (`a`, `e` ~ 0): `s = t = 0`;
/// * `p` a point: `s = 0`, `t = clamp(f / e)`; `q` a point: `t = 0`,
///   `s = clamp(-c / a)`;
/// * otherwise `s = clamp((b f - c e) / D)`, then `t = clamp((b s + f) / e)`
///   and, if `t` was clamped, `s = clamp((b t - c) / a)` (one re-projection
///   is exact for convex parameter ranges).
///
/// "clamp" is to `[0, 1]` for a segment and the identity for a line.
///
/// **Parallel pieces** (`D <= PARALLEL_SIN2 a e`): the closest pair is not
/// unique when they overlap. The routine takes the middle of the overlap of
/// `q`'s projection onto `p` (or the end of `p` nearest to it when they do
/// not overlap), so the pair moves continuously as the overlap changes; the
/// distance is right whichever pair is taken, and the pair is marked
/// `unique: false`. Parallel lines: `s = 0`.
///
/// A zero-length *line* is treated as a point.
pub fn closest_between(p: &Piece, q: &Piece) -> Closest {
    let d1 = p.end - p.start;
    let d2 = q.end - q.start;
    let r = p.start - q.start;
    let (a, e, b) = (d1.dot(&d1), d2.dot(&d2), d1.dot(&d2));
    let (c, f) = (d1.dot(&r), d2.dot(&r));
    let scale2 = scale2(p).max(scale2(q));
    let p_point = a <= POINT_LENGTH2 * scale2;
    let q_point = e <= POINT_LENGTH2 * scale2;
    let mut unique = true;
    let (s, t) = if p_point && q_point {
        unique = !(p.extent == Extent::Line || q.extent == Extent::Line);
        (0.0, 0.0)
    } else if p_point {
        unique = p.extent == Extent::Segment;
        (0.0, q.clamp(f / e))
    } else if q_point {
        unique = q.extent == Extent::Segment;
        (p.clamp(-c / a), 0.0)
    } else {
        let denom = a * e - b * b;
        let s = if denom > PARALLEL_SIN2 * a * e {
            p.clamp((b * f - c * e) / denom)
        } else {
            unique = false;
            parallel_choice(p, q, a, d1)
        };
        let t_free = (b * s + f) / e;
        let t = q.clamp(t_free);
        let s = if t != t_free {
            p.clamp((b * t - c) / a)
        } else {
            s
        };
        (s, t)
    };
    let (pa, pb) = (p.at(s), q.at(t));
    Closest {
        s,
        t,
        a: pa,
        b: pb,
        distance: norm_no_overflow(&(pa - pb)),
        unique,
    }
}

/// `|v|` without overflow for any finite `v` (the squares of entries past
/// 1.3e154 overflow, so two points 2e300 m apart measured `inf`). The plain
/// norm when it is finite (bit for bit as before); otherwise scaled by the
/// largest entry first. Infinite or NaN entries give that entry.
pub(crate) fn norm_no_overflow(v: &Vector3<f64>) -> f64 {
    let n = v.norm();
    if n.is_finite() {
        return n;
    }
    let m = v.amax();
    if !m.is_finite() {
        return m;
    }
    m * (v / m).norm()
}

/// `s` for parallel pieces: the middle of the overlap of `q` projected on
/// `p`, clamped to `p`.
fn parallel_choice(p: &Piece, q: &Piece, a: f64, d1: Vector3<f64>) -> f64 {
    if p.extent == Extent::Line || q.extent == Extent::Line {
        // A line overlaps everything parallel to it: take p's start, or the
        // foot of q's start on p when p is the line.
        return if p.extent == Extent::Line {
            (q.start - p.start).dot(&d1) / a
        } else {
            0.0
        };
    }
    let s0 = (q.start - p.start).dot(&d1) / a;
    let s1 = (q.end - p.start).dot(&d1) / a;
    let (lo, hi) = (s0.min(s1).max(0.0), s0.max(s1).min(1.0));
    if lo <= hi {
        0.5 * (lo + hi)
    } else if s0.max(s1) < 0.0 {
        0.0
    } else {
        1.0
    }
}

/// The squared magnitude that sets what "zero length" means (>= 1 m^2).
fn scale2(p: &Piece) -> f64 {
    let m = p.start.amax().max(p.end.amax());
    (m * m).max(1.0)
}

/// A plane `n . x = offset` with unit normal `n`; the half-space
/// `n . x >= offset` is "above" (outside an obstacle whose surface it is).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing to the free side.
    pub normal: Vector3<f64>,
    /// `n . x` for the points of the plane \[m\].
    pub offset: f64,
}

impl Plane {
    /// The plane through `point` with unit normal `normal` (not checked).
    pub fn through(point: &Vector3<f64>, normal: Vector3<f64>) -> Self {
        Self {
            offset: normal.dot(point),
            normal,
        }
    }

    /// Signed distance of `x` \[m\]: positive on the normal's side.
    pub fn signed_distance(&self, x: &Vector3<f64>) -> f64 {
        self.normal.dot(x) - self.offset
    }
}

/// The point of `p` deepest on the plane's side (lowest signed distance),
/// its foot on the plane and that signed distance (Ericson sec. 5.1.1 for a
/// point).
///
/// For a segment the signed distance is `min(s0, s1)` with `s0`, `s1` the
/// signed distances of its ends: it goes negative when the segment crosses
/// the plane (by the depth of its lower end), which is what a constraint
/// "stay above the plane" needs. (Ericson's unsigned segment-plane distance,
/// zero when crossing, sec. 5.3.1, is not.) A segment parallel to the plane
/// (`s0 == s1` to rounding) has every point closest: its middle is
/// returned with `unique: false`. A line that is not parallel to the plane
/// crosses it without bound: `distance` is then `-inf`; callers refuse
/// line-plane pairs.
pub fn closest_to_plane(p: &Piece, plane: &Plane) -> Closest {
    let s0 = plane.signed_distance(&p.start);
    let s1 = plane.signed_distance(&p.end);
    let tol = 1e-12 * (s0.abs().max(s1.abs()).max(1.0));
    let (s, unique) = if p.extent == Extent::Line {
        if (s0 - s1).abs() <= tol {
            (0.0, false)
        } else {
            let a = p.at(0.0);
            return Closest {
                s: f64::NAN,
                t: 0.0,
                a,
                b: a,
                distance: f64::NEG_INFINITY,
                unique: false,
            };
        }
    } else if (s0 - s1).abs() <= tol {
        let same_point = (p.end - p.start).norm_squared() <= POINT_LENGTH2 * scale2(p);
        (if same_point { 0.0 } else { 0.5 }, same_point)
    } else if s0 < s1 {
        (0.0, true)
    } else {
        (1.0, true)
    };
    let a = p.at(s);
    let distance = plane.signed_distance(&a);
    Closest {
        s,
        t: 0.0,
        a,
        b: a - plane.normal * distance,
        distance,
        unique,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn crossing_segments_meet_at_their_crossing() {
        let p = Piece::segment(v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let q = Piece::segment(v(0.0, -1.0, 0.5), v(0.0, 1.0, 0.5));
        let c = closest_between(&p, &q);
        assert!((c.distance - 0.5).abs() < 1e-15);
        assert!((c.s - 0.5).abs() < 1e-15 && (c.t - 0.5).abs() < 1e-15);
        assert!(c.unique);
    }

    #[test]
    fn parallel_overlapping_segments_take_the_middle_of_the_overlap() {
        let p = Piece::segment(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let q = Piece::segment(v(0.5, 0.2, 0.0), v(3.0, 0.2, 0.0));
        let c = closest_between(&p, &q);
        assert!((c.distance - 0.2).abs() < 1e-15);
        assert!((c.s - 0.75).abs() < 1e-15, "{c:?}");
        assert!((c.a - v(0.75, 0.0, 0.0)).norm() < 1e-15);
        assert!(!c.unique);
    }

    #[test]
    fn parallel_disjoint_segments_meet_at_their_near_ends() {
        let p = Piece::segment(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let q = Piece::segment(v(2.0, 0.3, 0.0), v(3.0, 0.3, 0.0));
        let c = closest_between(&p, &q);
        assert!((c.distance - (1.0f64 + 0.09).sqrt()).abs() < 1e-15, "{c:?}");
        assert_eq!((c.s, c.t), (1.0, 0.0));
    }

    #[test]
    fn zero_length_segments_are_points() {
        let p = Piece::point(v(1.0, 2.0, 3.0));
        let q = Piece::segment(v(0.0, 0.0, 0.0), v(0.0, 0.0, 10.0));
        let c = closest_between(&p, &q);
        assert!((c.distance - 5f64.sqrt()).abs() < 1e-15);
        assert!((c.t - 0.3).abs() < 1e-15);
        let c = closest_between(&q, &p);
        assert!((c.s - 0.3).abs() < 1e-15 && c.t == 0.0);
        let c = closest_between(&p, &Piece::point(v(1.0, 2.0, 4.0)));
        assert!((c.distance - 1.0).abs() < 1e-15 && c.unique);
    }

    #[test]
    fn a_line_is_not_clamped() {
        let p = Piece::point(v(5.0, 1.0, 0.0));
        let line = Piece::line(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let c = closest_between(&p, &line);
        assert!((c.t - 5.0).abs() < 1e-15 && (c.distance - 1.0).abs() < 1e-15);
    }

    #[test]
    fn segments_and_planes_take_the_lower_end_and_go_negative_when_crossing() {
        let plane = Plane::through(&v(0.0, 0.0, 1.0), v(0.0, 0.0, 1.0));
        let c = closest_to_plane(&Piece::segment(v(0.0, 0.0, 3.0), v(1.0, 0.0, 0.5)), &plane);
        assert_eq!(c.s, 1.0);
        assert!((c.distance + 0.5).abs() < 1e-15);
        assert!((c.b - v(1.0, 0.0, 1.0)).norm() < 1e-15);
        let flat = closest_to_plane(&Piece::segment(v(0.0, 0.0, 2.0), v(4.0, 0.0, 2.0)), &plane);
        assert!(!flat.unique && flat.s == 0.5 && (flat.distance - 1.0).abs() < 1e-15);
        let line = closest_to_plane(&Piece::line(v(0.0, 0.0, 2.0), v(1.0, 0.0, 3.0)), &plane);
        assert_eq!(line.distance, f64::NEG_INFINITY);
    }
}
