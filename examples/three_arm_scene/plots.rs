//! SVG plots of the three-arm scene.

use std::error::Error;
use std::path::Path;

use crate::scene::Run;

/// Writes the plots into `out` (filled in by a later commit).
pub fn all(runs: &[(&str, Run)], out: &Path) -> Result<(), Box<dyn Error>> {
    let _ = (runs, out);
    Ok(())
}
