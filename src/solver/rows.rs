// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The constraint stack: every constraint row of the hierarchy, stacked in
//! level order, with its bounds this tick, the bounds kept after a level
//! used slack, and the row values at the current `qdot`.

use faer::MatMut;

use super::SolveError;
use super::builder::LevelSpec;
use super::info::{ItemKind, LevelFailure};
use super::kernels::{WIDE_MIN_FLOPS, abs_sum, dot, norm2, wide_if, zero};
use crate::constraints::{ConstraintContext, ConstraintKind, ConstraintRows, writes_identity_rows};

/// One constraint row of the hierarchy.
#[derive(Debug, Clone, Copy)]
pub(super) struct RowInfo {
    /// Level that introduces the row.
    pub(super) level: usize,
    /// Slack weight for soft rows.
    pub(super) soft: Option<f64>,
    /// For rows of a plain joint-bound constraint (`A = I`): the joint.
    pub(super) joint: Option<usize>,
    /// For hard joint-bound rows: their precedence (0 wins; see
    /// [`JointBounds`](crate::constraints::JointBounds)).
    pub(super) precedence: Option<u8>,
    /// The constraint (index in its level) and the row within it.
    pub(super) constraint: usize,
    pub(super) offset: usize,
}

/// Which rows of a level's QP get a slack, in the order a level tries
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    /// None: soft rows are tried as hard rows first.
    Hard,
    /// The soft rows introduced at this level.
    Soft,
    /// After an infeasible solve: every row introduced at this level but the
    /// hard joint bounds (they are consistent among themselves after
    /// clipping, and the physical limits give way last).
    Elastic,
    /// Still infeasible (the level's joint bounds conflict with what the
    /// levels above fixed): every row introduced at this level.
    ElasticAll,
}

impl Mode {
    /// Every mode, in slot order.
    pub(super) const ALL: [Mode; 4] = [Mode::Hard, Mode::Soft, Mode::Elastic, Mode::ElasticAll];

    /// Whether a row introduced at the level gets a slack in this mode.
    #[inline]
    pub(super) fn has_slack(self, row: &RowInfo) -> bool {
        match self {
            Mode::Hard => false,
            Mode::Soft => row.soft.is_some(),
            Mode::Elastic => row.soft.is_some() || row.joint.is_none(),
            Mode::ElasticAll => true,
        }
    }

    /// The backend slot of this mode at level `k`.
    pub(super) fn slot(self, k: usize) -> usize {
        4 * k + self as usize
    }
}

/// Every constraint row of the hierarchy, in order of level, then
/// constraint, then row.
#[derive(Debug)]
pub(super) struct ConstraintStack {
    n: usize,
    pub(super) info: Vec<RowInfo>,
    /// Per level, per constraint: its first row and its row count.
    ranges: Vec<Vec<(usize, usize)>>,
    /// Per level: the rows introduced at or above it (the first `active[k]`
    /// rows), those introduced at it, and the slacks each mode gives it.
    pub(super) active: Vec<usize>,
    pub(super) own: Vec<usize>,
    pub(super) slacks: Vec<[usize; 4]>,
    /// Per level: its hard joint-bound rows, by precedence (see
    /// [`Self::clip_joint_bounds`]; none when they all come from one
    /// constraint); and how many were clipped this tick.
    clip_order: Vec<Vec<usize>>,
    any_hard_joint_bounds: bool,
    /// The plain joint-bound rows of each joint, in increasing order: those
    /// of joint `j` are `joint_rows[joint_start[j]..joint_start[j + 1]]`.
    joint_start: Vec<usize>,
    joint_rows: Vec<usize>,
    /// Per level: whether every row active at it is a plain joint bound;
    /// and per row, its joint (0 for other rows).
    joint_only: Vec<bool>,
    row_joint: Vec<usize>,
    pub(super) clipped: Vec<usize>,
    clip_lo: Vec<f64>,
    clip_hi: Vec<f64>,
    /// Where each constraint writes its rows: the block of rows
    /// `row..row + dim` is `blocks[row * n..(row + dim) * n]`, column-major
    /// with stride `dim`, so that a block is one contiguous pass. A
    /// joint-bound block is all zeros between ticks (its check zeroes the
    /// diagonal it verified; a failed or inert block is zeroed whole),
    /// except a built-in joint limit's (`trusted`), which holds its identity.
    blocks: Vec<f64>,
    /// Per level, whether each constraint is one of the crate's joint
    /// limits ([`writes_identity_rows`]): rows known to be the identity,
    /// never read back.
    trusted: Vec<Vec<bool>>,
    /// This tick's bounds (after clipping).
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    /// The bounds with the slack of the levels solved so far kept.
    pub(super) relax_lo: Vec<f64>,
    pub(super) relax_hi: Vec<f64>,
    /// The coefficients of the rows that are not plain joint bounds, copied
    /// row-major (`c_rows[r * n..(r + 1) * n]` is row `r`; joint-bound rows
    /// are `e_i^T` and are never stored).
    c_rows: Vec<f64>,
    /// Per row: `||C_r||^2` (this tick), `C_r qdot` at the current `qdot`,
    /// and the values before the current level's step.
    pub(super) c2: Vec<f64>,
    pub(super) val: Vec<f64>,
    before: Vec<f64>,
    /// Per level, whether each constraint is switched on
    /// ([`Hqp::set_constraint_enabled`](super::Hqp::set_constraint_enabled)):
    /// an off constraint is not evaluated and its rows constrain nothing.
    pub(super) enabled: Vec<Vec<bool>>,
}

