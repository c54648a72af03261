// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! A level QP whose rows are all joint bounds, solved in joint space with
//! the bounds as simple bounds: the cascade's whole-body levels at a vertex
//! of their limits.
//!
//! The level QP in the remaining freedom `Z` (`n x r`, orthonormal),
//!
//! ```text
//! min_z  1/2 s |A Z z + res|^2 + 1/2 delta |z|^2   s.t.  l <= (Z z)_J <= u,
//! ```
//!
//! is, in the step `d = Z z` (`|z| = |d|` since `Z` is orthonormal),
//!
//! ```text
//! min_d  1/2 s |A d + res|^2 + 1/2 delta |d|^2
//!   s.t. Y^T d = 0,  d_B = 0,  l <= d_J <= u,
//! ```
//!
//! with `B` the joints `Z` holds fixed (rows of `Z` within the rank
//! tolerance of zero: joints frozen by the levels above) and `Y` (`n x p`)
//! an orthonormal basis of what `Z` leaves out of the other joints. At a
//! vertex most joints sit at a bound: a working set `W` fixes them, and its
//! equality-constrained problem has only the free joints `F` as unknowns,
//! tied by the `p` rows `Y_F^T d_F = -Y_W^T d_W`. On a 48-joint chain below a
//! pose level that is about 8 unknowns and 6 rows, where the z-space QP has
//! 42 unknowns and re-adds 40 dense rows.
//!
//! The working set is found by Goldfarb and Idnani's dual method, as the
//! dense backend does in z-space, with the same warm start: the level's
//! set of the previous tick (the joint-space solver's, or the dense
//! backend's when that solved the level), each joint held at the wrong one
//! of its two bounds moved to the other once (a loop whose joints sit at
//! their velocity bounds swaps many sides from one tick to the next), then
//! fixed joints with a multiplier of the wrong sign released until none is.
//! From that dual feasible point the most violated bound is pushed to its
//! value; a fixed joint whose multiplier reaches zero on the way leaves.
//! Each step solves the set's equality-constrained problem afresh: its
//! sizes are a few joints and rows.
//!
//! A level whose level above was just solved here (or its set remembered)
//! starts instead from that level's answer, `d = 0`, which is feasible
//! here, with the joints the level above ended at their bounds held: a
//! primal active-set descent (the shortcut's, in joint space). Its dual
//! start would have to release every multiplier of the wrong sign first,
//! and on a 48-joint chain that took 40 to 150 steps where the descent
//! takes a few. At a degenerate vertex (more joints at bounds than
//! directions) held joints are freed until the free ones span `Y`.
//!
//! An answer is returned only when it is certified: every free joint within
//! its bounds, every fixed joint's multiplier of the right sign (a KKT point
//! of a strictly convex QP, so its optimum). Anything else (a level that
//! does not start at a vertex, a set whose free joints cannot meet the rows
//! `Y_F^T`, a factorisation that fails, too many steps) gives up, and the
//! caller solves the z-space QP instead.

use super::fallback_qp::within;
use super::freeze::{Blocking, FREEZE_WEIGHT};
use super::kernels::{
    axpy, cholesky, cholesky_solve, dot, gemv, householder_apply_q, householder_apply_qt,
    householder_qr,
};

/// A working set to start from may leave at most this many directions of
/// the freedom off its bounds: a level further from a vertex goes to the
/// z-space QP.
const MAX_OFF_VERTEX: usize = 8;

/// At most this many changes of the working set per solve.
const MAX_STEPS: u32 = 400;

/// A working set's free joints give `Y_F` a column that keeps at most this
/// share of its norm outside the others' span: the set is degenerate.
const DEPENDENT: f64 = 1e-8;

/// A joint's state in a working set.
const FREE: i8 = 0;
const AT_LOWER: i8 = -1;
const AT_UPPER: i8 = 1;
/// Both bounds equal: fixed whatever its multiplier.
const EQUAL: i8 = 2;

/// The level's problem in joint space (see the module docs).
#[derive(Debug, Clone, Copy)]
pub(super) struct VertexProblem<'a> {
    /// The level's index (its warm start).
    pub(super) level: usize,
    /// `Z`, column-major `n x r`.
    pub(super) basis: &'a [f64],
    pub(super) free: usize,
    /// The level's task Jacobian `A_k`, column-major `rows x n`.
    pub(super) jacobian: &'a [f64],
    pub(super) rows: usize,
    /// `res = A_k qdot_{k-1} - b_k`.
    pub(super) residual: &'a [f64],
    /// The objective's scale `s` and damping `delta`.
    pub(super) scale: f64,
    pub(super) damping: f64,
    /// A row of `Z` this short (relative to a unit row) fixes its joint.
    pub(super) rank_tolerance: f64,
    /// The relative tolerance of a bound: a free joint within
    /// `tol (1 + |b|)` of it is feasible.
    pub(super) tolerance: f64,
}

/// The joint-space solver's buffers, sized at build.
#[derive(Debug)]
pub(super) struct VertexQp {
    n: usize,
    /// Per joint: the level's bounds on `d` (infinite where there is none).
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per level: each joint's state in the last working set, in the one
    /// before it, and whether the sets alternate (the last is more like the
    /// one before the previous than like the previous); a set being
    /// remembered.
    warm: Vec<Vec<i8>>,
    older: Vec<Vec<i8>>,
    alternating: Vec<bool>,
    /// The level whose set was remembered last in this cascade, and
    /// whether the last certified solve descended from the level above's
    /// vertex.
    last: Option<usize>,
    descended: bool,
    next: Vec<i8>,
    /// Per joint: its state now, and whether `Z` leaves it free (`F_0`).
    state: Vec<i8>,
    var: Vec<bool>,
    /// `Y` (`n x p`, rows of fixed joints zero; column-major in `y`,
    /// row-major in `yr`), the squared norms of what `Y` does not yet span
    /// of each unit vector, and a column scratch.
    y: Vec<f64>,
    yr: Vec<f64>,
    p: usize,
    nu: Vec<f64>,
    w: Vec<f64>,
    /// `F_0` as a list (`nv` joints), the working set's free joints (`nf`)
    /// and fixed ones (`nw`), and `Y_F`, factorised in place.
    vars: Vec<usize>,
    nv: usize,
    free: Vec<usize>,
    nf: usize,
    fixed: Vec<usize>,
    nw: usize,
    yf: Vec<f64>,
    v0: Vec<f64>,
    beta: Vec<f64>,
    /// `Q^T A_F^T` (`|F| x rows`), and `A^T` (`n x rows`, its joints'
    /// gradient entries outside `F_0` zero).
    af: Vec<f64>,
    at: Vec<f64>,
    /// `[t; u]`, then `d_F`; the Gram matrix of the reduced problem and its
    /// right-hand side.
    x: Vec<f64>,
    gram: Vec<f64>,
    rhs: Vec<f64>,
    /// `A d + res`, the step `d`, the gradient `s A^T (A d + res) + delta d`,
    /// `mu` (the rows `Y^T`' multipliers) and each joint's bound multiplier.
    rho: Vec<f64>,
    d: Vec<f64>,
    grad: Vec<f64>,
    mu: Vec<f64>,
    lambda: Vec<f64>,
    /// The step and multipliers where a push starts.
    d0: Vec<f64>,
    lambda0: Vec<f64>,
    /// A free joint's dependence on the fixed ones, and a scratch for it.
    r: Vec<f64>,
    mu0: Vec<f64>,
    /// The nullspace update's scratch ([`Self::shrink_and_freeze`]): two
    /// matrices of up to `n x (n + rows)`, a square one, norms, each
    /// joint's candidate (plus one, zero if none), and the candidates
    /// frozen.
    sv: Vec<f64>,
    cb: Vec<f64>,
    sq: Vec<f64>,
    norms: Vec<f64>,
    mark: Vec<usize>,
    picked: Vec<usize>,
}

/// What [`VertexQp::shrink_and_freeze`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum JointSpaceUpdate {
    /// Rows were frozen: the new basis (`free` columns) is written; the
    /// tasks removed `rank`.
    Frozen { rank: usize, free: usize },
    /// No row has a certificate: nothing is frozen, and the basis is the
    /// caller's to shrink by the level's tasks.
    NothingFrozen,
}

