//! Self-collision and obstacle avoidance over many shapes with a fixed row
//! budget.

use nalgebra::{Isometry3, Vector3};

use super::{Constraint, ConstraintContext, ConstraintKind, ConstraintRows};
use crate::geometry::{
    AllowedCollisions, GeometryError, JacobianScratch, NamedShape, PairFilter, Separation, Shape,
    SolidBounds, distance_jacobian, separation_between,
};
use crate::model::{KinematicState, Model};
use crate::tasks::TaskError;

/// Sets of at most this many shape pairs (about 360 shapes) test their
/// checked pairs from a list made at construction (8 bytes a pair); larger
/// ones sweep and prune each tick, in `O(n)` memory.
const LISTED_PAIRS: usize = 1 << 16;

/// Most rows one collision set may have (the level QP is sized by the
/// square of its rows).
pub const MAX_COLLISION_ROWS: usize = 1024;

/// Keeps the closest pairs of many shapes at least `d_safe` apart with
/// velocity dampers, in a fixed number of rows `K`: the robot's shapes
/// against each other (self-collision) and against obstacles (shapes fixed
/// in the world or on any frame: a table, the patient as a box or a
/// hull, a no-fly zone).
///
/// Each tick:
///
/// 1. **Broadphase.** Every shape's bounding sphere (and a solid's
///    bounding box) is placed, the shapes are kept sorted along the base
///    axis their centres spread most over (insertion sort: nearly sorted
///    from the previous tick, so linear), and only pairs whose spheres
///    come within the detection distance `d_i`, and whose sphere-to-box
///    distances do too, are looked at (sweep and prune): pairs far apart
///    cost a comparison.
/// 2. **Narrowphase.** Those pairs that the filter keeps (self pairs on two
///    bodies not joined by one joint and not allowed to touch by the
///    [`AllowedCollisions`] matrix; obstacle pairs not on one body) get
///    their exact signed distance ([`Separation`]); a pair whose sphere
///    bound is already farther than the `K`-th closest is skipped.
/// 3. **The `K` closest pairs inside `d_i`** each get one row
///    `J_d qdot >= -eta (d - d_safe)` (as
///    [`DistanceConstraint`](super::DistanceConstraint)); unused rows have
///    no coefficients and infinite bounds.
///
/// The QP's size, the memory and the per-tick work are bounded whatever
/// the number of shapes; nothing allocates after construction.
///
/// # Rows that change pair
///
/// A pair keeps its row while it stays among the `K` closest (the rows'
/// order is stable, so the solver's warm start sees the same rows), and
/// it enters or leaves at `d = d_i`, where its bound `eta (d_i - d_safe)`
/// (1 m/s with the defaults) is far above any approach speed it can have:
/// a row that appears or disappears there was not binding, so the command
/// does not jump. Only when more than `K` pairs are inside `d_i` is a
/// pair left out (the farthest ones: [`dropped`](Self::dropped) bounds
/// their number each tick); choose `K` above the number of pairs that can
/// be close at once.
///
/// Reading the result: [`pairs`](Self::pairs) after a solve, through
/// [`Hqp::constraint`](crate::solver::Hqp::constraint).
#[derive(Debug, Clone)]
pub struct CollisionConstraint {
    shapes: Vec<NamedShape>,
    /// `shapes[..robot]` are the robot's, the rest obstacles.
    robot: usize,
    self_collision: bool,
    filter: PairFilter,
    rigid: Vec<bool>,
    rows: usize,
    d_safe: f64,
    detection: f64,
    gain: f64,
    kind: ConstraintKind,
    // Per-tick scratch, sized at construction.
    /// Each solid's bounding box on its frame (see
    /// [`Shape::bounding_box`]).
    solid_bounds: Vec<Option<SolidBounds>>,
    spheres: Vec<(Vector3<f64>, f64)>,
    boxes: Vec<Option<(Isometry3<f64>, Vector3<f64>)>>,
    /// Shapes sorted by where their spheres start along the sweep axis,
    /// and those starts.
    order: Vec<u32>,
    start: Vec<f64>,
    /// Up to [`LISTED_PAIRS`] checked pairs: every one of them, tested
    /// directly each tick instead of swept (`listed`).
    pair_list: Vec<(u32, u32)>,
    listed: bool,
    best: Vec<Entry>,
    slots: Vec<Option<Entry>>,
    previous: Vec<Option<(u32, u32)>>,
    ja: Vec<Vector3<f64>>,
    jb: Vec<Vector3<f64>>,
    scratch: Vec<Vector3<f64>>,
    considered: usize,
    dropped: usize,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    a: u32,
    b: u32,
    sep: Separation,
}

