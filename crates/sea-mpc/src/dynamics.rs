//! Rigid-body algorithms over a [`Model`] with a mutable [`Data`] workspace:
//! forward kinematics, frame Jacobians and their time derivative, RNEA, CRBA, ABA,
//! gravity and Coriolis terms, and exact first derivatives of RNEA and ABA.
//!
//! Conventions follow Pinocchio: body frames coincide with joint frames, spatial vectors
//! are (linear, angular), frame Jacobians are `LOCAL_WORLD_ALIGNED` (origin of the frame,
//! axes of the world). None of the algorithms allocates after [`Data::new`].
//!
//! Derivatives: [`rnea_derivatives`] differentiates the RNEA recursion in forward mode
//! (one tangent sweep per coordinate and per velocity, i.e. `2 n` sweeps of cost O(n)),
//! which gives the exact partial derivatives (machine precision, no step size).
//! [`aba_derivatives`] uses `∂q̈/∂(q,v) = −M⁻¹ ∂τ/∂(q,v)` evaluated at `a = q̈`.

use crate::error::{Result, SeaMpcError, check_vec};
use crate::model::{JointKind, Model};
use crate::spatial::{Force, Inertia, Motion, Se3};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// Mutable workspace for the algorithms of this module (one per thread).
#[derive(Clone, Debug)]
pub struct Data {
    /// Pose of each body in its parent (`parent_M_i`).
    pub li_m_i: Vec<Se3>,
    /// Pose of each body in the world.
    pub o_m_i: Vec<Se3>,
    /// Spatial velocity of each body in its own frame.
    pub v: Vec<Motion>,
    /// Spatial acceleration of each body (with gravity as base acceleration in RNEA).
    pub a: Vec<Motion>,
    /// Spatial force transmitted through each joint (body frame).
    pub f: Vec<Force>,
    /// Joint torques from the last [`rnea`].
    pub tau: DVector<f64>,
    /// Joint-space mass matrix from the last [`crba`] (full, symmetric).
    pub mass_matrix: DMatrix<f64>,
    /// Joint accelerations from the last [`aba`].
    pub ddq: DVector<f64>,
    /// `∂τ/∂q` from [`rnea_derivatives`].
    pub dtau_dq: DMatrix<f64>,
    /// `∂τ/∂v` from [`rnea_derivatives`].
    pub dtau_dv: DMatrix<f64>,
    /// `∂q̈/∂q` from [`aba_derivatives`].
    pub dddq_dq: DMatrix<f64>,
    /// `∂q̈/∂v` from [`aba_derivatives`].
    pub dddq_dv: DMatrix<f64>,
    /// `M⁻¹` (= `∂q̈/∂τ`) from [`aba_derivatives`].
    pub minv: DMatrix<f64>,
    // workspaces
    s: Vec<Motion>,
    ic: Vec<Inertia>,
    ia: Vec<Matrix6<f64>>,
    pa: Vec<Vector6<f64>>,
    uu: Vec<Vector6<f64>>,
    dd: Vec<f64>,
    u: Vec<f64>,
    c: Vec<Motion>,
    dv: Vec<Motion>,
    da: Vec<Motion>,
    vx: Vec<Motion>,
    ax: Vec<Motion>,
    hv: Vec<Force>,
    df: Vec<Force>,
    chol: DMatrix<f64>,
    zeros: Vec<f64>,
    acc: Vec<f64>,
    rhs: Vec<f64>,
    lt: Vec<f64>,
}

