//! Ports: capabilities this crate needs but does not own. The mission supplies adapters
//! (grasp collision checking from grasp2jaw, reach from heap-model); closures work too.

use nalgebra::Isometry3;

use crate::model::{Grasp, ObjectModel};

/// Outcome of checking a grasp on an object at a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Verdict {
    /// Collision-free and reachable.
    Feasible,
    /// The gripper would collide with the scene or penetrate the object.
    Collides,
    /// The gripper pose cannot be reached by the arm.
    Unreachable,
}

/// "Is this desired grasp collision-free and reachable on the object at this pose?"
pub trait GraspCheck {
    /// Checks `grasp` (object frame) with the object at `t_world_object`.
    fn check(
        &self,
        object: &ObjectModel,
        t_world_object: &Isometry3<f64>,
        grasp: &Grasp,
    ) -> Verdict;
}

impl<F> GraspCheck for F
where
    F: Fn(&ObjectModel, &Isometry3<f64>, &Grasp) -> Verdict,
{
    fn check(
        &self,
        object: &ObjectModel,
        t_world_object: &Isometry3<f64>,
        grasp: &Grasp,
    ) -> Verdict {
        self(object, t_world_object, grasp)
    }
}

/// "Is this gripper pose reachable?" (`t_world_tcp`, jaw opening in rad).
pub trait Reach {
    /// True if the arm can put its TCP at `t_world_tcp` with the given opening.
    fn reachable(&self, t_world_tcp: &Isometry3<f64>, opening: f64) -> bool;
}

impl<F> Reach for F
where
    F: Fn(&Isometry3<f64>, f64) -> bool,
{
    fn reachable(&self, t_world_tcp: &Isometry3<f64>, opening: f64) -> bool {
        self(t_world_tcp, opening)
    }
}

/// "Which placement grasps work on the object resting at this pose?" — the placement grasp
/// planner, asked again once the object has settled at an intermediate pose (dissertation
/// §5.3.3: the settled object is handed back to the placement grasp planner).
///
/// Given the settled pose `t_world_object`, an implementation returns the grasps (object
/// frame) that are feasible BOTH for picking the object from that pose and at the placement
/// pose it knows about, best first; an empty list means "none". The reorientation planner
/// asks it only when none of the caller's desired grasps is feasible at a settled pose
/// (and at the final pose of a flip), and records which grasp it took
/// ([`crate::plan::GraspSource`]). Closures implement it.
pub trait GraspGenerator {
    /// Placement grasps feasible at the settled pose `t_world_object` and at the
    /// placement pose, ranked best first.
    fn generate(&self, object: &ObjectModel, t_world_object: &Isometry3<f64>) -> Vec<Grasp>;
}

impl<F> GraspGenerator for F
where
    F: Fn(&ObjectModel, &Isometry3<f64>) -> Vec<Grasp>,
{
    fn generate(&self, object: &ObjectModel, t_world_object: &Isometry3<f64>) -> Vec<Grasp> {
        self(object, t_world_object)
    }
}
