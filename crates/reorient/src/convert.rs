//! The one place where nalgebra (public API) meets glam (parry / rapier internals).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};

/// nalgebra point → glam vector.
pub(crate) fn p2g(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// nalgebra vector → glam vector.
pub(crate) fn v2g(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra vector.
pub(crate) fn g2v(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra point.
pub(crate) fn g2p(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// nalgebra isometry → glam pose.
pub(crate) fn iso2g(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let rot = Rotation::from_xyzw(q.i, q.j, q.k, q.w);
    Pose::from_parts(v2g(&t.translation.vector), rot)
}

/// glam pose → nalgebra isometry.
pub(crate) fn g2iso(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z));
    Isometry3::from_parts(Translation3::from(g2v(p.translation)), q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let t = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, -0.2, 1.1));
        let back = g2iso(&iso2g(&t));
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-12);
        let p = Point3::new(0.2, 0.4, -0.9);
        let a = t * p;
        let b = g2p(iso2g(&t).transform_point(p2g(&p)));
        assert!((a - b).norm() < 1e-12);
    }
}
