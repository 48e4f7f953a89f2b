//! nalgebra ↔ glam conversions for the rapier closing simulation (the only
//! place in this crate that touches glam types).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Pose, Rotation, Vector};

/// A nalgebra point as a glam vector.
pub(crate) fn p2g(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// A nalgebra vector as a glam vector.
pub(crate) fn v2g(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// A glam vector as a nalgebra point.
pub(crate) fn g2p(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// A nalgebra isometry as a rapier pose.
pub(crate) fn iso2g(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let v = t.translation.vector;
    Pose::from_parts(
        Vector::new(v.x, v.y, v.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// A rapier pose as a nalgebra isometry.
pub(crate) fn g2iso(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z));
    let t = p.translation;
    Isometry3::from_parts(Translation3::new(t.x, t.y, t.z), q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let t = Isometry3::new(Vector3::new(0.1, -2.0, 3.5), Vector3::new(0.3, -0.2, 1.1));
        let back = g2iso(&iso2g(&t));
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-9);
        let p = Point3::new(1.0, 2.0, -3.0);
        assert_eq!(g2p(p2g(&p)), p);
        assert_eq!(g2p(v2g(&p.coords)), p);
    }
}
