//! End-to-end planner tests on synthetic scenes.

use grasp2jaw::object::{box_mesh, sphere_mesh};
use grasp2jaw::synthetic::{cluttered_site, min_z, stone_mesh};
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

fn ground() -> Plane {
    Plane::new(Vector3::z(), Point3::origin()).unwrap()
}

fn params(n: usize) -> PlannerParams {
    PlannerParams {
        num_samples: n,
        cloud: CloudParams {
            voxel_size: 0.05,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    }
}

fn site<'a>(
    map: &'a [Point3<f64>],
    models: &'a [Vec<Point3<f64>>],
    pose: Isometry3<f64>,
) -> SiteInputs<'a> {
    SiteInputs {
        map,
        models,
        ground: Some(ground()),
        t_map_object: pose,
    }
}

fn check_feasible(
    g: &Gripper,
    obj: &ObjectModel,
    req: &PlanRequest<'_>,
    plan: &GraspPlan,
    p: &PlannerParams,
) {
    let place = build_planning_cloud(obj, &req.place, g.max_aperture(), &p.cloud).unwrap();
    let pick_pts =
        grasp2jaw::plan::pick_site_points(obj, &req.pick, g.max_aperture(), &p.cloud).unwrap();
    let pick_grid = PointGrid::new(&pick_pts, 0.2);
    let target_grid = PointGrid::new(&place.target_points, 0.2);
    for gr in &plan.grasps {
        assert!(!pose_collides(
            g,
            &place.env_points,
            &gr.t_map_tcp_place,
            gr.opening_angle
        ));
        assert!(!pose_collides(
            g,
            &place.target_points,
            &gr.t_map_tcp_place,
            gr.opening_angle
        ));
        assert!(!pose_collides(
            g,
            &pick_pts,
            &gr.t_map_tcp_pick,
            gr.opening_angle
        ));
        assert!(stroke_is_free(
            g,
            &pick_grid,
            &gr.t_map_tcp_pick,
            gr.opening_angle,
            gr.travel
        ));
        for c in &gr.contacts_place {
            assert!(
                target_grid.any_within(&c.point, 2.0 * p.cloud.voxel_size),
                "contact off target"
            );
        }
        let w = grasp2jaw::force_closure::primitive_wrenches(
            &gr.contacts_place,
            &place.centroid,
            obj.char_length(),
            &FrictionModel {
                mu: g.params().friction,
                torsional_length: g.params().torsional_friction_length,
                cone_edges: p.cone_edges,
            },
        )
        .unwrap();
        assert!(
            grasp2jaw::force_closure::force_closure_lp(&w)
                .unwrap()
                .force_closure
        );
    }
}

/// A 0.5 m sphere mesh as the object model (5 cm sampling).
fn sphere_object() -> ObjectModel {
    let (v, f) = sphere_mesh(0.5, 16);
    ObjectModel::new(v, f, 0.05, 3).unwrap()
}

/// `obj` resting on open ground (empty map) at the origin, placed 5 m along x.
fn open_ground_request(obj: &ObjectModel) -> PlanRequest<'_> {
    PlanRequest {
        object: obj,
        pick: site(&[], &[], Isometry3::translation(0.0, 0.0, 0.5)),
        place: site(&[], &[], Isometry3::translation(5.0, 0.0, 0.5)),
    }
}