/// The nullspace update after a level the joint-space solver answered
/// ([`VertexQp::shrink_and_freeze`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct ShrinkProblem<'a> {
    /// The level's task Jacobian `A_k`, column-major `rows x n`.
    pub(super) jacobian: &'a [f64],
    pub(super) rows: usize,
    pub(super) rank_tolerance: f64,
    pub(super) rank_floor: f64,
}

/// Why a working set has no equality-constrained solution here.
struct Degenerate;

impl VertexQp {
    /// Buffers for `n` joints, `levels` levels and at most `max_rows` task
    /// rows per level.
    pub(super) fn new(n: usize, levels: usize, max_rows: usize) -> Self {
        let m = max_rows.max(1);
        let g = n.max(m);
        Self {
            n,
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
            warm: vec![vec![FREE; n]; levels],
            older: vec![vec![FREE; n]; levels],
            alternating: vec![false; levels],
            last: None,
            descended: false,
            next: vec![FREE; n],
            state: vec![FREE; n],
            var: vec![false; n],
            y: vec![0.0; n * n],
            yr: vec![0.0; n * n],
            p: 0,
            nu: vec![0.0; n],
            w: vec![0.0; n],
            vars: vec![0; n],
            nv: 0,
            free: vec![0; n],
            nf: 0,
            fixed: vec![0; n],
            nw: 0,
            yf: vec![0.0; n * n],
            v0: vec![0.0; n],
            beta: vec![0.0; n],
            af: vec![0.0; n * m],
            at: vec![0.0; n * m],
            x: vec![0.0; n],
            gram: vec![0.0; g * g],
            rhs: vec![0.0; g],
            rho: vec![0.0; m],
            d: vec![0.0; n],
            grad: vec![0.0; n],
            mu: vec![0.0; n],
            lambda: vec![0.0; n],
            d0: vec![0.0; n],
            lambda0: vec![0.0; n],
            r: vec![0.0; n],
            mu0: vec![0.0; n],
            sv: vec![0.0; n * (n + m)],
            cb: vec![0.0; n * (n + m)],
            sq: vec![0.0; (n + m) * (n + m)],
            norms: vec![0.0; n + m],
            mark: vec![0; n],
            picked: Vec::with_capacity(n),
        }
    }

