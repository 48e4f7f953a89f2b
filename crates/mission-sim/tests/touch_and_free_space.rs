//! Session 12: `Ctx::lower_until_touch` sets a carried stone on the terrain (which
//! `move_until_contact` does not sense), `Site::stone_contact_shifted` counts the terrain,
//! and `free_space_violation` tells a model at its true pose from one moved into space the
//! rays saw free.

mod support;

use mission_sim::field::{Ctx, ScanRays, free_space_violation, setup_heap};
use mission_sim::progress::Progress;
use mission_sim::site::StoneId;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// A site with no other stone and stone 0 carried `h` m above the terrain under the TCP,
/// which is parked at (5, 0, 3.4).
fn carried_over_ground(h: f64) -> (mission_sim::field::World, mission_sim::field::Robot) {
    let site = support::terrain_site(14.0, 3);
    let set = support::boulders();
    let (mut world, mut robot) = setup_heap(site, &Point3::new(5.0, 0.0, 3.4), 100, 1, 1).unwrap();
    let tcp = robot.rig.tcp_pose().unwrap();
    // put the stone's lowest vertex h above the terrain under it
    let stone = &set[1].1;
    let low = stone
        .mesh
        .vertices
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let gz = world.site.terrain().height_at(5.0, 0.0).unwrap();
    let t_world_stone = Isometry3::translation(5.0, 0.0, gz + h - low);
    assert!(
        t_world_stone.translation.z + low < tcp.translation.z - 0.3,
        "the stone must hang under the TCP"
    );
    let id = world
        .site
        .add_stone("carried", stone, &t_world_stone)
        .unwrap();
    world.site.set_stone_carried(id, true).unwrap();
    world.carried = Some((id, tcp.inverse() * t_world_stone));
    world.site.refresh_queries();
    (world, robot)
}

#[test]
fn contact_counts_the_terrain_and_penetration_does_not() {
    let (world, _) = carried_over_ground(0.10);
    let id = StoneId(0);
    let down = Vector3::new(0.0, 0.0, -0.2);
    // 0.2 m down the stone is 10 cm in the ground: only the contact query sees it
    let c = world.site.stone_contact_shifted(id, &down).unwrap();
    let p = world.site.stone_penetration_shifted(id, &down).unwrap();
    assert!(c > 0.05, "contact with the terrain {c}");
    assert_eq!(p, 0.0, "stone-stone penetration {p}");
    // where it hangs it touches nothing
    let c0 = world
        .site
        .stone_contact_shifted(id, &Vector3::zeros())
        .unwrap();
    assert_eq!(c0, 0.0);
}

#[test]
fn lowering_stops_on_the_ground() {
    let (mut world, mut robot) = carried_over_ground(0.15);
    let progress = Progress::new(1, true);
    let z0 = world.site.stone_pose(StoneId(0)).unwrap().translation.z;
    let mut ctx = Ctx {
        world: &mut world,
        robot: &mut robot,
        progress: &progress,
    };
    let dz = ctx.lower_until_touch(0.4, 0.005, 0.005).unwrap();
    let z1 = ctx.world.site.stone_pose(StoneId(0)).unwrap().translation.z;
    assert!(
        (z0 - z1 - dz).abs() < 1e-6,
        "lowered {dz}, stone went {}",
        z0 - z1
    );
    // it went down about the 15 cm gap (the terrain under the footprint is not flat, so
    // the first touch can come a little earlier), not the full 0.4 m
    assert!(dz > 0.05 && dz < 0.2, "lowered {dz} m");
    let here = ctx
        .world
        .site
        .stone_contact_shifted(StoneId(0), &Vector3::zeros())
        .unwrap();
    assert!(here <= 0.005, "pressing {here} m where it stopped");
    let further = ctx
        .world
        .site
        .stone_contact_shifted(StoneId(0), &Vector3::new(0.0, 0.0, -0.01))
        .unwrap();
    assert!(further > 0.0, "1 cm further down it touches ({further})");
    // a bad step is an error, not a panic
    assert!(ctx.lower_until_touch(0.4, 0.0, 0.005).is_err());
}

