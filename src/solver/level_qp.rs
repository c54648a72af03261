// Dense matrix loops over explicit indices read best here.
#![allow(clippy::needless_range_loop)]

//! A level's QP: assembled from the level's problem and the constraint
//! stack in the remaining freedom, solved by the backend with the slack
//! modes a level goes through (hard, soft, elastic).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, Par};

use super::dense_qp::DenseQp;
use super::fallback_qp::{FallbackQp, within};
use super::freeze::Blocking;
use super::freeze::FrozenRows;
use super::kernels::{WIDE_MIN_N, dot, zeros_padded};
use super::nullspace::Nullspace;
use super::qp::{QpBackend, QpOutcome, QpStatus};
use super::rows::{ConstraintStack, Mode, widen_inherited};
use super::shortcut::LevelProblem;
use super::vertex::{JointSpaceUpdate, ShrinkProblem, VertexProblem, VertexQp};

/// The joint-space solver ([`super::vertex`]) takes a level from this many
/// free directions on: below, the z-space QP is small enough (at 24 joints
/// the joint-space steps cost more than the dense method's).
pub(super) const JOINT_SPACE_MIN_FREE: usize = 32;

/// One general row of a level's QP.
#[derive(Debug, Clone, Copy, Default)]
struct QpRow {
    /// The hierarchy row it is built from.
    source: usize,
    /// Slack column and its coefficient, for a relaxed row.
    slack: Option<(usize, f64)>,
    /// The row's normal has no component in the remaining freedom (only the
    /// slack enters).
    frozen: bool,
}

/// The numbers of the level QP that the hierarchy's settings fix.
#[derive(Debug, Clone, Copy)]
pub(super) struct QpSettings {
    pub(super) damping: f64,
    pub(super) rank_tolerance: f64,
    pub(super) relaxation_weight: f64,
    pub(super) active_tolerance: f64,
    /// The relative feasibility tolerance of the dense QP (the fallback's
    /// check of its start point and answers).
    pub(super) feasibility_tolerance: f64,
    /// Check an optimum the backend reports against the QP's rows (the
    /// dense backend, whose answers are exact to rounding; not the
    /// interior-point and ADMM backends, exact only to their tolerances).
    pub(super) verify: bool,
    /// Solve a whole-body level whose rows are all joint bounds in joint
    /// space first ([`super::vertex`]), the z-space QP only if that gives
    /// up (with the exact backend, whose answers it matches).
    pub(super) joint_space: bool,
}

/// How the level's QP ended: the mode of the final solve, the backend's
/// status and the iterations of every solve.
#[derive(Debug, Clone, Copy)]
pub(super) struct LevelOutcome {
    pub(super) mode: Mode,
    pub(super) status: QpStatus,
    pub(super) iterations: u32,
}

/// The QP buffers, sized for the largest level problem, and the backend.
#[derive(Debug)]
pub(super) struct LevelQp {
    backend: Box<dyn QpBackend>,
    settings: QpSettings,
    /// The QP passed to the backend.
    buf: QpBuffers,
    x: Vec<f64>,
    /// Which hierarchy row each QP row comes from, and the shape (rows,
    /// variables) of the last QP passed to the backend.
    rows: Vec<QpRow>,
    last_shape: (usize, usize),
    /// Per joint: the row of the level QP that carries its joint bounds.
    joint_row: Vec<Option<usize>>,
    /// `C Z` for the active rows, and `||C_r Z||^2`.
    cn: Mat<f64>,
    /// The fallback when the backend gives up, and its start point.
    fallback: FallbackQp,
    start: Vec<f64>,
    backend_x: Vec<f64>,
    cz2: Vec<f64>,
    /// `C x` of the backend's answer, checked.
    row_values: Vec<f64>,
    /// Each slack's weight in `H` (pass 1 of [`Self::solve_qp`]).
    slack_weight: Vec<f64>,
    /// The tolerance the last QP's answer was checked against.
    last_check_tol: f64,
    /// The joint-space solver, whether it gave the last QP's answer, and
    /// that answer's multipliers and working set in the backend's layout.
    vertex: VertexQp,
    vertex_answer: bool,
    vertex_multipliers: Vec<f64>,
    vertex_set: Vec<i8>,
    vertex_step: Vec<f64>,
    /// The freezing candidates with their joints, and the new basis, of
    /// [`Self::shrink_in_joint_space`].
    vertex_candidates: Vec<(usize, Blocking)>,
    vertex_basis: Vec<f64>,
}

