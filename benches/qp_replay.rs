//! The dense QP solver alone, on the level QPs of a whole-body closed loop.
//!
//! The conflicting chains of `benches/whole_body.rs` are chaotic closed
//! loops: a change that rounds one solve differently sends the loop along
//! another trajectory, whose ticks may go to the QP more or less often, so
//! their instructions per tick mix the solver's cost with the trajectory's
//! luck. Here a chain runs once with the cargo feature `qp-trace`, which
//! records every QP the dense backend solves ([`Hqp::take_qp_trace`]), and
//! the recorded QPs are then solved again, in order, by one
//! [`DenseQpSolver`] per slot warm-started as the hierarchy's are: the same
//! problems for every build of the solver.
//!
//! A change that rounds differently also changes the loop it records, so
//! two builds compare on one recording: with `HQP_REPLAY_TRACE=<file>` a
//! run loads the QPs from the file, or records and writes them there if
//! the file does not exist yet.
//!
//! **Instructions per QP**: `benches/qp_replay.sh` runs this binary under
//! callgrind with `HQP_REPLAY_CASE=<case>` and `HQP_REPLAY=0` (load or
//! record only) and `=1` (then replay), and prints the difference over the
//! QPs. With `HQP_REPLAY=1` a run also prints the QP count, the iterations
//! and a fingerprint of every solution's bits: two builds that print the
//! same one solved every QP to the same bits.
//!
//! [`Hqp::take_qp_trace`]: hqp::solver::Hqp::take_qp_trace

#[path = "support/whole_body.rs"]
#[allow(dead_code)] // the humanoid, UR5 and spec types serve other benches
mod whole_body;

use std::hint::black_box;

use criterion::{Criterion, criterion_group};
use hqp::solver::HqpSettings;
use hqp::solver::dense_qp::{DenseQpSettings, DenseQpSolver, OwnedQp, TracedQp};

/// Ticks of the recorded closed loop (one run of `benches/whole_body.rs`).
const TICKS: usize = 500;

/// The replayed cases: (DOF, levels, ticks recorded).
const CASES: [(usize, usize, usize); 4] =
    [(24, 8, TICKS), (48, 4, TICKS), (96, 4, 100), (96, 8, 100)];

fn case_name(n: usize, levels: usize) -> String {
    format!("chain_{n}dof_{levels}_levels_conflicting")
}

/// The QPs of `ticks` ticks of the conflicting chain of `n` DOF and
/// `levels` levels, as its dense backend solved them.
fn record(n: usize, levels: usize, ticks: usize) -> Vec<TracedQp> {
    let mut case = whole_body::chain(n, levels, true, HqpSettings::default());
    for _ in 0..ticks {
        case.tick();
    }
    case.hqp.take_qp_trace()
}

