//! Analytic force closure: soft-finger Coulomb contacts, a linearized friction
//! pyramid, an LP (Clarabel) for "the origin lies strictly inside the grasp
//! wrench space", and the Ferrari–Canny ε quality.
//!
//! # Model
//! A contact `i` at point `c_i` with unit normal `n_i` (the direction in which
//! the jaw pushes the object) transmits forces in the Coulomb cone
//! `‖f_t‖ ≤ μ f_n` plus a moment about `n_i` of at most `ℓ_t f_n`
//! (soft finger). The cone is replaced by an inscribed pyramid with
//! `cone_edges` edges; every generator has unit normal component. With the
//! object's centroid `r_c` and characteristic length `L` (torque
//! normalization, e.g. the largest centroid-to-surface distance), a generator
//! `f` gives the primitive wrench `w = [f ; (c_i - r_c) × f / L]`, and the
//! torsion generators give `w = [n_i ; ±ℓ_t n_i / L]`.
//!
//! The grasp wrench space is the convex hull of the union of all primitive
//! wrenches (total normal force ≤ 1, the "L1" variant of Ferrari–Canny). The
//! grasp is force closure iff the origin is in its interior; ε is the radius
//! of the largest origin-centred ball inside it, i.e. the smallest distance
//! from the origin to a facet hyperplane.

use crate::error::{GraspError, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use nalgebra::{Matrix6, Point3, SVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// A wrench `[force; torque / L]`.
pub type Wrench = Vector6<f64>;

/// A point contact with its push direction (unit, into the object).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// Contact point.
    pub point: Point3<f64>,
    /// Unit normal along which the finger pushes the object.
    pub normal: Vector3<f64>,
}

/// Friction model parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrictionModel {
    /// Coulomb coefficient μ.
    pub mu: f64,
    /// Torsional friction length ℓ_t in m (0 = hard finger).
    pub torsional_length: f64,
    /// Number of pyramid edges approximating the cone (≥ 3).
    pub cone_edges: usize,
}

impl Default for FrictionModel {
    fn default() -> Self {
        Self {
            mu: 0.5,
            torsional_length: 0.0,
            cone_edges: 4,
        }
    }
}

/// Result of the LP force-closure test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClosureTest {
    /// The origin is strictly inside the wrench hull.
    pub force_closure: bool,
    /// LP margin: largest `t` with `Σλ w = 0, Σλ = 1, λ ≥ t` (≤ 1/m).
    pub margin: f64,
    /// Smallest singular value of the wrench matrix (rank check).
    pub min_singular_value: f64,
    /// Whether the solver reported a (possibly reduced-accuracy) solution.
    pub solved: bool,
}