/// Per level of `levels` levels: whether every row introduced at or above
/// it (`info` is in level order) is a plain joint bound.
fn joint_bounds_only(info: &[RowInfo], levels: usize) -> Vec<bool> {
    (0..levels)
        .map(|k| {
            info.iter()
                .take_while(|r| r.level <= k)
                .all(|r| r.joint.is_some())
        })
        .collect()
}

impl ConstraintStack {
    pub(super) fn new(n: usize, levels: &[LevelSpec]) -> Self {
        let mut info = Vec::new();
        let mut ranges = Vec::with_capacity(levels.len());
        let mut trusted = Vec::with_capacity(levels.len());
        for (k, level) in levels.iter().enumerate() {
            let mut level_ranges = Vec::with_capacity(level.constraints.len());
            let mut level_trusted = Vec::with_capacity(level.constraints.len());
            for (index, c) in level.constraints.iter().enumerate() {
                let soft = match c.kind() {
                    ConstraintKind::Hard => None,
                    ConstraintKind::Soft { weight } => Some(weight),
                };
                let bounds = c.joint_bounds().filter(|_| c.dim() == n);
                level_ranges.push((info.len(), c.dim()));
                level_trusted.push(bounds.is_some() && writes_identity_rows(c.as_ref()));
                info.extend((0..c.dim()).map(|i| RowInfo {
                    level: k,
                    soft,
                    joint: bounds.map(|_| i),
                    precedence: bounds.filter(|_| soft.is_none()).map(|b| b.precedence()),
                    constraint: index,
                    offset: i,
                }));
            }
            ranges.push(level_ranges);
            trusted.push(level_trusted);
        }
        let total = info.len();
        let count = |k: usize, keep: &dyn Fn(&RowInfo) -> bool| {
            info.iter().filter(|r| r.level == k && keep(r)).count()
        };
        let levels_n = levels.len();
        let active = (0..levels_n)
            .map(|k| info.iter().filter(|r| r.level <= k).count())
            .collect();
        let own = (0..levels_n).map(|k| count(k, &|_| true)).collect();
        let slacks = (0..levels_n)
            .map(|k| Mode::ALL.map(|mode| count(k, &|r| mode.has_slack(r))))
            .collect();
        let clip_order: Vec<Vec<usize>> = (0..levels_n)
            .map(|k| {
                let mut rows: Vec<usize> = (0..total)
                    .filter(|&r| info[r].level == k && info[r].precedence.is_some())
                    .collect();
                rows.sort_by_key(|&r| info[r].precedence);
                // One constraint's rows cannot conflict with each other.
                let first = rows.first().map(|&r| info[r].constraint);
                if rows.iter().all(|&r| Some(info[r].constraint) == first) {
                    rows.clear();
                }
                rows
            })
            .collect();
        let any_hard_joint_bounds = clip_order.iter().any(|rows| !rows.is_empty());
        // (A counting sort: the rows of each joint stay in order.)
        let mut joint_start = vec![0; n + 1];
        for j in info.iter().filter_map(|r| r.joint) {
            joint_start[j + 1] += 1;
        }
        for j in 0..n {
            joint_start[j + 1] += joint_start[j];
        }
        let joint_only = joint_bounds_only(&info, levels_n);
        let row_joint = info.iter().map(|r| r.joint.unwrap_or(0)).collect();
        let mut joint_rows = vec![0; joint_start[n]];
        let mut next = joint_start.clone();
        for (r, j) in info
            .iter()
            .enumerate()
            .filter_map(|(r, i)| Some((r, i.joint?)))
        {
            joint_rows[next[j]] = r;
            next[j] += 1;
        }
        let enabled = ranges.iter().map(|r| vec![true; r.len()]).collect();
        Self {
            enabled,
            trusted,
            n,
            info,
            ranges,
            active,
            own,
            slacks,
            clip_order,
            any_hard_joint_bounds,
            joint_start,
            joint_rows,
            joint_only,
            row_joint,
            clipped: vec![0; levels_n],
            clip_lo: vec![f64::NEG_INFINITY; n],
            clip_hi: vec![f64::INFINITY; n],
            blocks: vec![0.0; total * n],
            lo: vec![0.0; total],
            hi: vec![0.0; total],
            relax_lo: vec![0.0; total],
            relax_hi: vec![0.0; total],
            c_rows: vec![0.0; total * n],
            c2: vec![0.0; total],
            val: vec![0.0; total],
            before: vec![0.0; total],
        }
    }

