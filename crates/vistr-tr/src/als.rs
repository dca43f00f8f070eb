//! Alternating least squares for the bilinear problem on projected frames
//! (the loop of the paper's Algorithm 1).
//!
//! Given projected frames `V_t` (P x Q) and targets `a_t` (J), minimise
//! `f(C_h, c) = 1/2 sum_t ||a_t - C_h V_t c||^2 + ridge/2 (||C_h||_F^2 + ||c||^2)`
//! over `C_h` (J x P) and `c` (Q) by exact minimisation in each block in turn.
//! The model is invariant to `(C_h s, c / s)`; after each sweep the pair is
//! rescaled to equal norms, which leaves the fit unchanged and can only lower
//! the ridge term, so `f` never increases. The convergence test compares the
//! identifiable normalisation (unit-norm `c`, its largest entry positive).

use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rayon::prelude::*;

use crate::TrError;

/// Settings of the ALS loop.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AlsSettings {
    /// Stop when `max(delta_h, delta_w) < tol`, with `delta` the largest absolute
    /// change of an entry relative to the largest absolute entry (the paper's
    /// relative change in the infinity norm; it uses 1e-6).
    pub tol: f64,
    /// The largest number of sweeps.
    pub max_iter: usize,
    /// Ridge penalty added to both normal equations (0 = the paper's plain least squares).
    pub ridge: f64,
    /// Form the normal equations from the frames' second moments, computed once,
    /// when `P * Q` is at most this (each sweep then costs O(P^2 Q^2) instead of
    /// O(n J P Q)); above it, from the frames at every sweep. 0 always uses the frames.
    pub moments_limit: usize,
}

impl Default for AlsSettings {
    fn default() -> Self {
        Self { tol: 1e-6, max_iter: 10_000, ridge: 0.0, moments_limit: 1024 }
    }
}

/// The data of the bilinear problem.
#[derive(Clone, Copy, Debug)]
pub struct BilinearProblem<'a> {
    /// Projected frames, `frames x P x Q` row-major.
    pub frames: &'a [f64],
    /// Targets, `frames x J` row-major.
    pub targets: &'a [f64],
    /// P.
    pub p: usize,
    /// Q.
    pub q: usize,
    /// J.
    pub joints: usize,
}

impl BilinearProblem<'_> {
    /// The number of frames.
    pub fn len(&self) -> usize {
        self.targets.len() / self.joints.max(1)
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The result of the ALS loop.
#[derive(Clone, Debug)]
pub struct AlsFit {
    /// `C_h`, J x P.
    pub c_h: Mat<f64>,
    /// `C_w`, unit norm, largest entry positive.
    pub c_w: Vec<f64>,
    /// The sweeps run.
    pub iterations: usize,
    /// Whether the convergence test passed within `max_iter`.
    pub converged: bool,
    /// `f(C_h, c)` after each sweep.
    pub objective: Vec<f64>,
}

impl AlsSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`TrError::Setting`] for a non-positive or non-finite `tol`, a zero
    /// `max_iter` or a negative or non-finite `ridge`.
    pub fn check(&self) -> Result<(), TrError> {
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(TrError::Setting { name: "tol", value: self.tol, reason: "must be finite and > 0" });
        }
        if self.max_iter == 0 {
            return Err(TrError::Setting { name: "max_iter", value: 0.0, reason: "must be at least 1" });
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(TrError::Setting { name: "ridge", value: self.ridge, reason: "must be finite and >= 0" });
        }
        Ok(())
    }

    /// Runs ALS from `C_w = e_1` (the leading mode-w component).
    ///
    /// # Errors
    /// Bad settings, or [`TrError::Singular`] when a normal-equation system is
    /// not positive definite (use a ridge).
    ///
    /// # Panics
    /// If the slices of `problem` do not have the sizes it declares.
    #[track_caller]
    pub fn solve(&self, problem: &BilinearProblem<'_>) -> Result<AlsFit, TrError> {
        self.check()?;
        let BilinearProblem { frames, targets, p, q, joints } = *problem;
        let n = problem.len();
        assert_eq!(targets.len(), n * joints, "targets must be frames x joints");
        assert_eq!(frames.len(), n * p * q, "frames must be frames x P x Q");
        let engine = if p * q <= self.moments_limit {
            Engine::Moments(Moments::new(problem))
        } else {
            Engine::Frames(Frames::new(problem))
        };
        let target_energy: f64 = targets.iter().map(|t| t * t).sum();

        let mut c = vec![0.0; q];
        c[0] = 1.0;
        let mut c_h = Mat::<f64>::zeros(joints, p);
        let mut previous: Option<(Mat<f64>, Vec<f64>)> = None;
        let mut objective = Vec::new();
        for iteration in 0..self.max_iter {
            // C_h step: C_h^T = (U^T U + ridge I)^-1 U^T A with U = V x_4 c.
            let (gram, rhs) = engine.c_h_system(&c);
            c_h = solve_spd(&ridged(&gram, self.ridge), &rhs, "C_h", iteration)?.transpose().to_owned();
            // C_w step: c = (W^T W + ridge I)^-1 W^T vec(A) with W = V x_3 C_h.
            let (gram, rhs) = engine.c_w_system(&c_h);
            c = solve_spd(&ridged(&gram, self.ridge), &rhs, "C_w", iteration)?.col_as_slice(0).to_vec();

            // The loss ||a - W c||^2 from the normal equations, then rebalancing
            // (which leaves the fit unchanged).
            let gc = &gram * col(&c);
            let c_gc: f64 = c.iter().zip(gc.col_as_slice(0)).map(|(a, b)| a * b).sum();
            let c_r: f64 = c.iter().zip(rhs.col_as_slice(0)).map(|(a, b)| a * b).sum();
            let loss = (target_energy - 2.0 * c_r + c_gc).max(0.0);
            let (norm_h, norm_w) = (c_h.norm_l2(), l2(&c));
            if norm_h > 0.0 && norm_w > 0.0 {
                let s = (norm_w / norm_h).sqrt();
                c_h *= faer::Scale(s);
                c.iter_mut().for_each(|v| *v /= s);
            }
            let penalty = self.ridge * (c_h.norm_l2().powi(2) + l2(&c).powi(2));
            let value = 0.5 * (loss + penalty);
            if !value.is_finite() {
                return Err(TrError::NonFinite { what: "the ALS objective", frame: iteration, joint: 0 });
            }
            objective.push(value);

            let current = normalised(&c_h, &c);
            let converged = previous.as_ref().is_some_and(|(ph, pw)| {
                let delta_h = relative_change(ph.as_ref(), current.0.as_ref());
                let delta_w = relative_change(col(pw), col(&current.1));
                delta_h.max(delta_w) < self.tol
            });
            previous = Some(current);
            if converged {
                let (c_h, c_w) = previous.expect("set above");
                return Ok(AlsFit { c_h, c_w, iterations: iteration + 1, converged: true, objective });
            }
        }
        let (c_h, c_w) = previous.unwrap_or_else(|| normalised(&c_h, &c));
        Ok(AlsFit { c_h, c_w, iterations: self.max_iter, converged: false, objective })
    }
}

