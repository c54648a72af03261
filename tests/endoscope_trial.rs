//! The paper trial end to end, headless (no plots), in both formulations.
//!
//! * `robust` (vector RCM with its step correction + insertion-depth
//!   bounds, image point, posture): reaches M1, M2, M3, keeps the RCM error
//!   under 0.0002 mm (observed 0.00014 mm; 0.00061 mm without the
//!   correction), the joints inside
//!   their limits and the insertion depth inside [45, 55] mm. The depth bound
//!   is a first-order (velocity-damper) row: one explicit Euler step adds a
//!   second-order residual, so at the lower bound the depth settles about
//!   1 um below 45 mm (observed 44.99901 mm); the test allows 2 um, the size
//!   of that residual, and no more.
//! * `paper` (the seed's two levels: scalar RCM, image point): reaches M1,
//!   M2, M3 with the RCM error under 0.1 mm (observed 0.069 mm), but the
//!   insertion depth is free: zooming out also shrinks the pixel error, so
//!   the least-norm motion keeps pulling the endoscope back along its axis.
//!   Observed: from 50 mm the depth falls below zero (the tip leaves the
//!   patient, about -155 mm at the end) while the RCM line test stays
//!   satisfied. That is the behaviour the robust formulation exists to fix.

use hqp::solver::BackendKind;
use hqp::trial::{self, Formulation, Outcome, Scenario, Trial};

fn run(formulation: Formulation) -> Outcome {
    let scenario = Scenario::load(trial::SCENARIO).unwrap();
    let mut trial = Trial::new(scenario, formulation, BackendKind::default()).unwrap();
    trial.run(None, &mut trial::euler).unwrap()
}

fn all_reached(o: &Outcome) {
    assert!(o.completed, "trial did not complete: {:?}", o.reached);
    let times: Vec<f64> = o.reached.iter().map(|(_, t)| t.unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    assert!(o.final_pixel_error_px < 10.0);
}

#[test]
fn robust_formulation_visits_all_markers_through_the_trocar() {
    let o = run(Formulation::Robust);
    all_reached(&o);
    assert!(
        o.rcm_error_max_mm() <= 0.0002,
        "RCM error max {} mm",
        o.rcm_error_max_mm()
    );
    let (dmin, dmax) = o.insertion_depth_mm();
    assert!(
        dmin >= 45.0 - 0.002 && dmax <= 55.0,
        "insertion depth {dmin} .. {dmax} mm"
    );
    assert_eq!(o.joint_limit_violations, 0);
    assert_eq!(o.non_optimal_levels, 0);
}

#[test]
fn paper_formulation_visits_all_markers_but_lets_the_depth_drift() {
    let o = run(Formulation::Paper);
    all_reached(&o);
    assert!(
        o.rcm_error_max_mm() < 0.1,
        "RCM error max {} mm",
        o.rcm_error_max_mm()
    );
    let (dmin, dmax) = o.insertion_depth_mm();
    assert!((dmax - 50.0).abs() < 1e-6, "starts at 50 mm, max {dmax}");
    assert!(
        dmin < 0.0,
        "expected the tip to be pulled out past the trocar, min depth {dmin} mm"
    );
    assert_eq!(o.joint_limit_violations, 0);
}
