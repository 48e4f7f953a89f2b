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
    check_bounds_len(bounds, n)?;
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
            clamped_stages += clamp_input(&mut u, &b[k]) as usize;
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

/// Reusable output buffers of [`solve_shooting`] (allocated once, reused every solve).
#[derive(Clone, Debug, Default)]
pub(crate) struct LqWorkspace<const NX: usize, const NU: usize> {
    /// State deviations `δx_0..δx_N`.
    pub dx: Vec<SVector<f64, NX>>,
    /// Input deviations `δu_0..δu_{N-1}`.
    pub du: Vec<SVector<f64, NU>>,
    /// Feedback gains `K_k`.
    pub gain: Vec<SMatrix<f64, NU, NX>>,
    /// Feed-forward terms `k_k`.
    pub ff: Vec<SVector<f64, NU>>,
    /// Number of stages where a bound was active.
    pub clamped_stages: usize,
    /// Scratch: the non-zero entries `(row, column, value)` of one stage's `B̂`.
    pub entries: Vec<(usize, usize, f64)>,
}

/// `bounds`, if given, must hold one `(lower, upper)` pair per stage.
fn check_bounds_len<const NU: usize>(
    bounds: Option<&[(SVector<f64, NU>, SVector<f64, NU>)]>,
    n: usize,
) -> Result<()> {
    match bounds {
        Some(b) if b.len() != n => Err(SeaMpcError::Dimension {
            what: "bounds",
            expected: n,
            got: b.len(),
        }),
        _ => Ok(()),
    }
}

/// Clamps `u` into the box `(lo, hi)` entry by entry; true if any entry was clipped.
fn clamp_input<const NU: usize>(
    u: &mut SVector<f64, NU>,
    (lo, hi): &(SVector<f64, NU>, SVector<f64, NU>),
) -> bool {
    let mut hit = false;
    for i in 0..NU {
        let c = u[i].clamp(lo[i], hi[i]);
        hit |= c != u[i];
        u[i] = c;
    }
    hit
}

/// Size of the position, velocity blocks of [`solve_shooting`]'s state.
const NB: usize = 6;

/// Dot product of the first `NB` entries (summed in order).
#[inline]
fn dot_nb(a: &[f64], b: &[f64]) -> f64 {
    let (a, b) = (&a[..NB], &b[..NB]);
    let mut s = 0.0;
    for i in 0..NB {
        s += a[i] * b[i];
    }
    s
}