/// One row's pair after a tick.
#[derive(Debug, Clone, Copy)]
pub struct CollisionPair<'a> {
    /// The row of the constraint it holds.
    pub row: usize,
    /// The first shape's name.
    pub a: &'a str,
    /// The second shape's name.
    pub b: &'a str,
    /// Distance, normal and witness points (base frame, see
    /// [`Separation`]).
    pub separation: &'a Separation,
}

impl CollisionConstraint {
    /// Default damper gain `eta` \[1/s\].
    pub const DEFAULT_GAIN: f64 = 20.0;
    /// Default detection distance above `d_safe` \[m\].
    pub const DEFAULT_DETECTION_MARGIN: f64 = 0.05;

    /// Self-collision of `shapes` (the robot's, e.g. from
    /// [`collision_shapes`](crate::geometry::collision_shapes)) in `rows`
    /// rows, keeping `d_safe` \[m\] surface to surface; link pairs in
    /// `allowed` are never checked. Gain [`Self::DEFAULT_GAIN`], detection
    /// distance `d_safe + DEFAULT_DETECTION_MARGIN`, hard.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for `rows` of 0 or above
    /// [`MAX_COLLISION_ROWS`], a non-finite `d_safe`, a line or plane among
    /// the robot's shapes (use capsules, and planes as obstacles), or a
    /// shape its constructor would refuse; [`TaskError::Model`] for a
    /// frame of another model.
    pub fn self_collision(
        model: &Model,
        shapes: Vec<NamedShape>,
        allowed: &AllowedCollisions,
        rows: usize,
        d_safe: f64,
    ) -> Result<Self, TaskError> {
        Self::build(model, shapes, Vec::new(), allowed, true, rows, d_safe)
    }

    /// The robot's `shapes` against `obstacles` only (no self pairs), in
    /// `rows` rows keeping `d_safe` \[m\]. Obstacles may be any shape but a
    /// line, on any frame (the base frame for the world); an obstacle is
    /// not checked against shapes on its own body.
    ///
    /// # Errors
    /// As [`CollisionConstraint::self_collision`].
    pub fn obstacles(
        model: &Model,
        shapes: Vec<NamedShape>,
        obstacles: Vec<NamedShape>,
        rows: usize,
        d_safe: f64,
    ) -> Result<Self, TaskError> {
        let none = AllowedCollisions::new();
        Self::build(model, shapes, obstacles, &none, false, rows, d_safe)
    }

    /// Self-collision of `shapes` and each of them against `obstacles`, in
    /// one set of `rows` rows.
    ///
    /// # Errors
    /// As [`CollisionConstraint::self_collision`].
    pub fn self_and_obstacles(
        model: &Model,
        shapes: Vec<NamedShape>,
        obstacles: Vec<NamedShape>,
        allowed: &AllowedCollisions,
        rows: usize,
        d_safe: f64,
    ) -> Result<Self, TaskError> {
        Self::build(model, shapes, obstacles, allowed, true, rows, d_safe)
    }