    /// Number of rows.
    pub(super) fn len(&self) -> usize {
        self.info.len()
    }

    /// Evaluates every constraint into the stack. A constraint that fails
    /// (an error, or invalid rows) marks its level in `failures` (the first
    /// failure of a level wins) and its rows are left inert (no
    /// coefficients, infinite bounds).
    ///
    /// # Errors
    /// [`SolveError::ShapeChanged`] for a constraint whose row count changed.
    pub(super) fn evaluate(
        &mut self,
        levels: &mut [LevelSpec],
        context: &ConstraintContext<'_>,
        failures: &mut [Option<LevelFailure>],
    ) -> Result<(), SolveError> {
        let n = self.n;
        for (k, level) in levels.iter_mut().enumerate() {
            for (index, c) in level.constraints.iter_mut().enumerate() {
                let (row, dim) = self.ranges[k][index];
                let actual = c.dim();
                if actual != dim {
                    return Err(SolveError::ShapeChanged {
                        level: k,
                        item: ItemKind::Constraint,
                        index,
                        expected: dim,
                        actual,
                    });
                }
                if dim == 0 {
                    continue;
                }
                if !self.enabled[k][index] {
                    self.make_inert(row, dim);
                    continue;
                }
                let block = &mut self.blocks[row * n..(row + dim) * n];
                let trusted = self.trusted[k][index];
                if self.info[row].joint.is_none() {
                    zero(block);
                }
                let a = MatMut::from_column_major_slice_mut(block, dim, n);
                let lower = &mut self.lo[row..row + dim];
                let upper = &mut self.hi[row..row + dim];
                lower.fill(f64::NEG_INFINITY);
                upper.fill(f64::INFINITY);
                let failure = match c.evaluate(context, ConstraintRows { a, lower, upper }) {
                    Err(cause) => Some(LevelFailure::Constraint { index, cause }),
                    Ok(()) if self.check_rows(row, dim, trusted) => None,
                    Ok(()) => Some(LevelFailure::InvalidConstraintRows { index }),
                };
                if let Some(failure) = failure {
                    failures[k].get_or_insert(failure);
                    self.make_inert(row, dim);
                }
            }
        }
        Ok(())
    }

