//! The one place where nalgebra (public API) meets glam (rapier/parry internals).

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Pose, Rotation, Vector};

/// nalgebra vector → glam vector.
pub(crate) fn vec_to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// nalgebra point → glam vector.
pub(crate) fn pt_to_glam(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// glam vector → nalgebra vector.
pub(crate) fn vec_from_glam(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra point.
pub(crate) fn pt_from_glam(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// nalgebra isometry → glam pose.
pub(crate) fn iso_to_glam(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    Pose::from_parts(
        vec_to_glam(&t.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// glam pose → nalgebra isometry.
pub(crate) fn iso_from_glam(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::from(vec_from_glam(p.translation)),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let t = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, -0.2, 1.1));
        let back = iso_from_glam(&iso_to_glam(&t));
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-12);
        let p = Point3::new(0.1, 0.2, 0.3);
        let a = t * p;
        let b = pt_from_glam(iso_to_glam(&t).transform_point(pt_to_glam(&p)));
        assert!((a - b).norm() < 1e-12);
    }
}
