// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! The active-set shortcut: a level's QP solved from a guessed working set
//! by its KKT conditions, without the QP backend.
//!
//! The level's QP (hard mode) is strictly convex, so a point that satisfies
//! its KKT conditions is its optimum. The working sets tried, in order: the
//! level's set of the previous tick, its set of the tick before, the
//! empty one (the unconstrained minimiser), and, on a level with many free
//! directions below one that ended at a vertex, a primal active-set descent
//! from that vertex ([`Shortcut::descend`]); see [`Shortcut::solve`]. For a
//! working set, the equality-constrained
//! minimiser and its multipliers come from the level's small factorisation
//! and the set's Schur complement ([`SetFactor`], updated row by row); they
//! are accepted when every multiplier has the right sign, the set's rows sit
//! at their bounds to rounding ([`WORKING_ROW_TOL`]) and every other row
//! holds (inherited rows no worse than they are) to the dense QP's
//! feasibility tolerance, as the QP itself would accept it. Whatever the
//! guess, only that check accepts it: a guess costs time, never accuracy.
//! A whole-body level whose shortcut fails on consecutive tries goes to
//! the backend directly for 1, then 2, 4 and at most 8 ticks after each
//! failure from the second on, until a shortcut succeeds again
//! ([`Shortcut::paused`]): below a relay oscillation, the remembered sets
//! fail on most ticks, and trying them costs about half a QP.

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::freeze::{Blocking, FrozenRows};
use super::kernels::{
    WIDE_MIN_N, axpy, cholesky, cholesky_solve, dot, householder_complement, householder_qr, norm2,
    wide, wide_if,
};
use super::nullspace::Nullspace;
use super::rows::ConstraintStack;
use super::task_stack::LevelTasks;
use super::working_set::SetFactor;

/// A Cholesky pivot must exceed this times its diagonal entry.
const PIVOT_TOL: f64 = 4.0 * f64::EPSILON;

/// From this many multiply-adds on, the level's Gram matrix is formed by
/// faer's vectorised matmul (whole-body levels); below it, by the scalar
/// loops, whose call costs less (arm-sized levels, unchanged to the bit).
const GEMM_MIN_FLOPS: usize = 4096;

/// From this many multiply-adds on, on a whole-body level (of
/// [`WIDE_MIN_N`] free directions or more), the Gram matrix is formed by
/// faer's matmul too.
const GEMM_WIDE_MIN_FLOPS: usize = 512;

/// Whether a Gram matrix of `flops` multiply-adds on a level of `free` free
/// directions is formed by faer's matmul ([`GEMM_MIN_FLOPS`],
/// [`GEMM_WIDE_MIN_FLOPS`]).
#[inline]
fn use_gemm(flops: usize, free: usize) -> bool {
    flops >= GEMM_MIN_FLOPS || (free >= WIDE_MIN_N && flops >= GEMM_WIDE_MIN_FLOPS)
}

/// From this many multiply-adds on (`w^2 free` for a set of `w` rows), a
/// remembered working set is factorised all at once
/// ([`Shortcut::stage_rows`]) rather than row by row.
const BATCH_MIN_FLOPS: usize = 4096;

/// From this many free directions on, a level may descend from the vertex
/// of the level above ([`Shortcut::try_descent`]). A smaller level's
/// remembered sets and QP cost less than a descent (and an arm's levels
/// keep their answers to the bit).
const DESCENT_MIN_FREE: usize = super::kernels::WIDE_MIN_N;

/// Steps of a descent ([`Shortcut::descend`]) before the level goes to the
/// QP backend.
const DESCENT_STEPS: usize = 24;

/// The longest pause of a level's shortcut after failures
/// ([`Shortcut::paused`]), in ticks.
const PAUSE_MAX: u16 = 8;

/// An accepted set's minimiser is refined ([`Shortcut::refine_stationarity`])
/// when the estimated relative error of its solve,
/// `eps cond(S) max(1, ||z_u|| / ||z||)`, exceeds this (a tenth of the
/// 1e-9 to which the shortcut and the QP must agree): the multipliers
/// solve `S nu = ..` with `S = C H^{-1} C^T`, ill-conditioned on a level
/// with a weak direction and a small damping, and `z = z_u + U nu` loses
/// the ratio of the lengths to cancellation. (A 7-DOF level with a
/// singular value of 3.4e-3 missed its KKT point by 4.3e-9; refined, by
/// 1.1e-16. Over 500 ticks of the bench's cases: none of the accepted sets
/// of the UR5 reach, the trials and the G1 humanoid; 476 of 1103 in the
/// Panda collision scene, 95 of 1590 in the 24-DOF chain with 8
/// conflicting levels.)
const REFINE_ABOVE: f64 = 1e-10;

/// How far (relative to the bound and `||C_r|| ||step||`) a row of the
/// guessed working set may miss its bound in the shortcut's solution before
/// the level is handed to the QP. The set's rows are solved as equalities,
/// so they meet their bounds to rounding; a larger miss means the solve was
/// inaccurate.
const WORKING_ROW_TOL: f64 = 1e-12;

/// A level's problem as the shortcut sees it: `M = A_k Z` (first `rows`
/// rows, `free` columns), the residual `r = A_k qdot_{k-1} - b_k`, and the
/// damping `mu` in the scaled units of the level.
#[derive(Debug, Clone, Copy)]
pub(super) struct LevelProblem<'a> {
    pub(super) level: usize,
    pub(super) m: &'a Mat<f64>,
    pub(super) rows: usize,
    pub(super) residual: &'a [f64],
    pub(super) mu: f64,
    /// `A_k` itself (column-major `rows x n`), for the joint-space solve of
    /// a level at a vertex of its joint bounds; `None` when `M` was zeroed
    /// as rounding noise.
    pub(super) jacobian: Option<&'a [f64]>,
    /// `Some((s, U))` when `M^T M = s (I - Z_U^T Z_U)` up to the rounding
    /// of `Z`'s orthonormality, `Z_U` the rows of `Z` at the joints `U`: a
    /// posture with one weight (`s = a^2`) that leaves the joints `U` (a
    /// floating base) out. The Hessian is then formed from the few rows
    /// `Z_U` instead of the product ([`LevelTasks::uniform_selection`]).
    pub(super) uniform: Option<(f64, &'a [usize])>,
}

impl<'a> LevelProblem<'a> {
    /// Level `level`'s problem.
    pub(super) fn new(
        level: usize,
        m: &'a Mat<f64>,
        rows: usize,
        residual: &'a [f64],
        mu: f64,
    ) -> Self {
        Self {
            level,
            m,
            rows,
            residual,
            mu,
            jacobian: None,
            uniform: None,
        }
    }

    /// With the structure of a uniform selection `level` (see
    /// [`Self::uniform`]), where it leaves out fewer joints than it
    /// selects.
    pub(super) fn with_uniform_selection(mut self, level: &'a LevelTasks) -> Self {
        let unselected = level.unselected();
        self.uniform = level
            .gram_scale()
            .filter(|_| 2 * unselected.len() < level.n())
            .map(|s| (s, unselected));
        self
    }

    /// The same problem with `A_k` (column-major `rows x n`) at hand.
    pub(super) fn with_jacobian(self, jacobian: Option<&'a [f64]>) -> Self {
        Self { jacobian, ..self }
    }
}

/// The shortcut's workspace and the per-level working-set guesses.
#[derive(Debug)]
pub(super) struct Shortcut {
    /// Factor of the level's small Gram matrix (see [`Self::factor`]), a
    /// right-hand side for it.
    gram: Vec<f64>,
    gram_rhs: Vec<f64>,
    /// The level's unconstrained minimiser `z_u`, and the candidate `z`.
    z_u: Vec<f64>,
    z: Vec<f64>,
    /// The working set being checked, with its factorised Schur complement.
    set: SetFactor,
    /// Per row of the constraint stack: its side in `set` (`0` outside),
    /// and a scratch mark of the same kind for comparing sets.
    side_of: Vec<f64>,
    mark: Vec<f64>,
    /// A normal `c` and `H^{-1} c`; the set's targets (relative to the
    /// current row values), multipliers (times the side) and the
    /// refinement residual.
    normal: Vec<f64>,
    normal_u: Vec<f64>,
    /// `M U` for a set staged all at once (`rows x w`); also the rows
    /// `Z_U` of a uniform selection's Hessian ([`uniform_gram`]).
    block: Vec<f64>,
    targets: Vec<f64>,
    nu: Vec<f64>,
    refine: Vec<f64>,
    /// The refinement of an accepted set's minimiser
    /// ([`Self::refine_stationarity`]).
    refinement: Refinement,
    /// Relative feasibility tolerance for rows outside the working set.
    feasibility_tolerance: f64,
    /// Per level: the rows at a bound in its last solution, with their side
    /// (`+1` lower, `-1` upper): the working set tried first next tick (at
    /// most `n` rows).
    pub(super) guesses: Vec<Vec<(usize, f64)>>,
    /// Per level: its set of the tick before, and whether the level's last
    /// set was nearer that one than the set before it (the level
    /// alternates: see [`Self::solve`]).
    older: Vec<Vec<(usize, f64)>>,
    alternating: Vec<bool>,
    /// Per level: chances of a descent ([`Self::try_descent`]) still to let
    /// pass after descents that failed, and how many the next failure costs.
    descent_pause: Vec<(u16, u16)>,
    /// Per level of [`WIDE_MIN_N`] free directions or more: ticks still to
    /// go to the backend directly after shortcuts that failed, and how many
    /// the next failure costs.
    pause: Vec<(u16, u16)>,
    /// Per row of the constraint stack: held at its bound by a level above
    /// in this solve ([`HqpSettings::freeze_blocking_rows`](super::HqpSettings::freeze_blocking_rows)).
    pub(super) frozen: FrozenRows,
    /// The level whose Hessian [`Self::factor`] holds.
    factored: Option<usize>,
    /// Per level: its last shortcut was a descent (tried first next tick).
    descent_first: Vec<bool>,
    /// The guess of the level being solved as it was when its solve began
    /// (for [`Self::finish_level`]).
    start: Vec<(usize, f64)>,
    start_level: Option<usize>,
    /// The set a descent starts from ([`Shortcut::stage_vertex`]).
    vertex: Vec<(usize, f64)>,
    /// The point of a descent ([`Shortcut::descend`]) and its joint step.
    z_at: Vec<f64>,
    step_at: Vec<f64>,
}