    /// One pass over freshly written rows: all finite (`||C_r||^2` too),
    /// and the row-major copy of general rows, or the exact check of joint
    /// bounds ([`Self::check_joint_rows`]); then the bounds (no NaN,
    /// `lower <= upper`). (A constraint's rows are all plain joint bounds or
    /// none.) The rows of a `trusted` constraint (a built-in joint limit)
    /// are the identity as written: only its bounds are read.
    fn check_rows(&mut self, row: usize, dim: usize, trusted: bool) -> bool {
        let n = self.n;
        if self.info[row].joint.is_some() {
            // `||C_r||^2 = 1` for each row of the identity.
            self.c2[row..row + dim].fill(1.0);
            return (trusted || self.check_joint_rows(row, dim)) && self.check_bounds(row, dim);
        }
        let c2 = &mut self.c2[row..row + dim];
        c2.fill(0.0);
        // Row by row in the order of the columns, vectorised across the
        // rows (the same sums either way).
        let block = &self.blocks[row * n..(row + dim) * n];
        wide_if(
            dim * n >= WIDE_MIN_FLOPS,
            #[inline(always)]
            || {
                for col in block.chunks_exact(dim) {
                    for (&v, s) in col.iter().zip(c2.iter_mut()) {
                        *s += v * v;
                    }
                }
            },
        );
        for (j, col) in block.chunks_exact(dim).enumerate() {
            for (i, &v) in col.iter().enumerate() {
                self.c_rows[(row + i) * n + j] = v;
            }
        }
        // A non-finite coefficient makes its row's `||C_r||^2` non-finite
        // (a sum of squares cannot cancel it), and `||C_r||` must be finite
        // anyway: the tolerances scale with it.
        let finite_rows = self.c2[row..row + dim].iter().all(|v| v.is_finite());
        finite_rows && self.check_bounds(row, dim)
    }

    /// A constraint that says its rows are joint bounds
    /// ([`Constraint::joint_bounds`](crate::constraints::Constraint::joint_bounds))
    /// is solved as bounds on `qdot_i`: its rows must be `e_i^T`, a unit
    /// diagonal and nothing else (exactly: an entry off the diagonal of
    /// `1e-300` fails; a signed zero is a zero).
    /// The block is contiguous: its diagonal is read and zeroed, then one
    /// sum of the magnitudes of the whole block is zero only if every
    /// other entry is (a NaN makes it NaN). The block is left all zeros,
    /// as the next tick's constraint expects it.
    fn check_joint_rows(&mut self, row: usize, dim: usize) -> bool {
        debug_assert_eq!(dim, self.n, "joint bounds have a row per joint");
        let n = self.n;
        let block = &mut self.blocks[row * n..(row + dim) * n];
        let mut ok = true;
        for i in 0..dim {
            ok &= std::mem::replace(&mut block[i * (dim + 1)], 0.0) == 1.0;
        }
        ok && wide_if(
            dim * dim >= WIDE_MIN_FLOPS,
            #[inline(always)]
            || abs_sum(block) == 0.0,
        )
    }

    /// The bounds of freshly written rows: no NaN, `lower <= upper`.
    fn check_bounds(&self, row: usize, dim: usize) -> bool {
        let (lo, hi) = (&self.lo[row..row + dim], &self.hi[row..row + dim]);
        // (`<=` is false when either side is not a number.)
        lo.iter().zip(hi).all(|(l, h)| l <= h)
    }

    /// Rows that constrain nothing: no coefficients, infinite bounds.
    fn make_inert(&mut self, row: usize, dim: usize) {
        let n = self.n;
        zero(&mut self.blocks[row * n..(row + dim) * n]);
        self.c_rows[row * n..(row + dim) * n].fill(0.0);
        self.c2[row..row + dim].fill(0.0);
        self.lo[row..row + dim].fill(f64::NEG_INFINITY);
        self.hi[row..row + dim].fill(f64::INFINITY);
    }

    /// Resolves conflicts between the hard joint bounds of each level: per
    /// joint, in order of precedence, each row's interval is intersected
    /// with those before it; a row whose interval misses that intersection
    /// is clipped to its nearest end (both bounds clamped into it, an
    /// equality there). Rows that meet the intersection are left exactly as
    /// the constraint wrote them. Counts the clipped rows per level.
    pub(super) fn clip_joint_bounds(&mut self) {
        if !self.any_hard_joint_bounds {
            return;
        }
        for k in 0..self.clip_order.len() {
            self.clipped[k] = 0;
            if self.clip_order[k].is_empty() {
                continue;
            }
            self.clip_lo.fill(f64::NEG_INFINITY);
            self.clip_hi.fill(f64::INFINITY);
            for &r in &self.clip_order[k] {
                let Some(i) = self.info[r].joint else {
                    continue;
                };
                let (l, u) = (self.clip_lo[i], self.clip_hi[i]);
                if self.hi[r] < l || self.lo[r] > u {
                    self.lo[r] = self.lo[r].max(l).min(u);
                    self.hi[r] = self.hi[r].max(l).min(u);
                    self.clipped[k] += 1;
                }
                self.clip_lo[i] = l.max(self.lo[r]);
                self.clip_hi[i] = u.min(self.hi[r]);
            }
        }
    }