/// How the normal equations of each step are formed.
enum Engine<'a> {
    Moments(Moments),
    Frames(Frames<'a>),
}

impl Engine<'_> {
    fn c_h_system(&self, c: &[f64]) -> (Mat<f64>, Mat<f64>) {
        match self {
            Engine::Moments(m) => m.c_h_system(c),
            Engine::Frames(f) => f.c_h_system(c),
        }
    }

    fn c_w_system(&self, c_h: &Mat<f64>) -> (Mat<f64>, Mat<f64>) {
        match self {
            Engine::Moments(m) => m.c_w_system(c_h),
            Engine::Frames(f) => f.c_w_system(c_h),
        }
    }
}

/// Second moments of the frames, computed once: `S = sum vec(V_t) vec(V_t)^T`
/// (PQ x PQ) and `T = sum a_t vec(V_t)^T` (J x PQ). Each sweep then costs
/// O(P^2 Q^2), independent of the number of frames.
struct Moments {
    s: Mat<f64>,
    t: Mat<f64>,
    p: usize,
    q: usize,
}

impl Moments {
    fn new(problem: &BilinearProblem<'_>) -> Self {
        let (p, q, n) = (problem.p, problem.q, problem.len());
        let v = MatRef::from_row_major_slice(problem.frames, n, p * q);
        let a = MatRef::from_row_major_slice(problem.targets, n, problem.joints);
        let mut s = Mat::<f64>::zeros(p * q, p * q);
        faer::linalg::matmul::matmul(s.as_mut(), Accum::Replace, v.transpose(), v, 1.0, Par::rayon(0));
        let mut t = Mat::<f64>::zeros(problem.joints, p * q);
        faer::linalg::matmul::matmul(t.as_mut(), Accum::Replace, a.transpose(), v, 1.0, Par::rayon(0));
        Self { s, t, p, q }
    }

    /// `G[p, p'] = sum_{q, q'} S[(p, q), (p', q')] c_q c_q'`, `R[p, j] = sum_q T[j, (p, q)] c_q`.
    fn c_h_system(&self, c: &[f64]) -> (Mat<f64>, Mat<f64>) {
        let (p, q) = (self.p, self.q);
        let gram = Mat::from_fn(p, p, |i, k| {
            let mut acc = 0.0;
            for (a, ca) in c.iter().enumerate() {
                let inner: f64 = c.iter().enumerate().map(|(b, cb)| self.s[(i * q + a, k * q + b)] * cb).sum();
                acc += ca * inner;
            }
            acc
        });
        let rhs = Mat::from_fn(p, self.t.nrows(), |i, j| (0..q).map(|a| self.t[(j, i * q + a)] * c[a]).sum());
        (gram, rhs)
    }