    fn build(
        model: &Model,
        mut shapes: Vec<NamedShape>,
        obstacles: Vec<NamedShape>,
        allowed: &AllowedCollisions,
        self_collision: bool,
        rows: usize,
        d_safe: f64,
    ) -> Result<Self, TaskError> {
        if rows == 0 || rows > MAX_COLLISION_ROWS {
            return Err(TaskError::InvalidParameter {
                name: "collision rows",
                reason: "must be between 1 and MAX_COLLISION_ROWS",
            });
        }
        if !d_safe.is_finite() {
            return Err(TaskError::InvalidParameter {
                name: "safe distance",
                reason: "must be finite [m]",
            });
        }
        let robot = shapes.len();
        shapes.extend(obstacles);
        for (k, s) in shapes.iter_mut().enumerate() {
            let line = matches!(s.shape, Shape::Line { .. });
            let plane = matches!(s.shape, Shape::Plane { .. });
            if line || (plane && k < robot) {
                return Err(TaskError::InvalidParameter {
                    name: "collision shape",
                    reason: "lines have no collision volume, and planes are obstacles only",
                });
            }
            // Shapes built from the enum's fields skip the constructors.
            s.shape = s.shape.clone().checked()?;
        }
        let plain: Vec<Shape> = shapes.iter().map(|s| s.shape.clone()).collect();
        let filter = PairFilter::new(model, &plain, allowed)?;
        let rigid = plain
            .iter()
            .map(|s| s.is_rigid(model))
            .collect::<Result<Vec<_>, _>>()?;
        let n = shapes.len();
        let nv = model.nv();
        let mut pair_list = Vec::new();
        let listed = n * n.saturating_sub(1) / 2 <= LISTED_PAIRS;
        let mut out = Self {
            shapes,
            robot,
            self_collision,
            filter,
            rigid,
            rows,
            d_safe,
            detection: d_safe + Self::DEFAULT_DETECTION_MARGIN,
            gain: Self::DEFAULT_GAIN,
            kind: ConstraintKind::Hard,
            solid_bounds: plain.iter().map(Shape::bounding_box).collect(),
            spheres: vec![(Vector3::zeros(), 0.0); n],
            boxes: vec![None; n],
            order: (0..n as u32).collect(),
            start: vec![0.0; n],
            pair_list: Vec::new(),
            listed,
            best: Vec::with_capacity(rows),
            slots: vec![None; rows],
            previous: vec![None; rows],
            ja: vec![Vector3::zeros(); nv],
            jb: vec![Vector3::zeros(); nv],
            scratch: vec![Vector3::zeros(); nv],
            considered: 0,
            dropped: 0,
        };
        if listed {
            for a in 0..n {
                for b in a + 1..n {
                    if out.is_pair(a, b) {
                        pair_list.push((a as u32, b as u32));
                    }
                }
            }
            out.pair_list = pair_list;
        }
        Ok(out)
    }

    /// Sets the detection distance `d_i` \[m\]: pairs farther apart get no
    /// row.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] unless finite and `> d_safe`.
    pub fn with_detection_distance(mut self, detection: f64) -> Result<Self, TaskError> {
        if !(detection.is_finite() && detection > self.d_safe) {
            return Err(TaskError::InvalidParameter {
                name: "detection distance",
                reason: "must be finite and greater than the safe distance [m]",
            });
        }
        self.detection = detection;
        Ok(self)
    }

    /// Sets the damper gain `eta` \[1/s\].
    ///
    /// # Errors
    /// [`TaskError::InvalidGain`] unless finite and > 0.
    pub fn with_gain(mut self, gain: f64) -> Result<Self, TaskError> {
        self.gain = super::damper_gain(gain)?;
        Ok(self)
    }

    /// Makes the rows soft with slack weight `weight` \[1/(m/s)^2\].
    ///
    /// # Errors
    /// [`TaskError::InvalidWeight`] unless finite and > 0.
    pub fn soft(mut self, weight: f64) -> Result<Self, TaskError> {
        self.kind = ConstraintKind::soft(weight)?;
        Ok(self)
    }

    /// `d_safe` \[m\].
    pub fn safe_distance(&self) -> f64 {
        self.d_safe
    }

    /// `d_i` \[m\].
    pub fn detection_distance(&self) -> f64 {
        self.detection
    }

    /// The shapes: the robot's first, then the obstacles.
    pub fn shapes(&self) -> &[NamedShape] {
        &self.shapes
    }