    /// Start of the cascade: `qdot = 0`, no slack kept yet.
    pub(super) fn begin_cascade(&mut self) {
        self.val.fill(0.0);
        self.relax_lo.copy_from_slice(&self.lo);
        self.relax_hi.copy_from_slice(&self.hi);
    }

    /// The joints of the rows active at level `k`, when every one of them is
    /// a plain joint bound (`C_r = e_j^T`).
    #[inline]
    pub(super) fn active_joints(&self, k: usize) -> Option<&[usize]> {
        self.joint_only[k].then(|| &self.row_joint[..self.active[k]])
    }

    /// The plain joint-bound rows of joint `j` (`C_r = e_j^T`), in
    /// increasing order.
    #[inline]
    pub(super) fn rows_of_joint(&self, j: usize) -> &[usize] {
        &self.joint_rows[self.joint_start[j]..self.joint_start[j + 1]]
    }

    /// The joint of row `r` when it is a plain bound on it (`C_r = e_i^T`).
    #[inline(always)]
    pub(super) fn joint_of(&self, r: usize) -> Option<usize> {
        self.info[r].joint
    }

    /// `C_r v` for row `r`: `v_i` for a plain bound on joint `i`, else the
    /// row's coefficients times `v`.
    #[inline(always)]
    pub(super) fn row_times(&self, r: usize, v: &[f64]) -> f64 {
        match self.joint_of(r) {
            Some(i) => v[i],
            // A row without coefficients (a distance row beyond its
            // influence, a collision set's free row) is 0 for any finite
            // `v` (a non-finite solution is caught at the end of the
            // solve): no dot product for it.
            None if self.c2[r] == 0.0 => 0.0,
            None => dot(&self.c_rows[r * self.n..(r + 1) * self.n], v),
        }
    }

    /// `val = C qdot` for every row, keeping the previous values for
    /// [`Self::find_violated`].
    #[inline]
    pub(super) fn update_values(&mut self, qdot: &[f64]) {
        std::mem::swap(&mut self.val, &mut self.before);
        if self.joint_only.last() == Some(&true) {
            // Joint bounds only (a whole-body hierarchy's limits): gathered.
            for (v, &j) in self.val.iter_mut().zip(&self.row_joint) {
                *v = qdot[j];
            }
            return;
        }
        for r in 0..self.info.len() {
            self.val[r] = self.row_times(r, qdot);
        }
    }

    /// Swaps the values with those before the last
    /// [`Self::update_values`] (twice: as they were).
    pub(super) fn swap_values(&mut self) {
        std::mem::swap(&mut self.val, &mut self.before);
    }

    /// Goes back to the values before the last [`Self::update_values`].
    pub(super) fn restore_values(&mut self) {
        self.val.copy_from_slice(&self.before);
    }

    /// The bounds row `r` has at level `k` on `C_r qdot`: its relaxed
    /// bounds, widened to include the current value for rows inherited from
    /// a higher level (they hold there up to rounding).
    #[inline]
    pub(super) fn level_bounds(&self, k: usize, r: usize) -> (f64, f64) {
        widen_inherited(
            self.relax_lo[r],
            self.relax_hi[r],
            self.val[r],
            self.info[r].level < k,
        )
    }

    /// Whether row `r` is an equality at level `k`.
    #[inline]
    pub(super) fn is_equality(&self, k: usize, r: usize) -> bool {
        let (lo, hi) = self.level_bounds(k, r);
        lo == hi
    }

    /// Whether row value `v` of row `r` sits at one of its (relaxed) bounds.
    #[inline]
    pub(super) fn at_bound(&self, r: usize, v: f64, tol: f64) -> bool {
        let lo = self.relax_lo[r];
        self.at_upper_bound(r, v, tol) || v <= lo + tol * (1.0 + lo.abs())
    }

    /// Whether row value `v` of row `r` sits at its (relaxed) upper bound.
    #[inline]
    pub(super) fn at_upper_bound(&self, r: usize, v: f64, tol: f64) -> bool {
        let hi = self.relax_hi[r];
        v >= hi - tol * (1.0 + hi.abs())
    }

