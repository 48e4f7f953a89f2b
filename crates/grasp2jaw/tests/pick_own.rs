//! The pick-collision test on analytic scenes: a neighbour box at a known gap, the object's
//! own map points inside a model larger than the object (`CloudParams::own_inside`), and
//! the own-point margin (`CloudParams::own_margin`).

use grasp2jaw::object::box_mesh;
use grasp2jaw::*;
use nalgebra::{Isometry3, Point3, Vector3};

const HALF: [f64; 3] = [0.35, 0.3, 0.3];

fn ground() -> Plane {
    Plane::new(Vector3::z(), Point3::origin()).unwrap()
}

fn params(own_inside: bool, own_margin: Option<f64>) -> PlannerParams {
    PlannerParams {
        num_samples: 400,
        parallel: false,
        cloud: CloudParams {
            own_inside,
            own_margin,
            ..CloudParams::default()
        },
        ..PlannerParams::default()
    }
}

/// The stone: a box resting on the ground at the origin.
fn stone() -> (ObjectModel, Isometry3<f64>) {
    let (v, f) = box_mesh(Vector3::new(HALF[0], HALF[1], HALF[2]));
    let obj = ObjectModel::new(v, f, 0.03, 7).unwrap();
    (obj, Isometry3::translation(0.0, 0.0, HALF[2]))
}

/// Points on the surface of the axis-aligned box `[lo, hi]` (sides and top), `step` apart.
fn box_surface(lo: Point3<f64>, hi: Point3<f64>, step: f64) -> Vec<Point3<f64>> {
    let n = |a: f64, b: f64| ((b - a) / step).round().max(1.0) as usize;
    let (nx, ny, nz) = (n(lo.x, hi.x), n(lo.y, hi.y), n(lo.z, hi.z));
    let at = |i: usize, m: usize, a: f64, b: f64| a + (b - a) * i as f64 / m as f64;
    let mut pts = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                let on = i == 0 || i == nx || j == 0 || j == ny || k == nz;
                if on {
                    pts.push(Point3::new(
                        at(i, nx, lo.x, hi.x),
                        at(j, ny, lo.y, hi.y),
                        at(k, nz, lo.z, hi.z),
                    ));
                }
            }
        }
    }
    pts
}

fn plan(
    obj: &ObjectModel,
    pose: Isometry3<f64>,
    map: &[Point3<f64>],
    p: &PlannerParams,
) -> GraspPlan {
    let pick = SiteInputs {
        map,
        models: &[],
        ground: Some(ground()),
        t_map_object: pose,
    };
    let place = SiteInputs { map: &[], ..pick };
    plan_grasps(
        &Gripper::heap(),
        p,
        &PlanRequest {
            object: obj,
            pick,
            place,
        },
    )
    .unwrap()
}

/// Whether the grasp closes its jaws along the world x axis (onto the stone's ±x faces).
fn closes_along_x(g: &RankedGrasp) -> bool {
    (g.t_map_tcp_pick.rotation * Vector3::y()).x.abs() > 0.9
}

/// Whether a jaw prism, at any of 9 angles from the opening angle to its contact angle,
/// holds one of `pts` (an independent check of what the planner promises).
fn jaws_meet(g: &RankedGrasp, pts: &[Point3<f64>]) -> bool {
    let gr = Gripper::heap();
    let inv = g.t_map_tcp_pick.inverse();
    [
        (Jaw::Left, g.contact_angles[0]),
        (Jaw::Right, g.contact_angles[1]),
    ]
    .into_iter()
    .any(|(jaw, phi)| {
        (0..=8).any(|k| {
            let a = phi + (g.opening_angle - phi) * k as f64 / 8.0;
            let prism = gr.jaw(jaw, a);
            pts.iter().any(|p| prism.contains(&(inv * p)))
        })
    })
}

