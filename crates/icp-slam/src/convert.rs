//! nalgebra ↔ glam (parry3d-f64) conversions, the only place they happen.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};

/// nalgebra isometry to a parry pose.
pub fn to_pose(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let v = t.translation.vector;
    Pose::from_parts(
        Vector::new(v.x, v.y, v.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// nalgebra vector to glam.
pub fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// nalgebra point to glam.
pub fn to_glam_point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}
