//! The MPC's stage costs are the interval length times the running cost (a discretised
//! integral, `mpc.rs` scales them by `2 h` for the `½`-convention of `lq`, the terminal
//! cost by 2). With that scaling the first-stage Riccati gain of `lq::solve` converges, as the interval `h` goes
//! to zero, to the continuous-time LQR gain `K(t_0) = −R⁻¹ Bᵀ P(t_0)` of the same problem
//! (`−Ṗ = AᵀP + PA − PBR⁻¹BᵀP + Q`, `P(T) = Q_f`). This is what the grid-refinement study
//! of `mpc_experiments` (`mpc_vm_grid_study`) relies on when it reads the finest grids as
//! the continuous-time gain that eqs. 3.14–3.16 integrate. Checked on a one-joint SEA
//! (state `(q, q̇, q_g)`, input the gear velocity `q̇_g`), whose spring makes the same
//! relative degree 3 as MPC-v_m's model.

use nalgebra::{SMatrix, SVector};
use sea_mpc::lq::{LqProblem, LqStage, solve};

type M3 = SMatrix<f64, 3, 3>;
type B3 = SMatrix<f64, 3, 1>;

/// `q̈ = ω² (q_g − q)`, `q̇_g = u`.
fn sea_joint(omega: f64) -> (M3, B3) {
    let w2 = omega * omega;
    let a = M3::new(0.0, 1.0, 0.0, -w2, 0.0, w2, 0.0, 0.0, 0.0);
    let b = B3::new(0.0, 0.0, 1.0);
    (a, b)
}

/// Continuous-time gain at `t = 0`: the Riccati ODE integrated backwards from `P(T) = qf`
/// with RK4 (step `T / steps`).
fn continuous_gain(a: &M3, b: &B3, q: &M3, r: f64, qf: &M3, t: f64, steps: usize) -> [f64; 3] {
    let rhs = |p: &M3| -> M3 {
        // dP/d(−t) = AᵀP + PA − PBR⁻¹BᵀP + Q
        a.transpose() * p + p * a - p * b * b.transpose() * p / r + q
    };
    let h = t / steps as f64;
    let mut p = *qf;
    for _ in 0..steps {
        let k1 = rhs(&p);
        let k2 = rhs(&(p + k1 * (h / 2.0)));
        let k3 = rhs(&(p + k2 * (h / 2.0)));
        let k4 = rhs(&(p + k3 * h));
        p += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    let k = -(b.transpose() * p) / r;
    [k[0], k[1], k[2]]
}

/// First-stage gain of the discrete problem on a grid of `n` intervals over `t`:
/// explicit Euler `A_d = I + hA`, `B_d = hB`, stage costs `h Q`, `h R` (½ convention).
fn discrete_gain(a: &M3, b: &B3, q: &M3, r: f64, qf: &M3, t: f64, n: usize) -> [f64; 3] {
    let h = t / n as f64;
    let st = LqStage::<3, 1> {
        a: M3::identity() + a * h,
        b: b * h,
        c: SVector::zeros(),
        q: q * h,
        qv: SVector::zeros(),
        r: SMatrix::<f64, 1, 1>::new(r * h),
        rv: SVector::zeros(),
        s: SMatrix::zeros(),
    };
    let p = LqProblem {
        stages: vec![st; n],
        qf: *qf,
        qf_v: SVector::zeros(),
        dx0: SVector::zeros(),
    };
    let sol = solve(&p, None).unwrap();
    let k = sol.gain[0];
    [k[0], k[1], k[2]]
}

fn rel_err(k: &[f64; 3], k_ct: &[f64; 3]) -> f64 {
    let scale = k_ct.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    k.iter()
        .zip(k_ct)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

#[test]
fn h_scaled_riccati_gain_converges_to_the_continuous_time_gain() {
    // shoulder-like joint: k_s / M ≈ 433 / 2.4 → ω ≈ 13.4 rad/s; weights of the order of
    // Table A.2 on a 0.5 m lever
    let (a, b) = sea_joint(13.4);
    let q = M3::from_diagonal(&SVector::<f64, 3>::new(400.0, 0.4, 0.0));
    let qf = M3::from_diagonal(&SVector::<f64, 3>::new(6.0, 0.4, 0.0));
    let r = 1.25e-3;
    let horizon = 0.5;
    let k_ct = continuous_gain(&a, &b, &q, r, &qf, horizon, 20_000);
    let errs: Vec<f64> = [250, 500, 1000, 2000]
        .iter()
        .map(|&n| rel_err(&discrete_gain(&a, &b, &q, r, &qf, horizon, n), &k_ct))
        .collect();
    // first order in h: the error halves (within 15 %) each time the grid is halved
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (1.7..2.3).contains(&ratio),
            "error ratio {ratio:.3} between successive grids (errors {errs:?})"
        );
    }
    assert!(errs[3] < 0.02, "finest grid still {:.3e} off", errs[3]);
    // and the continuous gain is far above the coarse-grid (10 ms) gain, as on the arm
    let k10 = discrete_gain(&a, &b, &q, r, &qf, horizon, 50);
    eprintln!("continuous {k_ct:?}, relative errors {errs:?}, 10 ms grid {k10:?}");
    assert!(
        k_ct[0].abs() > 1.5 * k10[0].abs(),
        "continuous {k_ct:?} vs 10 ms grid {k10:?}"
    );
}
