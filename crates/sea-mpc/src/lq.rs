//! Linear-quadratic optimal control by a Riccati recursion (cost linear in the horizon).
//!
//! Stage `k` (`0 ≤ k < N`):
//! `min ½ δxᵀQδx + qᵀδx + ½ δuᵀRδu + rᵀδu + δuᵀSδx` subject to
//! `δx_{k+1} = A δx_k + B δu_k + c_k`, `δx_0` given, plus the terminal cost
//! `½ δx_Nᵀ Q_N δx_N + q_Nᵀ δx_N`. Dimensions are compile-time constants so the recursion
//! runs on stack matrices.
//!
//! Input bounds are handled by clamping: the backward pass is the unconstrained Riccati
//! recursion; the forward pass applies `δu = K δx + k` projected onto the box and propagates
//! the clamped input through the dynamics (so the returned trajectory is always dynamically
//! consistent and within the bounds, but only optimal when no bound is active).

use crate::error::{Result, SeaMpcError};
use nalgebra::{SMatrix, SVector};

/// One stage of the LQ problem.
#[derive(Clone, Debug)]
pub struct LqStage<const NX: usize, const NU: usize> {
    /// State transition.
    pub a: SMatrix<f64, NX, NX>,
    /// Input matrix.
    pub b: SMatrix<f64, NX, NU>,
    /// Defect / affine term.
    pub c: SVector<f64, NX>,
    /// State Hessian.
    pub q: SMatrix<f64, NX, NX>,
    /// State gradient.
    pub qv: SVector<f64, NX>,
    /// Input Hessian (must make the stage Hessian positive definite in `δu`).
    pub r: SMatrix<f64, NU, NU>,
    /// Input gradient.
    pub rv: SVector<f64, NU>,
    /// Input-state cross term.
    pub s: SMatrix<f64, NU, NX>,
}

impl<const NX: usize, const NU: usize> Default for LqStage<NX, NU> {
    fn default() -> Self {
        LqStage {
            a: SMatrix::identity(),
            b: SMatrix::zeros(),
            c: SVector::zeros(),
            q: SMatrix::zeros(),
            qv: SVector::zeros(),
            r: SMatrix::identity(),
            rv: SVector::zeros(),
            s: SMatrix::zeros(),
        }
    }
}

/// A full LQ problem.
#[derive(Clone, Debug)]
pub struct LqProblem<const NX: usize, const NU: usize> {
    /// Stages `0..N`.
    pub stages: Vec<LqStage<NX, NU>>,
    /// Terminal Hessian.
    pub qf: SMatrix<f64, NX, NX>,
    /// Terminal gradient.
    pub qf_v: SVector<f64, NX>,
    /// Initial state deviation.
    pub dx0: SVector<f64, NX>,
}

/// Solution and feedback policy.
#[derive(Clone, Debug)]
pub struct LqSolution<const NX: usize, const NU: usize> {
    /// State deviations `δx_0..δx_N`.
    pub dx: Vec<SVector<f64, NX>>,
    /// Input deviations `δu_0..δu_{N-1}`.
    pub du: Vec<SVector<f64, NU>>,
    /// Feedback gains `K_k` (the LQR gain; `K_0` is the policy's sensitivity to the
    /// measured state).
    pub gain: Vec<SMatrix<f64, NU, NX>>,
    /// Feed-forward terms `k_k`.
    pub ff: Vec<SVector<f64, NU>>,
    /// Number of stages where a bound was active.
    pub clamped_stages: usize,
}

/// Solve by the Riccati recursion. `bounds`, if given, are per-stage `(lower, upper)` on `δu`.
pub fn solve<const NX: usize, const NU: usize>(
    p: &LqProblem<NX, NU>,
    bounds: Option<&[(SVector<f64, NU>, SVector<f64, NU>)]>,
) -> Result<LqSolution<NX, NU>> {
    let n = p.stages.len();
    if let Some(b) = bounds
        && b.len() != n
    {
        return Err(SeaMpcError::Dimension {
            what: "bounds",
            expected: n,
            got: b.len(),
        });
    }
    let mut gain = vec![SMatrix::<f64, NU, NX>::zeros(); n];
    let mut ff = vec![SVector::<f64, NU>::zeros(); n];
    let mut pm = p.qf;
    let mut pv = p.qf_v;
    for k in (0..n).rev() {
        let st = &p.stages[k];
        let pb = pm * st.b; // NX x NU
        let pa = pm * st.a; // NX x NX
        let h = st.r + st.b.transpose() * pb;
        let g = st.s + pb.transpose() * st.a;
        let pc = pv + pm * st.c;
        let hv = st.rv + st.b.transpose() * pc;
        let chol = h.cholesky().ok_or_else(|| {
            SeaMpcError::NotPositiveDefinite(format!("Riccati input Hessian at stage {k}"))
        })?;
        let kk = -chol.solve(&g);
        let kf = -chol.solve(&hv);
        pm = st.q + st.a.transpose() * pa + g.transpose() * kk;
        pm = (pm + pm.transpose()) * 0.5;
        pv = st.qv + st.a.transpose() * pc + g.transpose() * kf;
        gain[k] = kk;
        ff[k] = kf;
    }
    let mut dx = Vec::with_capacity(n + 1);
    let mut du = Vec::with_capacity(n);
    let mut x = p.dx0;
    dx.push(x);
    let mut clamped_stages = 0;
    for k in 0..n {
        let mut u = gain[k] * x + ff[k];
        if let Some(b) = bounds {
            let (lo, hi) = &b[k];
            let mut hit = false;
            for i in 0..NU {
                let c = u[i].clamp(lo[i], hi[i]);
                hit |= c != u[i];
                u[i] = c;
            }
            clamped_stages += hit as usize;
        }
        let st = &p.stages[k];
        x = st.a * x + st.b * u + st.c;
        du.push(u);
        dx.push(x);
    }
    Ok(LqSolution {
        dx,
        du,
        gain,
        ff,
        clamped_stages,
    })
}
