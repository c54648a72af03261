use faer::MatMut;
use nalgebra::Vector3;

use super::shaft::{ShaftJacobians, check_trocar};
use super::{Shaft, ShaftGeometry, Task, TaskError, TaskGains, TickContext, gains_setters};
use crate::model::{KinematicState, Model};

/// Which rows an [`RcmTask`] has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RcmForm {
    /// The seed paper's form (eq. 1-3): one row, the distance
    /// `e = |p_rcm - p_trocar|` \[m\], `J = p_e^T dp_rcm/dq` with
    /// `p_e = (p_rcm - p_trocar) / e`.
    ///
    /// The gradient of a distance does not exist at zero distance, and an
    /// error at rounding level points in the direction of the rounding
    /// noise (at the seed trial's start, 1.6e-16 m, not even orthogonal to
    /// the shaft). So an error `e <= RcmTask::ZERO_ERROR * |p_post - p_pre|`
    /// counts as zero: the task reports `e = 0` and keeps the direction of
    /// its previous evaluation made orthogonal to the current shaft (the
    /// one-sided limit along the path it came from); before any direction
    /// was seen it uses a unit vector orthogonal to the shaft. Both are
    /// valid subgradients. The row constrains only the current error
    /// direction, so the shaft may drift sideways: prefer a vector form.
    Scalar,
    /// Two rows: the components of `e_v = p_rcm - p_trocar` \[m\] along a unit
    /// basis `(u1, u2)` orthogonal to the shaft, with
    /// `u1 = normalize((I - s s^T) w)`, `u2 = s x u1` for a fixed reference
    /// axis `w` (the base axis least aligned with the shaft when the task
    /// first runs; re-chosen only if the shaft turns within 25 deg of it).
    /// The Jacobian includes the basis' own motion, so it is exact. Well
    /// defined at zero error.
    Orthogonal,
    /// Three rows: `e_v = p_rcm - p_trocar` \[m\] in base axes,
    /// `J = dp_rcm/dq`. Well defined at zero error; the row along the shaft
    /// is (almost) dependent, which the hierarchy's rank test handles.
    Full,
}

/// Remote centre of motion: the shaft must pass through the trocar.
///
/// The shaft is the line through `p_pre` and `p_post` (see [`Shaft`] and the
/// formulas of [`ShaftGeometry`]); the error is the offset of the closest
/// shaft point `p_rcm` from the trocar, in the chosen [`RcmForm`] \[m\].
/// Source: Colan, Davila, Hasegawa, *Constrained Motion Planning for a
/// Robotic Endoscope Holder based on Hierarchical Quadratic Programming*,
/// eq. (1)-(3), with the sign of eq. (3) corrected.
#[derive(Debug, Clone)]
pub struct RcmTask {
    shaft: Shaft,
    trocar: Vector3<f64>,
    form: RcmForm,
    gains: TaskGains,
    jac: ShaftJacobians,
    /// `dp_rcm/dq`, one column per joint.
    drcm: Vec<Vector3<f64>>,
    /// Last error direction of the scalar form.
    last_direction: Option<Vector3<f64>>,
    /// Reference axis of the orthogonal form.
    reference: Option<Vector3<f64>>,
    /// Whether the second-order step correction is on.
    step: bool,
    /// The last evaluation's error and Jacobian rows (per joint), for the
    /// step correction.
    last_error: [f64; 3],
    last_rows: Vec<[f64; 3]>,
}

gains_setters!(RcmTask);

impl RcmTask {
    /// An RCM task for `shaft` through `trocar` \[m\] (base frame), gain 1
    /// \[1/s\], weight 1.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite trocar.
    pub fn new(shaft: Shaft, trocar: Vector3<f64>, form: RcmForm) -> Result<Self, TaskError> {
        check_trocar(&trocar)?;
        Ok(Self {
            shaft,
            trocar,
            form,
            gains: TaskGains::default(),
            jac: ShaftJacobians::new(0),
            drcm: Vec::new(),
            last_direction: None,
            reference: None,
            step: false,
            last_error: [0.0; 3],
            last_rows: Vec::new(),
        })
    }

    /// Errors below this fraction of the shaft length count as zero in the
    /// scalar form (see [`RcmForm::Scalar`]): 1e-12, i.e. 0.3 pm on a 0.3 m
    /// shaft, well above the rounding of `e_v` (about 1e-16 of the
    /// coordinates) and far below any physical error.
    pub const ZERO_ERROR: f64 = 1e-12;

