//! Helpers for the solver's unit tests.

use crate::model::Model;

/// A plain serial chain of `n` revolute joints (alternating z/y axes, 0.1 m
/// links, limits +-2.5 rad, 2 rad/s).
pub(crate) fn serial_chain(n: usize) -> Model {
    let mut xml = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 0..n {
        let axis = if i % 2 == 0 { "0 0 1" } else { "0 1 0" };
        xml += &format!(
            "<link name=\"l{}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"{axis}\"/><limit lower=\"-2.5\" upper=\"2.5\" velocity=\"2\" effort=\"1\"/></joint>",
            i + 1,
            i + 1
        );
    }
    xml += "</robot>";
    Model::from_urdf_str(&xml).expect("serial chain")
}

/// A small deterministic generator (64-bit LCG) for random test problems.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// Uniform in `[lo, hi)`.
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}