/// Riccati recursion for the LQ problem of a multiple-shooting discretisation by one
/// semi-implicit Euler step per interval, exploiting its structure. The stage matrices
/// `a`, `b` hold `Â`, `B̂` of the factorisation `A = T Â`, `B = T B̂`, where
/// `T = [[I, h I, 0], [0, I, 0], [0, 0, I]]` adds `h` times the velocity rows (`6..12`) to
/// the position rows (`0..6`; `q⁺ = q + h v⁺`), and `Â` equals the identity except in the
/// velocity rows. Only those rows of `a` are read (the others are taken as identity rows);
/// the rows of `b` that are exactly zero are skipped. Mathematically the same recursion as
/// [`solve`] on `(T Â, T B̂)`: the successor's value function is pulled back through `T`
/// (`P̃ = TᵀPT`, `p̃ = Tᵀ(p + P c)`), after which the products with `Â` cost `O(6 NX²)`
/// instead of `O(NX³)`. Results go to `ws`, whose buffers are reused.
pub(crate) fn solve_shooting<const NX: usize, const NU: usize>(
    p: &LqProblem<NX, NU>,
    h: f64,
    bounds: Option<&[(SVector<f64, NU>, SVector<f64, NU>)]>,
    ws: &mut LqWorkspace<NX, NU>,
) -> Result<()> {
    let n = p.stages.len();
    if NX < 2 * NB {
        return Err(SeaMpcError::Dimension {
            what: "structured LQ state (positions and velocities of 6 joints)",
            expected: 2 * NB,
            got: NX,
        });
    }
    check_bounds_len(bounds, n)?;
    ws.gain.resize(n, SMatrix::zeros());
    ws.ff.resize(n, SVector::zeros());
    ws.dx.clear();
    ws.du.clear();
    let mut pm = p.qf;
    let mut pv = p.qf_v;
    let mut pt = SMatrix::<f64, NX, NX>::zeros();
    let mut z = SMatrix::<f64, NX, NX>::zeros();
    let mut entries = std::mem::take(&mut ws.entries);
    for k in (0..n).rev() {
        let st = &p.stages[k];
        // pull the successor's value function back through T: P̃ = TᵀPT, p̃ = Tᵀ(p + P c)
        let pc = pv + pm * st.c;
        pt.copy_from(&pm);
        {
            let ps = pt.as_mut_slice();
            for i in 0..NB {
                for r in 0..NX {
                    ps[(NB + i) * NX + r] += h * ps[i * NX + r];
                }
            }
            for col in ps.chunks_exact_mut(NX) {
                for i in 0..NB {
                    col[NB + i] += h * col[i];
                }
            }
        }
        let mut pvt = pc;
        for i in 0..NB {
            pvt[NB + i] += h * pc[i];
        }
        let ps = pt.as_slice();
        let asl = st.a.as_slice(); // D[r, j] = asl[j * NX + NB + r]
        // Z = P̃ Â (Â = identity outside the velocity rows D)
        {
            let zs = z.as_mut_slice();
            for j in 0..NX {
                let zc = &mut zs[j * NX..(j + 1) * NX];
                if (NB..2 * NB).contains(&j) {
                    zc.fill(0.0);
                } else {
                    zc.copy_from_slice(&ps[j * NX..(j + 1) * NX]);
                }
                for r in 0..NB {
                    let dr = asl[j * NX + NB + r];
                    if dr == 0.0 {
                        continue;
                    }
                    let pc_r = &ps[(NB + r) * NX..(NB + r + 1) * NX];
                    for (x, y) in zc.iter_mut().zip(pc_r) {
                        *x += dr * y;
                    }
                }
            }
        }
        let zs = z.as_slice();
        // non-zero entries of B̂
        entries.clear();
        for r in 0..NX {
            for u in 0..NU {
                let br = st.b[(r, u)];
                if br != 0.0 {
                    entries.push((r, u, br));
                }
            }
        }
        let be = entries.as_slice();
        // P̃ B̂, G = S + B̂ᵀ Z, H = R + B̂ᵀ P̃ B̂, h = r + B̂ᵀ p̃
        let mut pb = SMatrix::<f64, NX, NU>::zeros();
        for &(r, u, br) in be {
            let pbc = &mut pb.as_mut_slice()[u * NX..(u + 1) * NX];
            for (x, y) in pbc.iter_mut().zip(&ps[r * NX..(r + 1) * NX]) {
                *x += br * y;
            }
        }
        let mut g = st.s;
        {
            let gs = g.as_mut_slice();
            for j in 0..NX {
                let zc = &zs[j * NX..(j + 1) * NX];
                let gc = &mut gs[j * NU..(j + 1) * NU];
                for &(r, u, br) in be {
                    gc[u] += br * zc[r];
                }
            }
        }
        let mut hm = st.r;
        let mut hv = st.rv;
        for &(r, u, br) in be {
            hv[u] += br * pvt[r];
            for w in 0..NU {
                hm[(u, w)] += br * pb[(r, w)];
            }
        }
        let Some(chol) = hm.cholesky() else {
            ws.entries = entries;
            return Err(SeaMpcError::NotPositiveDefinite(format!(
                "Riccati input Hessian at stage {k}"
            )));
        };
        let kk = -chol.solve(&g);
        let kf = -chol.solve(&hv);
        // P = Q + Âᵀ P̃ Â + Gᵀ K (symmetric: upper triangle, mirrored)
        {
            let gs = g.as_slice();
            let ks = kk.as_slice();
            let qs = st.q.as_slice();
            let pms = pm.as_mut_slice();
            for j in 0..NX {
                let zvj = &zs[j * NX + NB..j * NX + 2 * NB];
                let kj = &ks[j * NU..(j + 1) * NU];
                for i in 0..=j {
                    let mut wij = if (NB..2 * NB).contains(&i) {
                        0.0
                    } else {
                        zs[j * NX + i]
                    };
                    wij += dot_nb(&asl[i * NX + NB..i * NX + 2 * NB], zvj);
                    let gi = &gs[i * NU..(i + 1) * NU];
                    let mut gk = 0.0;
                    for u in 0..NU {
                        gk += gi[u] * kj[u];
                    }
                    let v = qs[j * NX + i] + wij + gk;
                    pms[j * NX + i] = v;
                    pms[i * NX + j] = v;
                }
            }
        }
        // p = q + Âᵀ p̃ + Gᵀ k
        let mut atp = pvt;
        for i in NB..2 * NB {
            atp[i] = 0.0;
        }
        for i in 0..NX {
            let di = &asl[i * NX + NB..i * NX + 2 * NB];
            let mut sacc = 0.0;
            for (x, y) in di.iter().zip(pvt.fixed_rows::<NB>(NB).iter()) {
                sacc += x * y;
            }
            atp[i] += sacc;
        }
        pv = st.qv + atp + g.transpose() * kf;
        ws.gain[k] = kk;
        ws.ff[k] = kf;
    }
    ws.entries = entries;
    let mut x = p.dx0;
    ws.dx.push(x);
    let mut clamped_stages = 0;
    for k in 0..n {
        let mut u = ws.gain[k] * x + ws.ff[k];
        if let Some(b) = bounds {
            clamped_stages += clamp_input(&mut u, &b[k]) as usize;
        }
        let st = &p.stages[k];
        // x⁺ = T (Â x + B̂ u) + c
        let mut y = x;
        let yv = st.a.fixed_rows::<NB>(NB) * x;
        y.fixed_rows_mut::<NB>(NB).copy_from(&yv);
        y += st.b * u;
        for i in 0..NB {
            y[i] += h * y[NB + i];
        }
        x = y + st.c;
        ws.du.push(u);
        ws.dx.push(x);
    }
    ws.clamped_stages = clamped_stages;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random structured problem (`Â`, `B̂` with zero rows as in the MPC) and the same
    /// problem with the full matrices `T Â`, `T B̂`.
    fn structured<const NX: usize, const NU: usize>(
        seed: u64,
        n: usize,
        h: f64,
        b_rows: std::ops::Range<usize>,
    ) -> (LqProblem<NX, NU>, LqProblem<NX, NU>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut t = SMatrix::<f64, NX, NX>::identity();
        for i in 0..NB {
            t[(i, NB + i)] = h;
        }
        let mut hat = Vec::new();
        let mut full = Vec::new();
        for _ in 0..n {
            let mut a = SMatrix::<f64, NX, NX>::identity();
            for r in NB..2 * NB {
                for c in 0..NX {
                    a[(r, c)] = rng.random_range(-1.0..1.0) + if r == c { 1.0 } else { 0.0 };
                }
            }
            let b = SMatrix::<f64, NX, NU>::from_fn(|r, _| {
                if b_rows.contains(&r) {
                    rng.random_range(-1.0..1.0)
                } else {
                    0.0
                }
            });
            let m = SMatrix::<f64, NX, NX>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let mu = SMatrix::<f64, NU, NU>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let st = LqStage {
                a,
                b,
                c: SVector::from_fn(|_, _| rng.random_range(-0.5..0.5)),
                q: m * m.transpose(),
                qv: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
                r: mu * mu.transpose() + SMatrix::identity() * 0.1,
                rv: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
                s: SMatrix::zeros(),
            };
            let mut stf = st.clone();
            stf.a = t * st.a;
            stf.b = t * st.b;
            hat.push(st);
            full.push(stf);
        }
        let m = SMatrix::<f64, NX, NX>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let qf = m * m.transpose();
        let qf_v = SVector::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let dx0 = SVector::from_fn(|_, _| rng.random_range(-1.0..1.0));
        (
            LqProblem {
                stages: hat,
                qf,
                qf_v,
                dx0,
            },
            LqProblem {
                stages: full,
                qf,
                qf_v,
                dx0,
            },
        )
    }

    fn check<const NX: usize, const NU: usize>(
        seed: u64,
        n: usize,
        h: f64,
        b_rows: std::ops::Range<usize>,
        bounded: bool,
    ) {
        let (hat, full) = structured::<NX, NU>(seed, n, h, b_rows);
        let bounds: Vec<_> = (0..n)
            .map(|k| {
                let w = 0.2 + 0.1 * (k % 3) as f64;
                (SVector::repeat(-w), SVector::repeat(w))
            })
            .collect();
        let bd = bounded.then_some(bounds.as_slice());
        let want = solve(&full, bd).unwrap();
        let mut ws = LqWorkspace::default();
        solve_shooting(&hat, h, bd, &mut ws).unwrap();
        let rel = |a: f64, b: f64, s: f64| (a - b).abs() / s.max(1.0);
        let gs = want.gain.iter().map(|g| g.amax()).fold(0.0, f64::max);
        for k in 0..n {
            for (a, b) in ws.gain[k].iter().zip(want.gain[k].iter()) {
                assert!(rel(*a, *b, gs) < 1e-9, "gain {k}: {a} vs {b}");
            }
            for (a, b) in ws.du[k].iter().zip(want.du[k].iter()) {
                assert!(rel(*a, *b, want.du[k].amax()) < 1e-9, "du {k}: {a} vs {b}");
            }
        }
        for k in 0..=n {
            for (a, b) in ws.dx[k].iter().zip(want.dx[k].iter()) {
                assert!(rel(*a, *b, want.dx[k].amax()) < 1e-9, "dx {k}: {a} vs {b}");
            }
        }
        assert_eq!(ws.clamped_stages, want.clamped_stages);
    }

    #[test]
    fn structured_riccati_equals_dense_riccati() {
        // MPC-v_m (input on the gear rows), MPC-τ (input on the velocity rows), MPC-v_m with
        // the wrench input (velocity and gear rows)
        check::<18, 6>(1, 50, 0.01, 12..18, false);
        check::<12, 6>(2, 50, 0.01, 6..12, false);
        check::<18, 12>(3, 20, 0.01, 6..18, false);
        check::<18, 6>(4, 30, 0.01, 12..18, true);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn structured_riccati_equals_dense_riccati_random(
            seed in 0u64..10_000,
            n in 1usize..12,
            h in 0.001f64..0.05,
            bounded: bool,
        ) {
            check::<18, 6>(seed, n, h, 12..18, bounded);
            check::<12, 6>(seed + 1, n, h, 6..12, bounded);
        }
    }
}
