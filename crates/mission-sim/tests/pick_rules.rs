//! The pick loop's rules on the planner's grasps (`field::PickRules`) and the squeeze
//! geometry they use (`grasping::squeeze_geometry`).

mod support;

use grasp2jaw::object::sphere_mesh;
use grasp2jaw::{Gripper, ObjectModel, Plane, RankedGrasp, SiteInputs};
use mission_sim::field::{PickRules, worst_edge_squeeze};
use mission_sim::grasping::squeeze_geometry;
use nalgebra::{Isometry3, Point3, Vector3};

#[test]
fn contacts_at_opposite_pad_edges_lean_the_squeeze_line() {
    // parallel pads pushing along ±y, contacts 0.6 m apart along y
    let push = [Vector3::new(0.0, -1.0, 0.0), Vector3::new(0.0, 1.0, 0.0)];
    let centred = squeeze_geometry(
        [Point3::new(-0.4, 0.3, 0.0), Point3::new(-0.4, -0.3, 0.0)],
        push,
    )
    .unwrap();
    assert!(centred.worst() < 1e-9, "{centred:?}");
    assert!(centred.across < 1e-12);
    // at opposite edges of a 0.32 m wide pad: atan(0.32 / 0.6) = 28.1°, outside μ = 0.5's cone
    let edges = squeeze_geometry(
        [Point3::new(-0.4, 0.3, 0.16), Point3::new(-0.4, -0.3, -0.16)],
        push,
    )
    .unwrap();
    let want = (0.32f64 / 0.6).atan();
    assert!((edges.off[0] - want).abs() < 1e-9, "{edges:?}");
    assert!((edges.off[1] - want).abs() < 1e-9, "{edges:?}");
    assert!((edges.across - 0.32).abs() < 1e-12);
    assert!(edges.worst() > 0.5f64.atan());
    assert!(squeeze_geometry([Point3::origin(); 2], push).is_none());
}

fn sphere_plan(radius: f64) -> (Gripper, Vec<RankedGrasp>, Isometry3<f64>, Vec<Point3<f64>>) {
    let g = Gripper::heap();
    let (v, f) = sphere_mesh(radius, 16);
    let samples = v.clone();
    let obj = ObjectModel::new(v, f, 0.05, 3).unwrap();
    let ground = Plane::new(Vector3::z(), Point3::origin()).unwrap();
    let t_pick = Isometry3::translation(0.0, 0.0, radius);
    let site = SiteInputs {
        map: &[],
        models: &[],
        ground: Some(ground),
        t_map_object: t_pick,
    };
    let plan = support::plan_in_place(&g, &obj, site, 300);
    assert!(plan.grasps.len() > 3, "{:?}", plan.no_grasp);
    (g, plan.grasps, t_pick, samples)
}

