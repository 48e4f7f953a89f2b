//! Property tests: settled + supported intermediate poses (also with a grasp generator), middle-plane geometry and the
//! mirror symmetry of reorientation grasps.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use reorient::*;

fn unit(v: [f64; 3]) -> Option<Unit<Vector3<f64>>> {
    let v = Vector3::from(v);
    (v.norm() > 0.2).then(|| Unit::new_normalize(v))
}

/// A seeded synthetic stone and a grasp approaching its centre of mass along `dir` from
/// 0.3 m outside its bounding sphere (`None` for a near-zero direction).
fn stone_with_grasp(seed: u64, dir: [f64; 3], size: [f64; 3]) -> Option<(ObjectModel, Grasp)> {
    let a = unit(dir)?;
    let (v, t) = synthetic::stone(seed, Vector3::from(size), 0.12, 80);
    let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &a).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let tcp = m.com() - a.into_inner() * (m.radius() + 0.3);
    let g = Grasp {
        t_object_tcp: Isometry3::from_parts(Translation3::from(tcp.coords), rot),
        opening: 0.3,
    };
    Some((m, g))
}

/// On a solid ground (trench or posts): a returned pose settled below the energy threshold,
/// touches the ground within the support tolerance, rests with its centre of mass over the
/// support polygon and stays within 3° when simulated again; no pose comes with a reason.
fn check_solid_rest(
    m: &ObjectModel,
    solid: &SolidGround,
    cfg: &IntermediateConfig,
    out: &IntermediateOutcome,
) -> Result<(), TestCaseError> {
    let Some(pose) = out.t_world_object else {
        prop_assert!(out.failure.is_some());
        return Ok(());
    };
    let at = out.attempts[out.chosen.unwrap()];
    prop_assert!(at.settled);
    prop_assert!(at.energy_per_kg < cfg.settle.energy_threshold_per_kg);
    let tol = cfg.settle.support_tolerance;
    let sup = support_on_ground(m, &pose, solid, tol).unwrap();
    prop_assert!(sup.gap <= tol, "{:?}", sup);
    prop_assert!(
        is_resting_on_ground(m, &pose, solid, &cfg.settle).unwrap(),
        "{:?}",
        sup
    );
    let again = settle(m, &Ground::Solid(solid.clone()), &pose, &cfg.settle).unwrap();
    prop_assert!(again.settled);
    let moved = again.t_world_object.rotation.angle_to(&pose.rotation);
    prop_assert!(moved < 3f64.to_radians(), "moved {} rad", moved);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Every enumerated rest pose of a seeded stone that is not fragile (tipping angle ≥
    /// 2°), released 5 mm above flat ground at any yaw, settles in rapier on the same face:
    /// within 3° of the released orientation and with the face down.
    #[test]
    fn rest_poses_settle_where_enumerated(
        seed in 0u64..1000,
        sx in 0.35f64..0.7, sy in 0.3f64..0.6, sz in 0.2f64..0.45,
        yaw in -3.2f64..3.2,
    ) {
        let (v, t) = synthetic::stone(seed, Vector3::new(sx, sy, sz), 0.12, 80);
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let poses = rest_poses(&m).unwrap();
        prop_assert!(!poses.is_empty());
        let cfg = SettleConfig::default();
        for p in poses.iter().filter(|p| p.tipping_angle >= 2f64.to_radians()).take(6) {
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * p.rotation;
            let ri = Isometry3::from_parts(Translation3::identity(), r);
            let start = Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.005 - m.lowest_height(&ri)),
                r,
            );
            let s = settle(&m, &Ground::default(), &start, &cfg).unwrap();
            prop_assert!(s.settled);
            let moved = s.t_world_object.rotation.angle_to(&r);
            prop_assert!(moved < 3f64.to_radians(), "tipping {} rad: moved {} rad", p.tipping_angle, moved);
            let down = s.t_world_object.rotation * p.normal.into_inner();
            prop_assert!(down.z < -0.99, "{:?}", down);
        }
    }

    /// Any returned intermediate pose settled (energy and speeds below the thresholds),
    /// touches the flat ground, has its centre of mass over the support polygon and, with
    /// the re-release check on, stays put when simulated again.
    #[test]
    fn intermediate_pose_is_settled_and_supported(
        seed in 0u64..1000,
        dir in prop::array::uniform3(-1.0f64..1.0),
        sx in 0.35f64..0.7, sy in 0.3f64..0.6, sz in 0.2f64..0.45,
        accept in 0u8..3,
    ) {
        let Some((m, g)) = stone_with_grasp(seed, dir, [sx, sy, sz]) else { return Ok(()); };
        // a port that accepts only some resting faces, so perturbations are exercised
        let port = move |_: &ObjectModel, t: &Isometry3<f64>, _: &Grasp| {
            let up = t.rotation.inverse() * Vector3::z();
            if accept == 0 || (up.x + up.y * 0.5 > 0.0) == (accept == 1) {
                Verdict::Feasible
            } else {
                Verdict::Collides
            }
        };
        // "stays put when simulated again" is what the reproducibility check tests; without
        // it (the default, 0) a marginal pose can be returned: seed 648 of the regression
        // file settles, then turns 0.47 rad when simulated again (found by CI, session 13)
        let cfg = IntermediateConfig {
            seed,
            max_attempts: 8,
            max_perturbation: 2.0,
            rerelease_height: 0.02,
            ..Default::default()
        };
        let out = find_intermediate_pose(&m, &Ground::default(), &g, &port, None, &cfg).unwrap();
        if let Some(pose) = out.t_world_object {
            let at = out.attempts[out.chosen.unwrap()];
            prop_assert!(at.settled);
            prop_assert!(at.energy_per_kg < cfg.settle.energy_threshold_per_kg);
            let sup = support_on_flat(&m, &pose, 0.0, cfg.settle.support_tolerance);
            prop_assert!(sup.is_supported(cfg.settle.support_tolerance), "{:?}", sup);
            prop_assert_eq!(port(&m, &pose, &g), Verdict::Feasible);
            // stays put on the same face
            let again = settle(&m, &Ground::default(), &pose, &cfg.settle).unwrap();
            prop_assert!(again.settled);
            // (restarting from rest re-solves the contact from scratch: a few degrees of
            // rocking onto the same face are allowed, 3° << the 10° execution tolerance)
            let moved = again.t_world_object.rotation.angle_to(&pose.rotation);
            prop_assert!(moved < 3f64.to_radians(), "moved {} rad", moved);
            prop_assert!((again.t_world_object.translation.vector - pose.translation.vector).norm() < 0.02);
        } else {
            prop_assert!(out.failure.is_some());
            // every fallback drop was tried (the rest-pose drops before them come on top;
            // seed 681 of the regression file has 8 of them, found by CI, session 13)
            prop_assert_eq!(out.attempts.iter().filter(|a| a.rest_pose.is_none()).count(), cfg.max_attempts);
        }
    }

    /// With the grasp-generator port: the desired grasp is never feasible, the generator
    /// offers a grasp along a random object direction wherever that approach points within
    /// 40° of straight down. A returned pose is settled and supported, carries no desired
    /// grasp index, and its recorded grasp is the generator's, which the generator offers
    /// again at that pose; when none is found, every drop was tried and no grasp recorded.
    #[test]
    fn regenerated_intermediate_pose_is_settled_and_offered(
        seed in 0u64..1000,
        dir in prop::array::uniform3(-1.0f64..1.0),
        other in prop::array::uniform3(-1.0f64..1.0),
        sx in 0.35f64..0.7, sy in 0.3f64..0.6, sz in 0.2f64..0.45,
    ) {
        let (Some(a), Some(b)) = (unit(dir), unit(other)) else { return Ok(()); };
        let (v, t) = synthetic::stone(seed, Vector3::new(sx, sy, sz), 0.12, 80);
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let along = |d: Unit<Vector3<f64>>| {
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &d)
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
            let tcp = m.com() - d.into_inner() * (m.radius() + 0.3);
            Grasp { t_object_tcp: Isometry3::from_parts(Translation3::from(tcp.coords), rot), opening: 0.3 }
        };
        let (desired, offered) = (along(a), along(b));
        let never = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Collides;
        let generator = move |_: &ObjectModel, t: &Isometry3<f64>| -> Vec<Grasp> {
            let down = t.rotation * offered.approach().into_inner();
            if -down.z > 40f64.to_radians().cos() { vec![offered] } else { Vec::new() }
        };
        let cfg = IntermediateConfig { seed, max_attempts: 8, max_perturbation: 2.0, ..Default::default() };
        let out = find_intermediate_pose_generating(
            &m, &Ground::default(), &[desired], &never, Some(&generator), None, &cfg,
        ).unwrap();
        if let Some(pose) = out.t_world_object {
            let at = out.attempts[out.chosen.unwrap()];
            prop_assert!(at.settled);
            prop_assert!(at.energy_per_kg < cfg.settle.energy_threshold_per_kg);
            let sup = support_on_flat(&m, &pose, 0.0, cfg.settle.support_tolerance);
            prop_assert!(sup.is_supported(cfg.settle.support_tolerance), "{:?}", sup);
            prop_assert_eq!(out.grasp_index, None);
            prop_assert_eq!(out.regenerated, Some(offered));
            prop_assert_eq!(at.regenerated, Some(offered));
            prop_assert_eq!(generator(&m, &pose), vec![offered]);
        } else {
            prop_assert!(out.failure.is_some());
            prop_assert_eq!(out.regenerated, None);
            // every fallback drop was tried (the rest-pose drops before them come on top;
            // seed 681 of the regression file has 8 of them, found by CI, session 13)
            prop_assert_eq!(out.attempts.iter().filter(|a| a.rest_pose.is_none()).count(), cfg.max_attempts);
            prop_assert!(out.attempts.iter().all(|x| x.regenerated.is_none()));
        }
    }

    /// The same in the default flipping bed (V-groove), with the re-release check on (as
    /// mission-sim runs it): a returned pose settled, touches the bed, has its centre of
    /// mass over the support polygon of its bed contacts, lies below the site ground (inside
    /// the trench) and stays put when simulated again.
    #[test]
    fn intermediate_pose_in_the_bed_is_settled_and_supported(
        seed in 0u64..1000,
        dir in prop::array::uniform3(-1.0f64..1.0),
        sx in 0.35f64..0.7, sy in 0.3f64..0.6, sz in 0.2f64..0.45,
    ) {
        let Some((m, g)) = stone_with_grasp(seed, dir, [sx, sy, sz]) else { return Ok(()); };
        let bed = FlipBed { centre_in_base: [0.0, 3.0], ..FlipBed::default() };
        let solid = bed.solid_world(&Isometry3::identity(), 0.0);
        let always = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Feasible;
        let cfg = IntermediateConfig {
            seed,
            max_attempts: 4,
            drop_xy: [0.0, 3.0],
            align_closing_axis: Some(bed.axis_world(&Isometry3::identity())),
            // "stays put when simulated again" is what the reproducibility check tests;
            // without it (the default, 0) a marginal pose can be returned: seed 233 of the
            // regression file settles, then tips 5.5° when simulated again
            rerelease_height: 0.02,
            ..Default::default()
        };
        let out = find_intermediate_pose(&m, &Ground::Solid(solid.clone()), &g, &always, None, &cfg).unwrap();
        if let Some(pose) = out.t_world_object {
            // inside the trench, below the site ground
            prop_assert!(m.lowest_height(&pose) < 0.0);
        }
        check_solid_rest(&m, &solid, &cfg, &out)?;
        prop_assert!(
            out.t_world_object.is_some()
                || out.attempts.iter().filter(|a| a.rest_pose.is_none()).count() == cfg.max_attempts
        );
    }

    /// The same on the default cradle of posts (`PostCradle::default()`, `plan_flips`' bed
    /// since session 11), with the cradle search at 12 yaws and the re-release check on, as
    /// the planner runs it there: a returned pose settled below the energy threshold, is
    /// supported by the solid ground (posts and site ground) with its centre of mass over
    /// the support polygon, and stays put when simulated again.
    #[test]
    fn intermediate_pose_on_the_posts_is_settled_and_supported(
        seed in 0u64..1000,
        dir in prop::array::uniform3(-1.0f64..1.0),
        sx in 0.35f64..0.7, sy in 0.3f64..0.6, sz in 0.2f64..0.45,
    ) {
        let Some((m, g)) = stone_with_grasp(seed, dir, [sx, sy, sz]) else { return Ok(()); };
        let bed = FlipBed { centre_in_base: [0.0, 3.0], posts: Some(PostCradle::default()), ..FlipBed::default() };
        let solid = bed.solid_world(&Isometry3::identity(), 0.0);
        let always = |_: &ObjectModel, _: &Isometry3<f64>, _: &Grasp| Verdict::Feasible;
        let cfg = IntermediateConfig {
            seed,
            max_attempts: 4,
            drop_xy: [0.0, 3.0],
            cradle_yaws: 12,
            rerelease_height: 0.02,
            ..Default::default()
        };
        let out = find_intermediate_pose(&m, &Ground::Solid(solid.clone()), &g, &always, None, &cfg).unwrap();
        check_solid_rest(&m, &solid, &cfg, &out)?;
    }

    /// Points on the middle plane are equidistant from both ground planes, and the plane's
    /// reflection maps one ground normal onto the other.
    #[test]
    fn middle_plane_bisects(
        na in prop::array::uniform3(-1.0f64..1.0),
        nb in prop::array::uniform3(-1.0f64..1.0),
        ca in -1.0f64..1.0, cb in -1.0f64..1.0,
        p in prop::array::uniform3(-3.0f64..3.0),
    ) {
        let (Some(na), Some(nb)) = (unit(na), unit(nb)) else { return Ok(()); };
        prop_assume!(na.dot(&nb) < 0.999);
        let a = Plane { normal: na, offset: ca };
        let b = Plane { normal: nb, offset: cb };
        let m = middle_plane(&a, &b).unwrap();
        let p = Point3::from(p);
        let q = p - m.plane.normal.into_inner() * m.plane.signed_distance(&p);
        prop_assert!((a.signed_distance(&q) - b.signed_distance(&q)).abs() < 1e-9);
        let n = m.plane.normal.into_inner();
        let refl = na.into_inner() - n * 2.0 * n.dot(&na);
        prop_assert!((refl - nb.into_inner()).norm() < 1e-9);
        prop_assert!((m.flip_angle - na.dot(&nb).clamp(-1.0, 1.0).acos()).abs() < 1e-12);
        if let Some(u) = m.towards_corner {
            prop_assert!(u.dot(&n).abs() < 1e-9);
            prop_assert!(u.dot(&na) < 0.0 && u.dot(&nb) < 0.0);
        }
    }

    /// A reorientation grasp on a box keeps the same clearance to the initial ground as to
    /// the (offset) intermediate ground: the gripper is mirror-symmetric about its jaw plane.
    #[test]
    fn reorientation_grasp_is_mirror_symmetric(
        hx in 0.3f64..0.6, hy in 0.25f64..0.45, hz in 0.2f64..0.4,
        face in 0usize..5, yaw in -3.0f64..3.0,
    ) {
        let (v, t) = synthetic::cuboid(Vector3::new(hx, hy, hz));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let t0 = Isometry3::new(Vector3::new(0.0, 0.0, hz), Vector3::z() * yaw);
        // intermediate: resting on another face
        let axes = [Vector3::x() * std::f64::consts::FRAC_PI_2, -Vector3::x() * std::f64::consts::FRAC_PI_2,
                    Vector3::y() * std::f64::consts::FRAC_PI_2, -Vector3::y() * std::f64::consts::FRAC_PI_2,
                    Vector3::x() * std::f64::consts::PI];
        let r1 = Isometry3::new(Vector3::zeros(), axes[face]);
        let t1 = Translation3::new(0.0, 0.0, -m.lowest_height(&r1)) * r1;
        let g = GripperGeometry::heap_like();
        let out = reorientation_grasp(&m, &t0, 0.0, &t1, 0.0, &g, &RegraspConfig::default()).unwrap();
        prop_assert!(out.failure.is_none() != out.candidates.is_empty());
        for c in &out.candidates {
            let pa = Plane::horizontal(0.0).transformed(&t0.inverse());
            let mut pb = Plane::horizontal(0.0).transformed(&t1.inverse());
            pb.offset -= c.drop_offset;
            let (ca, oa) = gripper_clearance(&g, c.grasp.opening, &c.grasp.t_object_tcp, &m, &[pa]);
            let (cb, _) = gripper_clearance(&g, c.grasp.opening, &c.grasp.t_object_tcp, &m, &[pb]);
            prop_assert!((ca - cb).abs() < 1e-6, "{} vs {}", ca, cb);
            prop_assert!(ca >= 0.0);
            prop_assert!(oa.is_some(), "jaws must not penetrate the object");
        }
    }
}
