//! `bcap_endoscope`'s logic (the example file, included as a module) over
//! the simulated RC8: the default 0x102 run at 500 Hz reaches the same
//! targets at the same ticks as the in-process trial (tolerance: none, the
//! HQP integrates its own command in both), the controller consumes one
//! target per 8 ms cycle and drops the rest, and the summary carries the
//! `endoscope_tracking` fields plus the b-CAP figures. The 0x202 run (125
//! Hz) matches the in-process trial at dt 8 ms. Absurd numbers on the
//! command line are refused.

#[path = "../examples/bcap_endoscope.rs"]
#[allow(dead_code)]
mod example;

use example::{Args, parse_args, reference, same_outcome, simulate, summary};
use hqp::bcap::SlaveMode;

fn args(line: &str) -> Args {
    parse_args(line.split_whitespace().map(str::to_owned))
        .unwrap()
        .unwrap()
}

#[test]
fn async_run_at_500_hz_matches_the_in_process_trial_and_reports_what_the_controller_took() {
    // 3 s: M1 is reached at 2.31 s.
    let a = args("--duration 3");
    assert_eq!(a.mode, SlaveMode::Async, "0x102 by default");
    let run = simulate(&a).unwrap();
    let local = reference(&a).unwrap();
    assert!(
        same_outcome(&run.outcome, &local),
        "{:?} vs {:?}",
        run.outcome.reached,
        local.reached
    );
    assert!(run.outcome.reached[0].1.is_some(), "M1 reached");
    let b = &run.bcap;
    assert_eq!(b.mode_word, 0x102);
    assert_eq!(b.dt_s, 0.002);
    let c = b.controller.as_ref().unwrap();
    println!(
        "0x102: sent {}, consumed {} in {} cycles, dropped {}, starved {}; round trip median {:.0} us p99 {:.0} us; lag median {} ms max {} ms",
        b.sent,
        c.targets_consumed,
        c.cycles,
        c.targets_dropped,
        c.starved_cycles,
        b.round_trip_us.0,
        b.round_trip_us.1,
        b.lag_ms.0,
        b.lag_ms.1
    );
    assert_eq!(b.sent, 1500);
    // Every target sent was consumed or overwritten, but for the last one,
    // which slvChangeMode 0 may discard.
    let accounted = c.targets_consumed + c.targets_dropped;
    assert!(
        accounted <= b.sent && b.sent <= accounted + 1,
        "{accounted} of {}",
        b.sent
    );
    assert!(c.targets_consumed <= c.cycles, "at most one per cycle");
    // 500 Hz into 125 Hz: about one in four is consumed.
    let ratio = c.targets_consumed as f64 / b.sent as f64;
    assert!((0.15..=0.35).contains(&ratio), "consumed fraction {ratio}");
    assert_eq!(b.controller_errors + c.slave_errors, 0);
    assert!(b.lag_ms.0 <= 10.0, "median lag {} ms", b.lag_ms.0);
    let v = summary(&run);
    for key in [
        "formulation",
        "completed",
        "targets",
        "duration_s",
        "ticks",
        "rcm_error_mm",
        "insertion_depth_mm",
        "joint_limit_violations",
        "final_pixel_error_px",
        "solve_time_us",
    ] {
        assert!(v.get(key).is_some(), "summary field {key}");
    }
    assert_eq!(v["bcap"]["mode"], "0x102");
    assert_eq!(v["bcap"]["targets_consumed"], c.targets_consumed);
    assert_eq!(v["bcap"]["targets_dropped"], c.targets_dropped);
    assert_eq!(v["bcap"]["controller_errors"], 0);
    assert!(v["bcap"]["round_trip_us"]["p99"].as_f64().unwrap() > 0.0);
    assert_eq!(v["ticks"], 1500);
}

#[test]
fn blocking_run_is_paced_by_the_controller_at_125_hz() {
    let a = args("--mode 0x202 --udp --duration 2.4");
    let run = simulate(&a).unwrap();
    let local = reference(&a).unwrap();
    assert_eq!(
        run.bcap.dt_s, 0.008,
        "the trial runs at the controller's rate"
    );
    assert!(
        same_outcome(&run.outcome, &local),
        "{:?} vs {:?}",
        run.outcome.reached,
        local.reached
    );
    let c = run.bcap.controller.as_ref().unwrap();
    assert_eq!(run.bcap.sent, 300);
    assert_eq!((c.targets_consumed, c.targets_dropped), (300, 0));
    // Each reply waits for its cycle.
    assert!(
        run.bcap.round_trip_us.0 > 1000.0,
        "{:?}",
        run.bcap.round_trip_us
    );
    assert!(
        run.bcap.tracking_error_max_rad < 1e-12,
        "0x202 replies carry the target"
    );
}

#[test]
fn absurd_numbers_are_refused_with_a_message() {
    for line in [
        "--cycle-ms 1e9",
        "--cycle-ms 0",
        "--timeout-ms -3",
        "--cleanup-ms NaN",
        "--duration 1e20",
        "--mode 0x999",
        "--mode 0x002",
        "--controller nowhere",
        "--cycle-ms",
    ] {
        let err = parse_args(line.split_whitespace().map(str::to_owned)).unwrap_err();
        let flag = line.split_whitespace().next().unwrap();
        assert!(err.contains(flag), "{line}: {err}");
    }
}