impl Data {
    /// Allocate a workspace for `model`.
    pub fn new(model: &Model) -> Data {
        let n = model.nv();
        let s = model
            .bodies
            .iter()
            .map(|b| match b.kind {
                JointKind::Revolute => Motion {
                    lin: Vector3::zeros(),
                    ang: b.axis,
                },
                JointKind::Prismatic => Motion {
                    lin: b.axis,
                    ang: Vector3::zeros(),
                },
            })
            .collect();
        Data {
            li_m_i: vec![Se3::identity(); n],
            o_m_i: vec![Se3::identity(); n],
            v: vec![Motion::zero(); n],
            a: vec![Motion::zero(); n],
            f: vec![Force::default(); n],
            tau: DVector::zeros(n),
            mass_matrix: DMatrix::zeros(n, n),
            ddq: DVector::zeros(n),
            dtau_dq: DMatrix::zeros(n, n),
            dtau_dv: DMatrix::zeros(n, n),
            dddq_dq: DMatrix::zeros(n, n),
            dddq_dv: DMatrix::zeros(n, n),
            minv: DMatrix::zeros(n, n),
            s,
            ic: vec![Inertia::default(); n],
            ia: vec![Matrix6::zeros(); n],
            pa: vec![Vector6::zeros(); n],
            uu: vec![Vector6::zeros(); n],
            dd: vec![0.0; n],
            u: vec![0.0; n],
            c: vec![Motion::zero(); n],
            dv: vec![Motion::zero(); n],
            da: vec![Motion::zero(); n],
            vx: vec![Motion::zero(); n],
            ax: vec![Motion::zero(); n],
            hv: vec![Force::default(); n],
            df: vec![Force::default(); n],
            chol: DMatrix::zeros(n, n),
            zeros: vec![0.0; n],
            acc: vec![0.0; n],
            rhs: vec![0.0; 3 * n * n],
            lt: vec![0.0; n * n],
        }
    }
}

#[inline]
fn joint_transform(kind: JointKind, axis: &Vector3<f64>, q: f64) -> Se3 {
    match kind {
        JointKind::Revolute => {
            let (s, c) = q.sin_cos();
            let a = axis;
            let t = 1.0 - c;
            let rot = Matrix3::new(
                c + t * a.x * a.x,
                t * a.x * a.y - s * a.z,
                t * a.x * a.z + s * a.y,
                t * a.x * a.y + s * a.z,
                c + t * a.y * a.y,
                t * a.y * a.z - s * a.x,
                t * a.x * a.z - s * a.y,
                t * a.y * a.z + s * a.x,
                c + t * a.z * a.z,
            );
            Se3 {
                rot,
                trans: Vector3::zeros(),
            }
        }
        JointKind::Prismatic => Se3 {
            rot: Matrix3::identity(),
            trans: axis * q,
        },
    }
}

/// Update `li_m_i` and `o_m_i` for configuration `q`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) -> Result<()> {
    check_vec("q", q.as_slice(), model.nv())?;
    fk_unchecked(model, data, q.as_slice());
    Ok(())
}

/// `placement * joint(q)`, with cheap column updates for axis-aligned revolute joints.
#[inline]
fn body_in_parent(b: &crate::model::Body, q: f64) -> Se3 {
    if b.kind == JointKind::Revolute {
        let a = &b.axis;
        let axis = if a.x.abs() == 1.0 {
            Some((1usize, 2usize, a.x))
        } else if a.y.abs() == 1.0 {
            Some((2, 0, a.y))
        } else if a.z.abs() == 1.0 {
            Some((0, 1, a.z))
        } else {
            None
        };
        if let Some((i, j, sign)) = axis {
            // rotation about e_k mixes columns i and j of the placement rotation
            let (s, c) = (q * sign).sin_cos();
            let p = &b.placement.rot;
            let ci = p.column(i) * c + p.column(j) * s;
            let cj = p.column(j) * c - p.column(i) * s;
            let mut rot = *p;
            rot.set_column(i, &ci);
            rot.set_column(j, &cj);
            return Se3 {
                rot,
                trans: b.placement.trans,
            };
        }
    }
    b.placement.mul(&joint_transform(b.kind, &b.axis, q))
}

fn fk_unchecked(model: &Model, data: &mut Data, q: &[f64]) {
    for (i, b) in model.bodies.iter().enumerate() {
        let li = body_in_parent(b, q[i]);
        data.li_m_i[i] = li;
        data.o_m_i[i] = match b.parent {
            Some(p) => data.o_m_i[p].mul(&li),
            None => li,
        };
    }
}