#[test]
fn failed_grasps_and_their_neighbours_go_last() {
    let (g, grasps, t_pick, _) = sphere_plan(0.5);
    let rules = PickRules {
        distinct_retry: Some((0.15, 20f64.to_radians())),
        ..PickRules::default()
    };
    let order: Vec<&RankedGrasp> = grasps.iter().collect();
    // nothing failed yet: the planner's order
    let same = rules.after_failures(order.clone(), &t_pick, &[]);
    assert!(same.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    // the best one failed: it and every grasp within 0.15 m and 20° of it go last
    let failed = [t_pick.inverse() * grasps[0].t_map_tcp_pick];
    let next = rules.after_failures(order.clone(), &t_pick, &failed);
    assert_eq!(next.len(), grasps.len());
    let similar = |x: &RankedGrasp| {
        let t = t_pick.inverse() * x.t_map_tcp_pick;
        (t.translation.vector - failed[0].translation.vector).norm() <= 0.15
            && t.rotation.angle_to(&failed[0].rotation) <= 20f64.to_radians()
    };
    let first_similar = next.iter().position(|x| similar(x)).unwrap();
    assert!(
        next[first_similar..].iter().all(|x| similar(x)) || first_similar == 0,
        "similar grasps are not all at the end"
    );
    assert!(std::ptr::eq(*next.last().unwrap(), &grasps[0]) || similar(next.last().unwrap()));
    if next.iter().any(|x| !similar(x)) {
        assert!(
            !similar(next[0]),
            "a dissimilar grasp exists but is not first"
        );
    }
    // the rule off: the planner's order even after failures
    let off = PickRules {
        distinct_retry: None,
        ..PickRules::default()
    };
    let kept = off.after_failures(order.clone(), &t_pick, &failed);
    assert!(kept.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    // the edge rule on a sphere: a finite angle below 90°, and the order is a permutation
    for x in &grasps {
        let a = worst_edge_squeeze(&g, x, &t_pick, &sphere_plan_samples(0.5)).unwrap();
        assert!(
            a.is_finite() && a > 0.0 && a < std::f64::consts::FRAC_PI_2,
            "{a}"
        );
    }
}

fn sphere_plan_samples(radius: f64) -> Vec<Point3<f64>> {
    sphere_mesh(radius, 16).0
}

#[test]
fn the_edge_rule_puts_narrow_grasps_after_wide_ones() {
    let (g, grasps, t_pick, samples) = sphere_plan(0.5);
    let strict = PickRules {
        // limit atan(0.5) − 10° = 16.6°: atan(e / d) with e up to the 0.4 m jaw width
        edge_squeeze_margin: Some(10f64.to_radians()),
        distinct_retry: None,
        squeeze_cone_margin: None,
        ..PickRules::default()
    };
    let limit = 0.5f64.atan() - 10f64.to_radians();
    let order = strict.order(&g, &grasps, &t_pick, &samples);
    assert_eq!(order.len(), grasps.len());
    let pass: Vec<bool> = order
        .iter()
        .map(|x| worst_edge_squeeze(&g, x, &t_pick, &samples).is_some_and(|a| a <= limit))
        .collect();
    // passing grasps first, then the others
    let first_fail = pass.iter().position(|p| !p).unwrap_or(pass.len());
    assert!(pass[first_fail..].iter().all(|p| !p), "{pass:?}");
}

/// A vertical TCP (approach straight down, closing along world y) with the TCP at `z`.
fn down_tcp(z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, z),
        mission_sim::field::down_rotation(0.0),
    )
}

#[test]
fn a_neighbour_in_the_mouth_or_in_the_push_path_is_flagged() {
    use mission_sim::grasping::{PointHash, neighbour_risk};
    let g = Gripper::heap();
    let theta = g.params().max_opening_angle;
    let t = down_tcp(0.6);
    // the jaws' closing axis (TCP y) in the world
    let y = t.rotation * Vector3::y();
    let z = t.rotation * Vector3::z();
    // stone: points on a 0.3 m sphere around the TCP
    let (v, _) = sphere_mesh(0.3, 12);
    let stone: Vec<Point3<f64>> = v.iter().map(|p| t * p).collect();
    // a neighbour's points: a small blob at 0.6 m along the closing axis (inside the open
    // mouth, which reaches about 0.85 m there) and one far outside
    let blob = |c: Point3<f64>| -> Vec<Point3<f64>> {
        (0..27)
            .map(|i| {
                let d = Vector3::new(
                    (i % 3) as f64 - 1.0,
                    ((i / 3) % 3) as f64 - 1.0,
                    (i / 9) as f64 - 1.0,
                );
                c + d * 0.03
            })
            .collect()
    };
    let inside = PointHash::new(&blob(Point3::new(0.0, 0.0, 0.6) + y * 0.6), 0.05);
    let r = neighbour_risk(&g, &t, theta, 0.0, &stone, &inside, 0.05);
    assert!(r.in_mouth >= 27, "{r:?}");
    assert!(!r.clear(2));
    // beside the jaws (along the hinge axis, 1 m off): nothing in the mouth, nothing pushed into
    let beside = PointHash::new(&blob(Point3::new(0.0, 0.0, 0.6) + z * 1.0), 0.05);
    let r = neighbour_risk(&g, &t, theta, 0.0, &stone, &beside, 0.05);
    assert!(r.clear(0), "{r:?}");
    // a neighbour 0.08 m beyond the stone's side along +y: pushed 0.1 m towards it the stone
    // meets it, pushed away it does not
    let ahead = PointHash::new(&blob(Point3::new(0.0, 0.0, 0.6) + y * 0.38), 0.05);
    let towards = neighbour_risk(&g, &t, theta, 0.1, &stone, &ahead, 0.0);
    let away = neighbour_risk(&g, &t, theta, -0.1, &stone, &ahead, 0.0);
    assert!(towards.push_hits > 0, "{towards:?}");
    assert_eq!(away.push_hits, 0, "{away:?}");
}