    /// The pairs that hold a row after the last tick, in row order.
    pub fn pairs(&self) -> impl Iterator<Item = CollisionPair<'_>> {
        self.slots.iter().enumerate().filter_map(|(row, e)| {
            e.as_ref().map(|e| CollisionPair {
                row,
                a: &self.shapes[e.a as usize].name,
                b: &self.shapes[e.b as usize].name,
                separation: &e.sep,
            })
        })
    }

    /// The smallest distance among the pairs inside the detection distance
    /// at the last tick \[m\] (`None` when no pair was inside it).
    pub fn min_distance(&self) -> Option<f64> {
        self.slots
            .iter()
            .flatten()
            .map(|e| e.sep.distance)
            .min_by(f64::total_cmp)
    }

    /// Pairs whose exact distance was computed at the last tick (the rest
    /// were culled by their bounding spheres).
    pub fn considered(&self) -> usize {
        self.considered
    }

    /// At the last tick, an upper bound on the pairs inside the detection
    /// distance that got no row because `K` closer pairs took them all
    /// (pairs skipped on their bounding spheres once `K` closer ones were
    /// known count too): 0 means no pair was left out.
    pub fn dropped(&self) -> usize {
        self.dropped
    }

    /// Whether shapes `i < j` are a pair of this set. (Asked for every
    /// pair of the broadphase: inlined always, as the compiler's own choice
    /// moves with unrelated code.)
    #[inline(always)]
    fn is_pair(&self, i: usize, j: usize) -> bool {
        match (i < self.robot, j < self.robot) {
            (true, true) => self.self_collision && self.filter.self_pair(i, j),
            (true, false) | (false, true) => !self.filter.same_body(i, j),
            (false, false) => false,
        }
    }

    /// Broadphase and narrowphase: the `K` closest pairs inside `d_i` into
    /// `best`, sorted by distance.
    fn closest_pairs(&mut self, state: &KinematicState) -> Result<(), GeometryError> {
        for (k, s) in self.shapes.iter().enumerate() {
            // A solid's box and its sphere from one pose product.
            match &self.solid_bounds[k] {
                Some(b) => {
                    let pose = state.frame_pose(b.frame)? * b.offset;
                    self.spheres[k] = (pose.translation.vector, b.radius);
                    self.boxes[k] = Some((pose, b.half));
                }
                None => self.spheres[k] = s.shape.bounding_sphere(state)?,
            }
        }
        self.best.clear();
        self.considered = 0;
        self.dropped = 0;
        if self.listed {
            // Few shapes: every checked pair, listed once at construction.
            for p in 0..self.pair_list.len() {
                let (a, b) = self.pair_list[p];
                let (a, b) = (a as usize, b as usize);
                if !self.spheres_apart(a, b) {
                    self.consider(a, b, state)?;
                }
            }
            return Ok(());
        }
        // Sweep along the axis the centres spread most over (an arm's
        // links stack along z, a row of boxes along x).
        let (mut lo_c, mut hi_c) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for (c, r) in &self.spheres {
            if r.is_finite() {
                lo_c = lo_c.inf(c);
                hi_c = hi_c.sup(c);
            }
        }
        let axis = (hi_c - lo_c).iamax();
        // Insertion sort by the spheres' lower end along it (infinite
        // spheres first): linear when the order barely changed since the
        // last tick.
        for (slot, &i) in self.start.iter_mut().zip(&self.order) {
            let (c, r) = self.spheres[i as usize];
            *slot = c[axis] - r;
        }
        for k in 1..self.order.len() {
            let mut m = k;
            while m > 0 && self.start[m - 1] > self.start[m] {
                self.order.swap(m - 1, m);
                self.start.swap(m - 1, m);
                m -= 1;
            }
        }
        for k in 0..self.order.len() {
            let i = self.order[k] as usize;
            let (ci, ri) = self.spheres[i];
            let reach = ci[axis] + ri + self.detection;
            for m in k + 1..self.order.len() {
                if self.start[m] > reach {
                    break; // every later shape starts farther along the axis
                }
                let j = self.order[m] as usize;
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                if !self.spheres_apart(a, b) && self.is_pair(a, b) {
                    self.consider(a, b, state)?;
                }
            }
        }
        Ok(())
    }

    /// Whether the bounding spheres of shapes `a` and `b` are at least
    /// `d_i` apart (no square root: the test most pairs end at).
    #[inline]
    fn spheres_apart(&self, a: usize, b: usize) -> bool {
        let ((ca, ra), (cb, rb)) = (&self.spheres[a], &self.spheres[b]);
        let reach = ra + rb + self.detection;
        reach.is_finite() && (ca - cb).norm_squared() >= reach * reach
    }

    /// Shapes `a < b`, a checked pair: culled on a lower bound of their
    /// distance (the spheres', then each sphere against the other shape's
    /// box: a table's sphere holds the whole workspace, its box does not),
    /// else their exact distance, kept when inside `d_i`.
    #[inline(never)]
    fn consider(
        &mut self,
        a: usize,
        b: usize,
        state: &KinematicState,
    ) -> Result<(), GeometryError> {
        let ((ca, ra), (cb, rb)) = (self.spheres[a], self.spheres[b]);
        let mut bound = (ca - cb).norm() - ra - rb;
        if bound.is_finite() {
            if bound >= self.detection {
                return Ok(());
            }
            if let Some(bx) = &self.boxes[b] {
                bound = bound.max(sphere_to_box(&ca, ra, bx));
            }
            if let Some(bx) = &self.boxes[a] {
                bound = bound.max(sphere_to_box(&cb, rb, bx));
            }
            if bound >= self.detection {
                return Ok(());
            }
            if self.best.len() == self.rows
                && self.best.last().is_some_and(|w| bound >= w.sep.distance)
            {
                self.dropped += 1;
                return Ok(());
            }
        }
        self.considered += 1;
        let (sa, sb) = (&self.shapes[a].shape, &self.shapes[b].shape);
        let swapped = matches!(sa, Shape::Plane { .. });
        let sep = separation_between(sa, sb, swapped, None, state)?;
        if sep.distance < self.detection {
            self.insert(Entry {
                a: a as u32,
                b: b as u32,
                sep,
            });
        }
        Ok(())
    }

    /// Inserts into `best` (sorted, at most `rows`), counting what falls
    /// off.
    fn insert(&mut self, e: Entry) {
        if self.best.len() == self.rows {
            match self.best.last() {
                Some(w) if e.sep.distance < w.sep.distance => {
                    self.best.pop();
                    self.dropped += 1;
                }
                _ => {
                    self.dropped += 1;
                    return;
                }
            }
        }
        let at = self
            .best
            .partition_point(|x| x.sep.distance <= e.sep.distance);
        self.best.insert(at, e); // within capacity: no allocation
    }

    /// Rows for `best`: a pair keeps the row it had, new pairs take free
    /// rows.
    fn assign_rows(&mut self) {
        for s in self.slots.iter_mut() {
            *s = None;
        }
        let mut placed = 0usize;
        for e in &self.best {
            if let Some(row) = self.previous.iter().position(|p| *p == Some((e.a, e.b))) {
                self.slots[row] = Some(*e);
                placed += 1;
            }
        }
        if placed < self.best.len() {
            for e in &self.best {
                if self.previous.contains(&Some((e.a, e.b))) {
                    continue;
                }
                if let Some(free) = self.slots.iter().position(Option::is_none) {
                    self.slots[free] = Some(*e);
                }
            }
        }
        for (p, s) in self.previous.iter_mut().zip(&self.slots) {
            *p = s.map(|e| (e.a, e.b));
        }
    }
}

