//! Minimal SE(3) Lie-group helpers (tangent vectors ordered `[translation; rotation]`).

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// Skew-symmetric matrix `[v]x` so that `[v]x w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn v_matrix(phi: &Vector3<f64>) -> Matrix3<f64> {
    let th = phi.norm();
    let k = skew(phi);
    if th < 1e-8 {
        Matrix3::identity() + 0.5 * k + k * k / 6.0
    } else {
        let th2 = th * th;
        Matrix3::identity() + (1.0 - th.cos()) / th2 * k + (th - th.sin()) / (th2 * th) * k * k
    }
}

/// Exponential map: tangent `[rho; phi]` to an isometry.
pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let phi = xi.fixed_rows::<3>(3).into_owned();
    let r = UnitQuaternion::from_scaled_axis(phi);
    Isometry3::from_parts(Translation3::from(v_matrix(&phi) * rho), r)
}

/// Logarithm map: isometry to tangent `[rho; phi]`.
pub fn log(t: &Isometry3<f64>) -> Vector6<f64> {
    let phi = t.rotation.scaled_axis();
    let th = phi.norm();
    let k = skew(&phi);
    let v_inv = if th < 1e-8 {
        Matrix3::identity() - 0.5 * k + k * k / 12.0
    } else {
        let half = 0.5 * th;
        Matrix3::identity() - 0.5 * k + (1.0 - half * half.cos() / half.sin()) / (th * th) * k * k
    };
    let rho = v_inv * t.translation.vector;
    let mut out = Vector6::zeros();
    out.fixed_rows_mut::<3>(0).copy_from(&rho);
    out.fixed_rows_mut::<3>(3).copy_from(&phi);
    out
}

/// Adjoint of `t` acting on `[rho; phi]` tangents: `t * exp(xi) * t⁻¹ = exp(Ad(t) xi)`.
pub fn adjoint(t: &Isometry3<f64>) -> Matrix6<f64> {
    let r = t.rotation.to_rotation_matrix().into_inner();
    let tx = skew(&t.translation.vector);
    let mut a = Matrix6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(tx * r));
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    a
}

/// Small adjoint `ad(xi)` of a tangent `[rho; phi]`.
pub fn ad(xi: &Vector6<f64>) -> Matrix6<f64> {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let phi = xi.fixed_rows::<3>(3).into_owned();
    let mut a = Matrix6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
    a.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&rho));
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&skew(&phi));
    a
}

/// The same pose with its rotation quaternion rescaled to unit norm.
///
/// nalgebra's `UnitQuaternion` products and inverses do not renormalise, and an
/// `Isometry3` inverse uses the conjugate, so a quaternion whose norm is `1 + ε` gives
/// `a⁻¹ · b` a norm error of `2ε` and `a · (a⁻¹ · b)` one of `3ε`. A mapper that composes
/// its ICP results with its graph poses node after node therefore grows round-off
/// geometrically (×3 per node) until rotated points are visibly scaled (1.5 % after 20
/// nodes in swing_sequence). Every pose this crate stores or iterates on passes through
/// this function.
///
/// ```
/// use icp_slam::se3::renormalize;
/// use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
/// let q = UnitQuaternion::new_unchecked(Quaternion::new(1.01, 0.0, 0.0, 0.0));
/// let t = renormalize(&Isometry3::from_parts(Translation3::new(1.0, 2.0, 3.0), q));
/// assert!((t.rotation.norm() - 1.0).abs() < 1e-15);
/// assert_eq!(t.translation.vector.x, 1.0);
/// ```
pub fn renormalize(t: &Isometry3<f64>) -> Isometry3<f64> {
    let mut out = *t;
    out.rotation.renormalize();
    out
}

/// Translation error (m) and rotation error (rad) between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_roundtrip_and_adjoint() {
        let xi = Vector6::new(0.3, -0.2, 1.1, 0.4, -0.7, 0.2);
        let t = exp(&xi);
        assert!((log(&t) - xi).norm() < 1e-10);
        let a = exp(&Vector6::new(1.0, 2.0, -0.5, 0.1, 0.2, -0.3));
        let lhs = a * exp(&xi) * a.inverse();
        let rhs = exp(&(adjoint(&a) * xi));
        let (dt, dr) = pose_error(&lhs, &rhs);
        assert!(dt < 1e-10 && dr < 1e-10);
        let small = Vector6::new(1e-10, 0.0, 0.0, 1e-10, 0.0, 0.0);
        assert!((log(&exp(&small)) - small).norm() < 1e-15);
    }
}