/// Which remembered set of a level [`Shortcut::solve`] tries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Remembered {
    Last,
    Older,
}

impl Shortcut {
    /// Storage for `n` joints, levels of at most `max_rows` task rows, and
    /// `constraint_rows` rows in the constraint stack.
    pub(super) fn new(
        n: usize,
        max_rows: usize,
        constraint_rows: usize,
        levels: usize,
        feasibility_tolerance: f64,
    ) -> Self {
        let g = max_rows.max(n);
        Self {
            gram: vec![0.0; g * g],
            gram_rhs: vec![0.0; g],
            z_u: vec![0.0; n],
            z: vec![0.0; n],
            set: SetFactor::new(n),
            side_of: vec![0.0; constraint_rows],
            mark: vec![0.0; constraint_rows],
            normal: vec![0.0; n],
            normal_u: vec![0.0; n],
            block: vec![0.0; g * n],
            targets: vec![0.0; n],
            nu: vec![0.0; n],
            refine: vec![0.0; n],
            refinement: Refinement::new(n, g),
            feasibility_tolerance,
            guesses: (0..levels).map(|_| Vec::with_capacity(n)).collect(),
            older: (0..levels).map(|_| Vec::with_capacity(n)).collect(),
            alternating: vec![false; levels],
            descent_pause: vec![(0, 0); levels],
            pause: vec![(0, 0); levels],
            frozen: FrozenRows::new(constraint_rows),
            factored: None,
            descent_first: vec![false; levels],
            start: Vec::with_capacity(n),
            start_level: None,
            vertex: Vec::with_capacity(n),
            z_at: vec![0.0; n],
            step_at: vec![0.0; n],
        }
    }

    /// Forgets every level's working sets.
    pub(super) fn reset(&mut self) {
        for set in self.guesses.iter_mut().chain(&mut self.older) {
            set.clear();
        }
        self.alternating.fill(false);
        self.descent_pause.fill((0, 0));
        self.pause.fill((0, 0));
        self.descent_first.fill(false);
        self.start_level = None;
    }

