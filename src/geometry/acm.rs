//! Which link pairs may touch: an allowed-collision matrix, read from an
//! SRDF's `<disable_collisions>` or given in code, and a helper that finds
//! the pairs in contact at a configuration (what MoveIt's setup assistant
//! samples to write one).

use std::collections::{BTreeSet, HashSet};
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::Event;

use super::{GeometryError, NamedShape, ShapePair};
use crate::io::ReadError;
use crate::model::KinematicState;

/// Largest SRDF read \[bytes\].
pub const MAX_SRDF_BYTES: usize = 16 << 20;

/// Link pairs whose shapes are never checked against each other (MoveIt's
/// allowed-collision matrix), by link name.
///
/// Self-collision sets also skip shapes on one rigid body and on two bodies
/// joined by one joint, whatever the matrix says (see
/// [`CollisionConstraint`](crate::constraints::CollisionConstraint)).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AllowedCollisions {
    pairs: HashSet<(String, String)>,
    links: HashSet<String>,
}

impl AllowedCollisions {
    /// No pair allowed.
    pub fn new() -> Self {
        Self::default()
    }

    /// Allows links `a` and `b` to touch (order does not matter).
    pub fn allow(&mut self, a: &str, b: &str) -> &mut Self {
        self.pairs.insert(ordered(a, b));
        self
    }

    /// Allows link `link` to touch anything (SRDF
    /// `<disable_default_collisions link>`).
    pub fn allow_link(&mut self, link: &str) -> &mut Self {
        self.links.insert(link.to_owned());
        self
    }

    /// Whether links `a` and `b` may touch.
    pub fn allows(&self, a: &str, b: &str) -> bool {
        self.links.contains(a) || self.links.contains(b) || self.pairs.contains(&ordered(a, b))
    }

    /// Number of allowed pairs (links allowed with everything not counted).
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether nothing is allowed.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty() && self.links.is_empty()
    }

    /// The `<disable_collisions link1 link2>` and
    /// `<disable_default_collisions link>` elements of SRDF text (other
    /// elements are ignored).
    ///
    /// # Errors
    /// [`SrdfError::Parse`] for malformed XML or a `disable_collisions`
    /// without both links (with the line), [`SrdfError::TooLarge`] past
    /// [`MAX_SRDF_BYTES`].
    pub fn from_srdf_str(srdf: &str) -> Result<Self, SrdfError> {
        if srdf.len() > MAX_SRDF_BYTES {
            return Err(SrdfError::TooLarge {
                max: MAX_SRDF_BYTES,
            });
        }
        let mut acm = Self::new();
        let mut reader = Reader::from_str(srdf);
        let line = |pos: u64| {
            srdf.as_bytes()[..(pos as usize).min(srdf.len())]
                .iter()
                .filter(|b| **b == b'\n')
                .count()
                + 1
        };
        loop {
            let event = reader.read_event().map_err(|e| SrdfError::Parse {
                line: line(reader.error_position()),
                reason: e.to_string(),
            })?;
            let start = match event {
                Event::Start(e) | Event::Empty(e) => e,
                Event::Eof => break,
                _ => continue,
            };
            let tag = start.name().as_ref().to_owned();
            if tag != b"disable_collisions" && tag != b"disable_default_collisions" {
                continue;
            }
            let get = |key: &[u8]| -> Result<Option<String>, SrdfError> {
                for attr in start.attributes() {
                    let attr = attr.map_err(|e| SrdfError::Parse {
                        line: line(reader.buffer_position()),
                        reason: e.to_string(),
                    })?;
                    if attr.key.as_ref() == key {
                        let value = attr.unescape_value().map_err(|e| SrdfError::Parse {
                            line: line(reader.buffer_position()),
                            reason: e.to_string(),
                        })?;
                        return Ok(Some(value.into_owned()));
                    }
                }
                Ok(None)
            };
            if tag == b"disable_collisions" {
                match (get(b"link1")?, get(b"link2")?) {
                    (Some(a), Some(b)) => {
                        acm.allow(&a, &b);
                    }
                    _ => {
                        return Err(SrdfError::Parse {
                            line: line(reader.buffer_position()),
                            reason: "<disable_collisions> needs link1 and link2".into(),
                        });
                    }
                }
            } else if let Some(link) = get(b"link")? {
                acm.allow_link(&link);
            }
        }
        Ok(acm)
    }

    /// [`from_srdf_str`](Self::from_srdf_str) on a file (read with the
    /// bounded reader: never blocks on a FIFO, at most
    /// [`MAX_SRDF_BYTES`]).
    ///
    /// # Errors
    /// [`SrdfError::Read`], and those of `from_srdf_str`.
    pub fn from_srdf_file(path: impl AsRef<Path>) -> Result<Self, SrdfError> {
        let text = crate::io::read_to_string_bounded(path, MAX_SRDF_BYTES)?;
        Self::from_srdf_str(&text)
    }

    /// The matrix as SRDF text (`<robot name>` with one
    /// `<disable_collisions reason="Sampled">` per pair, sorted), for
    /// saving what [`pairs_in_contact`] found.
    pub fn to_srdf(&self, robot: &str) -> String {
        let mut out = format!(
            "<?xml version=\"1.0\"?>\n<robot name=\"{}\">\n",
            escape(robot)
        );
        let sorted: BTreeSet<_> = self.pairs.iter().collect();
        for (a, b) in sorted {
            out.push_str(&format!(
                "  <disable_collisions link1=\"{}\" link2=\"{}\" reason=\"Sampled\"/>\n",
                escape(a),
                escape(b)
            ));
        }
        let links: BTreeSet<_> = self.links.iter().collect();
        for l in links {
            out.push_str(&format!(
                "  <disable_default_collisions link=\"{}\"/>\n",
                escape(l)
            ));
        }
        out.push_str("</robot>\n");
        out
    }
}