/// Writes `trace` to `path`: per QP its slot, `n` and `m` (`u64`), then
/// `h g c lo hi xlo xhi` (`f64`), all little-endian.
fn save(trace: &[TracedQp], path: &str) -> std::io::Result<()> {
    let mut bytes = Vec::new();
    for TracedQp { slot, problem: p } in trace {
        for v in [*slot, p.n, p.m] {
            bytes.extend_from_slice(&(v as u64).to_le_bytes());
        }
        for part in [&p.h, &p.g, &p.c, &p.lo, &p.hi, &p.xlo, &p.xhi] {
            for v in part {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(path, bytes)
}

/// Reads a trace [`save`] wrote.
fn load(path: &str) -> std::io::Result<Vec<TracedQp>> {
    let bytes = std::fs::read(path)?;
    let bad = || std::io::Error::new(std::io::ErrorKind::InvalidData, "truncated trace");
    let mut words = bytes.chunks_exact(8).map(|w| {
        let w: [u8; 8] = w.try_into().expect("8 bytes");
        u64::from_le_bytes(w)
    });
    let mut take = |k: usize| -> std::io::Result<Vec<f64>> {
        (0..k)
            .map(|_| words.next().map(f64::from_bits).ok_or_else(bad))
            .collect()
    };
    let mut trace = Vec::new();
    while let Ok(head) = take(3) {
        let [slot, n, m] = [0, 1, 2].map(|i| head[i].to_bits() as usize);
        let problem = OwnedQp {
            n,
            m,
            h: take(n * n)?,
            g: take(n)?,
            c: take(m * n)?,
            lo: take(m)?,
            hi: take(m)?,
            xlo: take(n)?,
            xhi: take(n)?,
        };
        trace.push(TracedQp { slot, problem });
    }
    Ok(trace)
}

/// The trace of a case: from `HQP_REPLAY_TRACE`'s file if it exists, else
/// recorded (and written there when the variable is set).
fn trace_of(n: usize, levels: usize, ticks: usize) -> Vec<TracedQp> {
    let path = std::env::var("HQP_REPLAY_TRACE").ok();
    if let Some(path) = &path {
        if std::path::Path::new(path).exists() {
            return load(path).expect("a trace written by this bench");
        }
    }
    let trace = record(n, levels, ticks);
    if let Some(path) = &path {
        save(&trace, path).expect("trace file written");
    }
    trace
}

/// Solves `trace` in order, one solver per slot, warm-started as the
/// hierarchy's backend is. Returns the iterations and an FNV-1a hash of
/// every solution's bits.
fn replay(trace: &[TracedQp], solvers: &mut Vec<DenseQpSolver>, x: &mut [f64]) -> (usize, u64) {
    let settings = DenseQpSettings::default().with_warm_start(true);
    let (max_n, max_m) = trace
        .iter()
        .fold((1, 1), |(n, m), t| (n.max(t.problem.n), m.max(t.problem.m)));
    let slots = trace.iter().map(|t| t.slot + 1).max().unwrap_or(0);
    solvers.clear();
    solvers.extend((0..slots).map(|_| DenseQpSolver::new(max_n, max_m)));
    let (mut iterations, mut fingerprint) = (0, 0xcbf2_9ce4_8422_2325u64);
    for t in trace {
        let x = &mut x[..t.problem.n];
        let info = solvers[t.slot]
            .solve(&t.problem.qp(), &settings, x)
            .expect("a recorded QP is valid");
        iterations += info.iterations;
        for v in x.iter() {
            fingerprint = (fingerprint ^ v.to_bits()).wrapping_mul(0x100_0000_01b3);
        }
    }
    (iterations, fingerprint)
}

fn qp_replay(c: &mut Criterion) {
    let mut group = c.benchmark_group("qp_replay");
    group.sample_size(10);
    for (n, levels, ticks) in CASES {
        let trace = record(n, levels, ticks);
        let mut solvers = Vec::new();
        let mut x = vec![0.0; n];
        group.bench_function(case_name(n, levels), |bench| {
            bench.iter(|| black_box(replay(&trace, &mut solvers, &mut x)))
        });
    }
    group.finish();
}

criterion_group!(benches, qp_replay);

fn main() {
    // Under callgrind: record one case, and replay it with HQP_REPLAY=1.
    if let Ok(name) = std::env::var("HQP_REPLAY_CASE") {
        if name == "list" {
            for (n, levels, _) in CASES {
                println!("{}", case_name(n, levels));
            }
            return;
        }
        let Some(&(n, levels, ticks)) = CASES.iter().find(|c| case_name(c.0, c.1) == name) else {
            eprintln!("unknown case {name}; HQP_REPLAY_CASE=list lists them");
            std::process::exit(2);
        };
        let trace = trace_of(n, levels, ticks);
        if std::env::var("HQP_REPLAY").is_ok_and(|v| v == "1") {
            let (iterations, fingerprint) = replay(&trace, &mut Vec::new(), &mut vec![0.0; n]);
            println!(
                "{} QPs, {iterations} iterations, solutions' fingerprint {fingerprint:016x}",
                trace.len()
            );
        } else {
            println!("{} QPs", trace.len());
        }
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