impl LevelQp {
    /// Buffers for `n` joints and `stack`'s rows; prepares the backend's
    /// slots (one per level and mode).
    pub(super) fn new(
        n: usize,
        max_rows: usize,
        stack: &ConstraintStack,
        mut backend: Box<dyn QpBackend>,
        settings: QpSettings,
    ) -> Self {
        let (mut max_nx, mut max_m) = (n, 0);
        for k in 0..stack.active.len() {
            for mode in Mode::ALL {
                let slacks = stack.slacks[k][mode as usize];
                backend.prepare(mode.slot(k), n + slacks, stack.active[k] + slacks);
            }
            max_nx = max_nx.max(n + stack.own[k]);
            max_m = max_m.max(stack.active[k] + stack.own[k]);
        }
        Self {
            backend,
            settings,
            buf: QpBuffers {
                h: vec![0.0; max_nx * max_nx],
                g: vec![0.0; max_nx],
                c: vec![0.0; max_m * max_nx],
                lo: vec![0.0; max_m],
                hi: vec![0.0; max_m],
                xlo: vec![0.0; max_nx],
                xhi: vec![0.0; max_nx],
            },
            x: vec![0.0; max_nx],
            rows: vec![QpRow::default(); max_m],
            last_shape: (0, 0),
            joint_row: vec![None; n],
            cn: zeros_padded(stack.len(), n),
            fallback: FallbackQp::new(max_nx, max_m),
            start: vec![0.0; max_nx],
            backend_x: vec![0.0; max_nx],
            cz2: vec![0.0; stack.len()],
            row_values: vec![0.0; max_m],
            slack_weight: vec![0.0; max_nx],
            last_check_tol: 0.0,
            vertex: VertexQp::new(n, stack.active.len(), max_rows),
            vertex_answer: false,
            vertex_multipliers: vec![0.0; max_m + max_nx],
            vertex_set: vec![0; max_m + max_nx],
            vertex_step: vec![0.0; n],
            vertex_candidates: Vec::with_capacity(n),
            vertex_basis: vec![0.0; n * n],
        }
    }

    /// Level `k` through the QP backend: soft rows first as hard rows, then
    /// with slacks if one ends at a bound; if infeasible, elastic (every
    /// row of the level but its hard joint bounds relaxed), then, if still
    /// infeasible, every row of the level relaxed. Leaves the step in
    /// `step` unless the final status is infeasible or a numerical error.
    pub(super) fn solve(
        &mut self,
        p: &LevelProblem<'_>,
        scale: f64,
        stack: &ConstraintStack,
        basis: &Nullspace,
        step: &mut [f64],
    ) -> LevelOutcome {
        let k = p.level;
        self.project_rows(k, stack, basis);
        // Soft rows first as hard rows: if none of them ends at a bound, that
        // is also the soft problem's optimum (zero slack, zero multiplier);
        // otherwise solve again with the slacks.
        let mut iterations = 0;
        let mut mode = Mode::Hard;
        let mut outcome = self.solve_qp(p, scale, mode, stack, basis);
        iterations += outcome.iterations;
        if stack.slacks[k][Mode::Soft as usize] > 0 {
            let solved = matches!(
                outcome.status,
                QpStatus::Optimal | QpStatus::ReducedAccuracy
            );
            if !solved || self.soft_row_at_bound(k, stack, basis) {
                mode = Mode::Soft;
                outcome = self.solve_qp(p, scale, mode, stack, basis);
                iterations += outcome.iterations;
            }
        }
        for relaxed in [Mode::Elastic, Mode::ElasticAll] {
            let more_slack = stack.slacks[k][relaxed as usize] > stack.slacks[k][mode as usize];
            if outcome.status == QpStatus::Infeasible && more_slack {
                mode = relaxed;
                outcome = self.solve_qp(p, scale, mode, stack, basis);
                iterations += outcome.iterations;
            }
        }
        if self.vertex_answer {
            // The joint-space answer's step, formed (by the same
            // `step_into`) when it was checked.
            step.copy_from_slice(&self.vertex_step);
        } else if !matches!(
            outcome.status,
            QpStatus::Infeasible | QpStatus::NumericalError
        ) {
            basis.step_into(&self.x, step);
        }
        LevelOutcome {
            mode,
            status: outcome.status,
            iterations,
        }
    }

    /// `C Z` for the rows active at level `k` (joint-bound rows are rows of
    /// `Z`) and their squared norms.
    fn project_rows(&mut self, k: usize, stack: &ConstraintStack, basis: &Nullspace) {
        let nz = basis.free();
        let active = stack.active[k];
        if let Some(joints) = stack.active_joints(k) {
            // Joint bounds only (a whole-body level's limits): rows of `Z`.
            for j in 0..nz {
                let zc = basis.column(j);
                let out = &mut self.cn.col_as_slice_mut(j)[..active];
                for (o, &i) in out.iter_mut().zip(joints) {
                    *o = zc[i];
                }
            }
        } else {
            for j in 0..nz {
                let zc = basis.column(j);
                let out = &mut self.cn.col_as_slice_mut(j)[..active];
                for (r, o) in out.iter_mut().enumerate() {
                    *o = stack.row_times(r, zc);
                }
            }
        }
        let cz2 = &mut self.cz2[..active];
        cz2.fill(0.0);
        for j in 0..nz {
            for (s, c) in cz2.iter_mut().zip(&self.cn.col_as_slice(j)[..active]) {
                *s += c * c;
            }
        }
    }