/// Forward kinematics with velocities: also fills the body velocities `data.v`.
pub fn forward_kinematics_vel(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
) -> Result<()> {
    check_vec("q", q.as_slice(), model.nv())?;
    check_vec("v", v.as_slice(), model.nv())?;
    fk_unchecked(model, data, q.as_slice());
    for (i, b) in model.bodies.iter().enumerate() {
        let vp = match b.parent {
            Some(p) => data.li_m_i[i].act_inv_motion(&data.v[p]),
            None => Motion::zero(),
        };
        data.v[i] = vp + data.s[i] * v[i];
    }
    Ok(())
}

/// World pose of frame `frame` (call [`forward_kinematics`] first).
pub fn frame_placement(model: &Model, data: &Data, frame: usize) -> Se3 {
    let f = &model.frames[frame];
    match f.body {
        Some(b) => data.o_m_i[b].mul(&f.placement),
        None => f.placement,
    }
}

/// `LOCAL_WORLD_ALIGNED` Jacobian (6 × nv, rows: linear, angular) of frame `frame`, written
/// into `jac` (call [`forward_kinematics`] first). Columns of joints not supporting the
/// frame are zero.
pub fn frame_jacobian(
    model: &Model,
    data: &Data,
    frame: usize,
    jac: &mut DMatrix<f64>,
) -> Result<()> {
    let n = model.nv();
    if jac.nrows() != 6 || jac.ncols() != n {
        return Err(SeaMpcError::Dimension {
            what: "jacobian columns",
            expected: n,
            got: jac.ncols(),
        });
    }
    jac.fill(0.0);
    let p = frame_placement(model, data, frame).trans;
    let mut cur = model.frames[frame].body;
    while let Some(j) = cur {
        let o = &data.o_m_i[j];
        let s = &data.s[j];
        let z_ang = o.rot * s.ang;
        let z_lin = o.rot * s.lin;
        let lin = z_lin + z_ang.cross(&(p - o.trans));
        for r in 0..3 {
            jac[(r, j)] = lin[r];
            jac[(r + 3, j)] = z_ang[r];
        }
        cur = model.bodies[j].parent;
    }
    Ok(())
}

/// Time derivative of the `LOCAL_WORLD_ALIGNED` frame Jacobian (call
/// [`forward_kinematics_vel`] first).
pub fn frame_jacobian_time_variation(
    model: &Model,
    data: &Data,
    frame: usize,
    djac: &mut DMatrix<f64>,
) -> Result<()> {
    let n = model.nv();
    if djac.nrows() != 6 || djac.ncols() != n {
        return Err(SeaMpcError::Dimension {
            what: "jacobian columns",
            expected: n,
            got: djac.ncols(),
        });
    }
    djac.fill(0.0);
    let fr = &model.frames[frame];
    let Some(b) = fr.body else { return Ok(()) };
    let p = frame_placement(model, data, frame).trans;
    let ob = &data.o_m_i[b];
    let wb = ob.rot * data.v[b].ang;
    let pdot = ob.rot * data.v[b].lin + wb.cross(&(p - ob.trans));
    let mut cur = Some(b);
    while let Some(j) = cur {
        let o = &data.o_m_i[j];
        let s = &data.s[j];
        let wj = o.rot * data.v[j].ang;
        let odot = o.rot * data.v[j].lin;
        let z_ang = o.rot * s.ang;
        let z_lin = o.rot * s.lin;
        let dz_ang = wj.cross(&z_ang);
        let dz_lin = wj.cross(&z_lin);
        let lin = dz_lin + dz_ang.cross(&(p - o.trans)) + z_ang.cross(&(pdot - odot));
        for r in 0..3 {
            djac[(r, j)] = lin[r];
            djac[(r + 3, j)] = dz_ang[r];
        }
        cur = model.bodies[j].parent;
    }
    Ok(())
}

/// `LOCAL_WORLD_ALIGNED` twist (linear velocity of the frame origin, angular velocity) of
/// frame `frame` (call [`forward_kinematics_vel`] first).
pub fn frame_velocity(model: &Model, data: &Data, frame: usize) -> Motion {
    let fr = &model.frames[frame];
    let Some(b) = fr.body else {
        return Motion::zero();
    };
    let ob = &data.o_m_i[b];
    let p = frame_placement(model, data, frame).trans;
    let w = ob.rot * data.v[b].ang;
    Motion {
        lin: ob.rot * data.v[b].lin + w.cross(&(p - ob.trans)),
        ang: w,
    }
}