    /// Keeps the values the rows introduced at level `k` have now as their
    /// bounds for the levels below, where they are violated (the rows that
    /// got a slack in `mode`, or all of them with `None`); returns the
    /// largest violation.
    pub(super) fn keep_violation(&mut self, k: usize, mode: Option<Mode>) -> f64 {
        let mut worst: f64 = 0.0;
        for r in 0..self.info.len() {
            let info = self.info[r];
            if info.level != k || mode.is_some_and(|m| !m.has_slack(&info)) {
                continue;
            }
            let v = self.val[r];
            worst = worst.max(v - self.hi[r]).max(self.lo[r] - v);
            self.relax_lo[r] = self.lo[r].min(v);
            self.relax_hi[r] = self.hi[r].max(v);
        }
        worst
    }

    /// After level `k` (solved in `mode`) moved `qdot`: the first row that
    /// must hold and misses its kept bounds by more than the tolerance, with
    /// the amount. Rows that must hold: every row introduced above `k` and
    /// the rows of `k` without a slack in `mode`, the soft ones excepted.
    /// The tolerance is `tol * (1 + |bound|)` for the bound that is missed,
    /// plus `tol * ||C_r|| ||qdot||` for a general row. A row inherited from a level above may stay as far
    /// out as it was before this level's step, but no further, so misses
    /// within the tolerance do not add up over the levels. A NaN value
    /// misses.
    pub(super) fn find_violated(
        &self,
        k: usize,
        mode: Mode,
        qdot: &[f64],
        tol: f64,
    ) -> Option<(usize, f64)> {
        let rows = self.active[k];
        let kept = self.relax_lo[..rows].iter().zip(&self.relax_hi[..rows]);
        for (r, (&v, (&lo, &hi))) in self.val[..rows].iter().zip(kept).enumerate() {
            // Most rows hold their kept bounds outright.
            if v >= lo && v <= hi {
                continue;
            }
            let info = self.info[r];
            let own = info.level == k;
            if own && (info.soft.is_some() || mode.has_slack(&info)) {
                continue;
            }
            // f64::max drops a NaN operand: a NaN value must miss.
            if v.is_nan() {
                return Some((r, f64::NAN));
            }
            // Relative to the bound that is missed (v is finite here, and
            // outside [lo, hi], so that bound is finite).
            let bound = if v < lo { lo } else { hi };
            let mut scale = 1.0 + bound.abs();
            if info.joint.is_none() {
                scale += self.c2[r].sqrt() * norm2(qdot);
            }
            let t = tol * scale;
            let (lo_ok, hi_ok) = if own {
                (lo - t, hi + t)
            } else {
                ((lo - t).min(self.before[r]), (hi + t).max(self.before[r]))
            };
            if v < lo_ok || v > hi_ok {
                return Some((r, (lo - v).max(v - hi)));
            }
        }
        None
    }
}

