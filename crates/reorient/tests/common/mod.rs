//! Test adapters shared by the integration tests.

use nalgebra::Isometry3;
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
