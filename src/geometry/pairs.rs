//! Which pairs of shapes a self-collision check needs.

use std::collections::HashMap;

use super::{AllowedCollisions, GeometryError, Shape};
use crate::model::{FrameId, Model};

/// The pairs `(i, j)`, `i < j`, of `shapes` that can collide: shapes on
/// different rigid bodies that are not joined by a single joint.
///
/// A shape's body is the frame of its first point (its plane's frame)
/// taken up through fixed joints to the first frame a joint moves (or the
/// base); two shapes on one body never move relative to each other, and
/// two shapes on a parent and a child body touch at the joint by
/// construction (mink and MuJoCo filter the same pairs). A capsule whose
/// ends sit on two bodies counts for both.
///
/// # Errors
/// [`GeometryError::Model`] for a frame of another model.
pub fn self_collision_pairs(
    model: &Model,
    shapes: &[Shape],
) -> Result<Vec<(usize, usize)>, GeometryError> {
    let filter = PairFilter::new(model, shapes, &AllowedCollisions::new())?;
    let mut pairs = Vec::new();
    for i in 0..shapes.len() {
        for j in i + 1..shapes.len() {
            if filter.self_pair(i, j) {
                pairs.push((i, j));
            }
        }
    }
    Ok(pairs)
}

/// Which shape pairs a collision set checks, in `O(1)` per pair: shapes
/// are grouped by the frames they sit on (keys), and a bit matrix over the
/// keys says which key pairs are checked. Memory: `keys^2` bits (125 kB for
/// 1000 shapes on 1000 links).
#[derive(Debug, Clone)]
pub(crate) struct PairFilter {
    key_of_shape: Vec<u32>,
    /// The bodies of each shape (its two frames' bodies).
    bodies: Vec<[FrameId; 2]>,
    keys: usize,
    bits: Vec<u64>,
}

impl PairFilter {
    /// The self-collision filter of `shapes`: pairs on different bodies
    /// not joined by one joint, and not allowed to touch by `acm` (by the
    /// names of the frames the shapes sit on).
    pub(crate) fn new(
        model: &Model,
        shapes: &[Shape],
        acm: &AllowedCollisions,
    ) -> Result<Self, GeometryError> {
        let mut key_index: HashMap<[FrameId; 2], u32> = HashMap::new();
        let mut key_frames: Vec<[FrameId; 2]> = Vec::new();
        let mut key_of_shape = Vec::with_capacity(shapes.len());
        let mut bodies = Vec::with_capacity(shapes.len());
        for s in shapes {
            let frames = s.frames();
            super::error::check_frames(model, &frames)?;
            let next = key_frames.len() as u32;
            let k = *key_index.entry(frames).or_insert_with(|| {
                key_frames.push(frames);
                next
            });
            key_of_shape.push(k);
            bodies.push([body(model, frames[0])?, body(model, frames[1])?]);
        }
        let keys = key_frames.len();
        // Per key: its bodies and each body's parent body.
        let mut key_bodies = Vec::with_capacity(keys);
        for f in &key_frames {
            let b = [body(model, f[0])?, body(model, f[1])?];
            let parents = [parent_body(model, b[0])?, parent_body(model, b[1])?];
            key_bodies.push((b, parents));
        }
        let words = (keys * keys).div_ceil(64);
        let mut filter = Self {
            key_of_shape,
            bodies,
            keys,
            bits: vec![0; words],
        };
        for i in 0..keys {
            for j in i + 1..keys {
                let ((bi, pi), (bj, pj)) = (key_bodies[i], key_bodies[j]);
                let mut far = true;
                for a in 0..2 {
                    for b in 0..2 {
                        far &= bi[a] != bj[b] && pi[a] != Some(bj[b]) && pj[b] != Some(bi[a]);
                    }
                }
                if far {
                    filter.set(i, j, true);
                }
            }
        }
        if !acm.is_empty() {
            // Names of each key's frames.
            for i in 0..keys {
                for j in i + 1..keys {
                    if !filter.get(i, j) {
                        continue;
                    }
                    let names = |k: usize| -> Result<[&str; 2], GeometryError> {
                        Ok([
                            model.frame_name(key_frames[k][0])?,
                            model.frame_name(key_frames[k][1])?,
                        ])
                    };
                    let (ni, nj) = (names(i)?, names(j)?);
                    if ni.iter().any(|a| nj.iter().any(|b| acm.allows(a, b))) {
                        filter.set(i, j, false);
                    }
                }
            }
        }
        Ok(filter)
    }

    fn set(&mut self, i: usize, j: usize, on: bool) {
        for (a, b) in [(i, j), (j, i)] {
            let bit = a * self.keys + b;
            if on {
                self.bits[bit / 64] |= 1 << (bit % 64);
            } else {
                self.bits[bit / 64] &= !(1 << (bit % 64));
            }
        }
    }

    fn get(&self, i: usize, j: usize) -> bool {
        let bit = i * self.keys + j;
        self.bits[bit / 64] & (1 << (bit % 64)) != 0
    }

    /// Whether the self-collision pair of shapes `i` and `j` is checked.
    pub(crate) fn self_pair(&self, i: usize, j: usize) -> bool {
        self.get(self.key_of_shape[i] as usize, self.key_of_shape[j] as usize)
    }

    /// Whether shapes `i` and `j` sit on one body (an obstacle on the
    /// robot's own link is not checked against that link).
    pub(crate) fn same_body(&self, i: usize, j: usize) -> bool {
        let (a, b) = (self.bodies[i], self.bodies[j]);
        a.iter().any(|x| b.contains(x))
    }
}

/// The first frame at or above `frame` that a joint moves (or the base).
pub(crate) fn body(model: &Model, mut frame: FrameId) -> Result<FrameId, GeometryError> {
    loop {
        if model.frame_joint(frame)?.is_some() {
            return Ok(frame);
        }
        match model.frame_parent(frame)? {
            Some(parent) => frame = parent,
            None => return Ok(frame),
        }
    }
}

/// The body of body `child`'s parent frame, `None` for the base.
fn parent_body(model: &Model, child: FrameId) -> Result<Option<FrameId>, GeometryError> {
    match model.frame_parent(child)? {
        Some(p) => Ok(Some(body(model, p)?)),
        None => Ok(None),
    }
}