/// Bounds `[lo, hi]` of a row whose value is `now`, widened to include
/// `now` for a row inherited from a higher level.
#[inline]
pub(super) fn widen_inherited(lo: f64, hi: f64, now: f64, inherited: bool) -> (f64, f64) {
    if inherited {
        (lo.min(now), hi.max(now))
    } else {
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::JointBounds;
    use crate::model::KinematicState;
    use crate::solver::test_support::ConstantRows;

    fn stack(constraints: Vec<ConstantRows>) -> (ConstraintStack, Vec<LevelSpec>) {
        let mut level = LevelSpec::default();
        for c in constraints {
            level.constraints.push(Box::new(c));
        }
        let levels = vec![level];
        (ConstraintStack::new(2, &levels), levels)
    }

    fn evaluated(constraints: Vec<ConstantRows>) -> ConstraintStack {
        let (mut s, mut levels) = stack(constraints);
        let model = std::sync::Arc::new(crate::solver::test_support::serial_chain(2));
        let state = KinematicState::new(model);
        let context = ConstraintContext {
            state: &state,
            dt: 0.01,
            previous_qdot: &[0.0, 0.0],
        };
        let mut failures = [None];
        s.evaluate(&mut levels, &context, &mut failures).unwrap();
        assert_eq!(failures, [None]);
        s
    }

    /// Joint 0 is 0.5 rad past its upper limit at dt = 0.01 (position
    /// bounds [-150, -50] rad/s), joint 1 is inside; velocity box 2 rad/s.
    fn outside_the_limits(position: ConstraintKind) -> ConstraintStack {
        let mut s = evaluated(vec![
            ConstantRows::joint_box(
                vec![-150.0, -10.0],
                vec![-50.0, 10.0],
                position,
                JointBounds::Position,
            ),
            ConstantRows::joint_box(
                vec![-2.0, -2.0],
                vec![2.0, 2.0],
                ConstraintKind::Hard,
                JointBounds::Velocity,
            ),
        ]);
        s.clip_joint_bounds();
        s
    }

    #[test]
    fn conflicting_position_bounds_are_clipped_into_the_velocity_box() {
        let s = outside_the_limits(ConstraintKind::Hard);
        assert_eq!(s.clipped, [1]);
        // Clipped to the nearest end of the velocity box: back at -2 rad/s.
        assert_eq!((s.lo[0], s.hi[0]), (-2.0, -2.0));
        // Joint 1 is left exactly as written.
        assert_eq!((s.lo[1], s.hi[1]), (-10.0, 10.0));
        assert_eq!((s.lo[2], s.hi[2]), (-2.0, 2.0));
    }

    #[test]
    fn soft_rows_are_never_clipped() {
        let s = outside_the_limits(ConstraintKind::Soft { weight: 1.0 });
        assert_eq!(s.clipped, [0]);
        assert_eq!((s.lo[0], s.hi[0]), (-150.0, -50.0));
    }

    #[test]
    fn violations_are_found_at_the_tolerance_that_does_not_grow_with_the_step() {
        let mut s = evaluated(vec![ConstantRows::joint_box(
            vec![-3.0, -3.0],
            vec![3.0, 3.0],
            ConstraintKind::Hard,
            JointBounds::Velocity,
        )]);
        s.begin_cascade();
        s.update_values(&[3.0 * (1.0 + 1e-10), 0.0]);
        // A joint row's tolerance does not grow with `||qdot||`.
        let huge = [1e20, 0.0];
        assert_eq!(s.find_violated(0, Mode::Hard, &huge, 1e-9), None);
        s.update_values(&[3.0 * 1.32, 0.0]);
        let (row, violation) = s.find_violated(0, Mode::Hard, &huge, 1e-9).unwrap();
        assert_eq!(row, 0);
        assert!((violation - 0.96).abs() < 1e-12);
        s.update_values(&[0.0, f64::NAN]);
        let (row, violation) = s
            .find_violated(0, Mode::Hard, &[0.0, f64::NAN], 1e-9)
            .unwrap();
        assert_eq!(row, 1);
        assert!(violation.is_nan());
    }

    #[test]
    fn a_constraint_with_zero_rows_is_inert() {
        let s = evaluated(vec![ConstantRows::joint_box(
            vec![],
            vec![],
            ConstraintKind::Hard,
            JointBounds::Other,
        )]);
        assert_eq!(s.len(), 0);
    }

    /// Each joint's index lists exactly its plain joint-bound rows, in
    /// order; a level sees only joint rows exactly when every row active at
    /// it is one.
    #[test]
    fn each_joints_bound_rows_are_indexed_in_order() {
        use crate::solver::test_support::Lcg;
        let boxed = |kind| {
            ConstantRows::joint_box(vec![-1.0, -1.0], vec![1.0, 1.0], ConstraintKind::Hard, kind)
        };
        let mut levels = vec![
            LevelSpec::default(),
            LevelSpec::default(),
            LevelSpec::default(),
        ];
        levels[0]
            .constraints
            .push(Box::new(boxed(JointBounds::Position)));
        levels[0]
            .constraints
            .push(Box::new(boxed(JointBounds::Velocity)));
        levels[1]
            .constraints
            .push(Box::new(ConstantRows::random_general(&mut Lcg(3), 3, 2)));
        levels[2]
            .constraints
            .push(Box::new(boxed(JointBounds::Velocity)));
        let s = ConstraintStack::new(2, &levels);
        for j in 0..2 {
            let expected: Vec<usize> = (0..s.len())
                .filter(|&r| s.info[r].joint == Some(j))
                .collect();
            assert_eq!(s.rows_of_joint(j), expected, "joint {j}");
            assert_eq!(expected.len(), 3, "joint {j}");
            for &r in &expected {
                assert_eq!(s.joint_of(r), Some(j));
            }
        }
        assert_eq!(s.active_joints(0), Some(&[0, 1, 0, 1][..]));
        assert_eq!(s.active_joints(1), None);
        assert_eq!(s.active_joints(2), None);
    }
}
