//! Port adapters: the capabilities one crate declares and another owns, wired together here
//! (the only place where the library crates meet, see DESIGN.md "Dependency rule").
//!
//! - [`IcpAlign`]: icp-slam's ICP as pcseg's [`pcseg::registration::Align`] port;
//! - [`ReorientGraspCheck`], [`HeapReach`]: grasp2jaw's gripper collision test and
//!   heap-model's IK as reorient's [`reorient::GraspCheck`] and [`reorient::Reach`] ports,
//!   with the TCP-frame conventions converted ([`t_reorient_tcp`]);
//! - [`ReplanGraspGenerator`]: grasp2jaw's pick-and-place planner asked again at a settled
//!   intermediate pose, as reorient's [`reorient::GraspGenerator`] port;
//! - mesh conversions between mission-sim, pcseg and grasp2jaw types.

use std::cell::{Cell, RefCell};

use icp_slam::{IcpConfig, IcpResult, Target, register};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Result, SimError};
use crate::heap_motion::HeapRig;
use crate::mesh::Mesh;

/// icp-slam point-to-plane ICP behind pcseg's `Align` port.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpAlign {
    /// ICP parameters.
    pub config: IcpConfig,
    /// Neighbours for the target normals.
    pub normal_k: usize,
}

impl Default for IcpAlign {
    fn default() -> Self {
        IcpAlign {
            config: IcpConfig {
                max_correspondence_distance: 0.3,
                min_correspondence_distance: 0.05,
                ..IcpConfig::default()
            },
            normal_k: 10,
        }
    }
}

impl IcpAlign {
    /// Registers `source` onto `target` from `initial` (`t_target_source`).
    ///
    /// # Errors
    /// Empty or non-finite clouds, too few points (icp-slam's typed error, as text).
    pub fn refine(
        &self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> Result<IcpResult> {
        let t = Target::new(target.to_vec(), self.normal_k)
            .map_err(|e| SimError::param("icp target", e.to_string()))?;
        register(source, &t, initial, &self.config)
            .map_err(|e| SimError::param("icp source", e.to_string()))
    }
}

impl pcseg::registration::Align for IcpAlign {
    fn align(
        &self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> pcseg::registration::AlignResult {
        match self.refine(source, target, initial) {
            Ok(r) => pcseg::registration::AlignResult {
                converged: r.converged(),
                transform: r.transform,
            },
            Err(_) => pcseg::registration::AlignResult {
                transform: *initial,
                converged: false,
            },
        }
    }
}

/// A mission-sim mesh as a pcseg mesh.
pub fn to_pcseg_mesh(m: &Mesh) -> pcseg::Mesh {
    pcseg::Mesh {
        vertices: m.vertices.clone(),
        triangles: m.triangles.clone(),
    }
}

/// A pcseg mesh as a mission-sim mesh (validated).
///
/// # Errors
/// Empty or out-of-range meshes.
pub fn from_pcseg_mesh(m: &pcseg::Mesh) -> Result<Mesh> {
    Mesh::new(m.vertices.clone(), m.triangles.clone())
}

/// Pose of grasp2jaw's / heap-model's TCP frame (approach −x, closing y, hinge z, TCP half a
/// metre in front of the palm) in reorient's TCP frame (approach z, closing x, hinge y, TCP on
/// the palm face): `t_reo_g2j`.
pub fn t_reorient_tcp() -> Isometry3<f64> {
    // columns: g2j axes expressed in the reorient frame
    // g2j x = −reo z, g2j y = reo x, g2j z = −reo y
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        -Vector3::z(),
        Vector3::x(),
        -Vector3::y(),
    ]));
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// reorient's `GraspCheck` port from grasp2jaw's gripper model: the desired grasp is
/// collision-free if no scene point (other than the object's own) and no ground point lies
/// inside the gripper's prisms at the grasp pose; reach through [`HeapReach`] if given.
pub struct ReorientGraspCheck<'a> {
    /// The gripper the grasp planner uses.
    pub gripper: &'a grasp2jaw::Gripper,
    /// Scene points around the flipping zone (world frame), object excluded.
    pub scene: &'a [Point3<f64>],
    /// Ground height of the flipping zone (world z): a grid of ground points is added.
    pub ground_z: f64,
    /// Optional reach port.
    pub reach: Option<&'a HeapReach>,
}

