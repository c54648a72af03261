//! `DenseQpSolver::solve` performs no heap allocation after `new`.
//!
//! A counting global allocator records allocations made by the current
//! thread while counting is switched on. This file holds a single test so
//! that no other test runs concurrently in this binary.

#[path = "dense_qp_support/mod.rs"]
mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use common::{Shape, random_problem};
use hqp::solver::dense_qp::{DenseQpSettings, DenseQpSolver, DenseQpStatus};

struct CountingAlloc;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note_allocation() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only adds a counter.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Runs `f` and returns the number of allocations it made on this thread.
fn count_allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn solve_does_not_allocate() {
    // The counter itself works.
    assert!(count_allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);

    let (max_n, max_m) = (30, 60);
    let problems: Vec<_> = (0..40)
        .map(|seed| {
            random_problem(Shape {
                n: 4 + (seed as usize % 27),
                m: (seed as usize * 7) % 61,
                seed,
            })
        })
        .collect();
    // Infeasible and iteration-limited variants exercise the other exits.
    let mut infeasible = random_problem(Shape {
        n: 5,
        m: 2,
        seed: 99,
    });
    infeasible.c = vec![1.0; 10];
    infeasible.lo = vec![1.0, f64::NEG_INFINITY];
    infeasible.hi = vec![f64::INFINITY, 0.0];
    let mut solver = DenseQpSolver::new(max_n, max_m);
    let mut x = vec![0.0; max_n];
    let cold = DenseQpSettings::default();
    let warm = cold.with_warm_start(true);
    let capped = cold.with_max_iterations(Some(2));
    let mut statuses = Vec::with_capacity(4 * problems.len() + 2);

    let count = count_allocations(|| {
        for p in &problems {
            let x = &mut x[..p.n];
            for s in [&cold, &warm, &warm, &capped] {
                match solver.solve(&p.qp(), s, x) {
                    Ok(info) => statuses.push(info.status),
                    Err(_) => statuses.push(DenseQpStatus::Infeasible),
                }
            }
        }
        let x = &mut x[..infeasible.n];
        if let Ok(info) = solver.solve(&infeasible.qp(), &cold, x) {
            statuses.push(info.status);
        }
        // A misuse error does not allocate either.
        let err = solver.solve(&infeasible.qp(), &cold, &mut [0.0; 3]);
        statuses.push(if err.is_err() {
            DenseQpStatus::Optimal
        } else {
            DenseQpStatus::Infeasible
        });
    });
    assert_eq!(count, 0, "solve allocated {count} times");
    assert_eq!(statuses.len(), 4 * problems.len() + 2);
    assert_eq!(statuses[statuses.len() - 2], DenseQpStatus::Infeasible);
    assert!(
        statuses
            .iter()
            .filter(|&&s| s == DenseQpStatus::Optimal)
            .count()
            >= 3 * problems.len()
    );
    assert!(statuses.contains(&DenseQpStatus::IterationLimit));
}