    /// The per-joint bounds on `d`, reset to none: the caller writes the
    /// level's.
    pub(super) fn bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        self.lo.fill(f64::NEG_INFINITY);
        self.hi.fill(f64::INFINITY);
        (&mut self.lo, &mut self.hi)
    }

    /// Whether [`Self::solve`] of level `k` with `free` directions starts
    /// from the vertex the level above just ended at: its set was the last
    /// remembered in this cascade, and it is near a vertex of this level.
    pub(super) fn starts_from_above(&self, k: usize, free: usize) -> bool {
        k > 0 && self.last == Some(k - 1) && near_vertex(&self.warm[k - 1], free)
    }

    /// Whether the last certified [`Self::solve`] descended from the level
    /// above's vertex.
    pub(super) fn descended(&self) -> bool {
        self.descended
    }

    /// A new cascade: no level's set is this cascade's yet.
    pub(super) fn begin_cascade(&mut self) {
        self.last = None;
    }

    /// Forgets every level's working set.
    pub(super) fn reset_warm_start(&mut self) {
        for w in self.warm.iter_mut().chain(&mut self.older) {
            w.fill(FREE);
        }
        self.alternating.fill(false);
    }

    /// A working set to remember ([`Self::remember`]), cleared: the caller
    /// writes each joint's side (`-1` lower, `+1` upper, `0` free).
    pub(super) fn next_set(&mut self) -> &mut [i8] {
        self.next.fill(FREE);
        &mut self.next
    }

    /// Level `k`'s final working set ([`Self::next_set`]) for its next
    /// start. As the dense backend does: while the sets alternate from one
    /// tick to the next (a loop whose joints swap between their velocity
    /// bounds), the next start is the set before the previous.
    pub(super) fn remember(&mut self, k: usize) {
        let common = |set: &[i8]| {
            set.iter()
                .zip(&self.next)
                .filter(|(a, b)| **a != FREE && a == b)
                .count()
        };
        self.alternating[k] = common(&self.older[k]) > common(&self.warm[k]);
        std::mem::swap(&mut self.older[k], &mut self.warm[k]);
        self.warm[k].copy_from_slice(&self.next);
        self.last = Some(k);
    }

    /// The step `d` of the last certified solve.
    pub(super) fn step(&self) -> &[f64] {
        &self.d
    }

    /// Joint `j`'s bound multiplier in the last certified solve (the dense
    /// QP's convention: `>= 0` at a lower bound, `<= 0` at an upper one,
    /// zero if free) and its side: `-1` lower, `+1` upper, `0` free.
    pub(super) fn joint_answer(&self, j: usize) -> (f64, i8) {
        match self.state[j] {
            FREE => (0.0, 0),
            AT_LOWER => (self.lambda[j], -1),
            AT_UPPER => (self.lambda[j], 1),
            _ => (self.lambda[j], if self.lambda[j] >= 0.0 { -1 } else { 1 }),
        }
    }

    /// Solves the level's problem (bounds from [`Self::bounds_mut`]):
    /// `Some(steps)` with a certified optimum in [`Self::step`], or `None`
    /// when it gives up (see the module docs).
    pub(super) fn solve(&mut self, p: &VertexProblem<'_>) -> Option<u32> {
        let k = p.level;
        // The starts: the vertex the level above just ended at, then the
        // level's own set. Neither near a vertex: the z-space QP costs less.
        let above = self.starts_from_above(k, p.free);
        let own = near_vertex(
            if self.alternating[k] {
                &self.older[k]
            } else {
                &self.warm[k]
            },
            p.free,
        );
        if !(above || own) || !self.complement(p) {
            return None;
        }
        let n = self.n;
        let rows = p.rows;
        for (j, col) in p.jacobian[..rows * n].chunks_exact(rows.max(1)).enumerate() {
            for (c, &v) in col.iter().enumerate() {
                self.at[j + c * n] = if self.var[j] { v } else { 0.0 };
            }
        }
        self.descended = false;
        if above {
            if let Some(steps) = self.descend_from_above(p) {
                self.next.copy_from_slice(&self.state);
                self.remember(k);
                self.descended = true;
                return Some(steps);
            }
        }
        if !own {
            return None;
        }
        // The warm start, kept to the bounds that exist now.
        for j in 0..n {
            let side = if self.alternating[k] {
                self.older[k][j]
            } else {
                self.warm[k][j]
            };
            self.state[j] = self.start_state(j, side, f64::is_finite);
        }
        self.equality_solve(p).ok()?;
        // A joint held at the wrong one of its bounds moves to the other,
        // once (a loop whose joints sit at their velocity bounds swaps many
        // sides from one tick to the next).
        let mut flipped = false;
        for j in 0..n {
            let flip = match self.state[j] {
                AT_LOWER => self.lambda[j] < 0.0 && self.hi[j].is_finite(),
                AT_UPPER => self.lambda[j] > 0.0 && self.lo[j].is_finite(),
                _ => false,
            };
            if flip {
                self.state[j] = -self.state[j];
                flipped = true;
            }
        }
        if flipped {
            self.equality_solve(p).ok()?;
        }
        // Dual feasible: the most wrong multiplier leaves, until none is
        // (the empty set is).
        let mut steps = 0;
        while let Some(j) = self.most_wrong_sign() {
            self.state[j] = FREE;
            steps += 1;
            self.equality_solve(p).ok()?;
        }
        // Goldfarb and Idnani's steps: the most violated bound is pushed to
        // its value; a fixed joint whose multiplier reaches zero on the way
        // leaves, and the push goes on from there.
        while let Some((jp, side)) = self.most_violated(p) {
            // The pushed joint's multiplier so far.
            let mut pushed = 0.0;
            loop {
                steps += 1;
                if steps > MAX_STEPS {
                    return None;
                }
                if self.dependency(jp) {
                    // The fixed joints hold `d_jp` already: a dual step
                    // alone, until the multiplier of a fixed joint it
                    // depends on reaches zero; that joint leaves (the point
                    // stays, the factor is the new set's) and the push goes
                    // on.
                    self.lambda[jp] = pushed;
                    let i = self.exchange(jp, side)?;
                    self.state[i] = FREE;
                    self.lambda[i] = 0.0;
                    pushed = self.lambda[jp];
                    self.d0[..n].copy_from_slice(&self.d[..n]);
                    self.lambda0[..n].copy_from_slice(&self.lambda[..n]);
                    self.equality_solve(p).ok()?;
                    self.d[..n].copy_from_slice(&self.d0[..n]);
                    self.lambda[..n].copy_from_slice(&self.lambda0[..n]);
                    continue;
                }
                self.d0[..n].copy_from_slice(&self.d[..n]);
                self.lambda0[..n].copy_from_slice(&self.lambda[..n]);
                self.lambda0[jp] = pushed;
                self.state[jp] = side;
                self.equality_solve(p).ok()?;
                // The first fixed joint whose multiplier turns on the way
                // from the current point (t = 0) to the push's end (t = 1).
                let (mut t, mut leaves) = (1.0, None);
                for i in 0..n {
                    let (l0, l1) = (self.lambda0[i], self.lambda[i]);
                    let turns = match self.state[i] {
                        AT_LOWER => l1 < 0.0,
                        AT_UPPER => l1 > 0.0,
                        _ => false,
                    };
                    if i != jp && turns {
                        let ti = (l0 / (l0 - l1)).max(0.0);
                        if ti < t {
                            (t, leaves) = (ti, Some(i));
                        }
                    }
                }
                let Some(i) = leaves else {
                    // The whole push: the joint is at its bound.
                    break;
                };
                for j in 0..n {
                    self.d[j] = self.d0[j] + t * (self.d[j] - self.d0[j]);
                    self.lambda[j] = self.lambda0[j] + t * (self.lambda[j] - self.lambda0[j]);
                }
                pushed = self.lambda[jp];
                self.state[i] = FREE;
                self.lambda[i] = 0.0;
                self.state[jp] = FREE;
            }
        }
        // Certified: no free joint out of its bounds (above), no fixed one
        // with a multiplier of the wrong sign.
        if self.most_wrong_sign().is_some() {
            return None;
        }
        self.next.copy_from_slice(&self.state);
        self.remember(p.level);
        Some(steps)
    }

    /// Joint `j`'s state at the start of a solve from a remembered `side`:
    /// free outside `F_0`, fixed where its bounds are equal, held at the
    /// side's bound if `holds` it, else free.
    fn start_state(&self, j: usize, side: i8, holds: impl Fn(f64) -> bool) -> i8 {
        let (lo, hi) = (self.lo[j], self.hi[j]);
        if !self.var[j] {
            FREE
        } else if lo == hi {
            EQUAL
        } else {
            match side {
                AT_LOWER if holds(lo) => AT_LOWER,
                AT_UPPER if holds(hi) => AT_UPPER,
                _ => FREE,
            }
        }
    }

    /// Primal active-set steps from `d = 0`, the level above's answer
    /// (feasible for this level's bounds), with the joints the level above
    /// ended at their bounds held there: at a vertex the levels above leave
    /// no room to move off, this level's optimum is that vertex or a few
    /// exchanges from it. Each step solves the set's equality problem and
    /// moves towards its minimiser, stopping at the first free joint that
    /// reaches a bound (which joins); once the minimiser is feasible, the
    /// fixed joint with the most wrong multiplier leaves. `None` when the
    /// start is not a vertex of this level or a set has no equality
    /// solution (the caller starts from the level's own set instead).
    fn descend_from_above(&mut self, p: &VertexProblem<'_>) -> Option<u32> {
        let n = self.n;
        let above = p.level - 1;
        // The start: a joint of the level above's set is held only where
        // its bound on that side is zero here (to the tolerance), and
        // `d = 0` must be within every bound.
        let at = |b: f64| b.abs() <= p.tolerance * (1.0 + b.abs());
        for j in 0..n {
            if self.var[j] && !within(0.0, self.lo[j], self.hi[j], p.tolerance) {
                return None;
            }
            self.state[j] = self.start_state(j, self.warm[above][j], at);
            self.d0[j] = 0.0;
        }
        // At a degenerate vertex (more joints at their bounds than the
        // level has directions) the free joints' rows of `Y` leave part of
        // it unspanned: held joints are freed, the one with the most
        // outside the span first, until they span it.
        if !self.span_by_free_joints() {
            return None;
        }
        let mut steps = 0;
        loop {
            self.equality_solve(p).ok()?;
            // From the current point (d0) towards the set's minimiser (d):
            // the first free joint to cross a bound by more than the
            // tolerance, and the fraction of the way.
            let (mut t, mut block) = (1.0, None);
            for j in 0..n {
                if self.state[j] != FREE || !self.var[j] {
                    continue;
                }
                let (d, c, lo, hi) = (self.d[j], self.d0[j], self.lo[j], self.hi[j]);
                let (side, bound) = if d - hi > p.tolerance * (1.0 + hi.abs()) {
                    (AT_UPPER, hi)
                } else if lo - d > p.tolerance * (1.0 + lo.abs()) {
                    (AT_LOWER, lo)
                } else {
                    continue;
                };
                let tj = ((bound - c) / (d - c)).clamp(0.0, 1.0);
                if tj < t {
                    (t, block) = (tj, Some((j, side)));
                }
            }
            if let Some((j, side)) = block {
                for i in 0..n {
                    self.d0[i] += t * (self.d[i] - self.d0[i]);
                }
                self.state[j] = side;
            } else {
                // The minimiser is feasible: an optimum if no fixed joint
                // has a multiplier of the wrong sign.
                let Some(j) = self.most_wrong_sign() else {
                    return Some(steps);
                };
                self.d0[..n].copy_from_slice(&self.d[..n]);
                self.state[j] = FREE;
            }
            steps += 1;
            if steps > MAX_STEPS {
                return None;
            }
        }
    }

    /// Frees held joints (not those with equal bounds) until the free
    /// joints' rows of `Y` span `R^p`: Gram-Schmidt on the free rows, then
    /// the held joint whose row has the most outside their span, each in
    /// turn. `false` when no held row adds to the span.
    fn span_by_free_joints(&mut self) -> bool {
        let pc = self.p;
        // An orthonormal basis of the span so far, column-major in `gram`
        // (`pc x rank`); joint `j`'s row of `Y` with the span taken out
        // (twice) in `rhs`, and its norm.
        let outside = |s: &mut Self, rank: usize, j: usize| -> f64 {
            let (gram, v) = (&s.gram, &mut s.rhs[..pc]);
            v.copy_from_slice(&s.yr[j * pc..(j + 1) * pc]);
            for _ in 0..2 {
                for col in gram[..rank * pc].chunks_exact(pc) {
                    axpy(-dot(col, v), col, v);
                }
            }
            dot(v, v).sqrt()
        };
        let join = |s: &mut Self, rank: usize, len: f64| {
            for (g, &x) in s.gram[rank * pc..(rank + 1) * pc]
                .iter_mut()
                .zip(&s.rhs[..pc])
            {
                *g = x / len;
            }
        };
        let mut rank = 0;
        for j in 0..self.n {
            if rank == pc {
                return true;
            }
            if self.var[j] && self.state[j] == FREE {
                let len = outside(self, rank, j);
                if len > DEPENDENT.sqrt() {
                    join(self, rank, len);
                    rank += 1;
                }
            }
        }
        while rank < pc {
            let (mut best, mut most) = (None, DEPENDENT.sqrt());
            for j in 0..self.n {
                if self.var[j] && matches!(self.state[j], AT_LOWER | AT_UPPER) {
                    let len = outside(self, rank, j);
                    if len > most {
                        (best, most) = (Some(j), len);
                    }
                }
            }
            let Some(j) = best else {
                return false;
            };
            self.state[j] = FREE;
            let len = outside(self, rank, j);
            join(self, rank, len);
            rank += 1;
        }
        true
    }

    /// After a certified [`Self::solve`] of a level: the nullspace the
    /// levels below work in, in joint space, as `Nullspace::shrink` by the
    /// level's tasks and then `Freezer::freeze` would give it, for its
    /// candidates (`candidates`, each with its joint).
    ///
    /// With `C = [Y, Q_A]` (`Q_A` an orthonormal basis of the part of
    /// `A_k^T` outside `Y`, ranked as the nullspace's pivoted QR ranks
    /// `A_k Z`: the same norms), the shrunk nullspace is `{d : d_B = 0,
    /// C^T d = 0}`. Weights on the candidates' normals that sum them to
    /// zero there are `omega = S C_W c` with `C_R c = 0` (`W` the
    /// candidates, `R` the other joints of `F_0`): the multipliers are
    /// projected onto that space, and the rows are certified and picked as
    /// `freeze` does. The picked joints join `B`; the new basis is an
    /// orthonormal basis of the null space of `C`'s rows at the joints
    /// left, into `basis` (column-major `n x free`), and the picked
    /// candidates are in [`Self::picked`]; when none has a certificate the
    /// basis is left to the caller. `None` when a factor finds no room or
    /// the basis does not check out (`C^T Z_new` above `1e-9`): the caller
    /// updates the nullspace in z-space instead.
    pub(super) fn shrink_and_freeze(
        &mut self,
        p: &ShrinkProblem<'_>,
        candidates: &[(usize, Blocking)],
        basis: &mut [f64],
    ) -> Option<JointSpaceUpdate> {
        let (n, pc, rows) = (self.n, self.p, p.rows);
        // A_k^T on F_0, its part in Y taken out (twice).
        for c in 0..rows {
            let col = &mut self.sv[c * n..(c + 1) * n];
            for j in 0..n {
                col[j] = if self.var[j] {
                    p.jacobian[c + j * rows]
                } else {
                    0.0
                };
            }
            for _ in 0..2 {
                for y in self.y[..n * pc].chunks_exact(n) {
                    let d = dot(y, col);
                    axpy(-d, y, col);
                }
            }
        }
        self.cb[..n * pc].copy_from_slice(&self.y[..n * pc]);
        let rank = span_and_complement(
            &mut self.sv,
            n,
            rows,
            p.rank_tolerance,
            p.rank_floor,
            &mut self.cb[n * pc..],
            &mut self.norms,
            false,
        )?;
        let mc = pc + rank;
        // The candidates' joints; the rows of C at the other joints of F_0
        // as columns (mc x rest).
        self.mark.fill(0);
        for (i, (j, _)) in candidates.iter().enumerate() {
            if !self.var[*j] || self.mark[*j] != 0 {
                return None;
            }
            self.mark[*j] = i + 1;
        }
        let w = candidates.len();
        let mut rest = 0;
        for &j in &self.vars[..self.nv] {
            if self.mark[j] == 0 {
                for c in 0..mc {
                    self.sv[c + rest * mc] = self.cb[j + c * n];
                }
                rest += 1;
            }
        }
        // N = null(C_R) (mc x nn), the last columns of a completed basis.
        let rr = span_and_complement(
            &mut self.sv,
            mc,
            rest,
            1e-9,
            0.0,
            &mut self.sq,
            &mut self.norms,
            true,
        )?;
        let nn = mc - rr;
        // U = S C_W N (w x nn), then the weights' projection onto range(U).
        let null = &self.sq[rr * mc..mc * mc];
        for c in 0..nn {
            let nc = &null[c * mc..(c + 1) * mc];
            for (i, (j, b)) in candidates.iter().enumerate() {
                let row: f64 = (0..mc).map(|k| self.cb[j + k * n] * nc[k]).sum();
                self.sv[i + c * w] = b.side * row;
            }
        }
        let ru = span_and_complement(
            &mut self.sv,
            w,
            nn,
            1e-12,
            0.0,
            &mut self.sq[mc * mc..],
            &mut self.norms,
            false,
        )?;
        let qu = &self.sq[mc * mc..mc * mc + w * ru];
        let weights = &mut self.x[..w];
        weights.fill(0.0);
        for col in qu.chunks_exact(w.max(1)) {
            let c: f64 = col
                .iter()
                .zip(candidates)
                .map(|(q, (_, b))| q * b.weight)
                .sum();
            for (x, q) in weights.iter_mut().zip(col) {
                *x += c * q;
            }
        }
        let largest = weights.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
        let floor = FREEZE_WEIGHT * largest;
        let certificate = weights
            .iter()
            .zip(candidates)
            .all(|(&x, (_, b))| b.equality || x >= -floor);
        self.picked.clear();
        if !(largest.is_nan() || largest <= 0.0 || !certificate) {
            for (i, (&x, (_, b))) in weights.iter().zip(candidates).enumerate() {
                if b.equality || x > floor {
                    self.picked.push(i);
                }
            }
        }
        // Nothing frozen: the tasks' update alone, which the nullspace's
        // own blocked update does for less than a completed basis of the
        // joints left.
        if self.picked.is_empty() {
            return Some(JointSpaceUpdate::NothingFrozen);
        }
        // The joints left, and null(C_{left}^T): the rows of C there as a
        // matrix (left x mc), its column span completed.
        for &i in &self.picked {
            self.mark[candidates[i].0] = usize::MAX;
        }
        let mut left = 0;
        for &j in &self.vars[..self.nv] {
            if self.mark[j] != usize::MAX {
                self.free[left] = j;
                left += 1;
            }
        }
        for c in 0..mc {
            for (f, &j) in self.free[..left].iter().enumerate() {
                self.sv[f + c * left] = self.cb[j + c * n];
            }
        }
        let rc = span_and_complement(
            &mut self.sv,
            left,
            mc,
            1e-9,
            0.0,
            &mut self.sq,
            &mut self.norms,
            true,
        )?;
        let free = left - rc;
        let out = &mut basis[..n * free];
        out.fill(0.0);
        for c in 0..free {
            let q = &self.sq[(rc + c) * left..(rc + c + 1) * left];
            for (f, &j) in self.free[..left].iter().enumerate() {
                out[j + c * n] = q[f];
            }
        }
        // The check: C^T Z_new = 0.
        for zc in out.chunks_exact(n) {
            for cc in self.cb[..n * mc].chunks_exact(n) {
                if dot(cc, zc).abs() > 1e-9 {
                    return None;
                }
            }
        }
        Some(JointSpaceUpdate::Frozen { rank, free })
    }

    /// The candidates [`Self::shrink_and_freeze`] froze (their indices).
    pub(super) fn picked(&self) -> &[usize] {
        &self.picked
    }

    /// Whether free joint `j` is fixed by the fixed ones through `Y`
    /// (`d_j` a combination `r^T d_W` for every `d` in the freedom), with
    /// the factor of the last [`Self::equality_solve`]: then `r` is in
    /// `self.r`. That is when `j`'s unit vector has nothing outside the span
    /// of `Y_F`'s columns (`Q_2^T e_j = 0`); `r = -Y_W R^{-1} Q_1^T e_j`.
    fn dependency(&mut self, j: usize) -> bool {
        let (n, nf, pc) = (self.n, self.nf, self.p);
        let Some(f) = self.free[..nf].iter().position(|&i| i == j) else {
            return false;
        };
        let e = &mut self.x[..nf];
        e.fill(0.0);
        e[f] = 1.0;
        let yf = &self.yf[..nf * pc];
        householder_apply_qt(yf, nf, pc, &self.v0, &self.beta, e);
        if dot(&e[pc..], &e[pc..]).sqrt() > DEPENDENT.sqrt() {
            return false;
        }
        for i in (0..pc).rev() {
            let s: f64 = (i + 1..pc).map(|c| yf[i + c * nf] * self.mu0[c]).sum();
            self.mu0[i] = (e[i] - s) / yf[i + i * nf];
        }
        for i in 0..n {
            self.r[i] = if self.state[i] == FREE {
                0.0
            } else {
                -(0..pc)
                    .map(|k| self.yr[i * pc + k] * self.mu0[k])
                    .sum::<f64>()
            };
        }
        true
    }

    /// The exchange that brings joint `j` (dependent on the fixed ones by
    /// `self.r`, see [`Self::dependency`]) into the set at `side`: its
    /// multiplier `theta` grows from zero with the side's sign while each
    /// fixed joint's goes `lambda_i - theta r_i`, until the first reaches
    /// zero. Applied to the current point (`lambda`); returns the joint that
    /// leaves, `None` when none does (the bounds cannot all hold).
    fn exchange(&mut self, j: usize, side: i8) -> Option<usize> {
        let n = self.n;
        // theta = sign * t, t >= 0.
        let sign = if side == AT_LOWER { 1.0 } else { -1.0 };
        let (mut t, mut leaves) = (f64::INFINITY, None);
        for i in 0..n {
            let rate = sign * self.r[i];
            let ratio = match self.state[i] {
                AT_LOWER if rate > 0.0 => self.lambda[i].max(0.0) / rate,
                AT_UPPER if rate < 0.0 => self.lambda[i].min(0.0) / rate,
                _ => continue,
            };
            if ratio < t {
                (t, leaves) = (ratio, Some(i));
            }
        }
        let i = leaves?;
        for k in 0..n {
            if self.state[k] != FREE {
                self.lambda[k] -= sign * t * self.r[k];
            }
        }
        self.lambda[j] = sign * t;
        Some(i)
    }

    /// `F_0` (the joints `Z` leaves free) and an orthonormal basis `Y` of
    /// what `Z` leaves out of them: pivoted Gram-Schmidt on the columns of
    /// `I - Z Z^T`, each the unit vector with the most left outside the
    /// columns taken, twice orthogonalised. `false` when `Z` holds more
    /// than its joints leave room for (not orthonormal to the tolerance).
    fn complement(&mut self, p: &VertexProblem<'_>) -> bool {
        let (n, r) = (self.n, p.free);
        let z = &p.basis[..n * r];
        // Squared row norms of Z.
        let rn = &mut self.w[..n];
        rn.fill(0.0);
        for col in z.chunks_exact(n) {
            for (s, &v) in rn.iter_mut().zip(col) {
                *s += v * v;
            }
        }
        let fixed = p.rank_tolerance * p.rank_tolerance;
        let mut vars = 0;
        for j in 0..n {
            self.var[j] = rn[j] > fixed;
            self.nu[j] = if self.var[j] { 1.0 - rn[j] } else { 0.0 };
            if self.var[j] {
                self.vars[vars] = j;
                vars += 1;
            }
            // A joint outside F_0 stays at zero.
            (self.d[j], self.lambda[j], self.grad[j]) = (0.0, 0.0, 0.0);
        }
        self.nv = vars;
        let Some(cols) = vars.checked_sub(r) else {
            return false;
        };
        self.p = cols;
        for k in 0..cols {
            // The unit vector with the most outside span(Z, y_0..y_{k-1});
            // their squares sum to p - k, so the largest is at least
            // (p - k) / |F_0|.
            let (mut best, mut norm) = (0, -1.0);
            for j in 0..n {
                if self.var[j] && self.nu[j] > norm {
                    (best, norm) = (j, self.nu[j]);
                }
            }
            // (A NaN fails the test.)
            let enough = norm * vars as f64 >= 0.5 * (cols - k) as f64;
            if !enough {
                return false;
            }
            // v = e_best - Z Z[best, :]^T on F_0.
            for c in 0..r {
                self.rhs[c] = z[best + c * n];
            }
            let (done, rest) = self.y.split_at_mut(k * n);
            let v = &mut rest[..n];
            gemv(z, n, r, &self.rhs[..r], v);
            for (j, vj) in v.iter_mut().enumerate() {
                *vj = if self.var[j] { -*vj } else { 0.0 };
            }
            v[best] += 1.0;
            for _ in 0..2 {
                for col in done.chunks_exact(n) {
                    let c = dot(col, v);
                    axpy(-c, col, v);
                }
            }
            let len = dot(v, v).sqrt();
            if len.is_nan() || len <= 0.0 {
                return false;
            }
            for vj in v.iter_mut() {
                *vj /= len;
            }
            for j in 0..n {
                self.nu[j] -= v[j] * v[j];
            }
            self.nu[best] = f64::NEG_INFINITY;
        }
        for k in 0..cols {
            for j in 0..n {
                self.yr[j * cols + k] = self.y[j + k * n];
            }
        }
        true
    }

    /// The equality-constrained problem of the current working set: the
    /// step `d` (fixed joints at their bounds, free ones from the reduced
    /// problem), the gradient and every fixed joint's multiplier.
    fn equality_solve(&mut self, p: &VertexProblem<'_>) -> Result<(), Degenerate> {
        // Every buffer as a local slice: its address and length are loaded
        // once, not at each access through `self`.
        let Self {
            n,
            lo,
            hi,
            state,
            vars,
            nv,
            free,
            nf: nf_out,
            fixed,
            nw: nw_out,
            y,
            yr,
            p: pc,
            yf,
            v0,
            beta,
            af,
            at,
            x,
            gram,
            rhs,
            rho,
            d,
            grad,
            mu,
            lambda,
            ..
        } = self;
        let (n, pc, rows) = (*n, *pc, p.rows);
        let (state, lo, hi) = (&state[..n], &lo[..n], &hi[..n]);
        let (d, grad, lambda) = (&mut d[..n], &mut grad[..n], &mut lambda[..n]);
        let a = |j: usize| &p.jacobian[j * rows..(j + 1) * rows];
        let (mut nf, mut nw) = (0, 0);
        for &j in &vars[..*nv] {
            if state[j] == FREE {
                free[nf] = j;
                nf += 1;
            } else {
                fixed[nw] = j;
                nw += 1;
            }
        }
        (*nf_out, *nw_out) = (nf, nw);
        if nf < pc {
            return Err(Degenerate);
        }
        let q = nf - pc;
        let (free, fixed) = (&free[..nf], &fixed[..nw]);
        // The fixed joints at their bounds (free ones zero for now); then
        // -Y^T d into x[..p] and A d + res into rho, whole columns at a time.
        for &j in free {
            d[j] = 0.0;
        }
        for &j in fixed {
            d[j] = match state[j] {
                AT_UPPER => hi[j],
                _ => lo[j],
            };
        }
        let x = &mut x[..nf];
        for (x, col) in x[..pc].iter_mut().zip(y.chunks_exact(n)) {
            *x = -dot(col, d);
        }
        let rho = &mut rho[..rows];
        gemv(p.jacobian, rows, n, d, rho);
        for (r, &v) in rho.iter_mut().zip(&p.residual[..rows]) {
            *r += v;
        }
        // Y_F = Q R, and t = R^{-T} (-Y_W^T d_W) (d_F = Q [t; u]).
        let yf = &mut yf[..nf * pc];
        for (f, &j) in free.iter().enumerate() {
            for (k, &y) in yr[j * pc..(j + 1) * pc].iter().enumerate() {
                yf[f + k * nf] = y;
            }
        }
        if !householder_qr(yf, nf, pc, DEPENDENT, v0, beta) {
            return Err(Degenerate);
        }
        let yf = &*yf;
        let (v0, beta) = (&v0[..pc], &beta[..pc]);
        for i in 0..pc {
            let s: f64 = (0..i).map(|j| yf[j + i * nf] * x[j]).sum();
            x[i] = (x[i] - s) / yf[i + i * nf];
        }
        // rho_0 = A_W d_W + res + (A_F Q_1) t, with Q^T A_F^T in `af`.
        let af = &mut af[..nf * rows];
        for (f, &j) in free.iter().enumerate() {
            for (c, &v) in a(j).iter().enumerate() {
                af[f + c * nf] = v;
            }
        }
        for (c, col) in af.chunks_exact_mut(nf.max(1)).enumerate().take(rows) {
            householder_apply_qt(yf, nf, pc, v0, beta, col);
            rho[c] += dot(&col[..pc], &x[..pc]);
        }
        // The reduced problem in u: (s B^T B + delta I) u = -s B^T rho_0,
        // B = A_F Q_2 (rows x q); through the rows x rows system
        // (s B B^T + delta I) w = rho_0, u = -s B^T w, when that is smaller.
        let (s, delta) = (p.scale, p.damping);
        let af = &*af;
        let b = |c: usize, i: usize| af[pc + i + c * nf];
        if q > 0 {
            let size = q.min(rows);
            let gram = &mut gram[..size * size];
            let rhs = &mut rhs[..size];
            if q <= rows {
                for i in 0..q {
                    for j in 0..=i {
                        gram[i + j * q] = s * (0..rows).map(|c| b(c, i) * b(c, j)).sum::<f64>();
                    }
                    gram[i + i * q] += delta;
                    rhs[i] = -s * (0..rows).map(|c| b(c, i) * rho[c]).sum::<f64>();
                }
                cholesky(gram, q, f64::EPSILON).map_err(|_| Degenerate)?;
                cholesky_solve(gram, q, rhs);
                x[pc..nf].copy_from_slice(rhs);
            } else {
                for c1 in 0..rows {
                    for c2 in 0..=c1 {
                        gram[c1 + c2 * rows] = s * dot(
                            &af[pc + c1 * nf..(c1 + 1) * nf],
                            &af[pc + c2 * nf..(c2 + 1) * nf],
                        );
                    }
                    gram[c1 + c1 * rows] += delta;
                }
                rhs.copy_from_slice(rho);
                cholesky(gram, rows, f64::EPSILON).map_err(|_| Degenerate)?;
                cholesky_solve(gram, rows, rhs);
                for i in 0..q {
                    x[pc + i] = -s * (0..rows).map(|c| b(c, i) * rhs[c]).sum::<f64>();
                }
            }
            // rho = rho_0 + B u = A d + res.
            for c in 0..rows {
                rho[c] += dot(&af[pc + c * nf..(c + 1) * nf], &x[pc..nf]);
            }
        }
        // d_F = Q [t; u].
        householder_apply_q(yf, nf, pc, v0, beta, x);
        for (f, &j) in free.iter().enumerate() {
            d[j] = x[f];
        }
        // The gradient on F_0, then mu from Y_F mu = -g_F (least squares:
        // R mu = -(Q^T g_F)[..p]), then each fixed joint's multiplier.
        // grad = s A^T rho + delta d, a row of A (a column of `at`) at a
        // time.
        for (g, &d) in grad.iter_mut().zip(d.iter()) {
            *g = delta * d;
        }
        for (c, &r) in rho.iter().enumerate() {
            axpy(s * r, &at[c * n..(c + 1) * n], grad);
        }
        for (f, &j) in free.iter().enumerate() {
            x[f] = -grad[j];
        }
        householder_apply_qt(yf, nf, pc, v0, beta, x);
        let mu = &mut mu[..pc];
        for i in (0..pc).rev() {
            let s: f64 = (i + 1..pc).map(|j| yf[i + j * nf] * mu[j]).sum();
            mu[i] = (x[i] - s) / yf[i + i * nf];
        }
        // lambda = grad + Y mu on the fixed joints, zero elsewhere. A
        // multiplier that is not a number (a residual that is not) would
        // pass every sign test: the set has no solution.
        gemv(&y[..n * pc], n, pc, mu, lambda);
        let mut nan = 0.0;
        for j in 0..n {
            lambda[j] = if state[j] == FREE {
                0.0
            } else {
                lambda[j] + grad[j]
            };
            nan += lambda[j] * 0.0;
        }
        if nan == 0.0 && free.iter().all(|&j| d[j].is_finite()) {
            Ok(())
        } else {
            Err(Degenerate)
        }
    }

    /// What rounds a multiplier: `1e-12` of the largest gradient entry.
    fn dual_tolerance(&self) -> f64 {
        let scale = self.grad[..self.n]
            .iter()
            .fold(0.0f64, |m, g| m.max(g.abs()));
        1e-12 * (1.0 + scale)
    }

    /// The fixed joint whose multiplier has the most wrong sign, beyond
    /// the rounding of the gradient.
    fn most_wrong_sign(&self) -> Option<usize> {
        let n = self.n;
        let mut worst = (None, self.dual_tolerance());
        for j in 0..n {
            let wrong = match self.state[j] {
                AT_LOWER => -self.lambda[j],
                AT_UPPER => self.lambda[j],
                _ => continue,
            };
            if wrong > worst.1 {
                worst = (Some(j), wrong);
            }
        }
        worst.0
    }

    /// The free joint furthest out of its bounds (relative to `1 + |b|`),
    /// beyond the tolerance, and the side it is out at.
    fn most_violated(&self, p: &VertexProblem<'_>) -> Option<(usize, i8)> {
        let mut worst = (None, p.tolerance);
        for j in 0..self.n {
            if self.state[j] != FREE || !self.var[j] {
                continue;
            }
            let (d, lo, hi) = (self.d[j], self.lo[j], self.hi[j]);
            let below = (lo - d) / (1.0 + lo.abs());
            let above = (d - hi) / (1.0 + hi.abs());
            if below > worst.1 {
                worst = (Some((j, AT_LOWER)), below);
            }
            if above > worst.1 {
                worst = (Some((j, AT_UPPER)), above);
            }
        }
        worst.0
    }
}