    /// Whether a soft row introduced at level `k` is at a bound in the
    /// candidate `qdot + N z` of the last (hard) solve.
    fn soft_row_at_bound(&self, k: usize, stack: &ConstraintStack, basis: &Nullspace) -> bool {
        (0..stack.active[k]).any(|r| {
            let info = stack.info[r];
            if info.level != k || info.soft.is_none() {
                return false;
            }
            let v = stack.val[r]
                + (0..basis.free())
                    .map(|j| self.cn[(r, j)] * self.x[j])
                    .sum::<f64>();
            stack.at_bound(r, v, self.settings.active_tolerance)
        })
    }

    /// Fills the level QP into the buffers and calls the backend.
    ///
    /// Only rows that constrain `z` become QP rows: a plain joint bound is a
    /// box on `z_i` while `Z = I`; several joint-bound rows on the same joint
    /// share one row; a row with no finite bound, or whose normal has no
    /// component in the remaining freedom, is left out (after checking that
    /// it holds).
    fn solve_qp(
        &mut self,
        p: &LevelProblem<'_>,
        scale: f64,
        mode: Mode,
        stack: &ConstraintStack,
        basis: &Nullspace,
    ) -> QpOutcome {
        self.vertex_answer = false;
        let settings = self.settings;
        let k = p.level;
        let nz = basis.free();
        // The check of an answer, as strict as the hierarchy's hard-row check.
        let check_tol = settings.feasibility_tolerance * super::hqp::size_factor(basis.dim(), k);
        let active = stack.active[k];
        let slacks = stack.slacks[k][mode as usize];
        let nx = nz + slacks;
        let (xlo, xhi) = (&mut self.buf.xlo[..nx], &mut self.buf.xhi[..nx]);
        xlo[..nz].fill(f64::NEG_INFINITY);
        xhi[..nz].fill(f64::INFINITY);
        xlo[nz..].fill(0.0);
        xhi[nz..].fill(f64::INFINITY);
        // Pass 1: which rows, with which bounds.
        let mut mq = 0;
        let mut s = 0; // slack index
        let mut own_row_infeasible = false;
        self.joint_row.fill(None);
        for r in 0..active {
            let info = stack.info[r];
            let shift = stack.val[r];
            // A row whose normal lies in the span of the higher levels'
            // Jacobians cannot be changed by this level.
            let frozen = self.cz2[r].sqrt() <= settings.rank_tolerance * stack.c2[r].sqrt();
            let has_slack = info.level == k && mode.has_slack(&info);
            if !has_slack {
                // Inherited rows hold at z = 0 up to rounding: keep z = 0
                // feasible exactly.
                let (lo, hi) =
                    widen_inherited(stack.relax_lo[r], stack.relax_hi[r], shift, info.level < k);
                let (l, u) = (lo - shift, hi - shift);
                if frozen {
                    own_row_infeasible |= l > 0.0 || u < 0.0;
                } else if let (Some(i), true) = (info.joint, basis.is_identity()) {
                    // A plain joint bound while Z = I: a box on z_i, no row.
                    xlo[i] = xlo[i].max(l);
                    xhi[i] = xhi[i].min(u);
                } else if l == f64::NEG_INFINITY && u == f64::INFINITY {
                    // Nothing to hold.
                } else if let Some(carrier) = info.joint.and_then(|i| self.joint_row[i]) {
                    // Rows of several joint-bound constraints on joint i are
                    // the same row (Z^T e_i): one row carries their
                    // intersected bounds.
                    self.buf.lo[carrier] = self.buf.lo[carrier].max(l);
                    self.buf.hi[carrier] = self.buf.hi[carrier].min(u);
                } else {
                    if let Some(i) = info.joint {
                        self.joint_row[i] = Some(mq);
                    }
                    self.rows[mq] = QpRow {
                        source: r,
                        slack: None,
                        frozen: false,
                    };
                    self.buf.lo[mq] = l;
                    self.buf.hi[mq] = u;
                    mq += 1;
                }
                continue;
            }
            let weight = if mode != Mode::Soft && info.soft.is_none() {
                settings.relaxation_weight
            } else {
                info.soft.unwrap_or(1.0) * scale
            };
            let col = nz + s;
            self.slack_weight[s] = weight;
            // C Z z - w <= hi - shift ; C Z z + w >= lo - shift
            let (l, u) = (stack.lo[r] - shift, stack.hi[r] - shift);
            if u < f64::INFINITY {
                self.rows[mq] = QpRow {
                    source: r,
                    slack: Some((col, -1.0)),
                    frozen,
                };
                (self.buf.lo[mq], self.buf.hi[mq]) = (f64::NEG_INFINITY, u);
                mq += 1;
            }
            if l > f64::NEG_INFINITY {
                self.rows[mq] = QpRow {
                    source: r,
                    slack: Some((col, 1.0)),
                    frozen,
                };
                (self.buf.lo[mq], self.buf.hi[mq]) = (l, f64::INFINITY);
                mq += 1;
            }
            s += 1;
        }
        debug_assert_eq!(s, slacks);
        let (lo, hi) = (&self.buf.lo[..mq], &self.buf.hi[..mq]);
        if own_row_infeasible || (0..nz).any(|i| xlo[i] > xhi[i]) || (0..mq).any(|r| lo[r] > hi[r])
        {
            return QpOutcome {
                status: QpStatus::Infeasible,
                iterations: 0,
            };
        }
        if let Some(outcome) =
            self.solve_in_joint_space(p, scale, mode, mq, stack, basis, check_tol)
        {
            return outcome;
        }
        // H = [M^T M * scale + damping I, 0; 0, diag(rho * scale)], g.
        self.fill_objective(p, scale, nz, nx);
        // Pass 2: the rows' coefficients, column-major mq x nx.
        let c = &mut self.buf.c[..mq * nx];
        // (Every entry of the first `nz` columns is written below; the
        // slacks' columns are zero but for their rows' own entries.)
        c[nz * mq..].fill(0.0);
        for j in 0..nz {
            let cn = self.cn.col_as_slice(j);
            let out = &mut c[j * mq..(j + 1) * mq];
            for (o, row) in out.iter_mut().zip(&self.rows[..mq]) {
                *o = if row.frozen { 0.0 } else { cn[row.source] };
            }
        }
        for (q, row) in self.rows[..mq].iter().enumerate() {
            if let Some((col, coefficient)) = row.slack {
                c[q + col * mq] = coefficient;
            }
        }
        self.last_shape = (mq, nx);
        let qp = self.buf.qp(mq, nx);
        self.last_check_tol = check_tol;
        let outcome = self.backend.solve(mode.slot(k), &qp, &mut self.x[..nx]);
        let solved = matches!(
            outcome.status,
            QpStatus::Optimal | QpStatus::ReducedAccuracy
        );
        // An exact backend's optimum must hold its rows: the dual method
        // sets aside rows it finds dependent at a degenerate vertex, and a
        // later step can take one of them far out.
        if solved
            && (!settings.verify
                || FallbackQp::is_feasible(&qp, &self.x[..nx], check_tol, &mut self.row_values))
        {
            if mode == Mode::Hard && self.solves_in_joint_space(k, stack, basis) {
                self.warm_joint_space(k, mq, nx, stack);
            }
            return outcome;
        }
        // The backend gave up: the fallback tries again on the equilibrated
        // problem, and from the feasible point `z = 0` with each slack at
        // its row's violation there, when that is one.
        fill_start(&self.rows[..mq], &qp, &mut self.start[..nx]);
        let start = &self.start[..nx];
        // The backend's answer stands if the fallback finds none.
        let x = &mut self.x[..nx];
        self.backend_x[..nx].copy_from_slice(x);
        match self.fallback.solve(&qp, Some(start), x, check_tol) {
            Some(iterations) => QpOutcome {
                status: QpStatus::Optimal,
                iterations: outcome.iterations + iterations,
            },
            None => {
                x.copy_from_slice(&self.backend_x[..nx]);
                outcome
            }
        }
    }