    /// Adds the second-order correction of one explicit Euler step (builder
    /// style).
    ///
    /// With `q_{k+1} = q_k + dt qdot_k`, the RCM error after the step is
    /// `e_{k+1} = e_k + dt J qdot_k + delta`, where `delta` is of second
    /// order in `dt qdot`: the shaft rotates within the tick, so the
    /// closest shaft point moves on an arc, not the line `J` predicts. The
    /// first-order row leaves `delta` in the error every tick, which a
    /// gain `k` settles at about `delta / (k dt)` (in the seed trial:
    /// 0.0006 mm after each target switch). This correction estimates
    /// `delta` with the previous tick's command `qdot_{k-1}` (the solver's
    /// previous output, [`TickContext::previous_qdot`]):
    ///
    /// ```text
    /// delta_hat = e(q_k (+) dt qdot_{k-1}) - e(q_k) - dt J(q_k) qdot_{k-1}
    /// f = -delta_hat / dt            (the task's feed-forward)
    /// ```
    ///
    /// so the hierarchy asks for `J qdot = -gain e - delta_hat / dt`, and
    /// `e_{k+1} = (1 - gain dt) e_k + (delta(qdot_k) - delta_hat)`: what is
    /// left is the change of the second-order term between two ticks.
    /// `e` at the predicted configuration is exact (the hierarchy's
    /// [`TickContext::predicted`] state, one forward-kinematics pass per
    /// tick shared by every task that asks; read in the same rows: the
    /// orthogonal form's basis at the predicted shaft, the scalar form
    /// projected on its current direction), so `delta_hat` has no
    /// truncation of its own. Zero before the first solve (no previous
    /// command) and when the context has no predicted state.
    pub fn with_step_correction(mut self) -> Self {
        self.step = true;
        self
    }

    /// The unit direction `p_e` \[base axes\] the scalar form's row used at
    /// its last evaluation (`None` before one, and for the vector forms).
    pub fn scalar_direction(&self) -> Option<Vector3<f64>> {
        self.last_direction
    }

    /// Whether the step correction is on.
    pub fn has_step_correction(&self) -> bool {
        self.step
    }

    /// The form chosen at construction.
    pub fn form(&self) -> RcmForm {
        self.form
    }

    /// The shaft.
    pub fn shaft(&self) -> &Shaft {
        &self.shaft
    }

    /// The trocar point \[m\], base frame.
    pub fn trocar(&self) -> &Vector3<f64> {
        &self.trocar
    }

    /// Moves the trocar \[m\], base frame.
    ///
    /// # Errors
    /// [`TaskError::InvalidParameter`] for a non-finite point.
    pub fn set_trocar(&mut self, trocar: Vector3<f64>) -> Result<(), TaskError> {
        check_trocar(&trocar)?;
        self.trocar = trocar;
        Ok(())
    }

    /// The shaft geometry (RCM point, error vector, insertion depth) at the
    /// configuration of `state`.
    ///
    /// # Errors
    /// As [`Shaft::geometry`].
    pub fn geometry(&self, state: &KinematicState) -> Result<ShaftGeometry, TaskError> {
        self.shaft.geometry(state, &self.trocar)
    }

    /// The RCM error `|p_rcm - p_trocar|` \[m\].
    ///
    /// # Errors
    /// As [`Shaft::geometry`].
    pub fn rcm_error(&self, state: &KinematicState) -> Result<f64, TaskError> {
        Ok(self.geometry(state)?.rcm_error.norm())
    }

    /// The RCM point \[m\], base frame.
    ///
    /// # Errors
    /// As [`Shaft::geometry`].
    pub fn rcm_point(&self, state: &KinematicState) -> Result<Vector3<f64>, TaskError> {
        Ok(self.geometry(state)?.rcm_point)
    }

    /// The insertion depth `(p_post - p_trocar) . s` \[m\].
    ///
    /// # Errors
    /// As [`Shaft::geometry`].
    pub fn insertion_depth(&self, state: &KinematicState) -> Result<f64, TaskError> {
        Ok(self.geometry(state)?.insertion_depth)
    }

    /// The reference axis of the orthogonal form for shaft direction `s`.
    fn reference_axis(&mut self, s: &Vector3<f64>) -> Vector3<f64> {
        // Re-choose only when the shaft comes within 25 deg of the axis.
        const MAX_ALIGNMENT: f64 = 0.906; // cos(25 deg)
        match self.reference {
            Some(w) if w.dot(s).abs() < MAX_ALIGNMENT => w,
            _ => {
                let i = s.iamin();
                let w = Vector3::ith(i, 1.0);
                self.reference = Some(w);
                w
            }
        }
    }
}

impl Task for RcmTask {
    fn dim(&self) -> usize {
        match self.form {
            RcmForm::Scalar => 1,
            RcmForm::Orthogonal => 2,
            RcmForm::Full => 3,
        }
    }