fn orthonormal_pair(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = n.cross(&a).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

/// Primitive wrenches of a set of contacts (see the module docs).
///
/// # Errors
/// Invalid μ, ℓ_t, edge count, characteristic length, or a contact with a
/// non-finite point or a normal that is not unit length.
pub fn primitive_wrenches(
    contacts: &[Contact],
    centroid: &Point3<f64>,
    char_length: f64,
    model: &FrictionModel,
) -> Result<Vec<Wrench>> {
    crate::error::positive("mu", model.mu)?;
    crate::error::non_negative("torsional_length", model.torsional_length)?;
    crate::error::positive("char_length", char_length)?;
    if model.cone_edges < 3 {
        return Err(GraspError::InvalidParameter {
            name: "cone_edges",
            value: model.cone_edges as f64,
            reason: "need at least 3 pyramid edges",
        });
    }
    let mut out = Vec::with_capacity(contacts.len() * (model.cone_edges + 2));
    for (i, c) in contacts.iter().enumerate() {
        if !(c.point.iter().all(|v| v.is_finite()) && (c.normal.norm() - 1.0).abs() < 1e-6) {
            return Err(GraspError::InvalidParameter {
                name: "contact",
                value: i as f64,
                reason: "contact point must be finite and normal unit length",
            });
        }
        let r = c.point - centroid;
        let (t1, t2) = orthonormal_pair(&c.normal);
        for k in 0..model.cone_edges {
            let a = std::f64::consts::TAU * k as f64 / model.cone_edges as f64;
            let f = c.normal + model.mu * (a.cos() * t1 + a.sin() * t2);
            let tau = r.cross(&f) / char_length;
            out.push(Wrench::new(f.x, f.y, f.z, tau.x, tau.y, tau.z));
        }
        if model.torsional_length > 0.0 {
            for s in [-1.0, 1.0] {
                let f = c.normal;
                let tau = (r.cross(&f) + s * model.torsional_length * c.normal) / char_length;
                out.push(Wrench::new(f.x, f.y, f.z, tau.x, tau.y, tau.z));
            }
        }
    }
    Ok(out)
}

/// LP test whether the origin lies strictly inside the convex hull of `w`.
///
/// Solves `max t s.t. Σ λ_i w_i = 0, Σ λ_i = 1, λ_i ≥ t` with Clarabel; the
/// grasp is force closure iff `t > 1e-9` and the wrenches span R⁶.
///
/// # Errors
/// Empty input, non-finite wrenches, or a solver setup failure.
pub fn force_closure_lp(w: &[Wrench]) -> Result<ClosureTest> {
    force_closure_lp_weights(w).map(|(t, _)| t)
}

/// [`force_closure_lp`] with the solver's weights `λ` (empty if unsolved).
pub(crate) fn force_closure_lp_weights(w: &[Wrench]) -> Result<(ClosureTest, Vec<f64>)> {
    if w.is_empty() {
        return Err(GraspError::InvalidParameter {
            name: "wrenches",
            value: 0.0,
            reason: "need at least one wrench",
        });
    }
    if w.iter().any(|x| x.iter().any(|v| !v.is_finite())) {
        return Err(GraspError::InvalidParameter {
            name: "wrenches",
            value: f64::NAN,
            reason: "wrenches must be finite",
        });
    }
    let m = w.len();
    // Rank: smallest singular value of the 6×6 Gram matrix's square root.
    let mut gram = Matrix6::<f64>::zeros();
    for x in w {
        gram += x * x.transpose();
    }
    let eig = gram.symmetric_eigenvalues();
    let min_sv = eig
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
        .sqrt();
    let scale = eig
        .iter()
        .cloned()
        .fold(0.0_f64, f64::max)
        .sqrt()
        .max(1e-300);
    let full_rank = min_sv > 1e-7 * scale;

    // Variables x = [λ_1..λ_m, t]; minimize -t.
    let n = m + 1;
    let p = CscMatrix::<f64>::zeros((n, n));
    let mut q = vec![0.0; n];
    q[m] = -1.0;
    // Rows: 0..6 Wλ = 0; 6: 1ᵀλ = 1; 7..7+m: t - λ_i + s = 0, s ≥ 0.
    let rows = 7 + m;
    let mut ii = Vec::new();
    let mut jj = Vec::new();
    let mut vv = Vec::new();
    for (j, x) in w.iter().enumerate() {
        for r in 0..6 {
            if x[r] != 0.0 {
                ii.push(r);
                jj.push(j);
                vv.push(x[r]);
            }
        }
        ii.push(6);
        jj.push(j);
        vv.push(1.0);
        ii.push(7 + j);
        jj.push(j);
        vv.push(-1.0);
        ii.push(7 + j);
        jj.push(m);
        vv.push(1.0);
    }
    let a = CscMatrix::new_from_triplets(rows, n, ii, jj, vv);
    let mut b = vec![0.0; rows];
    b[6] = 1.0;
    let cones = [ZeroConeT(7), NonnegativeConeT(m)];
    let mut solver = lp_solver(&p, &q, &a, &b, &cones)?;
    solver.solve();
    let sol = &solver.solution;
    let solved = matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    );
    let margin = if solved { sol.x[m] } else { f64::NEG_INFINITY };
    let weights = if solved {
        sol.x[..m].to_vec()
    } else {
        Vec::new()
    };
    Ok((
        ClosureTest {
            force_closure: solved && full_rank && margin > 1e-9,
            margin,
            min_singular_value: min_sv,
            solved,
        },
        weights,
    ))
}

/// Largest load per unit of total normal force: the largest `k` such that
/// the contacts, pushing with total normal force 1 (`Σλ = 1`, every
/// generator of [`primitive_wrenches`] has unit normal component), balance
/// the external wrench `k · w_ext` (`Σ λ_i w_i + k w_ext = 0`, `λ ≥ 0`).
///
/// With `w_ext = [ĝ; (r_com − r_c) × ĝ / L]` (ĝ the unit direction of
/// gravity in the contacts' frame), the grasp can hold an object of weight
/// `W` only if the jaws squeeze with a total normal force of at least
/// `W / k`; a grasp whose jaw faces are tilted so that the squeeze ejects the
/// object, or whose contacts leave the centre of mass on a long lever about
/// the contact axis, has a small `k` even if it is force closure. Returns
/// `0` when no non-negative `k` is feasible (the LP is infeasible).
///
/// # Errors
/// Empty input, a non-finite or zero `w_ext`, or the errors of
/// [`force_closure_lp`].
pub fn load_capacity(w: &[Wrench], w_ext: &Wrench) -> Result<f64> {
    let ones = vec![1.0; w.len()];
    weighted_load_capacity(w, &ones, w_ext)
}