    /// `H[q, q'] = sum_{p, p'} M[p, p'] S[(p, q), (p', q')]` with `M = C_h^T C_h`,
    /// `r[q] = sum_{j, p} C_h[j, p] T[j, (p, q)]`.
    fn c_w_system(&self, c_h: &Mat<f64>) -> (Mat<f64>, Mat<f64>) {
        let (p, q) = (self.p, self.q);
        let m = c_h.transpose() * c_h;
        let mut gram = Mat::<f64>::zeros(q, q);
        for i in 0..p {
            for k in 0..p {
                let weight = m[(i, k)];
                for a in 0..q {
                    for b in 0..q {
                        gram[(a, b)] += weight * self.s[(i * q + a, k * q + b)];
                    }
                }
            }
        }
        let rhs = Mat::from_fn(q, 1, |a, _| {
            (0..c_h.nrows()).map(|j| (0..p).map(|i| c_h[(j, i)] * self.t[(j, i * q + a)]).sum::<f64>()).sum()
        });
        (gram, rhs)
    }
}

/// The normal equations formed from the frames at every sweep: O(n J P Q)
/// per sweep, O(n P Q) memory beyond the frames. Used when PQ is large.
struct Frames<'a> {
    problem: BilinearProblem<'a>,
}

impl<'a> Frames<'a> {
    fn new(problem: &BilinearProblem<'a>) -> Self {
        Self { problem: *problem }
    }

    fn c_h_system(&self, c: &[f64]) -> (Mat<f64>, Mat<f64>) {
        let BilinearProblem { frames, targets, p, q, joints } = self.problem;
        let n = self.problem.len();
        let stacked = MatRef::from_row_major_slice(frames, n * p, q);
        let u = stacked * col(c);
        let u_mat = MatRef::from_column_major_slice(u.col_as_slice(0), p, n).transpose();
        let a = MatRef::from_row_major_slice(targets, n, joints);
        (u_mat.transpose() * u_mat, u_mat.transpose() * a)
    }

    fn c_w_system(&self, c_h: &Mat<f64>) -> (Mat<f64>, Mat<f64>) {
        let BilinearProblem { frames, targets, p, q, joints } = self.problem;
        let n = self.problem.len();
        let mut w_bar = vec![0.0; n * joints * q];
        w_bar.par_chunks_mut(joints * q).zip(frames.par_chunks(p * q)).for_each(|(w_t, v_t)| {
            let target = MatMut::from_row_major_slice_mut(w_t, joints, q);
            let v_t = MatRef::from_row_major_slice(v_t, p, q);
            faer::linalg::matmul::matmul(target, Accum::Replace, c_h.as_ref(), v_t, 1.0, Par::Seq);
        });
        let w_mat = MatRef::from_row_major_slice(&w_bar, n * joints, q);
        (w_mat.transpose() * w_mat, w_mat.transpose() * col(targets))
    }
}

/// A slice as a column.
fn col(v: &[f64]) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(v, v.len(), 1)
}

fn l2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn ridged(gram: &Mat<f64>, ridge: f64) -> Mat<f64> {
    let mut g = gram.clone();
    for i in 0..g.nrows() {
        g[(i, i)] += ridge;
    }
    g
}

/// Solves an SPD system by Cholesky, reporting a singular system.
fn solve_spd(gram: &Mat<f64>, rhs: &Mat<f64>, step: &'static str, iteration: usize) -> Result<Mat<f64>, TrError> {
    let singular = || TrError::Singular { step, size: gram.nrows(), iteration };
    let llt = gram.llt(Side::Lower).map_err(|_| singular())?;
    let x = llt.solve(rhs);
    if x.col_iter().flat_map(|c| c.iter().copied().collect::<Vec<_>>()).all(f64::is_finite) {
        Ok(x)
    } else {
        Err(singular())
    }
}

/// The identifiable form: unit-norm `c` with its largest-magnitude entry positive.
pub(crate) fn normalised(c_h: &Mat<f64>, c: &[f64]) -> (Mat<f64>, Vec<f64>) {
    let norm = l2(c);
    if norm == 0.0 {
        return (c_h.clone(), c.to_vec());
    }
    let largest = c.iter().copied().fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
    let s = norm.copysign(largest);
    (c_h * faer::Scale(s), c.iter().map(|v| v / s).collect())
}

/// `max |new - old| / max |new|` over the entries.
fn relative_change(old: MatRef<'_, f64>, new: MatRef<'_, f64>) -> f64 {
    let mut change = 0.0f64;
    let mut scale = 0.0f64;
    for j in 0..new.ncols() {
        for i in 0..new.nrows() {
            change = change.max((new[(i, j)] - old[(i, j)]).abs());
            scale = scale.max(new[(i, j)].abs());
        }
    }
    if scale > 0.0 { change / scale } else { change }
}