/// The distance from a sphere to a box (pose, half edges), negative
/// inside: a lower bound on the distance of anything in the sphere to
/// anything in the box.
fn sphere_to_box(c: &Vector3<f64>, r: f64, (pose, half): &(Isometry3<f64>, Vector3<f64>)) -> f64 {
    let local = pose
        .inverse_transform_point(&nalgebra::Point3::from(*c))
        .coords;
    let outside = (local.abs() - half).sup(&Vector3::zeros());
    outside.norm() - r
}

impl Constraint for CollisionConstraint {
    fn dim(&self) -> usize {
        self.rows
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        for s in &self.shapes {
            for f in s.shape.frames() {
                model.frame_name(f)?;
            }
        }
        let nv = model.nv();
        self.ja = vec![Vector3::zeros(); nv];
        self.jb = vec![Vector3::zeros(); nv];
        self.scratch = vec![Vector3::zeros(); nv];
        Ok(())
    }

    fn evaluate(
        &mut self,
        context: &ConstraintContext<'_>,
        mut rows: ConstraintRows<'_>,
    ) -> Result<(), TaskError> {
        let state = context.state;
        crate::tasks::check_scratch("collision scratch (prepare)", state.dof(), self.ja.len())?;
        self.closest_pairs(state)?;
        self.assign_rows();
        let rate = self.gain.min(1.0 / context.dt);
        for row in 0..self.rows {
            let Some(e) = self.slots[row] else {
                continue; // no coefficients, infinite bounds
            };
            let (a, b) = (e.a as usize, e.b as usize);
            let sep = &e.sep;
            let mut scratch = JacobianScratch {
                ja: &mut self.ja,
                jb: &mut self.jb,
                other: &mut self.scratch,
            };
            distance_jacobian(
                state,
                [
                    (&self.shapes[a].shape, self.rigid[a]),
                    (&self.shapes[b].shape, self.rigid[b]),
                ],
                sep,
                &mut scratch,
                |j, v| rows.a[(row, j)] = v,
            )?;
            rows.lower[row] = -rate * (sep.distance - self.d_safe);
        }
        Ok(())
    }

    fn kind(&self) -> ConstraintKind {
        self.kind
    }

    fn name(&self) -> &str {
        "collision"
    }
}