fn ordered(a: &str, b: &str) -> (String, String) {
    if a <= b {
        (a.to_owned(), b.to_owned())
    } else {
        (b.to_owned(), a.to_owned())
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// An SRDF that could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SrdfError {
    /// The file cannot be read.
    #[error("SRDF: {0}")]
    Read(#[from] ReadError),
    /// Text longer than [`MAX_SRDF_BYTES`].
    #[error("SRDF text is larger than the {max} bytes accepted")]
    TooLarge {
        /// The cap \[bytes\].
        max: usize,
    },
    /// Malformed XML or a malformed `<disable_collisions>`.
    #[error("SRDF line {line}: {reason}")]
    Parse {
        /// The line (from 1).
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

/// The pairs of `shapes` on different links that are closer than `margin`
/// \[m\] at the configuration of `state` (touching or overlapping at
/// `margin = 0`), with their distance: what a user samples over
/// configurations to build an [`AllowedCollisions`] (pairs in contact at
/// every sample, adjacent links in mesh form typically, are the ones to
/// allow). `links` gives each shape's link name.
///
/// # Errors
/// [`GeometryError`] for a pair whose distance cannot be computed (a
/// frame of another model, two planes).
pub fn pairs_in_contact(
    state: &KinematicState,
    shapes: &[NamedShape],
    links: &[&str],
    margin: f64,
) -> Result<Vec<(usize, usize, f64)>, GeometryError> {
    super::error::check_length("links", shapes.len(), links.len())?;
    let mut out = Vec::new();
    for i in 0..shapes.len() {
        for j in i + 1..shapes.len() {
            if links[i] == links[j] {
                continue;
            }
            let (ci, ri) = shapes[i].shape.bounding_sphere(state)?;
            let (cj, rj) = shapes[j].shape.bounding_sphere(state)?;
            if (ci - cj).norm() - ri - rj > margin {
                continue;
            }
            let mut pair = ShapePair::new(shapes[i].shape.clone(), shapes[j].shape.clone())?;
            let d = pair.separation(state)?.distance;
            if d < margin {
                out.push((i, j, d));
            }
        }
    }
    Ok(out)
}
