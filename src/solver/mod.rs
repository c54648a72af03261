//! The hierarchical QP solver: levels of tasks stacked by nullspace
//! projection, with constraints at every level.
//!
//! # The cascade
//!
//! Level k (k = 1 is the highest priority) stacks its tasks into
//! `A_k = [sqrt(w_i) J_i]`, `b_k = [-sqrt(w_i) gain_i e_i]` and solves, over
//! `z` and the slacks `w` of its soft rows,
//!
//! ```text
//! min  1/2 ||A_k (qdot_{k-1} + Z_{k-1} z) - b_k||^2 + mu_k/2 ||z||^2 + sum_i rho_i/2 w_i^2
//! s.t. every constraint row introduced at levels <= k, on qdot_{k-1} + Z_{k-1} z
//! ```
//!
//! then `qdot_k = qdot_{k-1} + Z_{k-1} z*`, where the columns of `Z_{k-1}`
//! (`dof x free`) are an orthonormal basis of the nullspace of
//! `A_1 .. A_{k-1}` and of the rows the levels above froze (see below;
//! `Z_0 = I`; `N = Z Z^T` is the projector of the seed
//! paper's eq. 16, and with the damping the two formulations have the same
//! solution). Because every lower level moves inside that nullspace,
//! `A_j qdot` of a higher level j is kept exactly: strict priority. A
//! level's QP has only as many variables as there is freedom left.
//!
//! `Z_k` comes from a Householder QR with column pivoting of
//! `(A_k Z_{k-1})^T`: the pivots reveal the rank (a pivot at or below
//! `max(rank_tolerance * |r_11|, rank_floor)` ends it), and the remaining
//! columns of `Q` span the new nullspace. (Pivoted QR estimates the
//! singular values within a small factor and, for the few rows of a level,
//! costs a fraction of an SVD.)
//!
//! * **Damping.** `mu_k = damping * ||A_k Z_{k-1}||_F^2` (relative, so the
//!   same setting works for tasks in metres and in pixels). It makes the
//!   minimiser unique when `A_k Z_{k-1}` is rank deficient (always the case
//!   for an RCM task) and hence independent of the QP backend.
//! * **Scaling.** Each level's objective is divided by
//!   `||A_k Z_{k-1}||_F^2` before it reaches the QP backend (the minimiser is
//!   unchanged), so a task error of 1e-3 m is not lost under an interior-point
//!   solver's tolerances.
//! * **Slack.** See [`crate::constraints`]: soft rows get a slack at the level
//!   that introduces them; the slack used there is kept as a relaxed hard
//!   bound at every lower level, so no lower level can increase a violation.
//! * **Working-set shortcut.** Most ticks of a control loop have the same
//!   rows at a bound as the tick before (often none). Each level therefore
//!   first factorises its Hessian `M^T M + mu I` (`M = A_k Z_{k-1}`) in its
//!   small form, `M M^T + mu I` when the level has fewer rows than freedom,
//!   and checks working sets by the KKT conditions: the previous tick's
//!   (the backend's final working set if the level went to the QP and the
//!   backend keeps one, else the rows that ended at a bound), the one of
//!   the tick before (first, while the level alternates between two sets,
//!   as a loop whose joints swing between their velocity bounds does), and
//!   the empty one (the unconstrained minimiser). A set whose
//!   equality-constrained minimiser has multipliers of the right sign and
//!   satisfies every other row (to the dense QP's feasibility tolerance;
//!   inherited rows no worse than they are; the set's own rows to 1e-12
//!   after one step of iterative refinement) is the level QP's optimum,
//!   since the QP is strictly convex; then no QP is formed.
//!   A level with at least 16 free directions below a level that ended
//!   with rows at their bounds also descends from that vertex: the rows
//!   are still at their bounds where the level starts (`z = 0`, feasible),
//!   and a primal active-set method there (move towards the minimiser with
//!   the set held, let the first row crossed join, drop a member whose
//!   multiplier has the wrong sign; at most 24 steps) finds the optimum of
//!   a level that cannot move off the vertex (the joints the level above
//!   holds at their velocity bounds) in a few steps, where the dense QP
//!   rebuilds the vertex row by row. It is tried first on a level whose
//!   last shortcut was a descent, and after failures it lets its next
//!   1, 2, 4 .. 64 chances pass. Only the same KKT check accepts its
//!   answer.
//!   Otherwise the level goes to the QP backend. Soft rows of the level
//!   itself never enter a guessed set (with a slack they might prefer to be
//!   violated), so such levels go to the backend whenever a soft row is at
//!   its bound. [`HqpSettings::active_set_shortcut`] turns this off.
//! * **Joint bounds as bounds.** A level whose rows are all plain joint
//!   bounds, with 32 free directions or more and fewer left out of the
//!   joint space than kept, whose previous working set leaves at most 8
//!   directions off its bounds (a conflicting level of a long chain, its
//!   joints at their velocity bounds), is solved in joint space before the
//!   backend: in the step `d = Z z` the bounds are simple bounds, a working
//!   set fixes joints, and its equality problem has only the joints off
//!   their bounds as unknowns, tied by the rows `Y^T d = 0` of what `Z`
//!   leaves out (about 7 unknowns and 6 rows below a 48-DOF chain's pose
//!   level, where the z-space QP has 42 unknowns and 40 dense rows). The
//!   method is the dense backend's (Goldfarb and Idnani, warm-started from
//!   the level's previous set, or the one before it while the sets
//!   alternate), and only a certified answer stands: free joints within
//!   their bounds, multipliers of the right sign, the step `Z Z^T d` within
//!   every row; anything else goes to the backend. A level below one
//!   solved this way in the same tick starts instead from that level's
//!   answer, with its joints at their bounds held: a primal descent in
//!   joint space (at a degenerate vertex, held joints are freed until the
//!   free ones span `Y`), which takes a few steps where the dual start
//!   released most of the vertex and pushed it back; such a level skips
//!   the active-set shortcut. After such a level the
//!   nullspace update and the freezing below are done in joint space too:
//!   the frozen joints leave the variables, and the new basis is the null
//!   space of what is left out at the joints left (about 10 x 9 at 48 DOF,
//!   where the z-space update factors 42 x 40), with the same certificate.
//!   See [`HqpSettings::joint_space_vertex`] and `src/solver/vertex.rs`.
//! * **Frozen rows.** After a level of 16 free directions or more, the
//!   members of its final working set that no direction left to the
//!   levels below can move join the nullspace, so those levels do not
//!   rebuild the level's vertex in their QPs. The certificate: with `d_i`
//!   the members' normals in the nullspace left by the level's tasks and
//!   `s_i` their sides, weights `lambda >= 0` with `sum lambda_i s_i d_i = 0`
//!   pin every row of positive weight (along a direction that keeps all
//!   members feasible, each term of that sum is `>= 0`). The level's
//!   multipliers, projected onto the nullspace of `[s_i d_i]` (which
//!   removes the damping's share), are the weights tried. See
//!   [`HqpSettings::freeze_blocking_rows`].
//! * **Conflicting joint bounds.** Before the cascade, the hard joint bounds
//!   of each level are intersected joint by joint in order of precedence
//!   (velocity, acceleration, position, other: see
//!   [`JointBounds`](crate::constraints::JointBounds)); a row that misses
//!   the intersection of those before it is clipped to its nearest end.
//!   A robot that starts past a position limit therefore moves back at its
//!   velocity limit, and the level says [`LevelStatus::Recovering`].
//! * **Infeasibility.** If the hard rows introduced at a level have no common
//!   point with what the levels above fixed, the level is solved again with
//!   slacks of weight `relaxation_weight` (in the level's normalised units),
//!   in a fixed order: first on every row it introduces except its hard
//!   joint bounds (the physical limits hold while the other rows can give
//!   way), then, if still infeasible, on all of them (a level's joint bounds
//!   that conflict with what the levels above fixed). The status says
//!   [`LevelStatus::InfeasibleRelaxed`] and the violation is kept, as above.
//!   There is never an equal split between the velocity box and a row that
//!   asks for more.
//!
//! # Failures and the hard-row check
//!
//! A level fails ([`LevelStatus::Failed`], with a [`LevelFailure`] naming
//! the cause) when one of its tasks or constraints cannot be evaluated (an
//! error such as a marker behind the camera, a non-finite value), when its
//! QP fails, or when its solution misses a hard row: after every level,
//! each hard row introduced so far is checked against the new `qdot` with a
//! tolerance that does not grow with the size of the level's unconstrained
//! solution ([`HqpSettings::hard_row_tolerance`]). A failed level
//! contributes nothing; the levels above it keep their solution, so the
//! safety task at level 1 is never lost to a failure below it. The levels
//! below are skipped by default ([`AfterFailure`]). `Err` is returned only
//! for misuse (wrong state dimension, a shape that changed).
//!
//! # The parts
//!
//! One tick reads top to bottom in [`Hqp::solve`]: the task stack and the
//! constraint stack are evaluated and checked, hard joint bounds are
//! clipped, then per level: `M = A_k Z`, the active-set shortcut or the
//! level QP, the hard-row check, the kept slack, the nullspace update. Each
//! part owns its buffers (sized once at build) and has its own tests.
//!
//! # Backends
//!
//! [`BackendKind`] is the only choice of QP solver; the seam between the
//! cascade and the backends is private to the crate. The cascade depends
//! on what a backend reports (statuses, final working sets, how
//! infeasibility shows), and keeping that protocol private lets it change
//! without breaking users. The dense active-set solver is also public as a
//! standalone QP solver in [`dense_qp`].

mod builder;
#[cfg(feature = "clarabel")]
mod clarabel_backend;
pub mod dense_qp;
mod error;
mod fallback_qp;
mod freeze;
mod hqp;
mod info;
mod kernels;
mod level_qp;
mod nullspace;
#[cfg(feature = "osqp")]
mod osqp_backend;
#[cfg(all(test, feature = "osqp"))]
mod osqp_tests;
mod qp;
mod rows;
mod settings;
mod shortcut;
mod task_stack;
#[cfg(test)]
pub(crate) mod test_support;
mod vertex;
#[cfg(test)]
mod wide_tests;
mod working_set;

pub use builder::{ConstraintHandle, HqpBuilder, TaskHandle};
#[cfg(feature = "clarabel")]
pub use clarabel_backend::ClarabelSettings;
pub use error::SolveError;
pub use hqp::Hqp;
pub use info::{ItemKind, LevelFailure, LevelInfo, LevelStatus};
#[cfg(feature = "osqp")]
pub use osqp_backend::OsqpSettings;
pub use settings::{AfterFailure, BackendKind, HqpSettings};