fn rnea_unchecked(model: &Model, data: &mut Data, q: &[f64], v: &[f64], a: &[f64], gravity: bool) {
    fk_unchecked(model, data, q);
    rnea_no_fk(model, data, v, a, gravity);
}

/// RNEA passes assuming `data.li_m_i` is current.
fn rnea_no_fk(model: &Model, data: &mut Data, v: &[f64], a: &[f64], gravity: bool) {
    let a0 = Motion {
        lin: if gravity {
            -model.gravity
        } else {
            Vector3::zeros()
        },
        ang: Vector3::zeros(),
    };
    for (i, b) in model.bodies.iter().enumerate() {
        let x = &data.li_m_i[i];
        let (vp, ap) = match b.parent {
            Some(p) => (x.act_inv_motion(&data.v[p]), x.act_inv_motion(&data.a[p])),
            None => (Motion::zero(), x.act_inv_motion(&a0)),
        };
        let s = data.s[i];
        let vj = s * v[i];
        let vi = vp + vj;
        let ai = ap + s * a[i] + vi.cross(&vj);
        data.vx[i] = vp;
        data.ax[i] = ap;
        let iner = &b.inertia;
        let hi = iner.mul_motion(&vi);
        data.hv[i] = hi;
        data.f[i] = iner.mul_motion(&ai) + vi.cross_force(&hi);
        data.v[i] = vi;
        data.a[i] = ai;
    }
    for i in (0..model.nv()).rev() {
        data.tau[i] = data.s[i].dot(&data.f[i]);
        if let Some(p) = model.bodies[i].parent {
            let fp = data.li_m_i[i].act_force(&data.f[i]);
            data.f[p] += fp;
        }
    }
}

/// Inverse dynamics (recursive Newton–Euler): `τ = M(q) a + b(q, v) + g(q)` (eq. 2.4 with
/// no external wrench). The result is in `data.tau`.
pub fn rnea<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    a: &DVector<f64>,
) -> Result<&'a DVector<f64>> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    check_vec("v", v.as_slice(), n)?;
    check_vec("a", a.as_slice(), n)?;
    rnea_unchecked(model, data, q.as_slice(), v.as_slice(), a.as_slice(), true);
    Ok(&data.tau)
}

/// Gravity torques `g(q)`.
pub fn gravity(model: &Model, data: &mut Data, q: &DVector<f64>) -> Result<DVector<f64>> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    let z = vec![0.0; n];
    rnea_unchecked(model, data, q.as_slice(), &z, &z, true);
    Ok(data.tau.clone())
}

/// Centrifugal and Coriolis torques `b(q, v)` (gravity excluded).
pub fn coriolis(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
) -> Result<DVector<f64>> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    check_vec("v", v.as_slice(), n)?;
    let z = vec![0.0; n];
    rnea_unchecked(model, data, q.as_slice(), v.as_slice(), &z, false);
    Ok(data.tau.clone())
}

fn crba_unchecked(model: &Model, data: &mut Data, q: &[f64]) {
    fk_unchecked(model, data, q);
    let n = model.nv();
    data.mass_matrix.fill(0.0);
    for i in 0..n {
        data.ic[i] = model.bodies[i].inertia;
    }
    for i in (0..n).rev() {
        let mut f = data.ic[i].mul_motion(&data.s[i]);
        data.mass_matrix[(i, i)] = data.s[i].dot(&f);
        let mut j = i;
        while let Some(p) = model.bodies[j].parent {
            f = data.li_m_i[j].act_force(&f);
            j = p;
            let mij = data.s[j].dot(&f);
            data.mass_matrix[(i, j)] = mij;
            data.mass_matrix[(j, i)] = mij;
        }
        if let Some(p) = model.bodies[i].parent {
            let t = data.ic[i].transformed(&data.li_m_i[i]);
            data.ic[p] = data.ic[p] + t;
        }
    }
}

/// Joint-space mass matrix (composite rigid-body algorithm), full and symmetric, in
/// `data.mass_matrix`.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &DVector<f64>) -> Result<&'a DMatrix<f64>> {
    check_vec("q", q.as_slice(), model.nv())?;
    crba_unchecked(model, data, q.as_slice());
    Ok(&data.mass_matrix)
}