impl reorient::GraspCheck for ReorientGraspCheck<'_> {
    fn check(
        &self,
        _object: &reorient::ObjectModel,
        t_world_object: &Isometry3<f64>,
        grasp: &reorient::Grasp,
    ) -> reorient::Verdict {
        let t_world_tcp = t_world_object * grasp.t_object_tcp * t_reorient_tcp();
        let theta = self
            .gripper
            .opening_angle_for_aperture(self.gripper.max_aperture() * 0.9);
        // ground points under the gripper
        let c = t_world_tcp.translation.vector;
        let mut pts: Vec<Point3<f64>> = self.scene.to_vec();
        let step = 0.1;
        for i in -15..=15 {
            for j in -15..=15 {
                pts.push(Point3::new(
                    c.x + i as f64 * step,
                    c.y + j as f64 * step,
                    self.ground_z - 0.02,
                ));
            }
        }
        if grasp2jaw::pose_collides(self.gripper, &pts, &t_world_tcp, theta) {
            return reorient::Verdict::Collides;
        }
        if let Some(r) = self.reach
            && !reorient::Reach::reachable(r, &(t_world_tcp * t_reorient_tcp().inverse()), 0.0)
        {
            return reorient::Verdict::Unreachable;
        }
        reorient::Verdict::Feasible
    }
}

/// reorient's `Reach` port from heap-model's IK (the pose given in reorient's TCP convention).
pub struct HeapReach {
    rig: RefCell<HeapRig>,
}

impl HeapReach {
    /// Wraps a rig (its joints are the IK warm start).
    pub fn new(rig: HeapRig) -> Self {
        HeapReach {
            rig: RefCell::new(rig),
        }
    }
}

impl reorient::Reach for HeapReach {
    fn reachable(&self, t_world_tcp: &Isometry3<f64>, _opening: f64) -> bool {
        let t = t_world_tcp * t_reorient_tcp();
        self.rig.borrow_mut().reachable(&t)
    }
}

/// reorient's [`reorient::GraspGenerator`] port from grasp2jaw (§5.3.3: the settled stone
/// is handed back to the placement grasp planner): at the settled pose it asks
/// [`grasp2jaw::plan_grasps`] for grasps that work both for the pick from the flipping zone
/// (the zone's scene points and its ground plane) and at the placement site, keeps those
/// whose pick, pre-grasp and place TCP poses heap-model's IK reaches (through
/// [`HeapReach`], if given), and returns them in reorient's TCP convention, best first.
///
/// A grasp plan costs about as much as the mission's own (hundreds of samples), so the
/// generator answers at most `max_calls` times (later calls return no grasp) and counts
/// its calls and the grasps it returned ([`ReplanGraspGenerator::calls`],
/// [`ReplanGraspGenerator::returned`]).
pub struct ReplanGraspGenerator<'a> {
    /// The gripper of the grasp planner.
    pub gripper: &'a grasp2jaw::Gripper,
    /// The grasp planner's parameters.
    pub params: grasp2jaw::PlannerParams,
    /// The grasp planner's model of the stone (same model frame as reorient's).
    pub object: &'a grasp2jaw::ObjectModel,
    /// Scene points around the flipping zone (world frame), the stone itself excluded.
    pub zone_scene: &'a [Point3<f64>],
    /// Ground of the flipping zone.
    pub zone_ground: grasp2jaw::Plane,
    /// The placement site (map, placed models, ground, target pose of the stone).
    pub place: grasp2jaw::SiteInputs<'a>,
    /// Optional reach port (heap-model IK).
    pub reach: Option<&'a HeapReach>,
    /// Most grasps returned per call.
    pub max_grasps: usize,
    /// Most grasp plans over the generator's life.
    pub max_calls: usize,
    calls: Cell<usize>,
    returned: Cell<usize>,
}