    /// The level QP's objective into the buffers: `H = [s M^T M + damping
    /// I, 0; 0, diag(w)]` (`w` the slacks' weights pass 1 of
    /// [`Self::solve_qp`] set) and `g = [s M^T r; 0]`, for `nz` free
    /// directions and `nx` variables.
    fn fill_objective(&mut self, p: &LevelProblem<'_>, scale: f64, nz: usize, nx: usize) {
        let settings = self.settings;
        let rows = p.rows;
        let h = &mut self.buf.h[..nx * nx];
        if nz >= WIDE_MIN_N {
            // The product below writes `H`'s first `nz` rows of its first
            // `nz` columns: zero the rest alone (a whole-body `H` is
            // thousands of entries).
            for col in h[..nz * nx].chunks_exact_mut(nx) {
                col[nz..].fill(0.0);
            }
            h[nz * nx..].fill(0.0);
        } else {
            h.fill(0.0);
        }
        let res = &p.residual[..rows];
        let g = &mut self.buf.g[..nx];
        g.fill(0.0);
        if nz >= WIDE_MIN_N {
            // Whole-body: `M^T M` by faer's product, its lower triangle
            // mirrored (the backends read a symmetric `H`).
            let m = p.m.as_ref().submatrix(0, 0, rows, nz);
            matmul(
                MatMut::from_column_major_slice_with_stride_mut(h, nz, nz, nx),
                Accum::Replace,
                m.transpose(),
                m,
                scale,
                Par::Seq,
            );
            for j in 0..nz {
                for i in 0..j {
                    h[i + j * nx] = h[j + i * nx];
                }
                h[j + j * nx] += settings.damping;
                g[j] = scale * dot(&p.m.col_as_slice(j)[..rows], res);
            }
        } else {
            for j in 0..nz {
                let mj = &p.m.col_as_slice(j)[..rows];
                for i in 0..=j {
                    let v = scale * dot(&p.m.col_as_slice(i)[..rows], mj);
                    h[i + j * nx] = v;
                    h[j + i * nx] = v;
                }
                h[j + j * nx] += settings.damping;
                // g = [M^T r * scale; 0]
                g[j] = scale * dot(mj, res);
            }
        }
        for (s, &weight) in self.slack_weight[..nx - nz].iter().enumerate() {
            let col = nz + s;
            h[col + col * nx] = weight;
        }
    }