#[test]
fn a_neighbour_in_the_jaws_path_rejects_the_grasps_that_would_meet_it() {
    let (obj, pose) = stone();
    let p = params(false, None);
    let free = plan(&obj, pose, &[], &p);
    assert!(free.no_grasp.is_none());
    assert!(
        free.grasps.iter().any(closes_along_x),
        "the open scene has grasps on the stone's ±x faces"
    );
    // a neighbour box 3 cm beyond the +x face: no 8 cm jaw plate fits in that gap
    let gap = 0.03;
    let near = box_surface(
        Point3::new(HALF[0] + gap, -0.4, 0.0),
        Point3::new(HALF[0] + gap + 0.6, 0.4, 0.55),
        0.025,
    );
    // the planner tests 5 cm voxel centroids: no jaw may reach deeper into the neighbour
    // than half a voxel, i.e. meet the surface of the neighbour shrunk by 2.5 cm
    let core = box_surface(
        Point3::new(HALF[0] + gap + 0.025, -0.375, 0.0),
        Point3::new(HALF[0] + gap + 0.575, 0.375, 0.525),
        0.025,
    );
    let blocked = plan(&obj, pose, &near, &p);
    assert!(
        !blocked.grasps.is_empty(),
        "grasps on the free faces remain"
    );
    for g in &blocked.grasps {
        assert!(
            !jaws_meet(g, &core),
            "rank {} puts a jaw into the neighbour",
            g.rank
        );
        assert!(
            !closes_along_x(g),
            "rank {} closes across the 3 cm gap",
            g.rank
        );
    }
    assert!(
        blocked.grasps.len() < free.grasps.len(),
        "the neighbour took no grasp away"
    );
    // the same box 0.6 m away: the jaws pass between, the ±x grasps are accepted
    let far = box_surface(
        Point3::new(HALF[0] + 0.6, -0.4, 0.0),
        Point3::new(HALF[0] + 1.2, 0.4, 0.55),
        0.025,
    );
    let open = plan(&obj, pose, &far, &p);
    assert!(open.grasps.iter().any(closes_along_x));
    for g in &open.grasps {
        assert!(!jaws_meet(g, &far));
    }
}

/// Map points of a stone smaller than its model: a grid inside the model, deeper than
/// `depth` below its surface.
fn interior(depth: f64, step: f64) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    let n = |h: f64| ((h - depth) / step).floor() as i64;
    for i in -n(HALF[0])..=n(HALF[0]) {
        for j in -n(HALF[1])..=n(HALF[1]) {
            for k in -n(HALF[2])..=n(HALF[2]) {
                pts.push(Point3::new(
                    i as f64 * step,
                    j as f64 * step,
                    HALF[2] + k as f64 * step,
                ));
            }
        }
    }
    pts
}

#[test]
fn map_points_inside_the_model_are_the_stones_own_with_own_inside() {
    let (obj, pose) = stone();
    let inside = interior(0.08, 0.05);
    assert!(inside.len() > 100);
    let site = SiteInputs {
        map: &inside,
        models: &[],
        ground: Some(ground()),
        t_map_object: pose,
    };
    let ap = Gripper::heap().max_aperture();
    let kept = plan::pick_site_points(&obj, &site, ap, &params(false, None).cloud).unwrap();
    let dropped = plan::pick_site_points(&obj, &site, ap, &params(true, None).cloud).unwrap();
    let in_box = |p: &Point3<f64>| {
        (p.x.abs() < HALF[0]) && (p.y.abs() < HALF[1]) && p.z > 0.0 && p.z < 2.0 * HALF[2]
    };
    assert!(kept.iter().filter(|p| in_box(p)).count() > 50);
    assert_eq!(dropped.iter().filter(|p| in_box(p)).count(), 0);
    // the plan with the interior points and own_inside is the plan without any map
    let p = params(true, None);
    let empty = plan(&obj, pose, &[], &p);
    let with = plan(&obj, pose, &inside, &p);
    assert_eq!(empty.grasps.len(), with.grasps.len());
    for (a, b) in empty.grasps.iter().zip(&with.grasps) {
        assert!(
            (a.t_map_tcp_pick.translation.vector - b.t_map_tcp_pick.translation.vector).norm()
                < 1e-12
        );
    }
}

#[test]
fn own_margin_sets_how_far_from_the_model_map_points_are_the_stones() {
    let (obj, pose) = stone();
    // a shell 6 cm outside the model's ±y faces
    let shell: Vec<Point3<f64>> = (0..=10)
        .flat_map(|i| {
            (0..=10).flat_map(move |k| {
                let x = -0.3 + 0.06 * i as f64;
                let z = 0.1 + 0.04 * k as f64;
                [
                    Point3::new(x, HALF[1] + 0.06, z),
                    Point3::new(x, -HALF[1] - 0.06, z),
                ]
            })
        })
        .collect();
    let site = SiteInputs {
        map: &shell,
        models: &[],
        ground: Some(ground()),
        t_map_object: pose,
    };
    let ap = Gripper::heap().max_aperture();
    let shell_pts = |m: Option<f64>| {
        plan::pick_site_points(&obj, &site, ap, &params(false, m).cloud)
            .unwrap()
            .iter()
            .filter(|p| (p.y.abs() - HALF[1] - 0.06).abs() < 0.03 && p.z > 0.05)
            .count()
    };
    assert!(
        shell_pts(None) > 20,
        "one voxel (5 cm) keeps the 6 cm shell"
    );
    assert_eq!(shell_pts(Some(0.1)), 0, "a 10 cm margin drops it");
    assert!(params(false, Some(-0.1)).validate().is_err());
}
