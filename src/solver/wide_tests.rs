//! The wide kernels ([`wide`](super::kernels::wide)) compute what the
//! plain ones do, to the bit: the dense QP on random problems of whole-body
//! size, and a whole hierarchy tick after tick.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::dense_qp::{DenseQp, DenseQpSettings, DenseQpSolver};
use super::kernels::{cholesky, with_plain_kernels};
use super::test_support::{Lcg, gram_plus_shift, serial_chain};
use super::{Hqp, HqpSettings};
use crate::constraints::{JointPositionLimit, JointVelocityLimit};
use crate::model::KinematicState;
use crate::tasks::{FramePoseTask, PostureTask};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn cholesky_is_the_same_wide_and_plain() {
    let mut rng = Lcg(11);
    for n in [16, 17, 24, 40, 64] {
        let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let a = gram_plus_shift(&b, n, n as f64);
        let mut wide = a.clone();
        assert_eq!(cholesky(&mut wide, n, 1e-15), Ok(()));
        let mut plain = a;
        with_plain_kernels(|| assert_eq!(cholesky(&mut plain, n, 1e-15), Ok(())));
        assert_eq!(bits(&wide), bits(&plain), "n = {n}");
    }
}

#[test]
fn the_dense_qp_is_the_same_wide_and_plain() {
    let mut rng = Lcg(5);
    for case in 0..40 {
        let n = 16 + case % 33;
        let m = n + case % 17;
        // H = B B^T + I/10, rows through a point near the origin so that
        // the problem is feasible, bounds active on both sides.
        let b: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let h = gram_plus_shift(&b, n, 0.1);
        let g: Vec<f64> = (0..n).map(|_| rng.range(-10.0, 10.0)).collect();
        let c: Vec<f64> = (0..m * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let lo: Vec<f64> = (0..m).map(|_| rng.range(-1.0, -0.1)).collect();
        let hi: Vec<f64> = (0..m).map(|_| rng.range(0.1, 1.0)).collect();
        let xlo = vec![-0.5; n];
        let xhi = vec![0.5; n];
        let qp = DenseQp {
            n,
            m,
            h: &h,
            g: &g,
            c: &c,
            lo: &lo,
            hi: &hi,
            xlo: &xlo,
            xhi: &xhi,
        };
        let settings = DenseQpSettings::default().with_warm_start(true);
        let solve = |solver: &mut DenseQpSolver| {
            let mut x = vec![0.0; n];
            let info = solver.solve(&qp, &settings, &mut x).expect("valid QP");
            (info, x, solver.multipliers().to_vec())
        };
        let mut wide_solver = DenseQpSolver::new(n, m);
        let mut plain_solver = DenseQpSolver::new(n, m);
        // Twice each: cold, then from the warm start.
        for round in 0..2 {
            let (wide_info, wide_x, wide_u) = solve(&mut wide_solver);
            let (plain_info, plain_x, plain_u) = with_plain_kernels(|| solve(&mut plain_solver));
            assert_eq!(wide_info.status, plain_info.status, "case {case}");
            assert_eq!(wide_info.iterations, plain_info.iterations, "case {case}");
            assert!(
                round > 0 || wide_info.iterations > 0,
                "case {case}: no constraint met"
            );
            assert_eq!(bits(&wide_x), bits(&plain_x), "case {case}");
            assert_eq!(bits(&wide_u), bits(&plain_u), "case {case}");
        }
    }
}

/// A chain's hierarchy: the tip's pose, then a posture, hard position and
/// velocity limits; the tip target out of reach in one step, so that
/// limits bind.
fn chain_hierarchy(model: &Arc<crate::model::Model>) -> Hqp {
    let n = model.nv();
    let tip = model.frame_id(&format!("l{n}")).expect("tip");
    let target = Isometry3::from_parts(
        Translation3::new(0.3, -0.2, 0.4),
        UnitQuaternion::from_euler_angles(0.4, 0.2, -0.3),
    );
    let mut b = Hqp::builder(model);
    b.task(
        0,
        FramePoseTask::new(tip, target)
            .unwrap()
            .with_gain(20.0)
            .unwrap(),
    );
    b.task(1, PostureTask::new(&vec![0.0; n]).unwrap());
    b.constraint(0, JointPositionLimit::from_model(model));
    b.constraint(0, JointVelocityLimit::from_model(model).unwrap());
    b.build(HqpSettings::default()).expect("hierarchy")
}

#[test]
fn a_hierarchy_ticks_the_same_wide_and_plain() {
    let n = 24;
    let model = Arc::new(serial_chain(n));
    let (mut wide, mut plain) = (chain_hierarchy(&model), chain_hierarchy(&model));
    let mut state = KinematicState::new(model);
    let start: Vec<f64> = (0..n).map(|i| 0.3 * ((i % 5) as f64 - 2.0)).collect();
    state.update(&start).expect("q");
    let dt = 0.01;
    let (mut qw, mut qp) = (vec![0.0; n], vec![0.0; n]);
    let mut q = state.q().to_vec();
    let mut next = q.clone();
    let mut used_backend = false;
    for tick in 0..60 {
        let info = wide.solve(&state, dt, &mut qw).expect("solve");
        used_backend |= info.iter().any(|l| l.used_backend);
        with_plain_kernels(|| plain.solve(&state, dt, &mut qp).map(|_| ())).expect("solve");
        assert_eq!(bits(&qw), bits(&qp), "tick {tick}");
        state
            .model()
            .integrate(&q, &qw, dt, &mut next)
            .expect("step");
        std::mem::swap(&mut q, &mut next);
        state.update(&q).expect("q");
    }
    assert!(used_backend, "the dense QP never ran");
}