/// Forward dynamics (articulated-body algorithm): `q̈ = M⁻¹ (τ − b − g)`, in `data.ddq`.
pub fn aba<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'a DVector<f64>> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    check_vec("v", v.as_slice(), n)?;
    check_vec("tau", tau.as_slice(), n)?;
    aba_unchecked(model, data, q.as_slice(), v.as_slice(), tau.as_slice());
    Ok(&data.ddq)
}

fn aba_unchecked(model: &Model, data: &mut Data, q: &[f64], v: &[f64], tau: &[f64]) {
    fk_unchecked(model, data, q);
    let n = model.nv();
    for (i, b) in model.bodies.iter().enumerate() {
        let vp = match b.parent {
            Some(p) => data.li_m_i[i].act_inv_motion(&data.v[p]),
            None => Motion::zero(),
        };
        let vj = data.s[i] * v[i];
        let vi = vp + vj;
        data.v[i] = vi;
        data.c[i] = vi.cross(&vj);
        data.ia[i] = b.inertia.matrix();
        let pb = vi.cross_force(&b.inertia.mul_motion(&vi));
        data.pa[i] = Vector6::new(pb.lin.x, pb.lin.y, pb.lin.z, pb.ang.x, pb.ang.y, pb.ang.z);
    }
    for i in (0..n).rev() {
        let s6 = data.s[i].to_vec6();
        let u6 = data.ia[i] * s6;
        let d = s6.dot(&u6);
        let u = tau[i] - s6.dot(&data.pa[i]);
        data.uu[i] = u6;
        data.dd[i] = d;
        data.u[i] = u;
        if let Some(p) = model.bodies[i].parent {
            let ia = data.ia[i] - u6 * u6.transpose() / d;
            let pa = data.pa[i] + ia * data.c[i].to_vec6() + u6 * (u / d);
            let x = data.li_m_i[i].inv_motion_matrix();
            let xt = x.transpose();
            data.ia[p] += xt * ia * x;
            data.pa[p] += xt * pa;
        }
    }
    let a0 = Motion {
        lin: -model.gravity,
        ang: Vector3::zeros(),
    };
    for (i, b) in model.bodies.iter().enumerate() {
        let ap = match b.parent {
            Some(p) => data.li_m_i[i].act_inv_motion(&data.a[p]),
            None => data.li_m_i[i].act_inv_motion(&a0),
        };
        let ai = ap + data.c[i];
        let qdd = (data.u[i] - data.uu[i].dot(&ai.to_vec6())) / data.dd[i];
        data.ddq[i] = qdd;
        data.a[i] = ai + data.s[i] * qdd;
    }
}

/// Exact partial derivatives of inverse dynamics: fills `data.dtau_dq` and `data.dtau_dv`
/// (and `data.tau`); `∂τ/∂a` is the mass matrix.
pub fn rnea_derivatives(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    a: &DVector<f64>,
) -> Result<()> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    check_vec("v", v.as_slice(), n)?;
    check_vec("a", a.as_slice(), n)?;
    rnea_unchecked(model, data, q.as_slice(), v.as_slice(), a.as_slice(), true);
    rnea_tangents(model, data, v.as_slice());
    Ok(())
}