    /// The hard-mode QP of a whole-body level whose rows (`mq` of them, as
    /// pass 1 of [`Self::solve_qp`] left them) are all joint bounds, in
    /// joint space ([`super::vertex`]), when `Z` leaves out fewer
    /// directions than it keeps. The answer stands only if its step `Z z`,
    /// `z = Z^T d`, holds every row to `check_tol`; its multipliers and
    /// working set then take the backend's place for freezing and the next
    /// guess. `None`: not such a level, or the solver gave up.
    #[allow(clippy::too_many_arguments)]
    fn solve_in_joint_space(
        &mut self,
        p: &LevelProblem<'_>,
        scale: f64,
        mode: Mode,
        mq: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
        check_tol: f64,
    ) -> Option<QpOutcome> {
        let (nz, k) = (basis.free(), p.level);
        let jacobian = p.jacobian?;
        if mode != Mode::Hard || !self.solves_in_joint_space(k, stack, basis) {
            return None;
        }
        let (vlo, vhi) = self.vertex.bounds_mut();
        for (q, row) in self.rows[..mq].iter().enumerate() {
            let j = stack.joint_of(row.source)?;
            (vlo[j], vhi[j]) = (self.buf.lo[q], self.buf.hi[q]);
        }
        let exchanges = self.vertex.solve(&VertexProblem {
            level: k,
            basis: basis.basis(),
            free: nz,
            jacobian,
            rows: p.rows,
            residual: p.residual,
            scale,
            damping: self.settings.damping,
            rank_tolerance: self.settings.rank_tolerance,
            tolerance: 0.1 * check_tol,
        })?;
        // z = Z^T d, and the step Z z checked against every row.
        let d = self.vertex.step();
        for (j, x) in self.x[..nz].iter_mut().enumerate() {
            *x = dot(basis.column(j), d);
        }
        basis.step_into(&self.x, &mut self.vertex_step);
        let mut holds = true;
        for (q, row) in self.rows[..mq].iter().enumerate() {
            let j = stack.joint_of(row.source)?;
            holds &= within(
                self.vertex_step[j],
                self.buf.lo[q],
                self.buf.hi[q],
                check_tol,
            );
        }
        if !holds {
            return None;
        }
        let multipliers = &mut self.vertex_multipliers[..mq + nz];
        let set = &mut self.vertex_set[..mq + nz];
        multipliers.fill(0.0);
        set.fill(0);
        for (q, row) in self.rows[..mq].iter().enumerate() {
            let j = stack.joint_of(row.source)?;
            (multipliers[q], set[q]) = self.vertex.joint_answer(j);
        }
        self.vertex_answer = true;
        self.last_shape = (mq, nz);
        self.last_check_tol = check_tol;
        Some(QpOutcome {
            status: QpStatus::Optimal,
            iterations: exchanges + 1,
        })
    }

    /// After a level the joint-space solver answered: the nullspace
    /// update by the level's tasks and the freezing of `candidates`, in
    /// joint space ([`VertexQp::shrink_and_freeze`]): `basis` replaced, the
    /// frozen rows added to `frozen`, and `Some(Some((rank, frozen)))` with
    /// the rank the tasks removed and the rows frozen; `Some(None)` when no row has a certificate (the
    /// caller shrinks `basis` by the tasks, nothing frozen); `None`
    /// (nothing changed) when the last answer was not the joint-space
    /// solver's, a candidate is not a plain joint bound, or the joint-space
    /// update gives up.
    pub(super) fn shrink_in_joint_space(
        &mut self,
        p: &ShrinkProblem<'_>,
        candidates: &[Blocking],
        stack: &ConstraintStack,
        basis: &mut Nullspace,
        frozen: &mut FrozenRows,
    ) -> Option<Option<(usize, usize)>> {
        if !self.vertex_answer || candidates.len() > self.vertex_candidates.capacity() {
            return None;
        }
        self.vertex_candidates.clear();
        for b in candidates {
            self.vertex_candidates.push((stack.joint_of(b.row)?, *b));
        }
        let update =
            self.vertex
                .shrink_and_freeze(p, &self.vertex_candidates, &mut self.vertex_basis)?;
        let JointSpaceUpdate::Frozen { rank, free } = update else {
            return Some(None);
        };
        basis.replace(&self.vertex_basis, free);
        let picked = self.vertex.picked();
        for &i in picked {
            frozen.insert(self.vertex_candidates[i].1.row);
        }
        Some(Some((rank, picked.len())))
    }

    /// Whether the last hard-mode QP answered in joint space started from
    /// the vertex of the level above ([`VertexQp::descended`]).
    pub(super) fn descended_in_joint_space(&self) -> bool {
        self.vertex_answer && self.vertex.descended()
    }

    /// Whether the last QP's answer is the joint-space solver's.
    pub(super) fn answered_in_joint_space(&self) -> bool {
        self.vertex_answer
    }

