//! The Riccati solve equals a dense KKT solve of the same LQ problem.
#![allow(clippy::needless_range_loop)]
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sea_mpc::lq::{LqProblem, LqStage, solve};

const NX: usize = 3;
const NU: usize = 2;

fn psd<const N: usize>(rng: &mut ChaCha8Rng, shift: f64) -> SMatrix<f64, N, N> {
    let m = SMatrix::<f64, N, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    m * m.transpose() + SMatrix::identity() * shift
}

fn random_problem(seed: u64, n: usize) -> LqProblem<NX, NU> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stages = (0..n)
        .map(|_| {
            // keep the joint stage Hessian [[Q, S^T],[S, R]] positive semi-definite
            let full = psd::<5>(&mut rng, 0.1);
            LqStage {
                a: SMatrix::from_fn(|_, _| rng.random_range(-1.2..1.2)),
                b: SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0)),
                c: SVector::from_fn(|_, _| rng.random_range(-0.5..0.5)),
                q: full.fixed_view::<NX, NX>(0, 0).into_owned(),
                qv: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
                r: full.fixed_view::<NU, NU>(NX, NX).into_owned(),
                rv: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
                s: full.fixed_view::<NU, NX>(NX, 0).into_owned(),
            }
        })
        .collect();
    LqProblem {
        stages,
        qf: psd::<NX>(&mut rng, 0.0),
        qf_v: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
        dx0: SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)),
    }
}

/// z = (x_0..x_N, u_0..u_{N-1}); KKT [[H, Cᵀ],[C, 0]] [z; λ] = [−g; d]
fn dense_solve(p: &LqProblem<NX, NU>) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let n = p.stages.len();
    let nz = (n + 1) * NX + n * NU;
    let nc = (n + 1) * NX;
    let xi = |k: usize| k * NX;
    let ui = |k: usize| (n + 1) * NX + k * NU;
    let mut h = DMatrix::zeros(nz, nz);
    let mut g = DVector::zeros(nz);
    let mut c = DMatrix::zeros(nc, nz);
    let mut d = DVector::zeros(nc);
    for (k, st) in p.stages.iter().enumerate() {
        h.view_mut((xi(k), xi(k)), (NX, NX)).copy_from(&st.q);
        h.view_mut((ui(k), ui(k)), (NU, NU)).copy_from(&st.r);
        h.view_mut((ui(k), xi(k)), (NU, NX)).copy_from(&st.s);
        h.view_mut((xi(k), ui(k)), (NX, NU))
            .copy_from(&st.s.transpose());
        g.rows_mut(xi(k), NX).copy_from(&st.qv);
        g.rows_mut(ui(k), NU).copy_from(&st.rv);
        // x_{k+1} - A x_k - B u_k = c_k
        let row = (k + 1) * NX;
        c.view_mut((row, xi(k + 1)), (NX, NX))
            .copy_from(&SMatrix::<f64, NX, NX>::identity());
        c.view_mut((row, xi(k)), (NX, NX)).copy_from(&(-st.a));
        c.view_mut((row, ui(k)), (NX, NU)).copy_from(&(-st.b));
        d.rows_mut(row, NX).copy_from(&st.c);
    }
    h.view_mut((xi(n), xi(n)), (NX, NX)).copy_from(&p.qf);
    g.rows_mut(xi(n), NX).copy_from(&p.qf_v);
    c.view_mut((0, 0), (NX, NX))
        .copy_from(&SMatrix::<f64, NX, NX>::identity());
    d.rows_mut(0, NX).copy_from(&p.dx0);
    let mut kkt = DMatrix::zeros(nz + nc, nz + nc);
    kkt.view_mut((0, 0), (nz, nz)).copy_from(&h);
    kkt.view_mut((nz, 0), (nc, nz)).copy_from(&c);
    kkt.view_mut((0, nz), (nz, nc)).copy_from(&c.transpose());
    let mut rhs = DVector::zeros(nz + nc);
    rhs.rows_mut(0, nz).copy_from(&(-g));
    rhs.rows_mut(nz, nc).copy_from(&d);
    let sol = kkt.lu().solve(&rhs).expect("KKT solvable");
    let xs = (0..=n).map(|k| sol.rows(xi(k), NX).into_owned()).collect();
    let us = (0..n).map(|k| sol.rows(ui(k), NU).into_owned()).collect();
    (xs, us)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn riccati_equals_dense_kkt(seed in 0u64..1_000_000, n in 1usize..8) {
        let p = random_problem(seed, n);
        let r = solve(&p, None).unwrap();
        let (xs, us) = dense_solve(&p);
        let scale = xs.iter().chain(us.iter()).fold(1.0f64, |m, v| m.max(v.amax()));
        for k in 0..=n {
            let e = (DVector::from_column_slice(r.dx[k].as_slice()) - &xs[k]).amax() / scale;
            prop_assert!(e < 1e-8, "x[{k}] differs by {e:.3e}");
        }
        for k in 0..n {
            let e = (DVector::from_column_slice(r.du[k].as_slice()) - &us[k]).amax() / scale;
            prop_assert!(e < 1e-8, "u[{k}] differs by {e:.3e}");
        }
    }

    #[test]
    fn clamped_inputs_stay_in_bounds(seed in 0u64..1_000_000, n in 1usize..8) {
        let p = random_problem(seed, n);
        let lim = SVector::<f64, NU>::from_element(0.05);
        let bounds: Vec<_> = (0..n).map(|_| (-lim, lim)).collect();
        let r = solve(&p, Some(&bounds)).unwrap();
        for k in 0..n {
            prop_assert!(r.du[k].amax() <= 0.05 + 1e-15);
            let next = p.stages[k].a * r.dx[k] + p.stages[k].b * r.du[k] + p.stages[k].c;
            prop_assert!((next - r.dx[k + 1]).amax() < 1e-12);
        }
    }
}

#[test]
fn indefinite_input_hessian_is_error() {
    let mut p = random_problem(1, 3);
    p.stages[1].r = -SMatrix::identity() * 100.0;
    assert!(solve(&p, None).is_err());
}
