//! The Rust side of `OsqpBackend::solve` does not allocate. (OSQP's C side uses
//! `malloc` directly, which this counting allocator does not see.)

#![cfg(feature = "osqp")]

mod osqp_support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use osqp_support::*;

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
fn solve_does_not_allocate_on_the_rust_side() {
    let mut rng = Rng::new(99);
    let problems: Vec<_> = (0..4).map(|_| random_problem(&mut rng, 18, 24).0).collect();
    let mut backend = OsqpBackend::new(OsqpSettings::default());
    backend.prepare(0, 18, 24);
    let mut x = vec![0.0; 18];
    let infeasible = {
        let mut p = problems[0].clone();
        p.lo[0] = 2.0;
        p.hi[0] = 1.0;
        p
    };
    // This is the only test in this binary, so no other thread allocates meanwhile.
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..200 {
        let out = backend.solve(0, &problems[k % 4].qp(), &mut x);
        assert_eq!(out.status, QpStatus::Optimal);
    }
    backend.solve(0, &infeasible.qp(), &mut x);
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "solve allocated on the Rust side");
}