    /// Whether level `k`'s hard-mode QP goes to the joint-space solver
    /// first: the exact backend, every row a joint bound, and a basis `Z`
    /// of at least [`JOINT_SPACE_MIN_FREE`] columns that leaves out fewer
    /// directions than it keeps (the solver's unknowns are the joints off
    /// their bounds, its rows the directions left out).
    pub(super) fn solves_in_joint_space(
        &self,
        k: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
    ) -> bool {
        let (n, nz) = (basis.dim(), basis.free());
        self.settings.joint_space
            && !basis.is_identity()
            && nz >= JOINT_SPACE_MIN_FREE
            && n - nz <= nz
            && stack.active_joints(k).is_some()
    }

    /// The backend's working set of level `k`'s hard-mode QP (`mq` rows,
    /// `nx` variables), as the joints at their bounds, for the joint-space
    /// solver's next start.
    fn warm_joint_space(&mut self, k: usize, mq: usize, nx: usize, stack: &ConstraintStack) {
        let Some(set) = self
            .backend
            .working_set(Mode::Hard.slot(k))
            .filter(|set| set.len() == mq + nx)
        else {
            return;
        };
        let next = self.vertex.next_set();
        for (row, &side) in self.rows[..mq].iter().zip(set) {
            if let Some(j) = stack.joint_of(row.source) {
                next[j] = side;
            }
        }
        self.vertex.remember(k);
    }

    /// The multipliers of the last hard-mode solve of level `k`: the
    /// joint-space solver's, or the backend's.
    fn multipliers(&self, k: usize) -> Option<&[f64]> {
        if self.vertex_answer {
            let (mq, nx) = self.last_shape;
            return Some(&self.vertex_multipliers[..mq + nx]);
        }
        self.backend.multipliers(Mode::Hard.slot(k))
    }

    /// The working set of the last hard-mode solve of level `k`, as
    /// [`Self::multipliers`].
    fn working_set(&self, k: usize) -> Option<&[i8]> {
        if self.vertex_answer {
            let (mq, nx) = self.last_shape;
            return Some(&self.vertex_set[..mq + nx]);
        }
        self.backend.working_set(Mode::Hard.slot(k))
    }

    /// Whether the backend's answers are exact to rounding (the dense
    /// active-set method), so that they are checked against the QP's rows.
    pub(super) fn is_exact(&self) -> bool {
        self.settings.verify
    }

    /// The last QP solved (still in the buffers) again by the exact
    /// fallback, after an inexact backend's answer missed a hard row by more
    /// than the hierarchy allows. On success the step is in `step`.
    pub(super) fn rescue(&mut self, basis: &Nullspace, step: &mut [f64]) -> bool {
        let (mq, nx) = self.last_shape;
        let qp = self.buf.qp(mq, nx);
        fill_start(&self.rows[..mq], &qp, &mut self.start[..nx]);
        let start = &self.start[..nx];
        let x = &mut self.x[..nx];
        if self
            .fallback
            .solve(&qp, Some(start), x, self.last_check_tol)
            .is_none()
        {
            return false;
        }
        basis.step_into(&self.x, step);
        true
    }

    /// Whether level `k`'s hard-mode QP goes to the joint-space solver,
    /// which starts it from the vertex the level above just ended at
    /// ([`VertexQp::starts_from_above`]).
    pub(super) fn starts_from_above(
        &self,
        k: usize,
        stack: &ConstraintStack,
        basis: &Nullspace,
    ) -> bool {
        self.vertex.starts_from_above(k, basis.free())
            && self.solves_in_joint_space(k, stack, basis)
    }

    /// A new cascade (see [`VertexQp::begin_cascade`]).
    pub(super) fn begin_cascade(&mut self) {
        self.vertex.begin_cascade();
    }

    /// Forgets the backend's warm starts.
    pub(super) fn reset_warm_start(&mut self) {
        self.backend.reset_warm_start();
        self.vertex.reset_warm_start();
    }

    /// The QPs the backend recorded ([`Hqp::take_qp_trace`](super::Hqp::take_qp_trace)).
    #[cfg(feature = "qp-trace")]
    pub(super) fn take_qp_trace(&mut self) -> Vec<super::dense_qp::TracedQp> {
        self.backend.take_trace()
    }

    /// The candidates for freezing after level `k` (hard mode) from the
    /// backend's last QP ([`QpBackend::multipliers`]): its rows and box
    /// entries with a nonzero multiplier, as the hierarchy rows at that
    /// bound (as [`Self::remember_working_set`] maps them), each with its
    /// multiplier's size as the weight. `false` (and nothing pushed) when
    /// the backend has no exact multipliers, the shape is not the last
    /// QP's, or a row is not at its bound to `1e-11 (1 + |bound|)`: the
    /// certificate holds only for rows at their bounds.
    pub(super) fn blocking_candidates(
        &self,
        k: usize,
        nz: usize,
        stack: &ConstraintStack,
        active: &[bool],
        tol: f64,
        out: &mut Vec<Blocking>,
    ) -> bool {
        let (mq, nx) = self.last_shape;
        let Some(mult) = self
            .multipliers(k)
            .filter(|m| m.len() == mq + nx && nx == nz)
        else {
            return false;
        };
        let at_bound_row = |joint, upper| at_bound_row(stack, k, active, tol, joint, upper);
        for (q, &lambda) in mult.iter().enumerate() {
            if lambda == 0.0 {
                continue;
            }
            // (Lower bound: lambda > 0.)
            let upper = lambda < 0.0;
            let row = if q < mq {
                let row = self.rows[q];
                if row.slack.is_some() {
                    continue;
                }
                match stack.info[row.source].joint {
                    Some(j) => at_bound_row(j, upper),
                    None => Some(row.source),
                }
            } else {
                at_bound_row(q - mq, upper)
            };
            let Some(r) = row else {
                out.clear();
                return false;
            };
            let (bound, side) = if upper {
                (stack.relax_hi[r], -1.0)
            } else {
                (stack.relax_lo[r], 1.0)
            };
            let equality = stack.relax_lo[r] == stack.relax_hi[r];
            let off = (stack.val[r] - bound).abs();
            if off.is_nan() || off > 1e-11 * (1.0 + bound.abs()) {
                out.clear();
                return false;
            }
            out.push(Blocking {
                row: r,
                side,
                weight: lambda.abs(),
                equality,
            });
        }
        true
    }

