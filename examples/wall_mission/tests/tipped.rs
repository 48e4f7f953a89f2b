//! Session 12, the believed as-built pose of a stone that tipped on release (hand-made
//! geometry, no site): a 1.0 x 0.6 x 0.4 m block was released standing on its end and fell
//! flat. ICP from the planned (standing) pose alone ends standing or finds nothing; the
//! rest poses of the block released at that pose in the planner's physics give starts
//! from which the fit lands on the block where the scan saw it.

mod support;

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{ElevationMap, WallConfig, WallStone};
use mission_sim::adapters::IcpAlign;
use mission_sim::field::ScanRays;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use wall_mission::{DENSITY, rest_poses, select_fit};

const H: [f64; 3] = [0.5, 0.3, 0.2];

fn block_surface(step: f64) -> Vec<Point3<f64>> {
    support::block_surface(H, step)
}

/// Rays from `o` towards the block at pose `t` (world): the first hit on it or on the
/// ground z = 0.
fn scan(o: &Point3<f64>, t: &Isometry3<f64>) -> ScanRays {
    let mut pts = Vec::new();
    let c = Point3::from(t.translation.vector);
    let to = c - o;
    let (az0, el0) = (to.y.atan2(to.x), to.z.atan2(to.xy().norm()));
    let ol = t.inverse() * o;
    for i in -70..=70 {
        for j in -50..=50 {
            let (az, el) = (az0 + i as f64 * 0.004, el0 + j as f64 * 0.004);
            let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            // slab test in the block's frame
            let dl = t.rotation.inverse() * d;
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            for k in 0..3 {
                let (a, b) = ((-H[k] - ol[k]) / dl[k], (H[k] - ol[k]) / dl[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            let ground = (d.z < -1e-9).then(|| -o.z / d.z);
            let hit = if t0 <= t1 {
                Some(ground.map_or(t0, |g| g.min(t0)))
            } else {
                ground
            };
            if let Some(h) = hit {
                pts.push(o + d * h);
            }
        }
    }
    (*o, pts)
}

/// Mean distance from the block's surface points at `a` to the nearest at `b` (the
/// block's symmetric poses are the same block).
fn surface_gap(samples: &[Point3<f64>], a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let pb: Vec<Point3<f64>> = samples.iter().map(|p| b * p).collect();
    samples
        .iter()
        .map(|p| {
            let q = a * p;
            pb.iter()
                .map(|r| (r - q).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / samples.len() as f64
}

#[test]
fn a_tipped_block_is_found_from_its_rest_poses() {
    let terrain = ElevationMap::flat(-4.0, -4.0, 4.0, 4.0, 0.2, 0.0).expect("flat map");
    let wcfg = WallConfig::default();
    let stone = WallStone::new(
        "block",
        &StoneMesh::cuboid(Vector3::new(1.0, 0.6, 0.4)),
        DENSITY,
    )
    .expect("block");
    // planned (as the stone was released): on its 0.6 x 0.4 end, tilted 35 deg about y,
    // past the 21.8 deg at which the 1 m tall block on its 0.4 m base tips over
    let planned = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.52),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (90f64 + 35.0).to_radians()),
    );
    let starts = rest_poses(&terrain, &[], &stone, &planned, &wcfg);
    assert!(!starts.is_empty(), "no rest pose");
    // every rest pose lies flat (a 0.4 m thickness: the centre 0.2 m up), not standing
    for s in &starts {
        assert!(
            s.translation.z < 0.32,
            "a rest pose stands: centre at z {}",
            s.translation.z
        );
    }
    // the truth: where one of them says it fell, shifted by 4 cm and turned 4 deg (the
    // real stone does not follow the planner's physics exactly)
    let truth = starts[0]
        * Isometry3::from_parts(
            Translation3::new(0.04, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians()),
        );
    let rays = vec![
        scan(&Point3::new(-6.0, 1.0, 4.0), &truth),
        scan(&Point3::new(-6.0, -1.5, 4.0), &truth),
    ];
    let samples = block_surface(0.05);
    let own: Vec<Point3<f64>> = rays
        .iter()
        .flat_map(|(_, p)| p.iter().copied())
        .filter(|p| p.z > 0.05)
        .collect();
    assert!(own.len() > 500, "{} own points", own.len());
    let icp = IcpAlign::default();
    let gap = |t: &Isometry3<f64>| surface_gap(&samples, t, &truth);
    // from the planned pose alone: standing, or no fit
    let alone = select_fit(&icp, &samples, &own, &rays, &terrain, &[planned], None);
    if let Some((t, _)) = &alone {
        assert!(
            gap(t) > 0.08,
            "ICP from the planned pose found it ({})",
            gap(t)
        );
    }
    // from the planned pose and the rest poses: on the block the scan saw
    let mut all = vec![planned];
    all.extend(starts.iter().copied());
    let (t, rmse) = select_fit(&icp, &samples, &own, &rays, &terrain, &all, None)
        .expect("a fit from the rest starts");
    assert!(
        gap(&t) < 0.02,
        "fit {} m from the block (rmse {rmse})",
        gap(&t)
    );
}