#[test]
fn sphere_on_open_ground_has_ranked_force_closure_grasps() {
    let g = Gripper::heap();
    let obj = sphere_object();
    let req = open_ground_request(&obj);
    // The wedge check (a later stage that moves wide-mouth grasps behind
    // the others, across cascade stages) is off: this test checks the
    // cascade's and the load stage's own order.
    let p = PlannerParams {
        load_rank_top: 40,
        wedge_max_fraction: None,
        ..params(300)
    };
    let plan = plan_grasps(&g, &p, &req).unwrap();
    assert!(plan.no_grasp.is_none(), "{:?}", plan.stats);
    assert!(plan.grasps.len() >= 5);
    // Open ground: the placement direction points down.
    assert!(
        plan.placement_direction.z < -0.9,
        "{:?}",
        plan.placement_direction
    );
    // Best grasp: approach roughly from above, jaws near the equator.
    let b = &plan.grasps[0];
    assert!(b.costs.align < 0.8, "{:?}", b.costs);
    assert!(b.epsilon > 0.0);
    // Ranks and stages are consistent.
    for w in plan.grasps.windows(2) {
        assert!(w[0].stage >= w[1].stage);
        assert_eq!(w[0].rank + 1, w[1].rank);
    }
    // Load stage: the leading grasps with a short closing push come in
    // order of decreasing load capacity, each a valid fraction (≤ 1 since a
    // unit of normal force carries at most √(1 + μ²) of force).
    let lead: Vec<&RankedGrasp> = plan
        .grasps
        .iter()
        .take(p.load_rank_top)
        .take_while(|g| g.closing_push <= p.max_closing_push)
        .collect();
    assert!(!lead.is_empty());
    for w in lead.windows(2) {
        assert!(
            w[0].load_capacity >= w[1].load_capacity,
            "{} {}",
            w[0].load_capacity,
            w[1].load_capacity
        );
    }
    // A sphere pinched near its equator by V-shaped jaws at contact angle φ
    // holds ≈ μ cos φ − sin φ per unit squeeze (0.5 at φ = 0, measured 0.22).
    assert!(
        lead[0].load_capacity > 0.1 && lead[0].load_capacity <= 1.2,
        "{}",
        lead[0].load_capacity
    );
    check_feasible(&g, &obj, &req, &plan, &p);
}

#[test]
fn box_in_clutter_is_feasible_at_pick_and_place() {
    let g = Gripper::heap();
    let (v, f) = box_mesh(Vector3::new(0.45, 0.3, 0.25));
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let pick = Isometry3::translation(0.0, 0.0, 0.25);
    let place = Isometry3::from_parts(
        nalgebra::Translation3::new(6.0, 1.0, 0.25),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7),
    );
    let s_pick = cluttered_site(Point3::new(0.0, 0.0, 0.0), 1.8, 0.55, 4, 0.8, 0.5, 0.05, 1);
    let s_place = cluttered_site(Point3::new(6.0, 1.0, 0.0), 1.8, 0.55, 4, 0.8, 0.5, 0.05, 2);
    let req = PlanRequest {
        object: &obj,
        pick: site(&s_pick.map, &s_pick.models, pick),
        place: site(&s_place.map, &s_place.models, place),
    };
    let p = params(300);
    let plan = plan_grasps(&g, &p, &req).unwrap();
    assert!(plan.no_grasp.is_none(), "{:?}", plan.stats);
    check_feasible(&g, &obj, &req, &plan, &p);
}

#[test]
fn object_larger_than_aperture_has_no_grasp() {
    let g = Gripper::small_arm(); // 10 cm aperture
    let (v, f) = sphere_mesh(0.2, 10); // 40 cm ball
    let obj = ObjectModel::new(v, f, 0.03, 3).unwrap();
    let map: Vec<Point3<f64>> = Vec::new();
    let req = PlanRequest {
        object: &obj,
        pick: site(&map, &[], Isometry3::translation(0.0, 0.0, 0.2)),
        place: site(&map, &[], Isometry3::translation(1.0, 0.0, 0.2)),
    };
    let mut p = PlannerParams::small_arm();
    p.num_samples = 100;
    p.cloud.voxel_size = 0.02;
    let plan = plan_grasps(&g, &p, &req).unwrap();
    assert!(plan.grasps.is_empty());
    // The jaws can close on shallow caps of the ball, but no such pinch is
    // force closure (edge contacts use the ball's own normals).
    assert!(
        matches!(
            plan.no_grasp,
            Some(NoGraspReason::NoneForceClosure | NoGraspReason::NoHypotheses)
        ),
        "{:?}",
        plan.stats
    );
}

/// A dense fence of points around the object at distance `gap` (m).
fn fence(center: Point3<f64>, gap: f64, height: f64, step: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let n = (2.0 * gap / step).ceil() as i64;
    let nz = (height / step).ceil() as i64;
    for k in 0..=nz {
        let z = k as f64 * step;
        for i in 0..=n {
            let a = -gap + i as f64 * step;
            for (x, y) in [(a, -gap), (a, gap), (-gap, a), (gap, a)] {
                out.push(Point3::new(center.x + x, center.y + y, z));
            }
        }
    }
    out
}

