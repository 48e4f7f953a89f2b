//! Criterion bench: one full reorientation plan (intermediate pose + reorientation grasp +
//! flip sequence) on a seeded synthetic stone, onto the flat pad and into the default
//! flipping bed, and its building blocks.
//!
//! The desired grasp is a top grasp at a physically stable placement orientation (another
//! settled pose of the same stone), so the plans succeed and the bench times a typical
//! feasible plan, not the exhaustive search of an impossible one.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use reorient::*;

fn setup() -> (ObjectModel, Isometry3<f64>, Vec<Grasp>, GripperGeometry) {
    let (v, t) = synthetic::stone(7, Vector3::new(0.6, 0.45, 0.32), 0.12, 160);
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let start = Isometry3::new(Vector3::new(5.0, 0.0, 1.0), Vector3::new(0.4, 1.1, 0.2));
    let t0 = settle(&m, &Ground::default(), &start, &SettleConfig::default())
        .unwrap()
        .t_world_object;
    // placement orientation: the stone settled after a quarter turn about world x
    let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let place_start =
        Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 1.0), r * t0.rotation);
    let t_place = settle(
        &m,
        &Ground::default(),
        &place_start,
        &SettleConfig::default(),
    )
    .unwrap()
    .t_world_object;
    let g = GripperGeometry::heap_like();
    // top grasps there (vertical approach, jaw tips above the middle of the lower half)
    let inv = t_place.inverse();
    let low = m.lowest_height(&t_place);
    let com_z = (t_place * m.com()).z;
    let support = Plane::horizontal(low + 0.5 * (com_z - low)).transformed(&inv);
    let approach = inv.rotation * -Vector3::z();
    let grasps: Vec<Grasp> = (0..12)
        .filter_map(|k| {
            let yaw = k as f64 * std::f64::consts::PI / 12.0;
            let y = inv.rotation * Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
            grasp_along(
                &m,
                &g,
                &RegraspConfig::default(),
                &[support],
                &approach,
                &y,
                &m.com(),
            )
            .ok()
            .map(|a| a.grasp)
        })
        .collect();
    assert!(!grasps.is_empty(), "no top grasp at the placement pose");
    (m, t0, grasps, g)
}

fn bench(c: &mut Criterion) {
    let (m, t0, grasps, gripper) = setup();
    let g2 = gripper.clone();
    let make_check = |ground: SolidGround| {
        let g2 = g2.clone();
        move |o: &ObjectModel, tw: &Isometry3<f64>, gr: &Grasp| {
            let solid = ground.transformed(&tw.inverse());
            let back = gr.t_object_tcp * nalgebra::Translation3::new(0.0, 0.0, -0.5);
            let (c1, o1) = gripper_ground_clearance(&g2, gr.opening, &gr.t_object_tcp, o, &solid);
            let (c2, _) = gripper_ground_clearance(&g2, gr.opening, &back, o, &solid);
            if c1 > 0.01 && c2 > 0.01 && o1.is_some() {
                Verdict::Feasible
            } else {
                Verdict::Collides
            }
        }
    };
    let reach = |_: &Isometry3<f64>, _: f64| true;
    let flat_cfg = ReorientConfig::default();
    let bed_cfg = {
        let mut c = ReorientConfig::default();
        c.flip.bed = Some(FlipBed::default());
        c
    };
    for (name, cfg) in [("flat", flat_cfg), ("bed", bed_cfg)] {
        let ground = match &cfg.flip.bed {
            Some(b) => b.solid_world(&cfg.flip.t_world_base, cfg.flip.ground_height),
            None => SolidGround::flat(cfg.flip.ground_height),
        };
        let check = make_check(ground);
        let plan = plan_reorientation_ranked(&m, &t0, 0.0, &grasps, &gripper, &check, &reach, &cfg)
            .unwrap();
        eprintln!(
            "plan ({name}): feasible {} ({:?}), {} drops, {} flips",
            plan.is_feasible(),
            plan.failure,
            plan.intermediate.attempts.len(),
            plan.flips.len()
        );
        c.bench_function(&format!("plan_reorientation/synthetic_stone_{name}"), |b| {
            b.iter(|| {
                plan_reorientation_ranked(&m, &t0, 0.0, &grasps, &gripper, &check, &reach, &cfg)
                    .unwrap()
            })
        });
        if let Some(t1) = plan.intermediate.t_world_object
            && name == "flat"
        {
            c.bench_function("reorientation_grasp/synthetic_stone", |b| {
                b.iter(|| {
                    reorientation_grasp(&m, &t0, 0.0, &t1, 0.0, &gripper, &cfg.regrasp).unwrap()
                })
            });
        }
    }
    {
        let (m, _, _, _) = setup();
        c.bench_function("rest_poses/flat_synthetic_stone", |b| {
            b.iter(|| rest_poses(&m).unwrap())
        });
        let groove = Groove::of_bed(&FlipBed::default(), &Isometry3::identity(), 0.0);
        // as many starts as the intermediate search uses with one desired grasp (6 + 48 + 16)
        let starts: Vec<UnitQuaternion<f64>> = (0..70)
            .map(|k| {
                UnitQuaternion::from_euler_angles(0.37 * k as f64, 0.71 * k as f64, 1.13 * k as f64)
            })
            .collect();
        c.bench_function("rest_poses/groove_synthetic_stone_70_starts", |b| {
            b.iter(|| groove_rest_poses(&m, &groove, &starts))
        });
    }
    c.bench_function("settle/synthetic_stone", |b| {
        let start = nalgebra::Translation3::new(0.0, 0.0, 0.05) * t0;
        b.iter(|| settle(&m, &Ground::default(), &start, &SettleConfig::default()).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