/// Tangent sweeps around the RNEA point stored in `data` (v, a, total f).
fn rnea_tangents(model: &Model, data: &mut Data, v: &[f64]) {
    let n = model.nv();
    for dir in 0..2 {
        for k in 0..n {
            for i in k..n {
                let b = &model.bodies[i];
                let x = &data.li_m_i[i];
                let s = data.s[i];
                let (dvp, dap) = match b.parent {
                    Some(p) if p >= k => {
                        (x.act_inv_motion(&data.dv[p]), x.act_inv_motion(&data.da[p]))
                    }
                    _ => (Motion::zero(), Motion::zero()),
                };
                let (vx, ax) = (data.vx[i], data.ax[i]);
                let mut dvi = dvp;
                let mut dai = dap;
                let vj = s * v[i];
                let mut dvj = Motion::zero();
                if i == k {
                    if dir == 0 {
                        dvi = dvi - s.cross(&vx);
                        dai = dai - s.cross(&ax);
                    } else {
                        dvj = s;
                    }
                }
                dvi = dvi + dvj;
                dai = dai + dvi.cross(&vj) + data.v[i].cross(&dvj);
                let iner = &b.inertia;
                let vi = data.v[i];
                data.df[i] = iner.mul_motion(&dai)
                    + dvi.cross_force(&data.hv[i])
                    + vi.cross_force(&iner.mul_motion(&dvi));
                data.dv[i] = dvi;
                data.da[i] = dai;
            }
            for i in (0..k).rev() {
                data.df[i] = Force::default();
            }
            for i in (0..n).rev() {
                let dt = data.s[i].dot(&data.df[i]);
                if dir == 0 {
                    data.dtau_dq[(i, k)] = dt;
                } else {
                    data.dtau_dv[(i, k)] = dt;
                }
                if let Some(p) = model.bodies[i].parent {
                    let mut dfp = data.li_m_i[i].act_force(&data.df[i]);
                    if dir == 0 && i == k {
                        dfp += data.li_m_i[i].act_force(&data.s[i].cross_force(&data.f[i]));
                    }
                    data.df[p] += dfp;
                }
            }
        }
    }
}

/// In-place Cholesky factorisation (lower triangle); false if not positive definite.
pub(crate) fn cholesky_in_place(m: &mut DMatrix<f64>) -> bool {
    let n = m.nrows();
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        m[(j, j)] = d;
        for i in (j + 1)..n {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s / d;
        }
    }
    true
}