#[test]
fn tight_place_gives_all_collide_at_place_and_tight_pick_all_collide_at_pick() {
    let g = Gripper::heap();
    let (v, f) = stone_mesh(0.8, 7);
    let dz = -min_z(&v);
    let obj = ObjectModel::new(v.clone(), f.clone(), 0.05, 3).unwrap();
    let pose = |x: f64| Isometry3::translation(x, 0.0, dz);
    let open: Vec<Point3<f64>> = Vec::new();
    let tight_pts = |x: f64| fence(Point3::new(x, 0.0, 0.0), 0.5, 1.6, 0.05);
    let p = params(200);

    // Tight at the place, open at the pick.
    let fence_place = vec![tight_pts(5.0)];
    let req = PlanRequest {
        object: &obj,
        pick: site(&open, &[], pose(0.0)),
        place: site(&open, &fence_place, pose(5.0)),
    };
    let plan = plan_grasps(&g, &p, &req).unwrap();
    assert_eq!(
        plan.no_grasp,
        Some(NoGraspReason::AllCollideAtPlace),
        "{:?}",
        plan.stats
    );

    // Open at the place, tight at the pick.
    let fence_pick = vec![tight_pts(0.0)];
    let req = PlanRequest {
        object: &obj,
        pick: site(&open, &fence_pick, pose(0.0)),
        place: site(&open, &[], pose(5.0)),
    };
    let plan = plan_grasps(&g, &p, &req).unwrap();
    assert_eq!(
        plan.no_grasp,
        Some(NoGraspReason::AllCollideAtPick),
        "{:?}",
        plan.stats
    );
    assert!(plan.stats.force_closure > 0);
}

#[test]
fn bad_inputs_are_errors() {
    let g = Gripper::heap();
    let (v, f) = sphere_mesh(0.5, 12);
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let map: Vec<Point3<f64>> = Vec::new();
    let mut bad = Isometry3::translation(0.0, 0.0, 0.5);
    bad.rotation = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0));
    let req = PlanRequest {
        object: &obj,
        pick: site(&map, &[], bad),
        place: site(&map, &[], Isometry3::identity()),
    };
    let e = plan_grasps(&g, &params(10), &req).unwrap_err();
    assert!(matches!(e, GraspError::InvalidPose { .. }), "{e}");
    let nan_map = vec![Point3::new(f64::NAN, 0.0, 0.0)];
    let req = PlanRequest {
        object: &obj,
        pick: site(&map, &[], Isometry3::identity()),
        place: site(&nan_map, &[], Isometry3::identity()),
    };
    assert!(plan_grasps(&g, &params(10), &req).is_err());
    let mut p = params(10);
    p.opening_fractions = vec![1.5];
    assert!(p.validate().is_err());
    let mut gp = Gripper::heap().params().clone();
    gp.jaw_length = f64::NAN;
    assert!(Gripper::new(gp).is_err());
    let mut gp = Gripper::heap().params().clone();
    gp.max_opening_angle = 2.0;
    assert!(Gripper::new(gp).is_err());
}

#[test]
fn gripper_geometry_is_consistent() {
    for g in [Gripper::heap(), Gripper::small_arm()] {
        let th = g.params().max_opening_angle;
        let a = g.max_aperture();
        assert!((g.opening_angle_for_aperture(a) - th).abs() < 1e-12);
        assert!(g.aperture(g.min_opening_angle()).abs() < 1e-12);
        // Jaw tips: inner-face tip point lies on the jaw boundary, just
        // inside the closing region's edge.
        let left = g.jaw(Jaw::Left, th);
        let tip = Point3::new(g.tip_x(th), a / 2.0, 0.0);
        let inside_tip = tip + Vector3::new(0.0, 1e-6, 0.0) + Vector3::new(1e-6, 0.0, 0.0);
        assert!(left.contains(&inside_tip));
        assert!(!left.contains(&Point3::new(g.tip_x(th), 0.0, 0.0)));
        // The TCP itself is free.
        assert!(g.bodies(th).iter().all(|b| !b.contains(&Point3::origin())));
    }
    assert!((Gripper::heap().max_aperture() - 1.8).abs() < 1e-12);
    assert!((Gripper::small_arm().max_aperture() - 0.10).abs() < 1e-12);
}

