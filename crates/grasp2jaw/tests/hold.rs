//! The planner's holding check with the jaw-face model and `hold_required`.

use grasp2jaw::hold::{drive_hold_capacity, jaw_face_contacts};
use grasp2jaw::object::sphere_mesh;
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, Vector3};

fn ground() -> Plane {
    Plane::new(Vector3::z(), Point3::origin()).unwrap()
}

fn site(pose: Isometry3<f64>) -> SiteInputs<'static> {
    SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground()),
        t_map_object: pose,
    }
}

fn params() -> PlannerParams {
    PlannerParams {
        num_samples: 300,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    }
}

fn sphere(mass: Option<f64>) -> ObjectModel {
    let (v, f) = sphere_mesh(0.5, 16);
    let o = ObjectModel::new(v, f, 0.05, 3).unwrap();
    match mass {
        Some(m) => o.with_mass(m).unwrap(),
        None => o,
    }
}

fn request(obj: &ObjectModel) -> PlanRequest<'_> {
    PlanRequest {
        object: obj,
        pick: site(Isometry3::translation(0.0, 0.0, 0.5)),
        place: site(Isometry3::translation(5.0, 0.0, 0.5)),
    }
}

#[test]
fn jaw_face_capacities_are_the_documented_lp_and_order_the_ranks() {
    let g = Gripper::heap();
    let obj = sphere(None);
    let p = PlannerParams {
        hold_jaw_faces: true,
        ..params()
    };
    let plan = plan_grasps(&g, &p, &request(&obj)).unwrap();
    assert!(plan.no_grasp.is_none(), "{:?}", plan.stats);
    let n = plan.stats.hold_checked;
    assert!(n > 0);
    let model = FrictionModel {
        mu: g.params().friction,
        torsional_length: g.params().torsional_friction_length,
        cone_edges: p.cone_edges,
    };
    // Pick and place differ by a translation only: one gravity direction.
    let centroid = Isometry3::translation(5.0, 0.0, 0.5) * obj.centroid();
    let need = p.hold_safety * plan.stats.weight;
    let mut seen_fail = false;
    for gr in &plan.grasps[..n] {
        // The planned angle plus the margin, but not beyond the opening.
        let th = gr.opening_angle;
        let angles = gr
            .contact_angles
            .map(|phi| (phi + p.hold_angle_margin).min(th.max(phi)));
        let c = jaw_face_contacts(&g, &gr.t_map_tcp_place, &gr.contacts_place, angles).unwrap();
        let k = drive_hold_capacity(
            &g,
            &gr.t_map_tcp_place,
            &c,
            &centroid,
            obj.char_length(),
            &model,
            &[-Vector3::z()],
        )
        .unwrap();
        assert!(
            (k - gr.hold_capacity).abs() <= 1e-6 * k.max(1.0),
            "{k} vs {}",
            gr.hold_capacity
        );
        // Predicted holds first, then the predicted failures.
        if gr.hold_capacity < need {
            seen_fail = true;
        } else {
            assert!(!seen_fail, "a holding rank after a failing one");
        }
    }
    // The margin only tilts the faces further open: never more capacity
    // than the same faces at the planned angles.
    for gr in &plan.grasps[..n.min(10)] {
        let c0 = jaw_face_contacts(
            &g,
            &gr.t_map_tcp_place,
            &gr.contacts_place,
            gr.contact_angles,
        )
        .unwrap();
        let k0 = drive_hold_capacity(
            &g,
            &gr.t_map_tcp_place,
            &c0,
            &centroid,
            obj.char_length(),
            &model,
            &[-Vector3::z()],
        )
        .unwrap();
        assert!(
            gr.hold_capacity <= k0 * (1.0 + 1e-6) + 1e-6,
            "{} > {k0}",
            gr.hold_capacity
        );
    }
}

#[test]
fn too_heavy_object_gives_none_holds_only_when_required() {
    let g = Gripper::heap();
    // 10 000 t: no grasp of the 120 kN·m drive can hold it.
    let obj = sphere(Some(1e7));
    let p = PlannerParams {
        hold_jaw_faces: true,
        ..params()
    };
    let plan = plan_grasps(&g, &p, &request(&obj)).unwrap();
    assert!(plan.no_grasp.is_none());
    assert!(!plan.grasps.is_empty());
    assert_eq!(plan.stats.hold_failed, plan.stats.hold_checked);
    assert!(plan.grasps[0].hold_capacity < plan.stats.weight);
    let req = PlannerParams {
        hold_required: true,
        ..p.clone()
    };
    let plan = plan_grasps(&g, &req, &request(&obj)).unwrap();
    assert_eq!(plan.no_grasp, Some(NoGraspReason::NoneHolds));
    assert!(plan.grasps.is_empty());
    // A light object still gets grasps with `hold_required`.
    let light = sphere(Some(100.0));
    let plan = plan_grasps(&g, &req, &request(&light)).unwrap();
    assert!(plan.no_grasp.is_none(), "{:?}", plan.stats);
    assert!(plan.stats.hold_failed < plan.stats.hold_checked);
}

#[test]
fn bad_hold_angle_margin_is_an_error() {
    let g = Gripper::heap();
    let obj = sphere(None);
    for m in [f64::NAN, 0.6, -1.0] {
        let p = PlannerParams {
            hold_jaw_faces: true,
            hold_angle_margin: m,
            ..params()
        };
        assert!(plan_grasps(&g, &p, &request(&obj)).is_err(), "{m}");
    }
}

/// Capacities of the checked ranks (the part of a plan the holding model
/// decides).
fn capacities(plan: &GraspPlan) -> Vec<u64> {
    plan.grasps[..plan.stats.hold_checked]
        .iter()
        .map(|g| g.hold_capacity.to_bits())
        .collect()
}

#[test]
fn mass_switch_uses_the_face_model_only_for_heavy_objects() {
    let g = Gripper::heap();
    let plain = PlannerParams {
        hold_faces_min_mass: None,
        ..params()
    };
    let faces = PlannerParams {
        hold_jaw_faces: true,
        hold_at_opening: true,
        ..plain.clone()
    };
    let switch = PlannerParams {
        hold_faces_min_mass: Some(1000.0),
        ..plain.clone()
    };
    // 999 kg: below the switch, the default model; 1000 kg: at it, the
    // face model at the opening angle.
    let light = sphere(Some(999.0));
    let heavy = sphere(Some(1000.0));
    let plan = |p: &PlannerParams, o: &ObjectModel| plan_grasps(&g, p, &request(o)).unwrap();
    let l_switch = plan(&switch, &light);
    let l_default = plan(&plain, &light);
    let l_faces = plan(&faces, &light);
    assert_eq!(capacities(&l_switch), capacities(&l_default));
    assert_ne!(capacities(&l_switch), capacities(&l_faces));
    let h_switch = plan(&switch, &heavy);
    let h_faces = plan(&faces, &heavy);
    assert_eq!(capacities(&h_switch), capacities(&h_faces));
    assert_ne!(capacities(&h_switch), capacities(&plan(&plain, &heavy)));
    // Bad switch masses are errors.
    for m in [0.0, -5.0, f64::NAN] {
        let p = PlannerParams {
            hold_faces_min_mass: Some(m),
            ..params()
        };
        assert!(plan_grasps(&g, &p, &request(&light)).is_err(), "{m}");
    }
}