/// Largest weight a grasp holds with a drive of limited torque: the largest
/// `k` such that `Σ λ_i w_i + k w_ext = 0`, `λ ≥ 0`, with the budget
/// `Σ c_i λ_i = 1`. [`load_capacity`] is the case `c_i = 1` (total normal
/// force 1). With `c_i = r_i / T_max`, where `r_i` is the lever arm of the
/// generator's contact about its jaw hinge and `T_max` the torque limit of
/// the closing drive (both jaws together), the budget is the drive's torque
/// (every generator of [`primitive_wrenches`] has unit normal component, and
/// a normal force `f_n` on a jaw face at distance `r` from the hinge needs
/// the hinge torque `r f_n`), so `k` is the largest weight in newtons that
/// the drive can hold against `w_ext` (the unit weight of
/// [`weight_wrench`]). Returns `0` when no non-negative `k` is feasible.
///
/// # Errors
/// Empty input, `costs` of a different length than `w` or not finite and
/// positive, a non-finite or zero `w_ext`, or a solver setup failure.
pub fn weighted_load_capacity(w: &[Wrench], costs: &[f64], w_ext: &Wrench) -> Result<f64> {
    if costs.len() != w.len() || costs.iter().any(|c| !(c.is_finite() && *c > 0.0)) {
        return Err(GraspError::InvalidParameter {
            name: "costs",
            value: costs.len() as f64,
            reason: "need one finite, positive cost per wrench",
        });
    }
    if w.is_empty() {
        return Err(GraspError::InvalidParameter {
            name: "wrenches",
            value: 0.0,
            reason: "need at least one wrench",
        });
    }
    if w.iter()
        .chain([w_ext])
        .any(|x| x.iter().any(|v| !v.is_finite()))
    {
        return Err(GraspError::InvalidParameter {
            name: "wrenches",
            value: f64::NAN,
            reason: "wrenches must be finite",
        });
    }
    if w_ext.norm() <= 1e-12 {
        return Err(GraspError::InvalidParameter {
            name: "w_ext",
            value: w_ext.norm(),
            reason: "external wrench must be non-zero",
        });
    }
    let m = w.len();
    // Variables x = [λ_1..λ_m, k]; minimize -k.
    let n = m + 1;
    let p = CscMatrix::<f64>::zeros((n, n));
    let mut q = vec![0.0; n];
    q[m] = -1.0;
    // Rows 0..6: Wλ + k w_ext = 0; 6: cᵀλ = 1; 7..7+m: -λ_i + s = 0, s ≥ 0.
    let rows = 7 + m;
    let (mut ii, mut jj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    for (j, x) in w.iter().chain([w_ext]).enumerate() {
        for r in 0..6 {
            if x[r] != 0.0 {
                ii.push(r);
                jj.push(j);
                vv.push(x[r]);
            }
        }
        if j < m {
            ii.push(6);
            jj.push(j);
            vv.push(costs[j]);
            ii.push(7 + j);
            jj.push(j);
            vv.push(-1.0);
        }
    }
    let a = CscMatrix::new_from_triplets(rows, n, ii, jj, vv);
    let mut b = vec![0.0; rows];
    b[6] = 1.0;
    let cones = [ZeroConeT(7), NonnegativeConeT(m)];
    let mut solver = lp_solver(&p, &q, &a, &b, &cones)?;
    solver.solve();
    let sol = &solver.solution;
    Ok(match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => sol.x[m].max(0.0),
        _ => 0.0,
    })
}

/// The wrench of a unit weight for [`load_capacity`]: gravity direction `g`
/// (unit or not; it is normalized) acting at `com`, expressed about
/// `centroid` with the torque normalization `char_length`.
///
/// # Errors
/// A zero or non-finite `g`, or a non-positive `char_length`.
pub fn weight_wrench(
    g: &Vector3<f64>,
    com: &Point3<f64>,
    centroid: &Point3<f64>,
    char_length: f64,
) -> Result<Wrench> {
    crate::error::positive("char_length", char_length)?;
    let Some(gu) = g
        .try_normalize(1e-12)
        .filter(|v| v.iter().all(|c| c.is_finite()))
    else {
        return Err(GraspError::InvalidParameter {
            name: "gravity",
            value: g.norm(),
            reason: "gravity direction must be finite and non-zero",
        });
    };
    let tau = (com - centroid).cross(&gu) / char_length;
    Ok(Wrench::new(gu.x, gu.y, gu.z, tau.x, tau.y, tau.z))
}

