//! The humanoid example in closed loop: Talos on a free flyer keeps its
//! centre of mass within 1 mm (horizontally) of the midpoint between its
//! soles while its left hand reaches 0.5 m forward, sideways and down; the
//! hand gets there (1 mm), the soles stay put (1 mm), the feet and balance
//! levels are optimal on every tick and no joint leaves its limits. With
//! the centre-of-mass task switched off, the same reach carries the centre
//! of mass several centimetres off the midpoint: the task is what holds it.

#[path = "../examples/humanoid_com.rs"]
mod humanoid_com;

use humanoid_com::{DEFAULT_DURATION, REACH_START, simulate, simulate_with};

#[test]
fn the_center_of_mass_stays_over_the_feet_while_the_hand_reaches() {
    let run = simulate(DEFAULT_DURATION).expect("Talos runs");
    assert_eq!(run.model.nv(), 38);
    assert!((run.model.total_mass() - 90.272192).abs() < 1e-9);
    let while_reaching = run.max_com_distance_from(REACH_START);
    let last = run.samples.last().unwrap();
    let feet = run.samples.iter().map(|s| s.feet_drift).fold(0.0, f64::max);
    let first = run.samples[0];
    eprintln!(
        "CoM within {:.4} mm while reaching ({:.3} mm at the start), hand error {:.2e} m, feet {:.1} um, CoM height {:.3} -> {:.3} m",
        while_reaching * 1e3,
        first.com_distance * 1e3,
        last.hand_error,
        feet * 1e6,
        first.com_height,
        last.com_height
    );
    assert!(
        while_reaching < 1e-3,
        "CoM {while_reaching} m from the midpoint"
    );
    assert!(
        last.hand_error < 1e-3,
        "hand {} m from its target",
        last.hand_error
    );
    assert!(feet < 1e-3, "a sole drifted {feet} m");
    assert!(run.samples.iter().all(|s| s.balanced_levels_optimal));
    assert!(
        run.max_limit_violation <= 1e-9,
        "{}",
        run.max_limit_violation
    );
    // The reach is a real one: the robot squats (its CoM height is free).
    assert!(first.com_height - last.com_height > 0.05);
}

#[test]
fn without_the_task_the_same_reach_moves_the_center_of_mass_away() {
    let run = simulate_with(DEFAULT_DURATION, false).expect("Talos runs");
    let off = run.max_com_distance_from(REACH_START);
    eprintln!(
        "without the CoM task: up to {:.1} mm from the midpoint",
        off * 1e3
    );
    assert!(
        off > 0.02,
        "only {off} m: the reach does not test the balance"
    );
}

#[test]
fn bad_durations_are_refused() {
    for d in [0.0, -1.0, f64::NAN, 1e9] {
        assert!(simulate(d).is_err(), "{d}");
    }
    let parse = |args: &[&str]| humanoid_com::parse_args(args.iter().map(|s| s.to_string()));
    assert!(parse(&["--duration", "abc"]).is_err());
    assert!(parse(&["--bogus"]).is_err());
    assert_eq!(
        parse(&["--duration", "2", "--quiet"]),
        Ok(Some((2.0, true)))
    );
}