/// Solve `L Lᵀ x = b` in place with the factor from [`cholesky_in_place`].
pub(crate) fn cholesky_solve(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// Exact partial derivatives of forward dynamics: fills `data.ddq`, `data.dddq_dq`,
/// `data.dddq_dv` and `data.minv` (= `∂q̈/∂τ`). Cost: one CRBA with Cholesky, two RNEA
/// passes (`q̈ = M⁻¹(τ − b − g)`), the RNEA tangent sweeps and `3n + 1` triangular solves.
pub fn aba_derivatives(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<()> {
    let z = vec![0.0; model.nv()];
    forward_dynamics_derivatives_regularized(model, data, q, v, tau, &z, 0.0)
}

/// Like [`aba_derivatives`] but for the shifted mass matrix `M + h2·diag(k)`: solves
/// `(M + h2 K) ã = τ − b − g` and fills `data.ddq = ã`, `data.dddq_dq = −Ã⁻¹ ∂RNEA/∂q`,
/// `data.dddq_dv = −Ã⁻¹ ∂RNEA/∂v` (RNEA evaluated at `a = ã`) and `data.minv = Ã⁻¹`.
/// This is what a step that is implicit in a joint spring of stiffness `k` needs
/// (`h2 = h²`); with `h2 = 0` it is exactly the forward-dynamics derivative.
pub fn forward_dynamics_derivatives_regularized(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
    k: &[f64],
    h2: f64,
) -> Result<()> {
    let n = model.nv();
    check_vec("q", q.as_slice(), n)?;
    check_vec("v", v.as_slice(), n)?;
    check_vec("tau", tau.as_slice(), n)?;
    check_vec("k", k, n)?;
    crba_unchecked(model, data, q.as_slice());
    data.chol.copy_from(&data.mass_matrix);
    for i in 0..n {
        data.chol[(i, i)] += h2 * k[i];
    }
    if !cholesky_in_place(&mut data.chol) {
        return Err(SeaMpcError::NotPositiveDefinite("mass matrix".into()));
    }
    let zeros = std::mem::take(&mut data.zeros);
    rnea_no_fk(model, data, v.as_slice(), &zeros, true);
    data.zeros = zeros;
    let mut acc = std::mem::take(&mut data.acc);
    for i in 0..n {
        acc[i] = tau[i] - data.tau[i];
    }
    cholesky_solve(&data.chol, &mut acc);
    rnea_no_fk(model, data, v.as_slice(), &acc, true);
    for i in 0..n {
        data.ddq[i] = acc[i];
    }
    data.acc = acc;
    rnea_tangents(model, data, v.as_slice());
    if n == 6 && fd_solves_fixed6(data) {
        return Ok(());
    }
    // one multi-column solve for [−∂τ/∂q, −∂τ/∂v, I]
    let nn = n * n;
    let rhs = &mut data.rhs;
    for (x, y) in rhs[..nn].iter_mut().zip(data.dtau_dq.as_slice()) {
        *x = -*y;
    }
    for (x, y) in rhs[nn..2 * nn].iter_mut().zip(data.dtau_dv.as_slice()) {
        *x = -*y;
    }
    rhs[2 * nn..].fill(0.0);
    for c in 0..n {
        rhs[2 * nn + c * n + c] = 1.0;
    }
    cholesky_solve_columns(data.chol.as_slice(), n, &mut data.lt, rhs);
    data.dddq_dq.as_mut_slice().copy_from_slice(&rhs[..nn]);
    data.dddq_dv
        .as_mut_slice()
        .copy_from_slice(&rhs[nn..2 * nn]);
    data.minv.as_mut_slice().copy_from_slice(&rhs[2 * nn..]);
    Ok(())
}

/// The solves of [`forward_dynamics_derivatives_regularized`] for 6 joints on stack
/// matrices: `Ã⁻¹ = L⁻ᵀ L⁻¹`, `∂q̈/∂(q, v) = −Ã⁻¹ ∂τ/∂(q, v)`. False (nothing written) if
/// the factor cannot be inverted.
fn fd_solves_fixed6(data: &mut Data) -> bool {
    type M6 = nalgebra::SMatrix<f64, 6, 6>;
    let c = &data.chol;
    let l = M6::from_fn(|r, k| if r >= k { c[(r, k)] } else { 0.0 });
    let Some(linv) = l.solve_lower_triangular(&M6::identity()) else {
        return false;
    };
    let minv = linv.tr_mul(&linv);
    let dq = M6::from_column_slice(data.dtau_dq.as_slice());
    let dv = M6::from_column_slice(data.dtau_dv.as_slice());
    data.dddq_dq
        .as_mut_slice()
        .copy_from_slice((-(minv * dq)).as_slice());
    data.dddq_dv
        .as_mut_slice()
        .copy_from_slice((-(minv * dv)).as_slice());
    data.minv.as_mut_slice().copy_from_slice(minv.as_slice());
    true
}

/// Solve `L Lᵀ X = B` in place for every column of `b` (column-major, `n` rows), with the
/// column-major factor `l` from [`cholesky_in_place`]. Same operations per column as
/// [`cholesky_solve`].
fn cholesky_solve_columns(l: &[f64], n: usize, lt: &mut [f64], b: &mut [f64]) {
    // row-major copy of the factor, so both substitutions read contiguous memory
    for i in 0..n {
        for k in 0..=i {
            lt[i * n + k] = l[k * n + i];
        }
    }
    for col in b.chunks_exact_mut(n) {
        for i in 0..n {
            let row = &lt[i * n..i * n + i + 1];
            let (done, rest) = col.split_at_mut(i);
            let mut s = rest[0];
            for (a, x) in row.iter().zip(done.iter()) {
                s -= a * x;
            }
            rest[0] = s / row[i];
        }
        for i in (0..n).rev() {
            let lc = &l[i * n..(i + 1) * n];
            let (head, tail) = col.split_at_mut(i + 1);
            let mut s = head[i];
            for (a, x) in lc[i + 1..].iter().zip(tail.iter()) {
                s -= a * x;
            }
            head[i] = s / lc[i];
        }
    }
}

/// Gravitational potential energy `−Σ m_i gᵀ c_i` of the moving bodies (zero at the world
/// origin height).
pub fn potential_energy(model: &Model, data: &mut Data, q: &DVector<f64>) -> Result<f64> {
    forward_kinematics(model, data, q)?;
    let mut e = 0.0;
    for (i, b) in model.bodies.iter().enumerate() {
        let c = data.o_m_i[i].act_point(&b.inertia.com());
        e -= b.inertia.mass * model.gravity.dot(&c);
    }
    Ok(e)
}