/// The friction-cone margin keeps only grasps whose contact normals lie
/// within `atan μ − margin` of the line between the contacts: the margin's
/// grasps are a subset of the plain plan's force-closure hypotheses, each
/// with both normals inside the narrowed cone, and a margin of at least the
/// friction angle is an error.
#[test]
fn friction_margin_narrows_the_cone() {
    let g = Gripper::heap();
    let obj = sphere_object();
    let pick = Isometry3::translation(0.0, 0.0, 0.5);
    let map: Vec<Point3<f64>> = Vec::new();
    let req = PlanRequest {
        object: &obj,
        pick: site(&map, &[], pick),
        place: site(&map, &[], pick),
    };
    let plain = plan_grasps(&g, &params(300), &req).unwrap();
    let margin = 10f64.to_radians();
    let p = PlannerParams {
        friction_margin: margin,
        ..params(300)
    };
    let narrow = plan_grasps(&g, &p, &req).unwrap();
    assert!(!narrow.grasps.is_empty());
    assert!(narrow.stats.force_closure <= plain.stats.force_closure);
    assert!(narrow.stats.antipodal < plain.stats.antipodal);
    let cone = g.params().friction.atan() - margin;
    for gr in &narrow.grasps {
        let [c0, c1] = &gr.contacts_place;
        let d = (c1.point - c0.point).normalize();
        // Contact normals point into the object: c0's along d, c1's against.
        assert!(c0.normal.angle(&d) <= cone + 1e-9, "{gr:?}");
        assert!(c1.normal.angle(&-d) <= cone + 1e-9, "{gr:?}");
        assert!(
            plain
                .grasps
                .iter()
                .any(|o| o.t_map_tcp_place == gr.t_map_tcp_place),
            "not in the plain plan"
        );
    }
    let bad = PlannerParams {
        friction_margin: g.params().friction.atan(),
        ..params(300)
    };
    assert!(plan_grasps(&g, &bad, &req).is_err());
    let nan = PlannerParams {
        friction_margin: f64::NAN,
        ..params(300)
    };
    assert!(plan_grasps(&g, &nan, &req).is_err());
}

#[test]
fn holding_check_ranks_grasps_the_drive_cannot_hold_last() {
    let g = Gripper::heap();
    let obj = sphere_object();
    let req_for = open_ground_request;
    let p = params(300);
    let off = PlannerParams {
        hold_check_top: 0,
        ..params(300)
    };
    // Default: the mass is estimated from the volume and the density.
    let plan = plan_grasps(&g, &p, &req_for(&obj)).unwrap();
    let w = 2700.0 * obj.volume() * 9.81;
    assert!((plan.stats.weight - w).abs() < 1e-6 * w);
    assert!(plan.stats.hold_checked > 0);
    let base = plan_grasps(&g, &off, &req_for(&obj)).unwrap();
    assert_eq!(base.stats.hold_checked, 0);
    assert!(base.grasps.iter().all(|gr| gr.hold_capacity.is_nan()));
    assert_eq!(plan.grasps.len(), base.grasps.len());
    let n_ok = plan.stats.hold_checked - plan.stats.hold_failed;
    assert!(n_ok > 0, "{:?}", plan.stats);
    // The passing ranks come first, in the cascade's order, and hold 1.5 W.
    for gr in plan.grasps.iter().take(n_ok) {
        assert!(gr.hold_capacity >= 1.5 * w, "{}", gr.hold_capacity);
    }
    let order = |pl: &GraspPlan| -> Vec<Isometry3<f64>> {
        pl.grasps.iter().map(|gr| gr.t_map_tcp_place).collect()
    };
    let base_order: Vec<_> = order(&base)
        .into_iter()
        .filter(|t| {
            plan.grasps[..n_ok]
                .iter()
                .any(|gr| gr.t_map_tcp_place == *t)
        })
        .collect();
    assert_eq!(order(&plan)[..n_ok].to_vec(), base_order);

    // A hundred times heavier: no grasp holds; all are checked and failed,
    // the most capable first; the capacities do not depend on the mass.
    let heavy = obj
        .clone()
        .with_mass(100.0 * 2700.0 * obj.volume())
        .unwrap();
    let hp = plan_grasps(&g, &p, &req_for(&heavy)).unwrap();
    assert_eq!(hp.stats.hold_failed, hp.stats.hold_checked);
    assert!(hp.stats.hold_checked > 0);
    let caps: Vec<f64> = hp.grasps[..hp.stats.hold_checked]
        .iter()
        .map(|gr| gr.hold_capacity)
        .collect();
    assert!(caps.windows(2).all(|c| c[0] >= c[1]), "{caps:?}");
    assert!(caps[0] < 1.5 * 100.0 * w);

    // Twice the drive torque: twice the capacity of the same grasp.
    let mut gp2 = g.params().clone();
    gp2.max_closing_torque *= 2.0;
    let g2 = Gripper::new(gp2).unwrap();
    let p2 = plan_grasps(&g2, &p, &req_for(&heavy)).unwrap();
    let first = &hp.grasps[0];
    let same = p2
        .grasps
        .iter()
        .find(|gr| gr.t_map_tcp_place == first.t_map_tcp_place)
        .unwrap();
    assert!(
        (same.hold_capacity - 2.0 * first.hold_capacity).abs() < 1e-3 * first.hold_capacity,
        "{} vs {}",
        same.hold_capacity,
        first.hold_capacity
    );

    // Unknown torque limit: no check.
    let mut gp0 = g.params().clone();
    gp0.max_closing_torque = 0.0;
    let g0 = Gripper::new(gp0).unwrap();
    let p0 = plan_grasps(&g0, &p, &req_for(&heavy)).unwrap();
    assert_eq!(p0.stats.hold_checked, 0);
    assert_eq!(order(&p0), order(&base));

    // Bad input.
    assert!(obj.clone().with_mass(-1.0).is_err());
    assert!(obj.clone().with_mass(f64::NAN).is_err());
    for bad in [
        PlannerParams {
            hold_safety: 0.5,
            ..params(300)
        },
        PlannerParams {
            object_density: f64::NAN,
            ..params(300)
        },
    ] {
        assert!(plan_grasps(&g, &bad, &req_for(&obj)).is_err());
    }
    let mut gpn = g.params().clone();
    gpn.max_closing_torque = -1.0;
    assert!(Gripper::new(gpn).is_err());
}