/// Whether a working set (each joint's state) leaves at most
/// [`MAX_OFF_VERTEX`] of a level's `free` directions off its bounds.
fn near_vertex(set: &[i8], free: usize) -> bool {
    free <= set.iter().filter(|&&s| s != FREE).count() + MAX_OFF_VERTEX
}

/// An orthonormal basis of the span of the `count` columns of `v`
/// (column-major `len x count`, destroyed) by pivoted Gram-Schmidt, twice
/// orthogonalised, stopped once the largest column left is at most
/// `max(tol * first, floor)` (`first` the largest column's norm), into
/// `q`'s first columns; then, when `complete`, the unit vectors of
/// `R^len` with the most left outside complete it to an orthonormal basis
/// of `R^len` (`q`: `len x len`). Returns the rank. `None` when a number
/// is not finite or the completion finds no room (rounding beyond the
/// tolerance).
#[allow(clippy::too_many_arguments)]
fn span_and_complement(
    v: &mut [f64],
    len: usize,
    count: usize,
    tol: f64,
    floor: f64,
    q: &mut [f64],
    norms: &mut [f64],
    complete: bool,
) -> Option<usize> {
    let v = &mut v[..len * count];
    for (c, col) in v.chunks_exact(len.max(1)).enumerate().take(count) {
        norms[c] = dot(col, col);
        if !norms[c].is_finite() {
            return None;
        }
    }
    let mut rank = 0;
    let mut threshold = floor;
    let mut taken = 0usize;
    while taken < count && rank < len {
        let (mut best, mut norm) = (0, -1.0);
        for c in 0..count {
            if norms[c] > norm {
                (best, norm) = (c, norms[c]);
            }
        }
        // The norm afresh (the downdated ones drift).
        let col = &v[best * len..(best + 1) * len];
        let fresh = dot(col, col).sqrt();
        if fresh.is_nan() {
            return None;
        }
        if rank == 0 {
            threshold = (tol * fresh).max(floor);
        }
        if fresh <= threshold {
            break;
        }
        let (done, rest) = q.split_at_mut(rank * len);
        let out = &mut rest[..len];
        out.copy_from_slice(col);
        for _ in 0..2 {
            for prev in done.chunks_exact(len) {
                let c = dot(prev, out);
                axpy(-c, prev, out);
            }
        }
        let l = dot(out, out).sqrt();
        if l.is_nan() || l <= threshold {
            break;
        }
        for x in out.iter_mut() {
            *x /= l;
        }
        norms[best] = f64::NEG_INFINITY;
        // The other columns' norms outside the span so far.
        for c in 0..count {
            if norms[c] > f64::NEG_INFINITY {
                let col = &mut v[c * len..(c + 1) * len];
                let d = dot(out, col);
                axpy(-d, out, col);
                norms[c] = dot(col, col);
            }
        }
        rank += 1;
        taken += 1;
    }
    if !complete {
        return Some(rank);
    }
    // Complete with unit vectors: e_j's part outside the span is
    // 1 - |q_j|^2 (rows of the basis so far).
    for j in 0..len {
        norms[j] = 1.0
            - (0..rank)
                .map(|c| q[j + c * len] * q[j + c * len])
                .sum::<f64>();
    }
    for k in rank..len {
        let (mut best, mut norm) = (0, -1.0);
        for j in 0..len {
            if norms[j] > norm {
                (best, norm) = (j, norms[j]);
            }
        }
        // Their squares sum to len - k: the largest is at least 1 / len.
        let enough = norm * len as f64 >= 0.5;
        if !enough {
            return None;
        }
        let (done, rest) = q.split_at_mut(k * len);
        let out = &mut rest[..len];
        out.fill(0.0);
        out[best] = 1.0;
        for _ in 0..2 {
            for prev in done.chunks_exact(len) {
                let c = dot(prev, out);
                axpy(-c, prev, out);
            }
        }
        let l = dot(out, out).sqrt();
        for x in out.iter_mut() {
            *x /= l;
        }
        for j in 0..len {
            norms[j] -= out[j] * out[j];
        }
        norms[best] = f64::NEG_INFINITY;
    }
    Some(rank)
}