impl<'a> ReplanGraspGenerator<'a> {
    /// A generator with the budget `max_calls` plans of at most `max_grasps` grasps each.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        gripper: &'a grasp2jaw::Gripper,
        params: grasp2jaw::PlannerParams,
        object: &'a grasp2jaw::ObjectModel,
        zone_scene: &'a [Point3<f64>],
        zone_ground: grasp2jaw::Plane,
        place: grasp2jaw::SiteInputs<'a>,
        reach: Option<&'a HeapReach>,
        max_grasps: usize,
        max_calls: usize,
    ) -> Self {
        ReplanGraspGenerator {
            gripper,
            params,
            object,
            zone_scene,
            zone_ground,
            place,
            reach,
            max_grasps,
            max_calls,
            calls: Cell::new(0),
            returned: Cell::new(0),
        }
    }

    /// Grasp plans made so far.
    pub fn calls(&self) -> usize {
        self.calls.get()
    }

    /// Grasps returned so far (over all calls).
    pub fn returned(&self) -> usize {
        self.returned.get()
    }

    fn reaches(&self, t_world_tcp_g2j: &Isometry3<f64>) -> bool {
        self.reach.is_none_or(|r| {
            reorient::Reach::reachable(r, &(t_world_tcp_g2j * t_reorient_tcp().inverse()), 0.0)
        })
    }
}

impl reorient::GraspGenerator for ReplanGraspGenerator<'_> {
    fn generate(
        &self,
        _object: &reorient::ObjectModel,
        t_world_object: &Isometry3<f64>,
    ) -> Vec<reorient::Grasp> {
        if self.calls.get() >= self.max_calls || self.max_grasps == 0 {
            return Vec::new();
        }
        self.calls.set(self.calls.get() + 1);
        let pick = grasp2jaw::SiteInputs {
            map: self.zone_scene,
            models: &[],
            ground: Some(self.zone_ground),
            t_map_object: *t_world_object,
        };
        let Ok(plan) = grasp2jaw::plan_grasps(
            self.gripper,
            &self.params,
            &grasp2jaw::PlanRequest {
                object: self.object,
                pick,
                place: self.place,
            },
        ) else {
            return Vec::new();
        };
        let t_object_world = t_world_object.inverse();
        let out: Vec<reorient::Grasp> = plan
            .grasps
            .iter()
            .filter(|g| {
                let pre = g.t_map_tcp_pick * Translation3::new(g.travel + 0.3, 0.0, 0.0);
                let pre_place = g.t_map_tcp_place * Translation3::new(0.5, 0.0, 0.0);
                self.reaches(&g.t_map_tcp_pick)
                    && self.reaches(&pre)
                    && self.reaches(&g.t_map_tcp_place)
                    && self.reaches(&pre_place)
            })
            .take(self.max_grasps)
            .map(|g| reorient::Grasp {
                t_object_tcp: t_object_world * g.t_map_tcp_pick * t_reorient_tcp().inverse(),
                opening: g.opening_angle,
            })
            .collect();
        self.returned.set(self.returned.get() + out.len());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcseg::registration::Align;

    #[test]
    fn icp_port_recovers_a_small_offset() {
        // a room corner, well constrained
        let mut pts = Vec::new();
        for i in 0..25 {
            for j in 0..25 {
                let (a, b) = (i as f64 * 0.06, j as f64 * 0.06);
                pts.push(Point3::new(a, b, 0.0));
                pts.push(Point3::new(a, 0.0, b));
                pts.push(Point3::new(0.0, a, b));
            }
        }
        let truth = Isometry3::new(
            Vector3::new(0.04, -0.03, 0.02),
            Vector3::new(0.0, 0.0, 0.03),
        );
        let src: Vec<_> = pts.iter().map(|p| truth.inverse() * p).collect();
        let r = IcpAlign::default().align(&src, &pts, &Isometry3::identity());
        assert!(r.converged);
        assert!((r.transform.translation.vector - truth.translation.vector).norm() < 5e-3);
        // bad input: no points → not converged, initial returned
        let r = IcpAlign::default().align(&[], &pts, &Isometry3::identity());
        assert!(!r.converged);
    }

    #[test]
    fn tcp_conventions_agree_on_the_approach() {
        let t = t_reorient_tcp();
        // reorient approach (z) is grasp2jaw's −x
        let a = t.rotation * -Vector3::x();
        assert!((a - Vector3::z()).norm() < 1e-12);
        // closing: grasp2jaw y is reorient x
        assert!((t.rotation * Vector3::y() - Vector3::x()).norm() < 1e-12);
    }
}