#[test]
fn push_check_ranks_accepted_pushes_first_and_keeps_the_grasp_set() {
    let g = Gripper::heap();
    // A standing 0.3 × 0.3 × 1.0 m post: pushes on its upper part tip it
    // (d / μ_g = 0.15 / 0.6 = 0.25 m above the ground).
    let (v, f) = box_mesh(Vector3::new(0.15, 0.15, 0.5));
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let req = PlanRequest {
        object: &obj,
        pick: site(&[], &[], Isometry3::translation(0.0, 0.0, 0.5)),
        place: site(&[], &[], Isometry3::translation(5.0, 0.0, 0.5)),
    };
    // The holding check (which acts after the push check) is off, so the
    // push order is seen unchanged.
    let on = PlannerParams {
        push_check: true,
        hold_check_top: 0,
        ..params(300)
    };
    let off = PlannerParams {
        push_check: false,
        ..on.clone()
    };
    let plan = plan_grasps(&g, &on, &req).unwrap();
    let base = plan_grasps(&g, &off, &req).unwrap();
    assert!(plan.no_grasp.is_none(), "{:?}", plan.stats);
    assert_eq!(plan.grasps.len(), base.grasps.len());
    // Unchecked: NaN distance and forces, accepted.
    assert!(
        base.grasps.iter().all(|gr| gr.push.distance.is_nan()
            && gr.push.slide_force.is_nan()
            && gr.push.accepted)
    );
    assert_eq!(base.stats.push_rejected, 0);
    // Same grasps, reordered.
    let key = |gr: &RankedGrasp| format!("{:?}", gr.t_map_tcp_place);
    let mut a: Vec<String> = plan.grasps.iter().map(key).collect();
    let mut b: Vec<String> = base.grasps.iter().map(key).collect();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    let n_ok = plan.grasps.iter().filter(|gr| gr.push.accepted).count();
    assert_eq!(plan.stats.push_rejected, plan.grasps.len() - n_ok);
    assert!(n_ok > 0);
    assert!(plan.grasps[..n_ok].iter().all(|gr| gr.push.accepted));
    let mut tips = 0;
    for gr in &plan.grasps {
        let p = &gr.push;
        assert_eq!(p.distance, gr.closing_push);
        assert!(p.slide_force > 0.0 && p.tip_force >= 0.0, "{p:?}");
        assert_eq!(p.slides, p.slide_force < p.tip_force);
        assert_eq!(
            p.accepted,
            p.distance <= on.push_max_distance && (p.slides || p.distance <= on.push_tip_free)
        );
        tips += usize::from(!p.slides);
    }
    assert!(tips > 0, "a 1 m post squeezed high up must tip");
    // The accepted stage-3 survivors lead, shortest push first.
    let lead: Vec<f64> = plan
        .grasps
        .iter()
        .take_while(|gr| gr.push.accepted && gr.stage == 3)
        .map(|gr| gr.push.distance)
        .collect();
    assert!(!lead.is_empty());
    assert!(lead.windows(2).all(|w| w[0] <= w[1]), "{lead:?}");
}
