//! The paper trial's states, replayed by the trial-tick benches
//! (`benches/hqp.rs`'s `hqp/trial`, `benches/whole_body.rs`'s
//! `trial_paper` and `trial_robust`): every tick of a reference run with the
//! default backend, as the configuration and the marker the camera tracks
//! then.

use hqp::nalgebra::Vector3;
use hqp::solver::BackendKind;
use hqp::trial;

/// One tick's state: q \[rad\] and the active target's position in the
/// base frame \[m\].
pub type Sample = ([f64; 6], Vector3<f64>);

/// The committed scenario and the state of every tick of its reference run
/// in `formulation`.
pub fn trial_samples(formulation: trial::Formulation) -> (trial::Scenario, Vec<Sample>) {
    let scenario = trial::Scenario::load(trial::SCENARIO).expect("scenario");
    let mut reference =
        trial::Trial::new(scenario.clone(), formulation, BackendKind::default()).expect("trial");
    let outcome = reference.run(None, &mut trial::euler).expect("trial run");
    let samples = outcome
        .trace
        .iter()
        .map(|t| {
            let name = &scenario.targets[t.target.min(scenario.targets.len() - 1)];
            (t.q, scenario.marker(name).expect("marker"))
        })
        .collect();
    (scenario, samples)
}