/// Ferrari–Canny ε: distance from the origin to the boundary of the convex
/// hull of `w`, or 0 if the origin is not strictly inside.
///
/// Exact for the given generators: every 6-subset of wrenches that spans a
/// hyperplane `a·w = 1` with all wrenches on the origin's side is a facet (or
/// lies in one); ε is the smallest `1/‖a‖` over those. Cost grows as
/// `C(m, 6)`; inputs with more than 24 wrenches are rejected.
///
/// # Errors
/// More than 24 wrenches, or the errors of [`force_closure_lp`].
pub fn epsilon_quality(w: &[Wrench]) -> Result<f64> {
    if w.len() > 24 {
        return Err(GraspError::InvalidParameter {
            name: "wrenches",
            value: w.len() as f64,
            reason: "epsilon_quality enumerates 6-subsets; use at most 24 wrenches",
        });
    }
    let test = force_closure_lp(w)?;
    if !test.force_closure {
        return Ok(0.0);
    }
    let m = w.len();
    let scale = w.iter().map(|x| x.norm()).fold(0.0_f64, f64::max);
    let tol = 1e-9 * scale.max(1.0);
    let mut best = f64::INFINITY;
    let mut idx = [0usize, 1, 2, 3, 4, 5];
    loop {
        let mut mat = Matrix6::<f64>::zeros();
        for (r, &k) in idx.iter().enumerate() {
            mat.set_row(r, &w[k].transpose());
        }
        if let Some(lu) = Some(mat.lu())
            && let Some(a) = lu.solve(&SVector::<f64, 6>::repeat(1.0))
            && a.iter().all(|v| v.is_finite())
        {
            // Reject near-singular subsets via the residual.
            let resid = (mat * a - SVector::<f64, 6>::repeat(1.0)).amax();
            if resid < 1e-8 && w.iter().all(|x| a.dot(x) <= 1.0 + tol * a.norm()) {
                let d = 1.0 / a.norm();
                if d < best {
                    best = d;
                }
            }
        }
        // next combination
        let mut i = 6;
        loop {
            if i == 0 {
                return Ok(if best.is_finite() { best } else { 0.0 });
            }
            i -= 1;
            if idx[i] < m - 6 + i {
                idx[i] += 1;
                for j in i + 1..6 {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}

/// Antipodal pre-filter for two contacts: the line between them lies inside
/// both (circular) friction cones, i.e. `n_1·û ≥ cos(atan μ)` and
/// `n_2·(-û) ≥ cos(atan μ)` with `û` the unit vector from contact 1 to 2.
/// For two soft-finger contacts this is Nguyen's condition for force closure.
pub fn is_antipodal(c1: &Contact, c2: &Contact, mu: f64) -> bool {
    let d = c2.point - c1.point;
    let len = d.norm();
    if len.is_nan() || len <= 1e-12 {
        return false;
    }
    let u = d / len;
    let cos_cone = (1.0 / (1.0 + mu * mu)).sqrt();
    c1.normal.dot(&u) > cos_cone && c2.normal.dot(&(-u)) > cos_cone
}

/// Whether direction `u` lies strictly inside the friction pyramid of a
/// contact with normal `n` (the same pyramid [`primitive_wrenches`] builds).
pub fn inside_pyramid(n: &Vector3<f64>, u: &Vector3<f64>, mu: f64, edges: usize) -> bool {
    let (t1, t2) = orthonormal_pair(n);
    let e = |k: usize| {
        let a = std::f64::consts::TAU * (k % edges) as f64 / edges as f64;
        n + mu * (a.cos() * t1 + a.sin() * t2)
    };
    (0..edges).all(|k| e(k).cross(&e(k + 1)).dot(u) > 1e-12)
}

/// Analytic force-closure test for **two** soft-finger contacts with the
/// linearized pyramids of [`primitive_wrenches`] (Nguyen's two-finger
/// condition): `ℓ_t > 0` and the line through the contacts lies strictly
/// inside both pyramids, either as a squeeze (`û` from contact 0 to 1 in
/// pyramid 0 and `-û` in pyramid 1) or as an expansion (`-û` in pyramid 0,
/// `û` in pyramid 1: fingers pushing outwards, e.g. inside a ring). Either
/// internal force is then an interior point of both contact cones, so this
/// test never accepts a grasp that [`force_closure_lp`] rejects.
///
/// It is *conservative* by a bounded amount: with non-parallel normals, the
/// torsional moments `τ_i n_i` (`|τ_i| ≤ ℓ_t f_n,i`) can balance the moment
/// `d × F` of an internal force `F` that is not along the line, so the LP
/// also accepts some grasps whose line lies just outside a pyramid. Every
/// such grasp has an internal force `F` in both (closed) pyramids with
/// `|d × F| ≤ 2 ℓ_t |F|`, i.e. within `asin(2 ℓ_t / D)` of the line
/// (`D` = contact distance); both facts are property-tested against the
/// LP. For the HEAP preset (ℓ_t = 2 cm, D ≳ 0.3 m) that is at most ≈ 8°.
pub fn two_soft_contacts_force_closure(c: &[Contact; 2], model: &FrictionModel) -> bool {
    if model.torsional_length.is_nan() || model.torsional_length <= 0.0 || model.cone_edges < 3 {
        return false;
    }
    let Some(u) = (c[1].point - c[0].point).try_normalize(1e-12) else {
        return false;
    };
    let inside =
        |k: usize, d: &Vector3<f64>| inside_pyramid(&c[k].normal, d, model.mu, model.cone_edges);
    (inside(0, &u) && inside(1, &-u)) || (inside(0, &-u) && inside(1, &u))
}

/// The clarabel solver both LPs of this module use (quiet, 60 iterations, 1e-7 tolerances).
fn lp_solver(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
) -> Result<DefaultSolver<f64>> {
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(60)
        .presolve_enable(false)
        .tol_gap_abs(1e-7)
        .tol_gap_rel(1e-7)
        .tol_feas(1e-7)
        .build()
        .map_err(|e| GraspError::Solver(format!("{e:?}")))?;
    DefaultSolver::new(p, q, a, b, cones, settings).map_err(|e| GraspError::Solver(format!("{e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(mu: f64, lt: f64) -> FrictionModel {
        FrictionModel {
            mu,
            torsional_length: lt,
            cone_edges: 4,
        }
    }

    #[test]
    fn cross_polytope_epsilon_is_one_over_sqrt6() {
        let mut w = Vec::new();
        for i in 0..6 {
            let mut e = Wrench::zeros();
            e[i] = 1.0;
            w.push(e);
            w.push(-e);
        }
        let eps = epsilon_quality(&w).unwrap();
        assert!((eps - 1.0 / 6f64.sqrt()).abs() < 1e-9, "eps = {eps}");
    }

    #[test]
    fn sphere_antipodal_is_force_closure_and_eps_matches_hand_value() {
        // Sphere of radius R, contacts at ±R y, pushing inwards, L = R.
        // Hand computation: with a 4-edge pyramid (edges along ±x, ±z) and
        // torsion g = ℓ_t / R (wrench order fx fy fz τx τy τz), the hyperplane fx/μ + fz/μ + τy/g = 1 passes
        // through the six generators (μ,-1,0,0,0,-μ), (0,-1,μ,μ,0,0),
        // (0,-1,0,0,g,0), (μ,1,0,0,0,μ), (0,1,μ,-μ,0,0), (0,1,0,0,g,0) and all
        // others give -1, so it is a facet at distance 1/sqrt(2/μ² + 1/g²);
        // ε can be no larger than that; the enumeration must find no closer
        // facet either.
        let r = 0.5;
        let (mu, lt) = (0.5, 0.1);
        let c = [
            Contact {
                point: Point3::new(0.0, r, 0.0),
                normal: -Vector3::y(),
            },
            Contact {
                point: Point3::new(0.0, -r, 0.0),
                normal: Vector3::y(),
            },
        ];
        assert!(is_antipodal(&c[0], &c[1], mu));
        let w = primitive_wrenches(&c, &Point3::origin(), r, &model(mu, lt)).unwrap();
        let t = force_closure_lp(&w).unwrap();
        assert!(t.force_closure, "{t:?}");
        let eps = epsilon_quality(&w).unwrap();
        let g = lt / r;
        let hand = 1.0 / (2.0 / (mu * mu) + 1.0 / (g * g)).sqrt();
        assert!((eps - hand).abs() < 1e-7, "eps {eps} vs hand {hand}");
    }

    #[test]
    fn hard_fingers_two_contacts_are_not_force_closure() {
        let c = [
            Contact {
                point: Point3::new(0.0, 0.5, 0.0),
                normal: -Vector3::y(),
            },
            Contact {
                point: Point3::new(0.0, -0.5, 0.0),
                normal: Vector3::y(),
            },
        ];
        let w = primitive_wrenches(&c, &Point3::origin(), 0.5, &model(0.5, 0.0)).unwrap();
        assert!(!force_closure_lp(&w).unwrap().force_closure);
        assert_eq!(epsilon_quality(&w).unwrap(), 0.0);
    }

    #[test]
    fn same_face_contacts_are_not_force_closure() {
        // Both fingers push on the top face (+z) of a box, downwards.
        let c = [
            Contact {
                point: Point3::new(0.2, 0.0, 0.5),
                normal: -Vector3::z(),
            },
            Contact {
                point: Point3::new(-0.2, 0.1, 0.5),
                normal: -Vector3::z(),
            },
        ];
        assert!(!is_antipodal(&c[0], &c[1], 0.5));
        let w = primitive_wrenches(&c, &Point3::origin(), 0.5, &model(0.5, 0.05)).unwrap();
        assert!(!force_closure_lp(&w).unwrap().force_closure);
    }

    #[test]
    fn box_antipodal_face_patches_are_force_closure() {
        // Box 1 × 0.6 × 0.4 grasped on its ±x faces with two contacts each.
        let mut c = Vec::new();
        for s in [-1.0, 1.0] {
            for z in [-0.1, 0.1] {
                c.push(Contact {
                    point: Point3::new(0.5 * s, 0.0, z),
                    normal: Vector3::new(-s, 0.0, 0.0),
                });
            }
        }
        let w = primitive_wrenches(&c, &Point3::origin(), 0.6, &model(0.4, 0.0)).unwrap();
        assert!(force_closure_lp(&w).unwrap().force_closure);
        assert!(epsilon_quality(&w).unwrap() > 0.0);
    }

    #[test]
    fn squeezing_out_beyond_friction_angle_fails() {
        // Jaws tilted by more than atan(μ): normals both have a -x component.
        let a = 0.6_f64; // rad > atan(0.5) = 0.4636
        let c = [
            Contact {
                point: Point3::new(0.0, 0.3, 0.0),
                normal: Vector3::new(-a.sin(), -a.cos(), 0.0),
            },
            Contact {
                point: Point3::new(0.0, -0.3, 0.0),
                normal: Vector3::new(-a.sin(), a.cos(), 0.0),
            },
        ];
        assert!(!is_antipodal(&c[0], &c[1], 0.5));
        let w = primitive_wrenches(&c, &Point3::origin(), 0.3, &model(0.5, 0.05)).unwrap();
        assert!(!force_closure_lp(&w).unwrap().force_closure);
    }

    /// Sum of the forces of contact `k`'s generators weighted by `lam`
    /// (generator layout of `primitive_wrenches`: edges, then 2 torsion).
    fn contact_force(w: &[Wrench], lam: &[f64], k: usize, per: usize) -> Vector3<f64> {
        (k * per..(k + 1) * per)
            .map(|j| Vector3::new(w[j][0], w[j][1], w[j][2]) * lam[j])
            .sum()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 400, ..Default::default() })]
        #[test]
        fn analytic_two_contact_test_agrees_with_lp(
            p in proptest::array::uniform6(-1.0f64..1.0),
            n in proptest::array::uniform6(-1.0f64..1.0),
            mu in 0.1f64..1.0,
            lt in 0.0f64..0.1,
            mode in 0u8..3,
        ) {
            let a = Vector3::new(n[0], n[1], n[2]);
            let b = Vector3::new(n[3], n[4], n[5]);
            proptest::prop_assume!(a.norm() > 0.1 && b.norm() > 0.1);
            let c0 = Point3::new(p[0], p[1], p[2]);
            let c1 = Point3::new(p[3], p[4], p[5]);
            proptest::prop_assume!((c1 - c0).norm() > 0.1);
            // Mode 0: random normals; 1: near-squeeze; 2: near-expansion.
            let u = (c1 - c0).normalize();
            let (na, nb) = match mode {
                1 => ((u + a * 0.4).normalize(), (-u + b * 0.4).normalize()),
                2 => ((-u + a * 0.4).normalize(), (u + b * 0.4).normalize()),
                _ => (a.normalize(), b.normalize()),
            };
            let c = [Contact { point: c0, normal: na }, Contact { point: c1, normal: nb }];
            let m = model(mu, lt);
            let w = primitive_wrenches(&c, &Point3::origin(), 1.0, &m).unwrap();
            let (lp, lam) = force_closure_lp_weights(&w).unwrap();
            // Skip numerically borderline cases (tiny LP margin).
            proptest::prop_assume!(lp.margin.abs() > 1e-6 || !lp.solved);
            let analytic = two_soft_contacts_force_closure(&c, &m);
            // Soundness: the analytic test never accepts what the LP rejects.
            proptest::prop_assert!(!analytic || lp.force_closure, "{:?}", lp);
            if lp.force_closure && !analytic {
                // The only slack: torsion balancing an internal force off the
                // line. Check the LP's own internal force against the bound.
                proptest::prop_assert!(lt > 0.0);
                let per = m.cone_edges + 2;
                let f0 = contact_force(&w, &lam, 0, per);
                let f1 = contact_force(&w, &lam, 1, per);
                let d = c0 - c1;
                let scale = f0.norm().max(1e-12);
                proptest::prop_assert!((f0 + f1).norm() < 1e-5 * scale.max(1.0), "{f0} {f1}");
                proptest::prop_assert!(
                    d.cross(&f0).norm() <= 2.0 * lt * f0.norm() + 1e-6,
                    "|d x F| = {} > 2 lt |F| = {}",
                    d.cross(&f0).norm(),
                    2.0 * lt * f0.norm()
                );
            }
        }
    }

    #[test]
    fn expanding_grasp_is_force_closure() {
        // The case proptest found in session 2: contact 0 pushes away from
        // contact 1 and contact 1 away from contact 0 (an expansion, as
        // fingers inside a ring); the LP accepts it and so must the
        // analytic test.
        let c = [
            Contact {
                point: Point3::origin(),
                normal: Vector3::new(-0.7560165017476301, 0.0, -0.7825789689312189).normalize(),
            },
            Contact {
                point: Point3::new(0.9507966673345187, 0.0, 0.9460315129105591),
                normal: Vector3::new(0.2153820582256337, 0.0, 0.5421357428810093).normalize(),
            },
        ];
        let m = model(0.8124135511488035, 0.08633761679501102);
        let w = primitive_wrenches(&c, &Point3::origin(), 1.0, &m).unwrap();
        assert!(force_closure_lp(&w).unwrap().force_closure);
        assert!(two_soft_contacts_force_closure(&c, &m));
        // Both normals reversed: the same line as a squeeze, also closure.
        let squeeze = [
            Contact {
                point: c[0].point,
                normal: -c[0].normal,
            },
            Contact {
                point: c[1].point,
                normal: -c[1].normal,
            },
        ];
        assert!(two_soft_contacts_force_closure(&squeeze, &m));
        let pushed_same_way = [
            c[0],
            Contact {
                point: c[1].point,
                normal: -c[1].normal,
            },
        ];
        assert!(!two_soft_contacts_force_closure(&pushed_same_way, &m));
        let w2 = primitive_wrenches(&pushed_same_way, &Point3::origin(), 1.0, &m).unwrap();
        assert!(!force_closure_lp(&w2).unwrap().force_closure);
    }

    #[test]
    fn torsion_assisted_closure_is_the_conservative_gap() {
        // Contacts 1.3 cm apart with ℓ_t = 5 cm (2 ℓ_t / D > 1): the line is
        // outside contact 1's pyramid, so the analytic test rejects, but
        // the torsional moments balance an internal force off the line and
        // the LP finds closure; its internal force obeys |d × F| ≤ 2 ℓ_t |F|.
        let c = [
            Contact {
                point: Point3::new(
                    0.13129811417562923,
                    0.1317721961350681,
                    -0.05738044657709773,
                ),
                normal: Vector3::new(0.7199017758607007, -0.6741795472356868, 0.16499506417373155)
                    .normalize(),
            },
            Contact {
                point: Point3::new(
                    0.1417418077912326,
                    0.12641182833590184,
                    -0.05200384184679052,
                ),
                normal: Vector3::new(-0.606944813676696, 0.6574109525193211, -0.4465745544235584)
                    .normalize(),
            },
        ];
        let m = model(0.5, 0.05);
        let w = primitive_wrenches(&c, &Point3::origin(), 1.0, &m).unwrap();
        let (lp, lam) = force_closure_lp_weights(&w).unwrap();
        assert!(lp.force_closure && lp.margin > 1e-3, "{lp:?}");
        assert!(!two_soft_contacts_force_closure(&c, &m));
        let f0 = contact_force(&w, &lam, 0, 6);
        let d = c[0].point - c[1].point;
        assert!(d.cross(&f0).norm() <= 2.0 * 0.05 * f0.norm() + 1e-9);
        // Without torsion the same pair is not force closure at all.
        let w0 = primitive_wrenches(&c, &Point3::origin(), 1.0, &model(0.5, 0.0)).unwrap();
        assert!(!force_closure_lp(&w0).unwrap().force_closure);
    }

    #[test]
    fn load_capacity_of_a_horizontal_pinch_is_mu() {
        // Two contacts on a vertical axis-aligned pinch, gravity -z through
        // the centroid: each contact can carry μ f_n vertically, so the
        // weight per unit total normal force is μ (the pyramid has edges
        // along ±z for normals along ±y, so it is exact).
        let r = 0.3;
        let c = [
            Contact {
                point: Point3::new(0.0, r, 0.0),
                normal: -Vector3::y(),
            },
            Contact {
                point: Point3::new(0.0, -r, 0.0),
                normal: Vector3::y(),
            },
        ];
        let m = model(0.5, 0.02);
        let w = primitive_wrenches(&c, &Point3::origin(), r, &m).unwrap();
        let we = weight_wrench(&-Vector3::z(), &Point3::origin(), &Point3::origin(), r).unwrap();
        let k = load_capacity(&w, &we).unwrap();
        assert!((k - 0.5).abs() < 1e-5, "k = {k}");
        // Jaw faces tilted by 10° so that the squeeze pushes the object
        // down: μ cos 10° − sin 10° per unit normal force.
        let a = 10f64.to_radians();
        let ct = [
            Contact {
                point: c[0].point,
                normal: Vector3::new(0.0, -a.cos(), -a.sin()),
            },
            Contact {
                point: c[1].point,
                normal: Vector3::new(0.0, a.cos(), -a.sin()),
            },
        ];
        let wt = primitive_wrenches(&ct, &Point3::origin(), r, &m).unwrap();
        let kt = load_capacity(&wt, &we).unwrap();
        let hand = 0.5 * a.cos() - a.sin();
        assert!((kt - hand).abs() < 1e-5, "k = {kt} vs {hand}");
        // The centre of mass 10 cm beside the contact line (y axis): only
        // the torsion generators (ℓ_t = 2 cm per unit normal force) resist
        // the moment 0.1 W about y, and only the edges carry W (μ per unit):
        // W (1/μ + 0.1/ℓ_t) = 1, so k = 1/7.
        let off = weight_wrench(
            &-Vector3::z(),
            &Point3::new(0.1, 0.0, 0.0),
            &Point3::origin(),
            r,
        )
        .unwrap();
        let ko = load_capacity(&w, &off).unwrap();
        assert!((ko - 1.0 / 7.0).abs() < 1e-5, "k = {ko}");
        assert!(load_capacity(&w, &Wrench::zeros()).is_err());
        // Torque-limited drive, T = 1000 N m, levers 0.5 m and 1.0 m about
        // the hinges: the y balance forces equal normal forces f, the
        // budget gives (0.5 + 1.0) f = T, and the two contacts carry
        // 2 μ f = T / 1.5 N of weight.
        let t_max = 1000.0;
        let per = w.len() / 2;
        let mut costs = vec![0.5 / t_max; per];
        costs.extend(vec![1.0 / t_max; per]);
        let kw = weighted_load_capacity(&w, &costs, &we).unwrap();
        assert!((kw - t_max / 1.5).abs() < 1e-3 * t_max, "k = {kw}");
        // Unit costs are `load_capacity`.
        let ones = vec![1.0; w.len()];
        let k1 = weighted_load_capacity(&w, &ones, &off).unwrap();
        assert!((k1 - ko).abs() < 1e-9);
        // Bad costs.
        assert!(weighted_load_capacity(&w, &costs[1..], &we).is_err());
        let mut zero = costs.clone();
        zero[0] = 0.0;
        assert!(weighted_load_capacity(&w, &zero, &we).is_err());
        assert!(weight_wrench(&Vector3::zeros(), &Point3::origin(), &Point3::origin(), r).is_err());
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(force_closure_lp(&[]).is_err());
        let c = [Contact {
            point: Point3::new(f64::NAN, 0.0, 0.0),
            normal: Vector3::z(),
        }];
        assert!(primitive_wrenches(&c, &Point3::origin(), 1.0, &model(0.5, 0.0)).is_err());
        assert!(epsilon_quality(&vec![Wrench::zeros(); 25]).is_err());
    }
}