/// Points on a box's faces (half extents `h`, centred at `c`), every `step`.
fn box_surface(c: &Point3<f64>, h: [f64; 3], step: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let n = |e: f64| (2.0 * e / step).ceil() as i64;
    for ax in 0..3 {
        let (u, v) = ((ax + 1) % 3, (ax + 2) % 3);
        for s in [-1.0, 1.0] {
            for i in 0..=n(h[u]) {
                for j in 0..=n(h[v]) {
                    let mut p = [0.0; 3];
                    p[ax] = s * h[ax];
                    p[u] = -h[u] + i as f64 * step;
                    p[v] = -h[v] + j as f64 * step;
                    out.push(c + Vector3::new(p[0], p[1], p[2]));
                }
            }
        }
    }
    out
}

/// Rays from `o` to the first hit on an axis-aligned box or on the plane z = 0 behind it.
fn scan_box_on_ground(o: &Point3<f64>, c: &Point3<f64>, h: [f64; 3]) -> ScanRays {
    let mut pts = Vec::new();
    let to = c - o;
    let az0 = to.y.atan2(to.x);
    let el0 = to.z.atan2(to.xy().norm());
    for i in -60..=60 {
        for j in -40..=40 {
            let az = az0 + i as f64 * 0.004;
            let el = el0 + j as f64 * 0.004;
            let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            // slab test against the box
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            for k in 0..3 {
                let (lo, hi) = (c[k] - h[k], c[k] + h[k]);
                if d[k].abs() < 1e-12 {
                    if o[k] < lo || o[k] > hi {
                        t0 = f64::INFINITY;
                    }
                    continue;
                }
                let (a, b) = ((lo - o[k]) / d[k], (hi - o[k]) / d[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            let hit_box = (t0 <= t1 && t0.is_finite()).then_some(t0);
            let hit_ground = (d.z < -1e-9).then(|| -o.z / d.z);
            let t = match (hit_box, hit_ground) {
                (Some(a), Some(b)) => a.min(b),
                (a, b) => match a.or(b) {
                    Some(t) => t,
                    None => continue,
                },
            };
            pts.push(o + d * t);
        }
    }
    (*o, pts)
}

#[test]
fn free_space_tells_the_true_pose_from_a_tipped_one() {
    // a 1.0 x 0.6 x 0.4 m block lying flat on the ground, seen from 6 m away and 4 m up
    let h = [0.5, 0.3, 0.2];
    let c = Point3::new(0.0, 0.0, 0.2);
    let o = Point3::new(-6.0, 1.0, 4.0);
    let rays = vec![scan_box_on_ground(&o, &c, h)];
    let model = box_surface(&Point3::origin(), h, 0.05);
    let at = |t: &Isometry3<f64>| -> Vec<Point3<f64>> { model.iter().map(|p| t * p).collect() };
    let truth = Isometry3::translation(c.x, c.y, c.z);
    let (f_true, n_true) = free_space_violation(&rays, &at(&truth), 0.5f64.to_radians(), 0.05);
    assert!(n_true > 50, "tested {n_true}");
    assert!(f_true < 0.02, "true pose violates {f_true}");
    // the belief of a stone that did not tip: standing on its end (tipped 90 deg about y),
    // 0.5 m tall where the scan saw ground and the top of a flat block
    let tipped = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 90f64.to_radians()),
    );
    let (f_tip, n_tip) = free_space_violation(&rays, &at(&tipped), 0.5f64.to_radians(), 0.05);
    assert!(n_tip > 50, "tested {n_tip}");
    assert!(f_tip > 0.1, "tipped pose violates only {f_tip}");
    // no rays: nothing tested
    assert_eq!(free_space_violation(&[], &at(&truth), 0.01, 0.05), (0.0, 0));
}
