//! Test adapters shared by the integration tests.

use nalgebra::{Isometry3, Vector3};
use reorient::*;

/// A polyhedral ground check of the crate's own gripper (test adapter for the port):
/// feasible when the gripper clears the ground plane z = 0 by more than 1 cm and touches
/// the object.
pub fn ground_check(
    g: &GripperGeometry,
) -> impl Fn(&ObjectModel, &Isometry3<f64>, &Grasp) -> Verdict {
    let g = g.clone();
    move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
        let ground = Plane::horizontal(0.0).transformed(&tw.inverse());
        let (clear, obj) = gripper_clearance(&g, gr.opening, &gr.t_object_tcp, o, &[ground]);
        if clear > 0.01 && obj.is_some() {
            Verdict::Feasible
        } else {
            Verdict::Collides
        }
    }
}

/// A 1.0 m × 0.7 m × 0.6 m gneiss box resting flat at (5, 1), the HEAP-like gripper, and a
/// desired grasp approaching along the box's +z: the box must rest upside down (a 180°
/// turn) before that grasp is free of the ground.
pub fn half_turn_box() -> (ObjectModel, Isometry3<f64>, GripperGeometry, Grasp) {
    let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.35, 0.3));
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let t0 = Isometry3::new(Vector3::new(5.0, 1.0, 0.3), Vector3::zeros());
    let desired = Grasp {
        t_object_tcp: Isometry3::translation(0.0, 0.0, -1.1),
        opening: 0.5,
    };
    (m, t0, GripperGeometry::heap_like(), desired)
}