#[test]
fn neighbour_points_leave_out_the_stone_and_the_terrain() {
    use mission_sim::grasping::{neighbour_points, neighbour_points_extruded};
    let mut map = Vec::new();
    // terrain: a flat grid at z = 0 over 2 m x 2 m
    for i in 0..40 {
        for j in 0..40 {
            map.push(Point3::new(
                i as f64 * 0.05 - 1.0,
                j as f64 * 0.05 - 1.0,
                0.0,
            ));
        }
    }
    // the stone's top at z = 0.5 around the origin, a neighbour's top at z = 0.6 at x = 0.8
    let own: Vec<Point3<f64>> = (0..9)
        .map(|i| Point3::new((i % 3) as f64 * 0.05, (i / 3) as f64 * 0.05, 0.5))
        .collect();
    map.extend(own.iter().copied());
    let other = Point3::new(0.8, 0.0, 0.6);
    map.push(other);
    let n = neighbour_points(&map, &own, 0.04, 0.1);
    assert_eq!(n, vec![other]);
    // extruded down to 0.1 m above the terrain every 5 cm: 0.6, 0.55, ..., 0.1
    let e = neighbour_points_extruded(&map, &own, 0.04, 0.1, true);
    assert_eq!(e.len(), 11, "{e:?}");
    assert!(
        e.iter()
            .all(|p| (p.x - 0.8).abs() < 1e-12 && p.z >= 0.1 - 1e-9)
    );
}

#[test]
fn sensed_contacts_are_the_points_each_pad_meets_first() {
    use mission_sim::grasping::sensed_contacts;
    let g = Gripper::heap();
    let theta = g.params().max_opening_angle;
    let cone = g.params().friction.atan();
    let t = down_tcp(0.6);
    // stone flanks in the TCP frame: planes at y = ±0.4, with one bump each at opposite
    // pad edges (z = ±0.15), 3 cm proud
    let mut tcp_pts = Vec::new();
    for i in 0..9 {
        for k in 0..9 {
            let x = -0.45 + i as f64 * 0.05;
            let z = -0.16 + k as f64 * 0.04;
            tcp_pts.push(Point3::new(x, 0.4, z));
            tcp_pts.push(Point3::new(x, -0.4, z));
        }
    }
    let bump_l = Point3::new(-0.3, 0.43, 0.15);
    let bump_r = Point3::new(-0.3, -0.43, -0.15);
    tcp_pts.push(bump_l);
    tcp_pts.push(bump_r);
    let world: Vec<Point3<f64>> = tcp_pts.iter().map(|p| t * p).collect();
    let c = sensed_contacts(&g, &t, theta, &world).unwrap();
    assert!((c.points[0] - bump_l).norm() < 1e-9, "{c:?}");
    assert!((c.points[1] - bump_r).norm() < 1e-9, "{c:?}");
    // the squeeze line leans atan(0.3 / 0.86) = 19.2° across the pads, plus the pads' own
    // angles: within μ = 0.5's cone here, outside it with a 10° margin
    let s = c.squeeze(&g).unwrap();
    assert!(s.worst() > (0.3f64 / 0.86).atan() - 1e-6, "{s:?}");
    assert!(s.worst() < cone, "{s:?}");
    // a pad that sees nothing: no prediction
    let left_only: Vec<Point3<f64>> = world
        .iter()
        .copied()
        .filter(|p| (t.inverse() * p).y > 0.0)
        .collect();
    assert!(sensed_contacts(&g, &t, theta, &left_only).is_none());
}

/// Points on the sphere of `radius` about `c`, about `n` of them (Fibonacci lattice).
fn sphere_points(c: Point3<f64>, radius: f64, n: usize) -> Vec<Point3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            c + Vector3::new(r * a.cos(), r * a.sin(), z) * radius
        })
        .collect()
}