#[cfg(test)]
mod tests {
    //! The joint-space solver gives the z-space QP's optimum (the dense
    //! backend's, on the same problem) wherever it answers, answers from a
    //! warm start near the optimum's working set, and gives up (never
    //! panics) on input it cannot certify.

    use super::*;
    use crate::solver::dense_qp::{DenseQp, DenseQpSettings, DenseQpSolver, DenseQpStatus};
    use crate::solver::kernels::{householder_complement, householder_qr};
    use crate::solver::test_support::Lcg;

    /// A level below a 6-row level on `n` joints: `Z` (orthonormal, `n x
    /// (n - 6)`), a 3-row task pulled far (most joints end at a bound), and
    /// bounds around zero: some one-sided, some infinite, some equal.
    struct Case {
        n: usize,
        free: usize,
        z: Vec<f64>,
        a: Vec<f64>,
        res: Vec<f64>,
        scale: f64,
        lo: Vec<f64>,
        hi: Vec<f64>,
    }

    const ROWS: usize = 3;
    const DAMPING: f64 = 1e-6;

    fn case(rng: &mut Lcg, n: usize, pull: f64) -> Case {
        let above = 6;
        let mut w: Vec<f64> = (0..n * above).map(|_| rng.range(-1.0, 1.0)).collect();
        let (mut v0, mut beta) = (vec![0.0; above], vec![0.0; above]);
        assert!(householder_qr(&mut w, n, above, 1e-12, &mut v0, &mut beta));
        let free = n - above;
        let mut z = vec![0.0; n * free];
        householder_complement(&w, n, above, &v0, &beta, &mut z);
        let a: Vec<f64> = (0..ROWS * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let res: Vec<f64> = (0..ROWS).map(|_| rng.range(-pull, pull)).collect();
        // s = 1 / |A Z|_F^2, as the level QP scales.
        let mut norm2 = 0.0;
        for c in 0..free {
            for r in 0..ROWS {
                let v: f64 = (0..n).map(|j| a[r + j * ROWS] * z[j + c * n]).sum();
                norm2 += v * v;
            }
        }
        let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
        for j in 0..n {
            let v = rng.range(0.05, 1.0);
            (lo[j], hi[j]) = match j % 11 {
                0 => (f64::NEG_INFINITY, v),
                1 => (-v, f64::INFINITY),
                2 => (0.0, 0.0),
                3 => (f64::NEG_INFINITY, f64::INFINITY),
                _ => (-v, rng.range(0.05, 1.0)),
            };
        }
        Case {
            n,
            free,
            z,
            a,
            res,
            scale: 1.0 / norm2,
            lo,
            hi,
        }
    }

    impl Case {
        fn problem(&self) -> VertexProblem<'_> {
            self.problem_at(0)
        }

        fn problem_at(&self, level: usize) -> VertexProblem<'_> {
            VertexProblem {
                level,
                basis: &self.z,
                free: self.free,
                jacobian: &self.a,
                rows: ROWS,
                residual: &self.res,
                scale: self.scale,
                damping: DAMPING,
                rank_tolerance: 1e-9,
                tolerance: 1e-10,
            }
        }