    /// Remembers the rows at a bound in level `k`'s solution (`active`, at
    /// most `nz`, one per joint, no own soft rows) as the next tick's
    /// working-set guess.
    ///
    /// After a hard-mode QP solve whose backend reports its working set
    /// (`from_qp`), that set is used: at a degenerate vertex more rows touch
    /// their bounds than the set holds, and the rows at a bound would be a
    /// wrong guess.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn remember_working_set(
        &mut self,
        k: usize,
        nz: usize,
        from_qp: bool,
        stack: &ConstraintStack,
        active: &[bool],
        tol: f64,
        guess: &mut Vec<(usize, f64)>,
    ) {
        guess.clear();
        let (mq, nx) = self.last_shape;
        let reported = if from_qp {
            self.working_set(k)
                .filter(|set| set.len() == mq + nx && nx == nz)
        } else {
            None
        };
        if let Some(set) = reported {
            let cap = nz.min(guess.capacity());
            let at_bound_row = |joint, upper| at_bound_row(stack, k, active, tol, joint, upper);
            for (q, &a) in set.iter().enumerate() {
                if a == 0 || guess.len() >= cap {
                    continue;
                }
                let row = if q < mq {
                    let row = self.rows[q];
                    if row.slack.is_some() {
                        continue;
                    }
                    match stack.info[row.source].joint {
                        Some(j) => at_bound_row(j, a > 0),
                        None => Some(row.source),
                    }
                } else {
                    at_bound_row(q - mq, a > 0)
                };
                if let Some(r) = row {
                    guess.push((r, if a < 0 { 1.0 } else { -1.0 }));
                }
            }
            return;
        }
        self.joint_row.fill(None);
        for r in 0..stack.active[k] {
            if guess.len() == nz.min(guess.capacity()) {
                break;
            }
            let info = stack.info[r];
            let v = stack.val[r];
            if (info.level == k && info.soft.is_some()) || !active[r] {
                continue;
            }
            if let Some(i) = info.joint {
                if self.joint_row[i].is_some() {
                    continue;
                }
                self.joint_row[i] = Some(r);
            }
            let side = if stack.at_upper_bound(r, v, tol) {
                -1.0
            } else {
                1.0
            };
            guess.push((r, side));
        }
    }
}

/// The hierarchy row of level `k` behind a joint's QP row or box entry at
/// its `upper` (or lower) bound: a joint's QP row (or box entry, while
/// `Z = I`) carries the intersected bounds of all its joint-bound rows, and
/// the one of them active (`active`) at the bound of that side (or fixed)
/// is the row meant.
fn at_bound_row(
    stack: &ConstraintStack,
    k: usize,
    active: &[bool],
    tol: f64,
    joint: usize,
    upper: bool,
) -> Option<usize> {
    let rows = stack.rows_of_joint(joint);
    rows.iter()
        .copied()
        .take_while(|&r| r < stack.active[k])
        .find(|&r| {
            active[r]
                && (stack.at_upper_bound(r, stack.val[r], tol) == upper
                    || stack.relax_lo[r] == stack.relax_hi[r])
        })
}

/// The buffers of a level QP (`DenseQp`'s fields), sized for the largest
/// level.
#[derive(Debug)]
struct QpBuffers {
    h: Vec<f64>,
    g: Vec<f64>,
    c: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    xlo: Vec<f64>,
    xhi: Vec<f64>,
}

impl QpBuffers {
    /// The QP of `m` rows and `n` variables they hold.
    fn qp(&self, m: usize, n: usize) -> DenseQp<'_> {
        DenseQp {
            n,
            m,
            h: &self.h[..n * n],
            g: &self.g[..n],
            c: &self.c[..m * n],
            lo: &self.lo[..m],
            hi: &self.hi[..m],
            xlo: &self.xlo[..n],
            xhi: &self.xhi[..n],
        }
    }
}

