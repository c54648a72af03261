//! The dual-arm example in closed loop: both arms in one hierarchy on the
//! cell's whole tree. Level 1 (each tip) is met up to the lag of a
//! first-order tracker (speed / gain), level 2 (the flanges' relative
//! position) converges in the remaining freedom, every level stays optimal
//! and every joint stays within its limits.

#[path = "../examples/dual_arm.rs"]
mod dual_arm;

#[test]
fn both_arms_track_and_the_relative_task_converges_within_limits() {
    let run = dual_arm::simulate(5.0).expect("the cell runs");
    let model = &run.model;
    assert_eq!(model.nv(), 12);
    assert_eq!(run.samples.len(), 500);
    assert!(
        run.samples.iter().all(|s| s.optimal),
        "every level optimal on every tick"
    );

    let after = |t0: f64, f: fn(&dual_arm::Sample) -> f64| {
        run.samples
            .iter()
            .filter(|s| s.t >= t0)
            .map(f)
            .fold(0.0, f64::max)
    };
    // Arm A's target moves at 2 pi 20 mm / 4 s = 31.4 mm/s with gain 20/s:
    // a lag of 1.57 mm.
    let lag = 2.0 * std::f64::consts::PI * 0.02 / 4.0 / 20.0;
    let a = after(1.0, |s| s.a_error);
    assert!((a - lag).abs() < 0.1 * lag, "arm A {a} m, lag {lag} m");
    assert!(after(1.0, |s| s.b_error) < 0.5e-3, "arm B holds its tip");
    let start = run.samples[0].relative_error;
    assert!(
        (start - 0.03).abs() < 1e-12,
        "the relative target starts 30 mm away"
    );
    assert!(
        after(2.0, |s| s.relative_error) < 1e-3,
        "the relative task converges"
    );

    let (lower, upper, v_max) = (
        model.lower_limits(),
        model.upper_limits(),
        model.velocity_limits(),
    );
    for (q, v) in run.configurations.iter().zip(&run.velocities) {
        for i in 0..model.nv() {
            assert!(q[i] >= lower[i] - 1e-9 && q[i] <= upper[i] + 1e-9);
            assert!(v[i].abs() <= v_max[i] + 1e-9);
        }
    }
}
