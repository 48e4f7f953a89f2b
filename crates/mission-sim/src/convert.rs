//! The one place where nalgebra (public API) meets glam (parry3d-f64 / rapier3d-f64).

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose, Vector};

/// nalgebra point → glam vector.
#[inline]
pub fn p2g(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// nalgebra vector → glam vector.
#[inline]
pub fn v2g(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra point.
#[inline]
pub fn g2p(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra vector.
#[inline]
pub fn g2v(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// nalgebra isometry → glam pose.
#[inline]
pub fn iso2g(iso: &Isometry3<f64>) -> Pose {
    Pose::from(*iso)
}

/// glam pose → nalgebra isometry.
#[inline]
pub fn g2iso(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from(*pose)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn pose_round_trip() {
        let iso = Isometry3::from_parts(
            Vector3::new(1.0, -2.0, 3.5).into(),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let back = g2iso(&iso2g(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        // the glam pose must act on points like the nalgebra one
        let p = Point3::new(0.4, 0.5, -0.6);
        let a = iso * p;
        let b = g2p(iso2g(&iso) * p2g(&p));
        assert!((a - b).norm() < 1e-12);
    }
}