/// The feasible point `z = 0` of a level QP with each slack at its row's
/// violation there (the fallback's start point), into `start`.
fn fill_start(rows: &[QpRow], qp: &DenseQp<'_>, start: &mut [f64]) {
    start.fill(0.0);
    for (q, row) in rows.iter().enumerate() {
        if let Some((col, coefficient)) = row.slack {
            let need = if coefficient > 0.0 {
                qp.lo[q]
            } else {
                -qp.hi[q]
            };
            if need.is_finite() {
                start[col] = start[col].max(need);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! The assembled level QP (joint bounds as a box or as shared rows,
    //! rows without freedom left out) has the solution of the same QP
    //! written out row by row; an infeasible level relaxes its general rows
    //! before its joint bounds.

    use super::*;
    use crate::constraints::{ConstraintKind, JointBounds};
    use crate::solver::dense_qp::DenseQpSettings;
    use crate::solver::kernels::norm2;
    use crate::solver::qp::DenseActiveSetBackend;
    use crate::solver::test_support::{ConstantRows, Lcg, LevelCase, level_case};

    const SETTINGS: QpSettings = QpSettings {
        damping: 1e-6,
        rank_tolerance: 1e-9,
        relaxation_weight: 1e6,
        active_tolerance: 1e-7,
        feasibility_tolerance: 1e-9,
        verify: true,
        joint_space: true,
    };

    /// The step of the level QP written out row by row.
    fn direct(c: &LevelCase, scale: f64) -> Vec<f64> {
        let (z, _) = c.written_out(scale, SETTINGS.damping);
        let mut step = vec![0.0; c.n];
        c.basis.step_into(&z, &mut step);
        step
    }

    fn level_qp(c: &LevelCase) -> LevelQp {
        let backend = Box::new(DenseActiveSetBackend::new(DenseQpSettings::default()));
        LevelQp::new(c.n, c.rows, &c.stack, backend, SETTINGS)
    }

    #[test]
    fn the_assembled_qp_has_the_solution_of_the_qp_written_out() {
        let mut rng = Lcg(5);
        for t in 0..300 {
            let n = [4, 7, 9][t % 3];
            let v = rng.range(0.05, 1.0);
            let g = 1 + t % 4;
            let general = ConstantRows::random_general(&mut rng, g, n);
            let constraints = vec![
                ConstantRows::joint_box(
                    vec![-v; n],
                    vec![v; n],
                    ConstraintKind::Hard,
                    JointBounds::Velocity,
                ),
                // Position bounds that bind on some joints, from both sides.
                ConstantRows::joint_box(
                    (0..n).map(|_| -rng.range(0.0, 2.0 * v)).collect(),
                    (0..n).map(|_| rng.range(0.0, 2.0 * v)).collect(),
                    ConstraintKind::Hard,
                    JointBounds::Position,
                ),
                general,
            ];
            let c = level_case(&mut rng, n, 1 + t % 3, t % 2 == 1, constraints);
            let scale = 0.3;
            let expected = direct(&c, scale);
            let mut qp = level_qp(&c);
            let problem = LevelProblem::new(0, &c.m, c.rows, &c.residual, SETTINGS.damping / scale);
            let mut step = vec![0.0; c.n];
            let outcome = qp.solve(&problem, scale, &c.stack, &c.basis, &mut step);
            assert_eq!(outcome.status, QpStatus::Optimal, "case {t}");
            assert_eq!(outcome.mode, Mode::Hard, "case {t}");
            let norm = norm2(&expected);
            for i in 0..c.n {
                assert!(
                    (step[i] - expected[i]).abs() <= 1e-8 * (1.0 + norm),
                    "case {t}: joint {i}: {} against {}",
                    step[i],
                    expected[i]
                );
            }
        }
    }

    #[test]
    fn an_infeasible_level_relaxes_its_general_rows_before_its_joint_bounds() {
        let mut rng = Lcg(9);
        let mut a = Mat::zeros(1, 3);
        a[(0, 0)] = 1.0;
        a[(0, 1)] = 1.0;
        let constraints = vec![
            ConstantRows::joint_box(
                vec![-1.0; 3],
                vec![1.0; 3],
                ConstraintKind::Hard,
                JointBounds::Velocity,
            ),
            // qdot_0 + qdot_1 >= 5: beyond the box.
            ConstantRows {
                a,
                lower: vec![5.0],
                upper: vec![f64::INFINITY],
                kind: ConstraintKind::Hard,
                bounds: None,
            },
        ];
        for higher in [false, true] {
            let c = level_case(&mut rng, 3, 1, higher, constraints.clone());
            let mut qp = level_qp(&c);
            let problem = LevelProblem::new(0, &c.m, c.rows, &c.residual, 1e-6);
            let mut step = vec![0.0; 3];
            let outcome = qp.solve(&problem, 1.0, &c.stack, &c.basis, &mut step);
            assert_eq!(outcome.mode, Mode::Elastic, "higher {higher}");
            assert_eq!(outcome.status, QpStatus::Optimal, "higher {higher}");
            assert!(
                step.iter().all(|v| v.abs() <= 1.0 + 1e-9),
                "higher {higher}: {step:?}"
            );
            if !higher {
                // As close to the row as the box allows.
                assert!(
                    (step[0] - 1.0).abs() < 1e-6 && (step[1] - 1.0).abs() < 1e-6,
                    "{step:?}"
                );
            }
        }
    }
}
