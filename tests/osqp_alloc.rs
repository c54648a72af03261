//! With the OSQP backend, the Rust side of a hierarchy tick does not
//! allocate once every level's problem has been seen. (OSQP's C side uses
//! `malloc` directly, which this counting allocator does not see.)

#![cfg(feature = "osqp")]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use hqp::constraints::{JointPositionLimit, JointVelocityLimit};
use hqp::model::KinematicState;
use hqp::solver::{BackendKind, Hqp, HqpSettings, OsqpSettings};
use hqp::tasks::{FramePositionTask, PostureTask};
use nalgebra::Vector3;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to `System`, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn hierarchy_ticks_with_osqp_do_not_allocate_on_the_rust_side() {
    let model = Arc::new(common::vs050());
    let flange = model.frame_id("flange").unwrap();
    let q0 = [0.0, 0.457, 1.375, 0.0, 0.611, -1.571];
    let mut b = Hqp::builder(6);
    let pos = b.task(
        0,
        FramePositionTask::new(flange, Vector3::new(0.45, 0.1, 0.4)).unwrap(),
    );
    b.task(1, PostureTask::new(&q0).unwrap());
    b.constraint(0, JointPositionLimit::from_model(&model));
    b.constraint(0, JointVelocityLimit::from_model(&model));
    let settings = HqpSettings::default()
        .with_active_set_shortcut(false)
        .with_backend(BackendKind::Osqp(OsqpSettings::default()));
    let mut hqp = b.build(settings).unwrap();
    let mut state = KinematicState::new(model.clone());
    let mut q = q0.to_vec();
    let mut qdot = vec![0.0; 6];
    let mut tick = |k: usize, q: &mut Vec<f64>, qdot: &mut Vec<f64>| {
        hqp.task_mut(pos)
            .unwrap()
            .set_target(Vector3::new(0.45, 0.1 + 1e-4 * k as f64, 0.4))
            .unwrap();
        state.update(q).unwrap();
        let info = hqp.solve(&state, 0.002, qdot).unwrap();
        assert!(info.iter().all(|l| l.status.is_solved()), "{info:?}");
        for (qi, vi) in q.iter_mut().zip(qdot.iter()) {
            *qi += vi * 0.002;
        }
    };
    // The first tick sets every level's problem up.
    tick(0, &mut q, &mut qdot);
    // This is the only test in this binary, so no other thread allocates.
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 1..200 {
        tick(k, &mut q, &mut qdot);
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "a tick allocated on the Rust side");
}