    /// Tries to solve the level without the QP backend. The working sets
    /// checked, in order:
    /// 1. the level's set of the previous tick (a level that pressed
    ///    against a row usually still does);
    /// 2. its set of the tick before, first instead while the level
    ///    alternates: a level whose targets it cannot meet, with its joints
    ///    at their velocity bounds, can step past its constrained optimum and
    ///    back on alternate ticks (a relay oscillation), and each tick's set
    ///    is then about the one of two ticks before, with most sides swapped
    ///    against last tick's;
    /// 3. the empty one;
    /// 4. the descent from the level above's vertex ([`Self::try_descent`]),
    ///    first instead when the level's last shortcut was one: below a level
    ///    that holds most joints at their velocity bounds, a level often
    ///    cannot move off that vertex, and its remembered sets (with sides
    ///    swapped by a relay oscillation) rarely pass.
    ///
    /// Going from the first set to the second costs a few row updates of
    /// the set's factor, not a factorisation (the sides of common rows cost
    /// nothing). On success the step `Z z` is in `step`
    /// and the set that passed is the level's guess; either way
    /// [`Self::finish_level`] then remembers the sets for the next tick.
    pub(super) fn solve(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> bool {
        let k = p.level;
        self.start.clear();
        self.start.extend_from_slice(&self.guesses[k]);
        self.start_level = Some(k);
        let nz = basis.free();
        self.clear_set(nz);
        self.factored = None;
        if !self.factor(p, basis) {
            return false;
        }
        self.factored = Some(k);
        // A level that its descent solved last time tries it first.
        let descent_first = self.descent_first[k];
        if descent_first && self.try_descent(p, stack, basis, step) {
            return self.accept(p, stack, basis, step);
        }
        let older_first = self.alternating[k] && !self.older[k].is_empty();
        let order = if older_first {
            [Remembered::Older, Remembered::Last]
        } else {
            [Remembered::Last, Remembered::Older]
        };
        for (i, which) in order.into_iter().enumerate() {
            let differs = i == 0 || self.older[k] != self.guesses[k];
            let empty = match which {
                Remembered::Last => self.guesses[k].is_empty(),
                Remembered::Older => self.older[k].is_empty(),
            };
            if empty || !differs {
                continue;
            }
            // A set with a row that cannot join (dependent on the others,
            // or a soft row of the level) is not checked: the dependent row
            // would be held only to the feasibility tolerance.
            if self.morph_to(p, stack, basis, which)
                && self.evaluate(p, self.set.len(), stack, basis, step) == SetCheck::Accepted
            {
                self.descent_first[k] = false;
                return self.accept(p, stack, basis, step);
            }
        }
        let empty = self.evaluate(p, 0, stack, basis, step);
        if empty == SetCheck::Accepted {
            self.descent_first[k] = false;
            self.guesses[k].clear();
            // The set checked before holds no answer: what was accepted is
            // the empty set (see `accepted_candidates`).
            self.clear_set(nz);
            return true;
        }
        if !descent_first && self.try_descent(p, stack, basis, step) {
            return self.accept(p, stack, basis, step);
        }
        false
    }

    /// Whether level `k`'s shortcut sits this tick out (`free` free
    /// directions): on a whole-body level, the second failure in a row
    /// skips the level's next tick, the next ones 2, 4 and at most
    /// [`PAUSE_MAX`] ticks, until a shortcut succeeds again
    /// ([`Self::record`]). A level whose remembered sets keep failing
    /// (a relay oscillation's swapped sides) then costs its QP alone, most
    /// ticks. The pause costs time, never accuracy: the QP solves the same
    /// problem.
    #[inline(always)]
    pub(super) fn paused(&mut self, k: usize, free: usize) -> bool {
        if free < WIDE_MIN_N || self.pause[k].0 == 0 {
            return false;
        }
        self.pause[k].0 -= 1;
        // No factor of this level's Hessian this tick: the QP's blocking
        // candidates must not be read from an older one.
        self.factored = None;
        true
    }

    /// The shortcut is not tried on this level: as for [`Self::paused`],
    /// no factor of its Hessian is this tick's.
    #[inline(always)]
    pub(super) fn skip(&mut self) {
        self.factored = None;
    }

    /// Records whether level `k`'s shortcut (of `free` free directions)
    /// succeeded, for [`Self::paused`].
    #[inline(always)]
    pub(super) fn record(&mut self, k: usize, free: usize, solved: bool) {
        if free < WIDE_MIN_N {
            return;
        }
        let penalty = self.pause[k].1;
        self.pause[k] = if solved {
            (0, 0)
        } else {
            (penalty, (2 * penalty).clamp(1, PAUSE_MAX))
        };
    }

    /// The descent from the level above's vertex ([`Self::descend`]), for
    /// a level of [`DESCENT_MIN_FREE`] free directions or more below one that
    /// ended with rows at their bounds: those rows stay there where this
    /// level starts (`z = 0`), and a level that cannot move off that vertex
    /// (as below a level at its velocity bounds) has it, or one a few steps
    /// away, as its optimum. A level whose descents fail lets its next 1, 2,
    /// 4 .. 64 chances of one pass.
    #[inline(never)]
    fn try_descent(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> bool {
        let k = p.level;
        let (pause, penalty) = self.descent_pause[k];
        if pause > 0 {
            self.descent_pause[k].0 = pause - 1;
            return false;
        }
        if k == 0 || basis.free() < DESCENT_MIN_FREE || self.guesses[k - 1].is_empty() {
            return false;
        }
        self.clear_set(basis.free());
        self.stage_vertex(p, stack, basis);
        let descended = wide(
            #[inline(always)]
            || self.descend(p, stack, basis, step),
        );
        if descended {
            self.descent_pause[k] = (0, 0);
            self.descent_first[k] = true;
            return true;
        }
        self.descent_pause[k] = (penalty, (2 * penalty).clamp(1, 64));
        false
    }

    /// Makes the set being checked the level above's final set (its rows
    /// are at their bounds where this level starts), with the rows this
    /// level held at the same sides in its remembered set (the older one
    /// while it alternates) first: when the vertex has more rows than free
    /// directions, those are the ones kept, and their multipliers have the
    /// right sign more often than an arbitrary choice.
    fn stage_vertex(&mut self, p: &LevelProblem<'_>, stack: &ConstraintStack, basis: &Nullspace) {
        let k = p.level;
        let mut next = std::mem::take(&mut self.vertex);
        next.clear();
        let above = &self.guesses[k - 1];
        for &(r, side) in above {
            self.mark[r] = side;
        }
        let own = if self.alternating[k] && !self.older[k].is_empty() {
            &self.older[k]
        } else {
            &self.guesses[k]
        };
        for &(r, side) in own {
            if self.mark[r] == side {
                next.push((r, side));
                self.mark[r] = 0.0;
            }
        }
        for &(r, side) in above {
            if self.mark[r] != 0.0 {
                next.push((r, side));
                self.mark[r] = 0.0;
            }
        }
        self.morph_into(p, stack, basis, &next);
        self.vertex = next;
    }

    /// A primal active-set descent from `z = 0` (the level above's
    /// solution, feasible for every row), where the members of the set
    /// being checked sit at their bounds: each step moves towards the
    /// minimiser with the set's rows held, stopping at the first row
    /// outside the set that it would cross (which joins), or, once that
    /// minimiser is feasible, drops the member with the most negative
    /// multiplier. A level that barely leaves the vertex the level above
    /// ended at (joints at their velocity bounds that it cannot use) ends in
    /// a few degenerate steps. At most [`DESCENT_STEPS`] steps; the answer
    /// is accepted only by the KKT check ([`Self::evaluate`]).
    #[inline(always)]
    fn descend(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> bool {
        let k = p.level;
        let (n, nz) = (basis.dim(), basis.free());
        // `z = 0` must hold every row (a row new at this level may not).
        for r in 0..stack.active[k] {
            let (lo, hi) = stack.level_bounds(k, r);
            if !(stack.val[r] >= lo && stack.val[r] <= hi) {
                return false;
            }
        }
        self.z_at[..nz].fill(0.0);
        self.step_at[..n].fill(0.0);
        for _ in 0..DESCENT_STEPS {
            let w = self.set.len();
            if self.solve_set(p, w, stack, nz, true).is_some() {
                return false;
            }
            basis.step_into(&self.z, step);
            // The first row outside the set crossed on the way from
            // `step_at` to `step`, and the fraction of the way.
            let mut block: Option<(usize, f64, f64)> = None;
            let step_norm = norm2(&step[..n]);
            // A full set leaves no direction: its minimiser is the vertex
            // it is at (any step is rounding), and only its multipliers
            // decide.
            for r in 0..if w < nz { stack.active[k] } else { 0 } {
                if self.side_of[r] != 0.0 {
                    continue;
                }
                let (lo, hi) = stack.level_bounds(k, r);
                let to = stack.val[r] + stack.row_times(r, step);
                if to >= lo && to <= hi {
                    continue;
                }
                // A row the step misses only by rounding does not block.
                let slack = row_slack(WORKING_ROW_TOL, lo, hi, stack.c2[r].sqrt(), step_norm);
                if to >= lo - slack && to <= hi + slack {
                    continue;
                }
                let from = stack.val[r] + stack.row_times(r, &self.step_at[..n]);
                let (bound, side) = if to < lo { (lo, 1.0) } else { (hi, -1.0) };
                let t = (bound - from) / (to - from);
                let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
                if block.is_none_or(|(_, bt, _)| t < bt) {
                    block = Some((r, t, side));
                }
            }
            match block {
                Some((r, t, side)) => {
                    for (a, b) in self.z_at[..nz].iter_mut().zip(&self.z[..nz]) {
                        *a += t * (b - *a);
                    }
                    for (a, b) in self.step_at[..n].iter_mut().zip(&step[..n]) {
                        *a += t * (b - *a);
                    }
                    if !self.push_row(p, stack, basis, r, side) {
                        return false;
                    }
                }
                None => {
                    self.z_at[..nz].copy_from_slice(&self.z[..nz]);
                    self.step_at[..n].copy_from_slice(&step[..n]);
                    let mut worst: Option<(usize, f64)> = None;
                    for (i, &(r, side)) in self.set.members().iter().enumerate() {
                        let lambda = side * self.nu[i];
                        if lambda.is_nan() {
                            return false;
                        }
                        if lambda < 0.0
                            && !stack.is_equality(k, r)
                            && worst.is_none_or(|(_, l)| lambda < l)
                        {
                            worst = Some((i, lambda));
                        }
                    }
                    match worst {
                        Some((i, _)) => self.remove_member(i),
                        None => {
                            return self.evaluate(p, w, stack, basis, step) == SetCheck::Accepted;
                        }
                    }
                }
            }
        }
        false
    }

    /// The set that passed becomes level `k`'s guess.
    fn accept(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> bool {
        self.refine_if_needed(p, stack, basis, step);
        let k = p.level;
        let guess = &mut self.guesses[k];
        guess.clear();
        guess.extend_from_slice(self.set.members());
        true
    }

    /// The members of the accepted set (the one last solved) with their
    /// multipliers (`>= 0` on the side held), pushed to `out`: the
    /// candidates for [`HqpSettings::freeze_blocking_rows`](super::HqpSettings::freeze_blocking_rows).
    pub(super) fn blocking_candidates(
        &self,
        level: usize,
        stack: &ConstraintStack,
        out: &mut Vec<Blocking>,
    ) {
        for (i, &(row, side)) in self.set.members().iter().enumerate() {
            out.push(Blocking {
                row,
                side,
                weight: side * self.nu[i],
                equality: stack.is_equality(level, row),
            });
        }
    }

    /// [`Self::blocking_candidates`] once [`Self::solve`] returned `true`
    /// for `level`: the set being checked is then the one accepted, the
    /// level's guess (an accepted empty set clears the set checked before
    /// it), so a failed set's members never pass for blocking rows.
    pub(super) fn accepted_candidates(
        &self,
        level: usize,
        stack: &ConstraintStack,
        out: &mut Vec<Blocking>,
    ) {
        debug_assert_eq!(
            self.set.members(),
            self.guesses[level].as_slice(),
            "the set being checked is the accepted one"
        );
        self.blocking_candidates(level, stack, out);
    }

    /// After the QP solved level `p.level` (its final set is the level's
    /// guess, its joint step `step`): that set's multipliers by its KKT
    /// system, then [`Self::blocking_candidates`]. None is pushed unless the
    /// set can be formed whole, its multipliers have the right signs and its
    /// minimiser is the QP's step (to 1e-9 of the step's length, plus
    /// 1e-12): the KKT point of that set is then the QP's, and so are its
    /// multipliers. Needs [`Self::factor`] of this level first, and the
    /// row values the level started from in `stack` (the KKT system is
    /// relative to them).
    pub(super) fn qp_blocking_candidates(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &[f64],
        out: &mut Vec<Blocking>,
    ) {
        let (k, nz, n) = (p.level, basis.free(), basis.dim());
        if self.factored != Some(k) || self.guesses[k].is_empty() {
            return;
        }
        self.clear_set(nz);
        if !self.morph_to(p, stack, basis, Remembered::Last) {
            return;
        }
        let w = self.set.len();
        if self.solve_set(p, w, stack, nz, false).is_some() {
            return;
        }
        for (i, &(r, side)) in self.set.members().iter().enumerate() {
            if !(side * self.nu[i] >= 0.0 || stack.is_equality(k, r)) {
                return;
            }
        }
        let own = &mut self.step_at[..n];
        basis.step_into(&self.z, own);
        let limit = 1e-9 * norm2(&step[..n]) + 1e-12;
        // (A NaN fails the test.)
        if !own
            .iter()
            .zip(&step[..n])
            .all(|(a, b)| (a - b).abs() <= limit)
        {
            return;
        }
        self.blocking_candidates(k, stack, out);
    }

    /// Remembers level `k`'s sets for the next tick, once its final set is
    /// its guess (the one the shortcut accepted, or the QP's): the set it
    /// started the tick with becomes the older one, and the level
    /// alternates if its final set matches the older set it started with in
    /// more rows (and sides) than the last one.
    pub(super) fn finish_level(&mut self, k: usize) {
        if self.start_level != Some(k) {
            return;
        }
        self.start_level = None;
        let with_older = count_common(&mut self.mark, &self.guesses[k], &self.older[k]);
        let with_last = count_common(&mut self.mark, &self.guesses[k], &self.start);
        self.alternating[k] = with_older > with_last;
        // The older set is now the one the level started with (`start`
        // keeps the stale one, to be overwritten).
        std::mem::swap(&mut self.older[k], &mut self.start);
    }

    /// Empties the set being checked, for a level of `nz` coordinates.
    fn clear_set(&mut self, nz: usize) {
        for &(r, _) in self.set.members() {
            self.side_of[r] = 0.0;
        }
        self.set.clear(nz);
    }

    /// Turns the set being checked into level `k`'s `which` set: rows not
    /// in it leave, rows in both take its side, its other rows join. `false`
    /// when some of them cannot (dependent on the others, soft rows of the
    /// level, more than the free directions): they stay out.
    fn morph_to(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        which: Remembered,
    ) -> bool {
        let k = p.level;
        let wanted = std::mem::take(match which {
            Remembered::Last => &mut self.guesses[k],
            Remembered::Older => &mut self.older[k],
        });
        let complete = self.morph_into(p, stack, basis, &wanted);
        match which {
            Remembered::Last => self.guesses[k] = wanted,
            Remembered::Older => self.older[k] = wanted,
        }
        complete
    }

    /// Turns the set being checked into `wanted` (see [`Self::morph_to`]).
    fn morph_into(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        wanted: &[(usize, f64)],
    ) -> bool {
        for &(r, side) in wanted {
            if !self.frozen.contains(r) {
                self.mark[r] = side;
            }
        }
        for i in (0..self.set.len()).rev() {
            let r = self.set.members()[i].0;
            match self.mark[r] {
                0.0 => self.remove_member(i),
                side => {
                    self.set.set_side(i, side);
                    self.side_of[r] = side;
                }
            }
        }
        let nz = basis.free();
        // At once, as many rows as there are free directions (the leading
        // ones that are independent stay), then the rest one by one.
        let batch = wanted.len().min(nz);
        if self.set.len() == 0
            && batch * batch * nz >= BATCH_MIN_FLOPS
            && !(self.frozen.any()
                && wanted[..batch]
                    .iter()
                    .any(|&(r, _)| self.frozen.contains(r)))
        {
            self.stage_rows(p, stack, basis, &wanted[..batch]);
        }
        let mut complete = true;
        for &(r, side) in wanted {
            self.mark[r] = 0.0;
            if self.frozen.contains(r) {
                continue;
            }
            if self.side_of[r] == 0.0 {
                complete &= self.push_row(p, stack, basis, r, side);
            }
        }
        complete
    }

    /// Makes the (empty) set being checked `rows` (at most the free
    /// directions) at once: their normals, `U = H^{-1} C^T` by blocked
    /// products and triangular solves, and the factor of `S` by
    /// [`SetFactor::factorize`]. The rows before the first that depends on
    /// the ones before it stay in the set; none does when a row is a soft
    /// row of the level. The caller adds the others one by one.
    fn stage_rows(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        rows: &[(usize, f64)],
    ) {
        let nz = basis.free();
        for &(r, side) in rows {
            let staged = if soft_row_of_level(p, stack, r) {
                None
            } else {
                self.set.stage(r, side)
            };
            let Some((c, u)) = staged else {
                self.set.clear(nz);
                return;
            };
            normal_into(stack, basis, r, c);
            u.copy_from_slice(c);
        }
        let w = self.set.len();
        let mut u = self.set.h_inverse_normals_mut();
        let m = p.m.as_ref().submatrix(0, 0, p.rows, nz);
        if p.rows <= nz {
            // Woodbury: U = (C^T - M^T G^{-1} M C^T) / mu.
            let t = &mut self.block[..p.rows * w];
            matmul(
                MatMut::from_column_major_slice_mut(t, p.rows, w),
                Accum::Replace,
                m,
                u.as_ref(),
                1.0,
                Par::Seq,
            );
            for col in t.chunks_exact_mut(p.rows) {
                cholesky_solve(&self.gram[..p.rows * p.rows], p.rows, col);
            }
            matmul(
                u.as_mut(),
                Accum::Add,
                m.transpose(),
                MatRef::from_column_major_slice(t, p.rows, w),
                -1.0,
                Par::Seq,
            );
            let inv_mu = 1.0 / p.mu;
            for v in self.set.h_inverse_normals_mut().col_iter_mut() {
                for x in v.iter_mut() {
                    *x *= inv_mu;
                }
            }
        } else {
            // H = L L^T itself: two triangular solves.
            let l = MatRef::from_column_major_slice(&self.gram[..nz * nz], nz, nz);
            solve_lower_triangular_in_place(l, u.as_mut(), Par::Seq);
            solve_upper_triangular_in_place(l.transpose(), u.as_mut(), Par::Seq);
        }
        self.set.factorize();
        for &(r, side) in self.set.members() {
            self.side_of[r] = side;
        }
    }

    /// Adds hierarchy row `r` at `side` to the set being checked; `false`
    /// (nothing added) for a soft row of the level, a full set, or a normal
    /// that depends on the set's.
    fn push_row(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        r: usize,
        side: f64,
    ) -> bool {
        let nz = basis.free();
        if soft_row_of_level(p, stack, r) || self.set.len() >= nz {
            return false;
        }
        let c = &mut self.normal[..nz];
        normal_into(stack, basis, r, c);
        let u = &mut self.normal_u[..nz];
        u.copy_from_slice(c);
        h_inverse(p.m, &self.gram, p.mu, p.rows, &mut self.gram_rhs, u);
        if !self
            .set
            .push(r, side, &self.normal[..nz], &self.normal_u[..nz])
        {
            return false;
        }
        self.side_of[r] = side;
        true
    }

    /// Removes member `i` from the set being checked.
    fn remove_member(&mut self, i: usize) {
        self.side_of[self.set.members()[i].0] = 0.0;
        self.set.remove(i);
    }

    /// Factorises the level's Hessian `H = M^T M + mu I` in the smaller of
    /// its two forms, and computes the unconstrained minimiser
    /// `z_u = -H^{-1} M^T r`:
    /// * `rows <= free`: `G = M M^T + mu I` (`rows x rows`), and
    ///   `z_u = -M^T G^{-1} r`;
    /// * otherwise `G = H` itself (`free x free`).
    fn factor(&mut self, p: &LevelProblem<'_>, basis: &Nullspace) -> bool {
        let nz = basis.free();
        let rows = p.rows;
        let mu = p.mu;
        let res = &p.residual[..rows];
        let z = &mut self.z_u[..nz];
        if rows <= nz {
            let g = &mut self.gram[..rows * rows];
            if use_gemm(rows * rows * nz, nz) {
                gram_product(g, p.m.as_ref().submatrix(0, 0, rows, nz));
            } else if (1..=6).contains(&rows) {
                // An arm's task rows: G stays in registers.
                g.fill(0.0);
                match rows {
                    1 => gram_lower_fixed::<1>(p.m, nz, g),
                    2 => gram_lower_fixed::<2>(p.m, nz, g),
                    3 => gram_lower_fixed::<3>(p.m, nz, g),
                    4 => gram_lower_fixed::<4>(p.m, nz, g),
                    5 => gram_lower_fixed::<5>(p.m, nz, g),
                    _ => gram_lower_fixed::<6>(p.m, nz, g),
                }
            } else {
                // Lower triangle of G, column b += M_bj M[b.., j].
                g.fill(0.0);
                for j in 0..nz {
                    let col = &p.m.col_as_slice(j)[..rows];
                    for b in 0..rows {
                        if col[b] != 0.0 {
                            axpy(col[b], &col[b..], &mut g[b + b * rows..(b + 1) * rows]);
                        }
                    }
                }
            }
            for a in 0..rows {
                g[a + a * rows] += mu;
            }
            if cholesky(g, rows, PIVOT_TOL).is_err() {
                return false;
            }
            let y = &mut self.gram_rhs[..rows];
            for (y, r) in y.iter_mut().zip(res) {
                *y = -r;
            }
            cholesky_solve(g, rows, y);
            for (j, zj) in z.iter_mut().enumerate() {
                *zj = dot(&p.m.col_as_slice(j)[..rows], y);
            }
        } else {
            let g = &mut self.gram[..nz * nz];
            let gemm = p.uniform.is_none() && use_gemm(nz * nz * rows, nz);
            if let Some((s, unselected)) = p.uniform {
                uniform_gram(g, s, unselected, basis, &mut self.block);
            } else if gemm {
                gram_product(g, p.m.as_ref().submatrix(0, 0, rows, nz).transpose());
            }
            for b in 0..nz {
                let cb = &p.m.col_as_slice(b)[..rows];
                if !gemm && p.uniform.is_none() {
                    for a in b..nz {
                        g[a + b * nz] = dot(&p.m.col_as_slice(a)[..rows], cb);
                    }
                }
                g[b + b * nz] += mu;
                z[b] = -dot(cb, res);
            }
            if cholesky(g, nz, PIVOT_TOL).is_err() {
                return false;
            }
            cholesky_solve(g, nz, z);
        }
        true
    }

    /// The equality-constrained minimiser `z` of the level's QP with the
    /// first `w` members of the set being checked held at their bounds (with
    /// `hold`, where they are at the descent's point `z_at` instead: see
    /// [`Self::descend`]), and their multipliers times their sides in `nu`
    /// (see [`Self::evaluate`]). `Some(i)` when member `i` is held at a side
    /// without a finite bound (nothing is computed then).
    #[inline(always)]
    fn solve_set(
        &mut self,
        p: &LevelProblem<'_>,
        w: usize,
        stack: &ConstraintStack,
        nz: usize,
        hold: bool,
    ) -> Option<usize> {
        let k = p.level;
        for (i, &(r, side)) in self.set.members()[..w].iter().enumerate() {
            let (lo, hi) = stack.level_bounds(k, r);
            let target = if side > 0.0 || lo == hi { lo } else { hi };
            if !target.is_finite() {
                return Some(i);
            }
            self.targets[i] = if hold {
                dot(self.set.normal(i), &self.z_at[..nz])
            } else {
                target - stack.val[r]
            };
            self.nu[i] = self.targets[i] - dot(self.set.normal(i), &self.z_u[..nz]);
        }
        if w > 0 {
            self.set.solve(&mut self.nu[..w]);
        }
        let x = &mut self.z[..nz];
        x.copy_from_slice(&self.z_u[..nz]);
        for (i, &nui) in self.nu[..w].iter().enumerate() {
            axpy(nui, self.set.h_inverse_normal(i), x);
        }
        if w > 0 {
            // One step of iterative refinement on the working rows: with
            // `mu` small, `U` is large along the nullspace of `M`, and the
            // first solve meets the targets only to about `eps / mu`.
            let e = &mut self.refine[..w];
            for (i, ei) in e.iter_mut().enumerate() {
                *ei = self.targets[i] - dot(self.set.normal(i), x);
            }
            self.set.solve(e);
            for (i, &ei) in e.iter().enumerate() {
                self.nu[i] += ei;
                axpy(ei, self.set.h_inverse_normal(i), x);
            }
        }
        None
    }

    /// After a set was accepted: refines its minimiser, and the step in
    /// `step`, when [`Self::needs_refinement`] says so (rarely: out of the
    /// shortcut's inlined paths). The refined step is kept only if it
    /// is finite and misses no row outside the set by more than the
    /// accepted step did: at a degenerate vertex such a row touches its
    /// bound, and the accepted step may hold it only by its rounding.
    #[inline(never)]
    fn refine_if_needed(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) {
        let (k, w, nz, n) = (p.level, self.set.len(), basis.free(), basis.dim());
        // (A full set's rows fix `z`: there is no direction to refine in.)
        if w == 0 || w >= nz || !self.needs_refinement(nz) {
            return;
        }
        self.refinement.z0[..nz].copy_from_slice(&self.z[..nz]);
        self.refinement.step0[..n].copy_from_slice(&step[..n]);
        self.refine_stationarity(p, w, nz);
        basis.step_into(&self.z, step);
        let miss = |v: f64, lo: f64, hi: f64| (lo - v).max(v - hi).max(0.0);
        let worse = step[..n].iter().any(|v| !v.is_finite())
            || (0..stack.active[k]).any(|r| {
                if self.side_of[r] != 0.0 {
                    return false;
                }
                let (lo, hi) = stack.level_bounds(k, r);
                let refined = stack.val[r] + stack.row_times(r, step);
                let accepted = stack.val[r] + stack.row_times(r, &self.refinement.step0[..n]);
                miss(refined, lo, hi) > miss(accepted, lo, hi)
            });
        if worse {
            self.z[..nz].copy_from_slice(&self.refinement.z0[..nz]);
            step[..n].copy_from_slice(&self.refinement.step0[..n]);
        }
    }

    /// Whether the accepted set's minimiser in `z` needs
    /// [`Self::refine_stationarity`] ([`REFINE_ABOVE`]).
    fn needs_refinement(&mut self, nz: usize) -> bool {
        let (zu2, z2) = (
            dot(&self.z_u[..nz], &self.z_u[..nz]),
            dot(&self.z[..nz], &self.z[..nz]),
        );
        let cancellation = if zu2 > z2 { (zu2 / z2).sqrt() } else { 1.0 };
        // (A zero `z` gives an infinite ratio: refined, as it should be
        // when `z_u` is not zero too.)
        // An arm-sized level is held to the 1e-9 agreement with the QP path:
        // its sets get the solves' estimate. A whole-body level keeps the
        // diagonal's: the refinement's cost grows with its directions (the
        // solves' estimate called for it often enough to cost the 96-DOF
        // chain with 8 conflicting levels 19% per tick); property (g'') of
        // `tests/hierarchy_properties.rs` holds its answers to the same 1e-9
        // on random hierarchies of 16 to 30 joints.
        let condition = if nz < WIDE_MIN_N {
            self.set.condition_estimate()
        } else {
            self.set.diagonal_condition_estimate()
        };
        f64::EPSILON * condition * cancellation > REFINE_ABOVE
    }

    /// One Newton step on the accepted set's minimiser `z` in the set's
    /// nullspace: with `A_W^T = Q R` (Householder) and `Z_W` the last
    /// `free - w` columns of `Q`, `z -= Z_W (Z_W^T H Z_W)^{-1} Z_W^T (H z +
    /// M^T r)`. `z = z_u + U nu` sums two terms that can be far longer than
    /// `z`, through `U = H^{-1} C^T`, which a small damping makes large;
    /// the correction passes through neither (the multipliers drop out of
    /// `Z_W^T (H z + M^T r - C^T nu)`), and it keeps the set's rows where
    /// they are. A set whose normals depend on each other is left as it is.
    fn refine_stationarity(&mut self, p: &LevelProblem<'_>, w: usize, nz: usize) {
        let (rows, f) = (p.rows, nz - w);
        let q = &mut self.refinement;
        let a = &mut q.a[..nz * w];
        for i in 0..w {
            a[i * nz..(i + 1) * nz].copy_from_slice(self.set.normal(i));
        }
        if !householder_qr(a, nz, w, 1e-10, &mut q.v0, &mut q.beta) {
            return;
        }
        householder_complement(a, nz, w, &q.v0, &q.beta, &mut q.basis);
        // The gradient H z + M^T r = M^T (M z + r) + mu z.
        let z = &self.z[..nz];
        let e = &mut self.gram_rhs[..rows];
        e.copy_from_slice(&p.residual[..rows]);
        for (j, &zj) in z.iter().enumerate() {
            axpy(zj, &p.m.col_as_slice(j)[..rows], e);
        }
        let grad = &mut self.normal_u[..nz];
        for (j, gj) in grad.iter_mut().enumerate() {
            *gj = dot(&p.m.col_as_slice(j)[..rows], e) + p.mu * z[j];
        }
        // M Z_W (rows x f), the reduced Hessian (M Z_W)^T (M Z_W) + mu I,
        // and the reduced gradient.
        let basis = &q.basis[..nz * f];
        let mz = &mut q.mz[..rows * f];
        mz.fill(0.0);
        for c in 0..f {
            for (j, &b) in basis[c * nz..(c + 1) * nz].iter().enumerate() {
                axpy(
                    b,
                    &p.m.col_as_slice(j)[..rows],
                    &mut mz[c * rows..(c + 1) * rows],
                );
            }
        }
        let h = &mut q.h[..f * f];
        for b in 0..f {
            for a in b..f {
                h[a + b * f] = dot(&mz[a * rows..(a + 1) * rows], &mz[b * rows..(b + 1) * rows]);
            }
            h[b + b * f] += p.mu;
        }
        if cholesky(h, f, PIVOT_TOL).is_err() {
            return;
        }
        let y = &mut q.y[..f];
        for (c, yc) in y.iter_mut().enumerate() {
            *yc = dot(&basis[c * nz..(c + 1) * nz], grad);
        }
        cholesky_solve(h, f, y);
        let z = &mut self.z[..nz];
        for (c, &yc) in y.iter().enumerate() {
            axpy(-yc, &basis[c * nz..(c + 1) * nz], z);
        }
    }

    /// The minimiser of the level's QP with the first `w` rows of the set
    /// being checked held at their bounds (`w` is `0` or the set's size),
    /// in `z` and its step `Z z` in `step`, checked by the KKT conditions:
    /// multipliers of the right sign, the set's rows at their bounds, every
    /// other row held. With the set's normals `c_i`, `U = H^{-1} [c_i]` and
    /// `S = [c_i]^T U`, the minimiser is `z = z_u + U nu` with
    /// `S nu = t - [c_i]^T z_u` (`t` the targets relative to the current row
    /// values); `nu_i` is the multiplier times the side (`+1` lower, `-1`
    /// upper, `0` equality). Needs [`Self::factor`] first.
    ///
    /// When the set fails, the answer names the row to change: the row
    /// outside the set that the minimiser misses most (relative to its
    /// norm), unless there is none or the set is full; then the member with
    /// the most negative multiplier (a member whose side has no finite bound
    /// counts as one).
    fn evaluate(
        &mut self,
        p: &LevelProblem<'_>,
        w: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> SetCheck {
        let k = p.level;
        let nz = basis.free();
        if let Some(i) = self.solve_set(p, w, stack, nz, false) {
            return SetCheck::WrongSign(i);
        }
        let members = &self.set.members()[..w];
        // The member with the most negative multiplier (an equality's may
        // have either sign).
        let mut worst: Option<(usize, f64)> = None;
        for (i, &(r, side)) in members.iter().enumerate() {
            let lambda = side * self.nu[i];
            if lambda.is_nan() {
                return SetCheck::Refused;
            }
            if lambda < 0.0 && !stack.is_equality(k, r) && worst.is_none_or(|(_, l)| lambda < l) {
                worst = Some((i, lambda));
            }
        }
        // The working rows must sit at their bounds to rounding; every other
        // row must hold to the dense QP's feasibility tolerance (at a
        // degenerate vertex rows outside the set touch their bounds too).
        // Both relative to the row's bound and `||C_r|| ||step||`.
        basis.step_into(&self.z, step);
        let step_norm = norm2(step);
        if !step_norm.is_finite() {
            // (Rows without coefficients would not see it.)
            return SetCheck::Refused;
        }
        let missed = match self.most_missed(k, w > 0, stack, step, step_norm) {
            Ok(missed) => missed,
            Err(()) => return SetCheck::Refused,
        };
        match (missed, worst) {
            (Some((row, lower)), worst) if worst.is_none() || w < nz => {
                SetCheck::Violated { row, lower }
            }
            (_, Some((i, _))) => SetCheck::WrongSign(i),
            _ => SetCheck::Accepted,
        }
    }

    /// The row the joint step `step` (of norm `step_norm`) misses most,
    /// relative to its norm, and whether at its lower bound, among the rows
    /// outside the set being checked (every row when not `with_set`), each
    /// held to the dense QP's feasibility tolerance. `Err` when a value is
    /// not a number or a row of the set misses its bound beyond rounding
    /// ([`WORKING_ROW_TOL`]).
    fn most_missed(
        &self,
        k: usize,
        with_set: bool,
        stack: &ConstraintStack,
        step: &[f64],
        step_norm: f64,
    ) -> Result<Option<(usize, bool)>, ()> {
        let mut missed: Option<(usize, bool, f64)> = None;
        let joints = stack.active_joints(k);
        for r in 0..stack.active[k] {
            let d = match joints {
                // Joint bounds only: the step's entry at the joint.
                Some(joints) => step[joints[r]],
                None => stack.row_times(r, step),
            };
            let (lo, hi) = stack.level_bounds(k, r);
            let v = stack.val[r] + d;
            if v >= lo && v <= hi {
                continue;
            }
            let in_set = with_set && self.side_of[r] != 0.0;
            let tol = if in_set {
                WORKING_ROW_TOL
            } else {
                self.feasibility_tolerance
            };
            let norm = stack.c2[r].sqrt();
            let slack = row_slack(tol, lo, hi, norm, step_norm);
            if v >= lo - slack && v <= hi + slack {
                continue;
            }
            if in_set || v.is_nan() {
                return Err(());
            }
            let lower = v < lo;
            let miss = if lower { lo - v } else { v - hi };
            let score = if norm > 0.0 {
                miss / norm
            } else {
                f64::INFINITY
            };
            if missed.is_none_or(|(_, _, s)| score > s) {
                missed = Some((r, lower, score));
            }
        }
        Ok(missed.map(|(r, lower, _)| (r, lower)))
    }

    /// Checks the level's guessed working set alone (no other set tried),
    /// leaving the step in `step` when it is accepted. For
    /// [`Hqp`](super::Hqp)'s polish of a step that missed a hard row; a
    /// [`SetCheck::WrongSign`] index is one of the guess.
    pub(super) fn check_guess(
        &mut self,
        p: &LevelProblem<'_>,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> SetCheck {
        let k = p.level;
        self.clear_set(basis.free());
        if !self.factor(p, basis) {
            return SetCheck::Refused;
        }
        for i in 0..self.guesses[k].len() {
            let (r, side) = self.guesses[k][i];
            if !self.push_row(p, stack, basis, r, side) {
                return SetCheck::Refused;
            }
        }
        let check = self.evaluate(p, self.set.len(), stack, basis, step);
        if check == SetCheck::Accepted {
            self.refine_if_needed(p, stack, basis, step);
        }
        check
    }
}

/// The workspace of [`Shortcut::refine_stationarity`]: the set's normals
/// factorised by Householder QR, the nullspace basis `Z_W`, `M Z_W`, the
/// reduced Hessian and the reduced step.
#[derive(Debug)]
struct Refinement {
    a: Vec<f64>,
    v0: Vec<f64>,
    beta: Vec<f64>,
    basis: Vec<f64>,
    mz: Vec<f64>,
    h: Vec<f64>,
    y: Vec<f64>,
    /// The accepted minimiser and step, kept while the refined ones are
    /// checked.
    z0: Vec<f64>,
    step0: Vec<f64>,
}

impl Refinement {
    /// For `n` free directions and levels of at most `rows` task rows.
    fn new(n: usize, rows: usize) -> Self {
        Self {
            a: vec![0.0; n * n],
            v0: vec![0.0; n],
            beta: vec![0.0; n],
            basis: vec![0.0; n * n],
            mz: vec![0.0; rows * n],
            h: vec![0.0; n * n],
            y: vec![0.0; n],
            z0: vec![0.0; n],
            step0: vec![0.0; n],
        }
    }
}

/// How far a row with bounds `lo`, `hi` and coefficient norm `norm` may
/// miss them under a step of norm `step_norm`, at relative tolerance
/// `tol`: `tol (max(|lo|, |hi|) + norm step_norm)`, an infinite bound
/// counting as 0.
#[inline]
fn row_slack(tol: f64, lo: f64, hi: f64, norm: f64, step_norm: f64) -> f64 {
    let finite_abs = |b: f64| if b.is_finite() { b.abs() } else { 0.0 };
    tol * (finite_abs(lo).max(finite_abs(hi)) + norm * step_norm)
}

/// Whether hierarchy row `r` is a soft row of the level being solved (it
/// never joins a working set: with a slack it may prefer to be violated).
fn soft_row_of_level(p: &LevelProblem<'_>, stack: &ConstraintStack, r: usize) -> bool {
    let info = stack.info[r];
    info.level == p.level && info.soft.is_some()
}

/// Row `r`'s normal in the level's coordinates, `c = Z^T C_r^T`
/// (`free` entries).
fn normal_into(stack: &ConstraintStack, basis: &Nullspace, r: usize, c: &mut [f64]) {
    for (col, cc) in c.iter_mut().enumerate() {
        *cc = stack.row_times(r, basis.column(col));
    }
}

/// How many (row, side) pairs of `a` are in `b`, with `mark` (one entry per
/// row, all zero) as scratch, left all zero.
fn count_common(mark: &mut [f64], a: &[(usize, f64)], b: &[(usize, f64)]) -> usize {
    for &(r, side) in b {
        mark[r] = side;
    }
    let common = a.iter().filter(|&&(r, side)| mark[r] == side).count();
    for &(r, _) in b {
        mark[r] = 0.0;
    }
    common
}

/// The lower triangle of `G = M M^T` for the first `D` rows and `nz`
/// columns of `m` into the column-major `g` (`D x D`; its upper triangle
/// is left as it is): the general loop of [`Shortcut::factor`] (column `b`
/// of `G` plus `M_bj M[b.., j]` for each column `j` whose `M_bj` is not
/// zero) with the row count known, so that `G` stays in registers (the
/// same products, added in the same order: the same bits).
#[inline(always)]
fn gram_lower_fixed<const D: usize>(m: &Mat<f64>, nz: usize, g: &mut [f64]) {
    let mut acc = [[0.0f64; D]; D];
    for j in 0..nz {
        let col = &m.col_as_slice(j)[..D];
        for b in 0..D {
            let cb = col[b];
            if cb != 0.0 {
                for a in b..D {
                    acc[b][a] += cb * col[a];
                }
            }
        }
    }
    for (b, column) in acc.iter().enumerate() {
        g[b * D + b..(b + 1) * D].copy_from_slice(&column[b..]);
    }
}

/// The lower triangle of `M^T M = s (I - Z_U^T Z_U)` into the column-major
/// `g` (`free x free`) for a uniform selection that leaves out the joints
/// `U` (see [`LevelProblem::uniform`]): `|U| free^2 / 2` multiply-adds
/// instead of the product's `rows free^2 / 2`, and none for a posture over
/// every joint (a diagonal `G`, whose Cholesky skips every zero). `rows`:
/// scratch for `Z_U` (`|U| x free`, row by row).
fn uniform_gram(g: &mut [f64], s: f64, unselected: &[usize], basis: &Nullspace, rows: &mut [f64]) {
    let (n, nz) = (basis.dim(), basis.free());
    let z = basis.basis();
    if n >= WIDE_MIN_N && (1..=UNSELECTED_LANES).contains(&unselected.len()) {
        wide(
            #[inline(always)]
            || uniform_gram_lanes(g, s, unselected, z, n, nz, rows),
        );
        return;
    }
    for (i, &j) in unselected.iter().enumerate() {
        for (c, v) in rows[i * nz..(i + 1) * nz].iter_mut().enumerate() {
            *v = z[j + c * n];
        }
    }
    let rows = &rows[..unselected.len() * nz];
    wide_if(
        nz >= WIDE_MIN_N,
        #[inline(always)]
        || {
            for b in 0..nz {
                // Column b: s e_b - s sum_j Z[j, b] Z[j, b..].
                let col = &mut g[b + b * nz..(b + 1) * nz];
                col.fill(0.0);
                col[0] = s;
                for row in rows.chunks_exact(nz) {
                    axpy(-s * row[b], &row[b..], col);
                }
            }
        },
    );
}

/// `G = A A^T` into the column-major `g` (`rows(A)` squared entries), with
/// faer's vectorised kernel: `M M^T` or `M^T M` of a whole-body level.
fn gram_product(g: &mut [f64], a: MatRef<'_, f64>) {
    let k = a.nrows();
    matmul(
        MatMut::from_column_major_slice_mut(g, k, k),
        Accum::Replace,
        a,
        a.transpose(),
        1.0,
        Par::Seq,
    );
}

/// What the KKT check says of a working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum SetCheck {
    /// Its equality-constrained minimiser is the level's optimum.
    Accepted,
    /// Entry `i` of the set has a multiplier of the wrong sign.
    WrongSign(usize),
    /// The minimiser misses row `row` (outside the set), at its lower or
    /// upper bound.
    Violated {
        /// The hierarchy row.
        row: usize,
        /// The lower bound is missed.
        lower: bool,
    },
    /// The set cannot be checked (singular, unbounded target, a soft row
    /// of the level, or a set row missed beyond rounding).
    Refused,
}

/// The most joints a uniform selection may leave out for
/// [`uniform_gram_lanes`]: two vector registers of four.
const UNSELECTED_LANES: usize = 8;

/// [`uniform_gram`] on a whole-body model whose selection leaves out one
/// to [`UNSELECTED_LANES`] joints (a floating base): each column of
/// `Z_U` gathered into eight lanes (zero-padded, in `lanes`), then each
/// entry of the lower triangle is `s delta_ab - s <Z_U e_a, Z_U e_b>`, one
/// short dot product of fixed width. (The general loops add `Z_U`'s rows
/// one axpy at a time, whose set-up costs more than the few entries of each.)
#[inline(always)]
fn uniform_gram_lanes(
    g: &mut [f64],
    s: f64,
    unselected: &[usize],
    z: &[f64],
    n: usize,
    nz: usize,
    lanes: &mut [f64],
) {
    const L: usize = UNSELECTED_LANES;
    let lanes = &mut lanes[..nz * L];
    for (c, lane) in lanes.chunks_exact_mut(L).enumerate() {
        lane.fill(0.0);
        for (v, &j) in lane.iter_mut().zip(unselected) {
            *v = z[j + c * n];
        }
    }
    let lanes = &*lanes;
    for (b, lb) in lanes.chunks_exact(L).enumerate() {
        let col = &mut g[b + b * nz..(b + 1) * nz];
        for (gab, la) in col.iter_mut().zip(lanes[b * L..].chunks_exact(L)) {
            let mut acc = [0.0; L];
            for ((acc, &x), &y) in acc.iter_mut().zip(la).zip(lb) {
                *acc = x * y;
            }
            let d =
                ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
            *gab = -s * d;
        }
        col[0] += s;
    }
}

/// `v <- H^{-1} v` with the factor `gram` of [`Shortcut::factor`]; in the
/// `rows <= len(v)` form by the Woodbury identity
/// `H^{-1} = (I - M^T G^{-1} M) / mu`.
fn h_inverse(m: &Mat<f64>, gram: &[f64], mu: f64, rows: usize, t: &mut [f64], v: &mut [f64]) {
    let nz = v.len();
    if rows <= nz {
        let t = &mut t[..rows];
        t.fill(0.0);
        for (j, &vj) in v.iter().enumerate() {
            axpy(vj, &m.col_as_slice(j)[..rows], t);
        }
        cholesky_solve(&gram[..rows * rows], rows, t);
        let inv_mu = 1.0 / mu;
        for (j, vj) in v.iter_mut().enumerate() {
            *vj = (*vj - dot(&m.col_as_slice(j)[..rows], t)) * inv_mu;
        }
    } else {
        cholesky_solve(&gram[..nz * nz], nz, v);
    }
}

#[cfg(test)]
mod tests {
    //! The shortcut against the dense QP on random level problems: whenever
    //! it accepts a working set (the empty one, or the QP's own optimal
    //! set), its step is the QP's optimum.

    use super::*;
    use crate::solver::test_support::{ConstantRows, Lcg, LevelCase, level_case};

    /// The damping of the test levels.
    const MU: f64 = 1e-6;

    /// A level problem with `rows` task rows, in the nullspace of a random
    /// higher level when `higher`, and `g` general rows whose bounds
    /// straddle zero, some tightly enough to bind.
    fn case(rng: &mut Lcg, n: usize, rows: usize, g: usize, higher: bool) -> LevelCase {
        let general = ConstantRows::random_general(rng, g, n);
        level_case(rng, n, rows, higher, vec![general])
    }

    /// The case's level problem, and the QP's optimal step with its working
    /// set (the QP written out row by row).
    fn problem_and_optimum(c: &LevelCase) -> (LevelProblem<'_>, Vec<f64>, Vec<(usize, f64)>) {
        let (z, set) = c.written_out(1.0, MU);
        let mut step = vec![0.0; c.n];
        c.basis.step_into(&z, &mut step);
        let problem = LevelProblem::new(0, &c.m, c.rows, &c.residual, MU);
        (problem, step, set)
    }

    /// `step` is the QP's optimal `step_qp`, to 1e-8 relative.
    fn assert_is_the_optimum(step: &[f64], step_qp: &[f64], case: usize) {
        let norm = norm2(step_qp);
        for (i, (s, q)) in step.iter().zip(step_qp).enumerate() {
            assert!(
                (s - q).abs() <= 1e-8 * (1.0 + norm),
                "case {case}: joint {i}: {s} against the QP's {q}"
            );
        }
    }

    #[test]
    fn an_accepted_working_set_gives_the_qp_optimum() {
        let mut rng = Lcg(11);
        let (mut accepted_empty, mut accepted_set) = (0, 0);
        for t in 0..400 {
            let n = [5, 7, 12][t % 3];
            let rows = 1 + t % 4;
            let c = case(&mut rng, n, rows, 1 + t % 6, t % 2 == 1);
            let (problem, step_qp, set) = problem_and_optimum(&c);
            let mut shortcut = Shortcut::new(c.n, c.rows, c.stack.len(), 1, 1e-9);
            for guess in [Vec::new(), set.clone()] {
                shortcut.guesses[0] = guess.clone();
                let mut step = vec![0.0; n];
                if !shortcut.solve(&problem, &c.stack, &c.basis, &mut step) {
                    continue;
                }
                if guess.is_empty() {
                    accepted_empty += 1;
                } else {
                    accepted_set += 1;
                }
                assert_is_the_optimum(&step, &step_qp, t);
            }
            // The QP's own optimal working set is always accepted (the
            // random rows are in general position).
            shortcut.guesses[0] = set.clone();
            let mut step = vec![0.0; n];
            assert!(
                set.len() > c.basis.free()
                    || shortcut.solve(&problem, &c.stack, &c.basis, &mut step),
                "case {t}: the QP's working set {set:?} was refused"
            );
        }
        // Both paths were exercised.
        assert!(
            accepted_empty > 50 && accepted_set > 50,
            "{accepted_empty} / {accepted_set}"
        );
    }

    /// A posture-like level, `M = a S Z` with `S` selecting every joint but
    /// those of `U` (none, or a few, as a floating base): its Hessian formed
    /// from the rows `Z_U` ([`uniform_gram`]) is `M^T M` to rounding, and
    /// the shortcut's step with it is the QP's optimum whenever accepted.
    #[test]
    fn a_uniform_selection_gives_the_hessian_of_the_product() {
        let mut rng = Lcg(31);
        let (mut accepted, mut with_u) = (0, 0);
        for t in 0..240 {
            let n = [8, 17, 35][t % 3];
            let left_out = [0, 1, 3, 6][(t / 3) % 4].min(n / 2 - 1);
            let a = [1.0, 0.3, 7.0][(t / 12) % 3];
            let mut c = case(&mut rng, n, n, 1 + t % 6, t % 2 == 1);
            // U: `left_out` distinct joints.
            let mut unselected: Vec<usize> = Vec::new();
            while unselected.len() < left_out {
                let j = (rng.range(0.0, n as f64) as usize).min(n - 1);
                if !unselected.contains(&j) {
                    unselected.push(j);
                }
            }
            unselected.sort_unstable();
            let nz = c.basis.free();
            for col in 0..nz {
                let z = c.basis.column(col);
                for r in 0..n {
                    c.m[(r, col)] = if unselected.contains(&r) {
                        0.0
                    } else {
                        a * z[r]
                    };
                }
            }
            let mut g = vec![f64::NAN; nz * nz];
            uniform_gram(&mut g, a * a, &unselected, &c.basis, &mut vec![0.0; n * n]);
            for b in 0..nz {
                for r in b..nz {
                    let product = dot(&c.m.col_as_slice(r)[..n], &c.m.col_as_slice(b)[..n]);
                    let formed = g[r + b * nz];
                    assert!(
                        (formed - product).abs() <= 1e-13 * a * a,
                        "case {t}: G[{r}, {b}] = {formed} against {product}"
                    );
                }
            }
            let (_, step_qp, set) = problem_and_optimum(&c);
            let mut problem = LevelProblem::new(0, &c.m, c.rows, &c.residual, MU);
            problem.uniform = Some((a * a, &unselected));
            let mut shortcut = Shortcut::new(c.n, c.rows, c.stack.len(), 1, 1e-9);
            // The QP's own working set, which the shortcut accepts when the
            // rows are in general position.
            shortcut.guesses[0] = set;
            let mut step = vec![0.0; n];
            if shortcut.solve(&problem, &c.stack, &c.basis, &mut step) {
                accepted += 1;
                with_u += usize::from(left_out > 0);
                assert_is_the_optimum(&step, &step_qp, t);
            }
        }
        assert!(
            accepted > 120 && with_u > 80,
            "{accepted} accepted, {with_u} with U"
        );
    }

    /// A level below one that ended at a vertex: joints at a bound where
    /// the level starts (`qdot = 0`), at times more of them than its free
    /// directions (a degenerate vertex). The descent from that vertex gives
    /// the QP's optimum whenever it accepts, and it accepts at least three
    /// in four within its [`DESCENT_STEPS`] (random targets here often lie
    /// far from the vertex; a control loop's rarely do).
    #[test]
    fn a_descent_from_the_vertex_above_gives_the_qp_optimum() {
        let mut rng = Lcg(23);
        let (mut tried, mut accepted, mut degenerate) = (0, 0, 0);
        for t in 0..300 {
            let n = [16, 21, 30][t % 3];
            let rows = 1 + t % 4;
            // Each joint at its lower or upper bound with probability
            // `share`, else free in [-1, 1].
            let share = [0.5, 0.8, 1.0][(t / 3) % 3];
            let (mut lower, mut upper) = (vec![-1.0; n], vec![1.0; n]);
            let mut above = Vec::new();
            for j in 0..n {
                if rng.range(0.0, 1.0) < share {
                    if rng.range(0.0, 1.0) < 0.5 {
                        lower[j] = 0.0;
                        above.push((j, 1.0));
                    } else {
                        upper[j] = 0.0;
                        above.push((j, -1.0));
                    }
                }
            }
            let bounds = ConstantRows::joint_box(
                lower,
                upper,
                crate::constraints::ConstraintKind::Hard,
                crate::constraints::JointBounds::Velocity,
            );
            let c = level_case(&mut rng, n, rows, t % 2 == 0, vec![bounds]);
            let (problem, step_qp, _) = problem_and_optimum(&c);
            let nz = c.basis.free();
            degenerate += usize::from(above.len() > nz);
            let mut shortcut = Shortcut::new(n, rows, c.stack.len(), 1, 1e-9);
            shortcut.clear_set(nz);
            assert!(shortcut.factor(&problem, &c.basis), "case {t}");
            shortcut.morph_into(&problem, &c.stack, &c.basis, &above);
            let mut step = vec![0.0; n];
            tried += 1;
            if shortcut.descend(&problem, &c.stack, &c.basis, &mut step) {
                accepted += 1;
                assert_is_the_optimum(&step, &step_qp, t);
            }
        }
        assert!(degenerate > 50, "{degenerate} degenerate vertices");
        assert!(accepted * 4 >= tried * 3, "{accepted} of {tried} accepted");
    }

    /// The equality-constrained minimiser of `1/2 z^T H z + g^T z` with
    /// `C z = t` (`C` row-major `w x nz`), by the nullspace method in plain
    /// loops: an orthonormal basis of `C`'s row space and of its
    /// complement by Gram-Schmidt twice over `[C^T, I]`, the reduced
    /// Hessian solved by elimination. No `H^{-1}` and no sum of long
    /// vectors: a reference for weakly conditioned levels.
    fn nullspace_reference(h: &[f64], g: &[f64], c: &[Vec<f64>], t: &[f64]) -> Vec<f64> {
        let nz = g.len();
        let w = c.len();
        let mut basis: Vec<Vec<f64>> = Vec::new();
        let candidates = c.iter().cloned().chain((0..nz).map(|i| {
            let mut e = vec![0.0; nz];
            e[i] = 1.0;
            e
        }));
        for mut v in candidates {
            for _ in 0..2 {
                for b in &basis {
                    let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
                    v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-8 && basis.len() < nz {
                basis.push(v.iter().map(|x| x / norm).collect());
            }
        }
        assert_eq!(basis.len(), nz);
        let (y, n) = basis.split_at(w);
        let solve = |a: Vec<Vec<f64>>, b: Vec<f64>| -> Vec<f64> {
            let k = b.len();
            let mut m: Vec<Vec<f64>> = a
                .into_iter()
                .zip(b)
                .map(|(mut r, v)| {
                    r.push(v);
                    r
                })
                .collect();
            for col in 0..k {
                let p = (col..k)
                    .max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))
                    .unwrap();
                m.swap(col, p);
                for r in 0..k {
                    if r != col {
                        let f = m[r][col] / m[col][col];
                        for q in col..=k {
                            let v = m[col][q];
                            m[r][q] -= f * v;
                        }
                    }
                }
            }
            (0..k).map(|i| m[i][k] / m[i][i]).collect()
        };
        let dotv = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        // z_p = Y (C Y)^{-1} t.
        let cy: Vec<Vec<f64>> = c
            .iter()
            .map(|ci| y.iter().map(|yj| dotv(ci, yj)).collect())
            .collect();
        let a = solve(cy, t.to_vec());
        let mut z = vec![0.0; nz];
        for (yj, aj) in y.iter().zip(&a) {
            z.iter_mut().zip(yj).for_each(|(zi, v)| *zi += aj * v);
        }
        // (N^T H N) b = -N^T (H z_p + g).
        let hv = |v: &[f64]| -> Vec<f64> {
            (0..nz)
                .map(|i| (0..nz).map(|j| h[i + j * nz] * v[j]).sum())
                .collect()
        };
        let hz = hv(&z);
        let grad: Vec<f64> = hz.iter().zip(g).map(|(a, b)| a + b).collect();
        let hn: Vec<Vec<f64>> = n.iter().map(|v| hv(v)).collect();
        let reduced: Vec<Vec<f64>> = n
            .iter()
            .map(|a| hn.iter().map(|hb| dotv(a, hb)).collect())
            .collect();
        let b = solve(reduced, n.iter().map(|a| -dotv(a, &grad)).collect());
        for (nj, bj) in n.iter().zip(&b) {
            z.iter_mut().zip(nj).for_each(|(zi, v)| *zi += bj * v);
        }
        z
    }

    /// On weakly conditioned levels (one direction of `M` scaled down to
    /// 3e-3 to 3e-4, the residual along it, tight velocity bounds: the
    /// unconstrained minimiser hundreds to thousands of times longer than
    /// the step), an accepted set's step is its KKT point to 1e-12
    /// relative, against the nullspace method; before the refinement of
    /// [`Shortcut::refine_stationarity`] it missed by up to 1e-9 and more.
    #[test]
    fn an_accepted_set_is_its_kkt_point_on_a_weakly_conditioned_level() {
        let mut rng = Lcg(31);
        let (mut accepted, mut cancelled) = (0, 0);
        for t in 0..200 {
            let n = [7, 9, 12][t % 3];
            let rows = [3, 5, 7][(t / 3) % 3].min(n - 2);
            let bound = [0.02, 0.05, 0.2][(t / 9) % 3];
            let bounds = ConstantRows::joint_box(
                vec![-bound; n],
                vec![bound; n],
                crate::constraints::ConstraintKind::Hard,
                crate::constraints::JointBounds::Velocity,
            );
            let mut c = level_case(&mut rng, n, rows, true, vec![bounds]);
            let nz = c.basis.free();
            let weak = [3e-3, 1e-3, 3e-4][t % 3];
            let j = t % nz;
            for v in &mut c.m.col_as_slice_mut(j)[..rows] {
                *v *= weak;
            }
            let (problem, _, set) = problem_and_optimum(&c);
            let mut shortcut = Shortcut::new(c.n, c.rows, c.stack.len(), 1, 1e-9);
            shortcut.guesses[0] = set.clone();
            let mut step = vec![0.0; n];
            if set.is_empty() || !shortcut.solve(&problem, &c.stack, &c.basis, &mut step) {
                continue;
            }
            // As the hierarchy does after an accepted set.
            shortcut.refine_if_needed(&problem, &c.stack, &c.basis, &mut step);
            accepted += 1;
            let members = shortcut.set.members().to_vec();
            let z_norm = norm2(&shortcut.z[..nz]);
            cancelled += usize::from(norm2(&shortcut.z_u[..nz]) > 100.0 * z_norm);
            // The level's QP: H = M^T M + mu I, g = M^T r; the set's rows
            // at their bounds.
            let mut h = vec![0.0; nz * nz];
            let mut g = vec![0.0; nz];
            for b in 0..nz {
                let mb = &c.m.col_as_slice(b)[..rows];
                for a in 0..nz {
                    h[a + b * nz] = dot(&c.m.col_as_slice(a)[..rows], mb);
                }
                h[b + b * nz] += MU;
                g[b] = dot(mb, &c.residual);
            }
            let normals: Vec<Vec<f64>> = members
                .iter()
                .map(|&(r, _)| {
                    (0..nz)
                        .map(|j| c.stack.row_times(r, c.basis.column(j)))
                        .collect()
                })
                .collect();
            let targets: Vec<f64> = members
                .iter()
                .map(|&(r, side)| {
                    let (lo, hi) = c.stack.level_bounds(0, r);
                    (if side > 0.0 { lo } else { hi }) - c.stack.val[r]
                })
                .collect();
            let z_ref = nullspace_reference(&h, &g, &normals, &targets);
            let mut step_ref = vec![0.0; n];
            c.basis.step_into(&z_ref, &mut step_ref);
            let norm = norm2(&step_ref);
            for (i, (s, r)) in step.iter().zip(&step_ref).enumerate() {
                assert!(
                    (s - r).abs() <= 1e-9 * (1.0 + norm),
                    "case {t}: joint {i}: {s} against the nullspace method's {r} (|z_u| / |z| = {:.0})",
                    norm2(&shortcut.z_u[..nz]) / z_norm
                );
            }
        }
        assert!(
            accepted >= 100 && cancelled >= 30,
            "{accepted} accepted, {cancelled} with |z_u| > 100 |z|"
        );
    }

    /// A whole-body level's failed shortcuts pause it for 0, 1, 2, 4, 8,
    /// 8 .. ticks, a success ends the pause, and an arm's level never
    /// pauses.
    #[test]
    fn failed_shortcuts_pause_a_whole_body_level_for_doubling_ticks() {
        let mut shortcut = Shortcut::new(WIDE_MIN_N, 4, 8, 2, 1e-9);
        let wide = WIDE_MIN_N;
        // Ticks until the level's shortcut runs again, after each failure.
        let mut pauses = Vec::new();
        for _ in 0..6 {
            assert!(!shortcut.paused(0, wide));
            shortcut.record(0, wide, false);
            let mut skipped = 0;
            while shortcut.paused(0, wide) {
                skipped += 1;
            }
            pauses.push(skipped);
        }
        assert_eq!(pauses, [0, 1, 2, 4, 8, 8]);
        // A success: no pause after the next failure either.
        shortcut.record(0, wide, true);
        assert!(!shortcut.paused(0, wide));
        shortcut.record(0, wide, false);
        assert!(!shortcut.paused(0, wide));
        shortcut.record(0, wide, false);
        assert!(shortcut.paused(0, wide));
        // Level 1 is separate; an arm-sized level never pauses.
        assert!(!shortcut.paused(1, wide));
        for _ in 0..4 {
            shortcut.record(1, wide - 1, false);
            assert!(!shortcut.paused(1, wide - 1));
        }
        // `reset` forgets the pauses.
        shortcut.record(0, wide, false);
        shortcut.reset();
        assert!(!shortcut.paused(0, wide));
    }

    /// A level whose last set has every side swapped against its optimum
    /// (a loop that alternates) is solved from its older set: the step is
    /// the QP's optimum, the level is then marked as alternating, and the
    /// set it started with becomes the older one.
    #[test]
    fn an_alternating_level_is_solved_from_its_older_set() {
        let mut rng = Lcg(17);
        let mut from_older = 0;
        for t in 0..300 {
            let n = [6, 9, 14][t % 3];
            let c = case(&mut rng, n, 1 + t % 3, 2 + t % 5, t % 2 == 1);
            let (problem, step_qp, set) = problem_and_optimum(&c);
            if set.is_empty() || set.len() > c.basis.free() {
                continue;
            }
            let swapped: Vec<(usize, f64)> = set.iter().map(|&(r, side)| (r, -side)).collect();
            for alternating in [false, true] {
                let mut shortcut = Shortcut::new(c.n, c.rows, c.stack.len(), 1, 1e-9);
                shortcut.guesses[0] = swapped.clone();
                shortcut.older[0] = set.clone();
                shortcut.alternating[0] = alternating;
                let mut step = vec![0.0; n];
                assert!(
                    shortcut.solve(&problem, &c.stack, &c.basis, &mut step),
                    "case {t}: the QP's set {set:?} was refused"
                );
                assert_is_the_optimum(&step, &step_qp, t);
                if shortcut.guesses[0] == set {
                    from_older += 1;
                    shortcut.finish_level(0);
                    assert!(shortcut.alternating[0], "case {t}");
                    assert_eq!(shortcut.older[0], swapped, "case {t}");
                }
                shortcut.reset();
                assert!(shortcut.guesses[0].is_empty() && shortcut.older[0].is_empty());
                assert!(!shortcut.alternating[0]);
            }
        }
        assert!(
            from_older > 100,
            "{from_older} levels solved from the older set"
        );
    }

    /// The fixed-size Gram matrix gives the general loop's bits (zero and
    /// signed-zero entries included), for 1 to 6 rows.
    #[test]
    fn the_fixed_size_gram_matrix_gives_the_general_loops_bits() {
        let mut rng = Lcg(13);
        for case in 0..400 {
            let rows = 1 + case % 6;
            let nz = 1 + (case * 7) % 20;
            let mut m = crate::solver::kernels::zeros_padded(rows + case % 3, nz);
            for j in 0..nz {
                for r in 0..rows {
                    m[(r, j)] = match (rng.range(0.0, 6.0)) as usize {
                        0 => 0.0,
                        1 => -0.0,
                        _ => rng.range(-2.0, 2.0),
                    };
                }
            }
            // The general loop of `Shortcut::factor`.
            let mut expected = vec![0.0; rows * rows];
            for j in 0..nz {
                let col = &m.col_as_slice(j)[..rows];
                for b in 0..rows {
                    if col[b] != 0.0 {
                        axpy(
                            col[b],
                            &col[b..],
                            &mut expected[b + b * rows..(b + 1) * rows],
                        );
                    }
                }
            }
            let mut got = vec![0.0; rows * rows];
            match rows {
                1 => gram_lower_fixed::<1>(&m, nz, &mut got),
                2 => gram_lower_fixed::<2>(&m, nz, &mut got),
                3 => gram_lower_fixed::<3>(&m, nz, &mut got),
                4 => gram_lower_fixed::<4>(&m, nz, &mut got),
                5 => gram_lower_fixed::<5>(&m, nz, &mut got),
                _ => gram_lower_fixed::<6>(&m, nz, &mut got),
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&expected), "{rows} rows, {nz} columns");
        }
    }
}