        /// The z-space QP by the dense backend: its step `Z z` and its
        /// working set per joint.
        fn dense(&self) -> (Vec<f64>, Vec<i8>) {
            let (n, nz) = (self.n, self.free);
            let mut m = vec![0.0; ROWS * nz];
            for c in 0..nz {
                for r in 0..ROWS {
                    m[r + c * ROWS] = (0..n)
                        .map(|j| self.a[r + j * ROWS] * self.z[j + c * n])
                        .sum();
                }
            }
            let mut h = vec![0.0; nz * nz];
            let mut g = vec![0.0; nz];
            for i in 0..nz {
                for j in 0..nz {
                    h[i + j * nz] = self.scale
                        * (0..ROWS)
                            .map(|r| m[r + i * ROWS] * m[r + j * ROWS])
                            .sum::<f64>();
                }
                h[i + i * nz] += DAMPING;
                g[i] = self.scale
                    * (0..ROWS)
                        .map(|r| m[r + i * ROWS] * self.res[r])
                        .sum::<f64>();
            }
            // C = Z (one row per joint), column-major n x nz: Z itself.
            let (xlo, xhi) = (vec![f64::NEG_INFINITY; nz], vec![f64::INFINITY; nz]);
            let qp = DenseQp {
                n: nz,
                m: n,
                h: &h,
                g: &g,
                c: &self.z,
                lo: &self.lo,
                hi: &self.hi,
                xlo: &xlo,
                xhi: &xhi,
            };
            let mut solver = DenseQpSolver::new(nz, n);
            let mut x = vec![0.0; nz];
            let info = solver
                .solve(&qp, &DenseQpSettings::default(), &mut x)
                .expect("a valid QP");
            assert_eq!(info.status, DenseQpStatus::Optimal);
            let mut d = vec![0.0; n];
            for (c, &xc) in x.iter().enumerate() {
                for j in 0..n {
                    d[j] += self.z[j + c * n] * xc;
                }
            }
            (d, solver.active_rows()[..n].to_vec())
        }
    }

    fn solver_for(c: &Case) -> VertexQp {
        let mut v = VertexQp::new(c.n, 1, ROWS);
        let (lo, hi) = v.bounds_mut();
        lo.copy_from_slice(&c.lo);
        hi.copy_from_slice(&c.hi);
        v
    }

    /// `v`'s answer is the dense QP's (`d_ref`) to `1e-9` of its largest
    /// entry, within the bounds, with multipliers of the right sign, and
    /// in the freedom.
    fn assert_is_the_dense_optimum(t: usize, c: &Case, v: &VertexQp, d_ref: &[f64]) {
        let n = c.n;
        let d = v.step();
        let scale = 1.0 + d_ref.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for j in 0..n {
            assert!(
                (d[j] - d_ref[j]).abs() <= 1e-9 * scale,
                "case {t}, joint {j}: {} against the dense QP's {}",
                d[j],
                d_ref[j]
            );
            let tol = 1e-10 * (1.0 + d[j].abs());
            assert!(d[j] >= c.lo[j] - tol && d[j] <= c.hi[j] + tol, "case {t}");
            // Multipliers of the right sign at each joint's bound.
            let (lambda, side) = v.joint_answer(j);
            match side {
                -1 if c.lo[j] != c.hi[j] => assert!(lambda >= 0.0, "case {t}"),
                1 if c.lo[j] != c.hi[j] => assert!(lambda <= 0.0, "case {t}"),
                _ => {}
            }
        }
        // d is in the freedom: Z Z^T d = d.
        let mut back = vec![0.0; n];
        for col in c.z.chunks_exact(n) {
            let zd: f64 = col.iter().zip(d).map(|(a, b)| a * b).sum();
            for j in 0..n {
                back[j] += col[j] * zd;
            }
        }
        for j in 0..n {
            assert!((back[j] - d[j]).abs() <= 1e-10 * scale, "case {t}");
        }
    }

    #[test]
    fn it_gives_the_z_space_optimum_from_a_warm_start_near_it() {
        let mut rng = Lcg(17);
        let (mut answered, mut vertices, cases) = (0, 0, 120);
        for t in 0..cases {
            let n = 32 + t % 29;
            let c = case(&mut rng, n, [10.0, 100.0, 1e4][t % 3]);
            let (d_ref, set) = c.dense();
            let mut v = solver_for(&c);
            // The optimum's set, a few sides flipped and two joints
            // dropped.
            let warm = v.next_set();
            let mut dropped = 0;
            for j in 0..n {
                warm[j] = match (set[j], j % 7) {
                    (s, 0) => -s,
                    (s, 1) if s != 0 && dropped < 2 => {
                        dropped += 1;
                        0
                    }
                    (s, _) => s,
                };
            }
            let at_vertex = c.free <= warm.iter().filter(|&&s| s != 0).count() + MAX_OFF_VERTEX;
            v.remember(0);
            vertices += usize::from(at_vertex);
            let Some(_) = v.solve(&c.problem()) else {
                continue;
            };
            assert!(at_vertex, "case {t}: answered off a vertex");
            answered += 1;
            assert_is_the_dense_optimum(t, &c, &v, &d_ref);
        }
        // Degenerate starts may give up (the dense QP takes those): most
        // must not. Most cases end at a vertex.
        assert!(
            answered * 10 >= vertices * 9,
            "{answered} of {vertices} answered"
        );
        assert!(vertices * 2 >= cases, "{vertices} of {cases} at a vertex");
    }

    /// A level whose start is the vertex the level above ended at: a bound
    /// of each of `free - 6 + t % 10` joints moved to zero and held there in
    /// the level above's set (equal bounds stay as they are, infinite ones
    /// take no part). The case and that set.
    fn above_vertex_case(rng: &mut Lcg, n: usize, pull: f64, t: usize) -> (Case, Vec<i8>) {
        let mut c = case(rng, n, pull);
        let held = c.free - 6 + t % 10;
        let mut above = vec![FREE; n];
        let mut count = 0;
        for j in 0..n {
            if count == held || c.lo[j] == c.hi[j] {
                continue;
            }
            let lower = rng.range(0.0, 1.0) < 0.5;
            match (lower, c.lo[j].is_finite(), c.hi[j].is_finite()) {
                (true, true, _) | (false, true, false) => {
                    c.lo[j] = 0.0;
                    above[j] = AT_LOWER;
                }
                (_, _, true) => {
                    c.hi[j] = 0.0;
                    above[j] = AT_UPPER;
                }
                _ => continue,
            }
            count += 1;
        }
        (c, above)
    }

    /// A solver for level 1 of `c` whose level 0 just ended with `above`.
    fn solver_below(c: &Case, above: &[i8]) -> VertexQp {
        let mut v = VertexQp::new(c.n, 2, ROWS);
        v.next_set().copy_from_slice(above);
        v.remember(0);
        let (lo, hi) = v.bounds_mut();
        lo.copy_from_slice(&c.lo);
        hi.copy_from_slice(&c.hi);
        v
    }

    /// A level whose start is the vertex the level above ended at: `d = 0`
    /// feasible, the joints of the above's set with a zero bound on their
    /// side, as many as the level's directions give or more (a degenerate
    /// vertex), and a pull that moves the optimum off it.
    #[test]
    fn it_descends_from_the_level_aboves_vertex_to_the_z_space_optimum() {
        let mut rng = Lcg(29);
        let (mut answered, mut degenerate, cases) = (0, 0, 120);
        for t in 0..cases {
            let n = 32 + t % 29;
            let (c, above) = above_vertex_case(&mut rng, n, [1.0, 10.0, 100.0][t % 3], t);
            let mut v = solver_below(&c, &above);
            assert!(v.starts_from_above(1, c.free), "case {t}");
            let (d_ref, _) = c.dense();
            // No set of its own: only the descent can answer.
            let Some(_) = v.solve(&c.problem_at(1)) else {
                continue;
            };
            answered += 1;
            // Joints with equal bounds are held too.
            let held = above.iter().filter(|&&s| s != FREE).count();
            let equal = (0..n).filter(|&j| c.lo[j] == c.hi[j]).count();
            degenerate += usize::from(held + equal > c.free);
            assert_is_the_dense_optimum(t, &c, &v, &d_ref);
        }
        assert!(answered * 10 >= cases * 9, "{answered} of {cases} answered");
        assert!(
            degenerate * 3 >= cases,
            "{degenerate} degenerate starts answered"
        );
        // A start that is not this level's vertex (`d = 0` outside a bound)
        // is not descended from.
        let mut c = case(&mut Lcg(31), 40, 10.0);
        c.lo[5] = 0.1;
        c.hi[5] = 0.5;
        let mut v = VertexQp::new(40, 2, ROWS);
        v.next_set()[5] = AT_LOWER;
        v.remember(0);
        let (lo, hi) = v.bounds_mut();
        lo.copy_from_slice(&c.lo);
        hi.copy_from_slice(&c.hi);
        assert_eq!(v.solve(&c.problem_at(1)), None);
    }

    #[test]
    fn the_span_and_its_complement_are_orthonormal_and_ranked() {
        let mut rng = Lcg(11);
        for t in 0..50 {
            let len = 5 + t % 9;
            let rank = 1 + t % len.min(4);
            let count = rank + t % 3;
            // `rank` random columns, then combinations of them.
            let mut v = vec![0.0; len * count];
            for c in 0..rank {
                for i in 0..len {
                    v[i + c * len] = rng.range(-1.0, 1.0);
                }
            }
            for c in rank..count {
                for i in 0..len {
                    v[i + c * len] = v[i] * 0.5 - v[i + (rank - 1) * len] * 2.0;
                }
            }
            let original = v.clone();
            let (mut q, mut norms) = (vec![0.0; len * len], vec![0.0; len + count]);
            let found =
                span_and_complement(&mut v, len, count, 1e-9, 0.0, &mut q, &mut norms, true);
            assert_eq!(found, Some(rank), "case {t}");
            for a in 0..len {
                for b in 0..len {
                    let d: f64 = (0..len).map(|i| q[i + a * len] * q[i + b * len]).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!(
                        (d - want).abs() < 1e-12,
                        "case {t}: q^T q at ({a}, {b}) is {d}"
                    );
                }
            }
            // Every column lies in the span, none outside: the complement
            // is orthogonal to all of them.
            for col in original.chunks_exact(len) {
                for c in rank..len {
                    let d: f64 = (0..len).map(|i| q[i + c * len] * col[i]).sum();
                    assert!(d.abs() < 1e-12, "case {t}");
                }
            }
        }
        // A number that is not finite, in the pivot or in another column.
        for bad in [
            [1.0, f64::NAN, 0.0, 0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0, 0.0, f64::INFINITY, 0.0],
        ] {
            let mut bad = bad.to_vec();
            let (mut q, mut norms) = (vec![0.0; 9], vec![0.0; 5]);
            assert_eq!(
                span_and_complement(&mut bad, 3, 2, 1e-9, 0.0, &mut q, &mut norms, true),
                None
            );
        }
    }

    #[test]
    fn a_start_far_from_a_vertex_or_input_it_cannot_certify_gives_up() {
        let mut rng = Lcg(3);
        let c = case(&mut rng, 40, 100.0);
        // No warm start: not at a vertex.
        assert_eq!(solver_for(&c).solve(&c.problem()), None);
        let (_, set) = c.dense();
        let warm_solver = |c: &Case| {
            let mut v = solver_for(c);
            v.next_set().copy_from_slice(&set);
            v.remember(0);
            v
        };
        assert!(warm_solver(&c).solve(&c.problem()).is_some());
        // A residual that is not a number.
        let mut bad = case(&mut Lcg(3), 40, 100.0);
        bad.res[1] = f64::NAN;
        assert_eq!(warm_solver(&bad).solve(&bad.problem()), None);
        // A basis that is not orthonormal (it claims more than its joints
        // leave room for).
        let mut bad = case(&mut Lcg(3), 40, 100.0);
        for v in &mut bad.z {
            *v *= 3.0;
        }
        assert_eq!(warm_solver(&bad).solve(&bad.problem()), None);
        // Huge and tiny pulls: an answer, if any, holds its bounds; at
        // level 0 and from the vertex of the level above.
        for pull in [1e-300, 1e300] {
            let c = case(&mut Lcg(5), 40, pull);
            let mut v = warm_solver(&c);
            if v.solve(&c.problem()).is_some() {
                assert_within_bounds(&c, &v);
            }
            let (c, above) = above_vertex_case(&mut Lcg(5), 40, pull, 3);
            let mut v = solver_below(&c, &above);
            if v.solve(&c.problem_at(1)).is_some() {
                assert_within_bounds(&c, &v);
            }
        }
        // From the vertex of the level above: it answers the clean case,
        // and gives up on a residual or a bound that is not a number, or a
        // basis that is not orthonormal.
        let (c, above) = above_vertex_case(&mut Lcg(7), 44, 10.0, 5);
        assert!(solver_below(&c, &above).solve(&c.problem_at(1)).is_some());
        let mut bad = above_vertex_case(&mut Lcg(7), 44, 10.0, 5).0;
        bad.res[0] = f64::NAN;
        assert_eq!(solver_below(&bad, &above).solve(&bad.problem_at(1)), None);
        let mut bad = above_vertex_case(&mut Lcg(7), 44, 10.0, 5).0;
        let j = (0..44)
            .find(|&j| above[j] == AT_LOWER)
            .expect("a held joint");
        bad.lo[j] = f64::NAN;
        assert_eq!(solver_below(&bad, &above).solve(&bad.problem_at(1)), None);
        let mut bad = above_vertex_case(&mut Lcg(7), 44, 10.0, 5).0;
        for v in &mut bad.z {
            *v *= 3.0;
        }
        assert_eq!(solver_below(&bad, &above).solve(&bad.problem_at(1)), None);
    }

    /// `v`'s step is finite and within `c`'s bounds.
    fn assert_within_bounds(c: &Case, v: &VertexQp) {
        for j in 0..c.n {
            let d = v.step()[j];
            assert!(d.is_finite() && d >= c.lo[j] - 1e-9 && d <= c.hi[j] + 1e-9);
        }
    }
}