#[test]
fn grasps_with_unseen_contacts_go_last() {
    use mission_sim::field::pick_contacts;
    use mission_sim::grasping::PointHash;
    let (_, grasps, t_pick, _) = sphere_plan(0.5);
    let c = t_pick * Point3::origin();
    let all = sphere_points(c, 0.5, 4000);
    let r = 0.05;
    let rules = PickRules {
        seen_contact_radius: Some(r),
        distinct_retry: None,
        ..PickRules::default()
    };
    let order: Vec<&RankedGrasp> = grasps.iter().collect();
    // the whole sphere seen: every planned contact lies on it, the planner's order stays
    let seen_all = PointHash::new(&all, r);
    let kept = rules.seen_contacts(order.clone(), &seen_all);
    assert!(kept.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
    // only the half with x > 0 seen: grasps with both contacts there first
    let half: Vec<Point3<f64>> = all.iter().filter(|p| p.x > c.x).copied().collect();
    let seen_half = PointHash::new(&half, r);
    let next = rules.seen_contacts(order.clone(), &seen_half);
    assert_eq!(next.len(), grasps.len());
    let pass = |g: &RankedGrasp| pick_contacts(g).iter().all(|p| seen_half.any_within(p, r));
    let n_pass = next.iter().filter(|g| pass(g)).count();
    assert!(
        n_pass > 0 && n_pass < grasps.len(),
        "{n_pass} of {}",
        grasps.len()
    );
    assert!(next[..n_pass].iter().all(|g| pass(g)));
    assert!(next[n_pass..].iter().all(|g| !pass(g)));
    // a passing grasp's contacts really lie on the seen half (within the radius)
    for g in &next[..n_pass] {
        for p in pick_contacts(g) {
            assert!(p.x > c.x - r, "{p:?}");
        }
    }
    // the rule off: the planner's order
    let off = PickRules {
        distinct_retry: None,
        ..PickRules::default()
    };
    let same = off.seen_contacts(order.clone(), &seen_half);
    assert!(same.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
}

#[test]
fn grasps_with_contacts_high_on_the_pads_go_last() {
    use mission_sim::field::{pick_contacts, planned_contact_tip_heights};
    let (g, grasps, _, _) = sphere_plan(0.5);
    // the heights above the tips by another route: the contacts moved to the pick, in the
    // pick TCP frame, against the tip of a jaw at its contact angle
    let len = g.params().jaw_length;
    for r in &grasps {
        let h = planned_contact_tip_heights(&g, r);
        let pts = pick_contacts(r);
        for k in 0..2 {
            let q = r.t_map_tcp_pick.inverse() * pts[k];
            let want = q.x - g.tip_x(r.contact_angles[k]);
            assert!((h[k] - want).abs() < 1e-6, "{h:?} vs {want}");
            // a contact lies on its jaw: between the tip and the palm
            assert!(h[k] > -0.05 && h[k] < len + 0.05, "{h:?}");
        }
    }
    let worst: Vec<f64> = grasps
        .iter()
        .map(|r| {
            planned_contact_tip_heights(&g, r)
                .into_iter()
                .fold(f64::MIN, f64::max)
        })
        .collect();
    let mut sorted = worst.clone();
    sorted.sort_by(f64::total_cmp);
    let depth = sorted[sorted.len() / 2];
    let rules = PickRules {
        tip_contact_depth: Some(depth),
        distinct_retry: None,
        ..PickRules::default()
    };
    let order: Vec<&RankedGrasp> = grasps.iter().collect();
    let next = rules.tip_contacts(&g, order.clone());
    assert_eq!(next.len(), grasps.len());
    let pass = |r: &RankedGrasp| {
        planned_contact_tip_heights(&g, r)
            .iter()
            .all(|h| *h <= depth)
    };
    let n_pass = grasps.iter().filter(|r| pass(r)).count();
    assert!(
        n_pass > 0 && n_pass < grasps.len(),
        "{n_pass} of {}",
        grasps.len()
    );
    assert!(next[..n_pass].iter().all(|r| pass(r)));
    assert!(next[n_pass..].iter().all(|r| !pass(r)));
    // stable: the passing grasps keep the planner's order
    let ranks: Vec<usize> = next[..n_pass].iter().map(|r| r.rank).collect();
    assert!(ranks.windows(2).all(|w| w[0] < w[1]), "{ranks:?}");
    // off: the planner's order
    let off = PickRules {
        distinct_retry: None,
        ..PickRules::default()
    };
    let same = off.tip_contacts(&g, order.clone());
    assert!(same.iter().zip(&order).all(|(a, b)| std::ptr::eq(*a, *b)));
}
