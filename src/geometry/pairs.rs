//! Which pairs of link shapes a self-collision check needs.

use super::Shape;
use crate::model::{FrameId, Model};
use crate::tasks::TaskError;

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
/// [`TaskError::Model`] for a frame of another model.
pub fn self_collision_pairs(
    model: &Model,
    shapes: &[Shape],
) -> Result<Vec<(usize, usize)>, TaskError> {
    let mut bodies = Vec::with_capacity(shapes.len());
    for s in shapes {
        let [f0, f1] = s.frames();
        bodies.push([body(model, f0)?, body(model, f1)?]);
    }
    let mut pairs = Vec::new();
    for i in 0..shapes.len() {
        for j in i + 1..shapes.len() {
            let mut far = true;
            for &a in &bodies[i] {
                for &b in &bodies[j] {
                    far &= a != b && !adjacent(model, a, b)? && !adjacent(model, b, a)?;
                }
            }
            if far {
                pairs.push((i, j));
            }
        }
    }
    Ok(pairs)
}

/// The first frame at or above `frame` that a joint moves (or the base).
pub(crate) fn body(model: &Model, mut frame: FrameId) -> Result<FrameId, TaskError> {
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

/// Whether body `child`'s joint connects it to body `parent`.
fn adjacent(model: &Model, child: FrameId, parent: FrameId) -> Result<bool, TaskError> {
    match model.frame_parent(child)? {
        Some(p) => Ok(body(model, p)? == parent),
        None => Ok(false),
    }
}