    fn prepare(&mut self, model: &Model) -> Result<(), TaskError> {
        self.shaft.check(model)?;
        self.jac = ShaftJacobians::new(model.nv());
        self.drcm = vec![Vector3::zeros(); model.nv()];
        self.last_rows = vec![[0.0; 3]; model.nv()];
        Ok(())
    }
    fn evaluate(
        &mut self,
        state: &KinematicState,
        error: &mut [f64],
        mut jacobian: MatMut<'_, f64>,
    ) -> Result<(), TaskError> {
        let g = self.jac.evaluate(state, &self.shaft, &self.trocar)?;
        let s = g.direction;
        let n = state.dof();
        // dp_rcm/dq = (I - s s^T) J_pre + (s p_r^T + lambda I) ds/dq
        for ((v, a), d) in self.drcm.iter_mut().zip(&self.jac.pre).zip(&self.jac.ds) {
            *v = a - s * s.dot(a) + s * g.to_trocar.dot(d) + d * g.lambda;
        }
        let e_v = g.rcm_error;
        match self.form {
            RcmForm::Full => {
                error[..3].copy_from_slice(e_v.as_slice());
                for j in 0..n {
                    for r in 0..3 {
                        jacobian[(r, j)] = self.drcm[j][r];
                    }
                }
            }
            RcmForm::Scalar => {
                let mut e = e_v.norm();
                let p_e = if e > Self::ZERO_ERROR * g.length {
                    e_v / e
                } else {
                    e = 0.0;
                    orthogonal_direction(self.last_direction, &s)
                };
                self.last_direction = Some(p_e);
                error[0] = e;
                for j in 0..n {
                    jacobian[(0, j)] = p_e.dot(&self.drcm[j]);
                }
            }
            RcmForm::Orthogonal => {
                let w = self.reference_axis(&s);
                let v = w - s * s.dot(&w);
                let v_norm = v.norm();
                let u1 = v / v_norm;
                let u2 = s.cross(&u1);
                error[0] = u1.dot(&e_v);
                error[1] = u2.dot(&e_v);
                for j in 0..n {
                    let ds = self.jac.ds[j];
                    // dv = -(s w^T + (s.w) I) ds ; du1 = (I - u1 u1^T) dv / |v|
                    let dv = -(s * w.dot(&ds) + ds * s.dot(&w));
                    let du1 = (dv - u1 * u1.dot(&dv)) / v_norm;
                    let du2 = ds.cross(&u1) + s.cross(&du1);
                    let de = self.drcm[j];
                    jacobian[(0, j)] = u1.dot(&de) + e_v.dot(&du1);
                    jacobian[(1, j)] = u2.dot(&de) + e_v.dot(&du2);
                }
            }
        }
        if self.step {
            let dim = self.dim();
            self.last_error[..dim].copy_from_slice(&error[..dim]);
            for (j, rows) in self.last_rows.iter_mut().enumerate() {
                for (r, v) in rows[..dim].iter_mut().enumerate() {
                    *v = jacobian[(r, j)];
                }
            }
        }
        Ok(())
    }

    fn has_feedforward(&self) -> bool {
        self.step
    }

    fn needs_prediction(&self) -> bool {
        self.step
    }

    fn feedforward(&mut self, context: &TickContext<'_>, out: &mut [f64]) -> Result<(), TaskError> {
        let (dt, v) = (context.dt, context.previous_qdot);
        let Some(predicted) = context.predicted else {
            return Ok(());
        };
        if !self.step || v.iter().all(|x| *x == 0.0) {
            return Ok(());
        }
        super::check_scratch(
            "rcm step-correction scratch (call prepare with the model)",
            v.len(),
            self.last_rows.len(),
        )?;
        let g = self.shaft.geometry(predicted, &self.trocar)?;
        let e_v = g.rcm_error;
        // The rows at the predicted configuration, in the same form.
        let mut next = [0.0; 3];
        match self.form {
            RcmForm::Full => next.copy_from_slice(e_v.as_slice()),
            RcmForm::Scalar => {
                next[0] = self.last_direction.map_or(0.0, |p| p.dot(&e_v));
            }
            RcmForm::Orthogonal => {
                let s = g.direction;
                let w = self
                    .reference
                    .unwrap_or_else(|| Vector3::ith(s.iamin(), 1.0));
                let u1 = (w - s * s.dot(&w)).normalize();
                next[0] = u1.dot(&e_v);
                next[1] = s.cross(&u1).dot(&e_v);
            }
        }
        let dim = self.dim();
        for (r, o) in out[..dim].iter_mut().enumerate() {
            let linear: f64 = self
                .last_rows
                .iter()
                .zip(v)
                .map(|(rows, vj)| rows[r] * vj * dt)
                .sum();
            let delta = next[r] - self.last_error[r] - linear;
            *o = -delta / dt;
        }
        Ok(())
    }

    super::task_gains!();

    fn name(&self) -> &str {
        "rcm"
    }
}

/// A unit vector orthogonal to the shaft direction `s`: `previous` made
/// orthogonal to `s` when it has a part orthogonal to it, else the base
/// axis least aligned with `s` made orthogonal to it.
fn orthogonal_direction(previous: Option<Vector3<f64>>, s: &Vector3<f64>) -> Vector3<f64> {
    if let Some(p) = previous {
        let o = p - s * s.dot(&p);
        if o.norm() > 1e-6 {
            return o.normalize();
        }
    }
    let w = Vector3::ith(s.iamin(), 1.0);
    (w - s * s.dot(&w)).normalize()
}
