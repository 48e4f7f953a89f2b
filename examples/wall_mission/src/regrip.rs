//! (session 27) The bottom measured instead of guessed: set the held stone down on its side,
//! grasp it again and spin it once more (`--regrip-scan`).
//!
//! The inventory's spin scan turns the held stone about the tool axis, which points up at a
//! grasp from above; the cabin LiDARs (3.55 m up) look down on it, so the stone's bottom
//! (what it stood on, the far end from the palm) is never seen, and the jaws cover two
//! patches of its sides (session 26's probes: the reconstruction's error is largest there).
//! A second view of the bottom from the held pose is not possible: at the spin scan's pose
//! HEAP's wrist reaches tilts of the tool axis of about −45…+15° only (session 27, traced
//! 2-stone runs), never one that turns the bottom towards the cabin.
//! So here the stone is set down turned by a quarter turn about the closing axis (it lands
//! on a side; its bottom now faces sideways), located on a rescan, picked again with a grasp
//! planned on the first reconstruction, spun in front of the cabin again, and that second
//! scan is fitted to the first reconstruction in the TCP frame ([`crate::inhand_spin_fit`]):
//! its points, moved into the first scan's frame, join the first scan's.

use grasp2jaw::ObjectModel;
use mission_sim::field::{Ctx, PickEnd};
use mission_sim::mesh::Mesh;
use mission_sim::report::{StageTimer, StoneRecord};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// How [`regrip_scan`] ended, and where the stone is.
#[derive(Debug, Clone)]
pub enum Regrip {
    /// Still held by the first grasp (nothing moved it): the caller sets it down as usual.
    FirstHold(String),
    /// On the ground after the turned set-down, at the believed model pose `t_map_model`
    /// (model frame = the first scan's TCP frame moved to `com`): the second pick failed.
    OnGround {
        /// Why the second pick or its fit failed.
        why: String,
        /// The belief of the model pose in the map.
        t_map_model: Isometry3<f64>,
    },
    /// Held by the second grasp. `t_tcp1_tcp2` is the second TCP frame in the first's
    /// (from the fit of the second scan, or from the belief when the fit failed, then
    /// `cloud` is empty); `cloud` is the second scan in the first TCP frame, `boxes` the
    /// gripper's boxes of the second hold in the first TCP frame (8 corners each), and
    /// `t_map_tcp_pick` the second grasp's pick pose.
    Held {
        /// The second TCP frame in the first.
        t_tcp1_tcp2: Isometry3<f64>,
        /// The second spin scan in the first TCP frame (empty: no fit).
        cloud: Vec<Point3<f64>>,
        /// The gripper's boxes of the second hold in the first TCP frame.
        boxes: Vec<[Point3<f64>; 8]>,
        /// The second grasp's pick pose (the set-down goes back there).
        t_map_tcp_pick: Isometry3<f64>,
        /// The fit's support (share of model samples with a scan point within 4 cm).
        support: f64,
        /// Why there is no second scan, if there is none.
        why: Option<String>,
    },
}

/// Waypoints from `a` to `b` with at most 15° of rotation between two (the translation
/// interpolated alike).
fn rotation_steps(a: &Isometry3<f64>, b: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
    let angle = a.rotation.angle_to(&b.rotation);
    let n = (angle / 15f64.to_radians()).ceil() as usize;
    mission_sim::heap_motion::interpolate_poses(a, b, n)
}

/// How far the open jaws back off along the tool's x axis after the turned release, m.
pub const TURNED_BACK_OFF: f64 = 0.15;

/// Opens the jaws at the turned release pose `t_rel`, backs the tool off by
/// [`TURNED_BACK_OFF`] along its x axis, then turns it back up along `turn_path` (the turn
/// that brought the stone down, reversed and moved by the back-off): a back-off along the
/// turned tool's x axis alone (`release_and_back_off`) leaves the arm low with the tool near
/// the horizontal, where HEAP's tool pitch refuses every next motion. A return that HEAP
/// does not make falls back to the plain back-off. The caller settles.
///
/// # Errors
/// The release fails.
fn turned_release_and_back_off(
    ctx: &mut Ctx<'_>,
    t_rel: &Isometry3<f64>,
    turn_path: &[Isometry3<f64>],
) -> Result<(), String> {
    ctx.world.release().map_err(|e| e.to_string())?;
    let shift = t_rel.rotation * Vector3::x() * TURNED_BACK_OFF;
    let mut up: Vec<Isometry3<f64>> = vec![*t_rel];
    up.extend(
        turn_path
            .iter()
            .rev()
            .map(|t| Translation3::from(shift) * t),
    );
    if ctx.plan_and_move(&up, true).is_ok() {
        return Ok(());
    }
    if mission_sim::field::trace_enabled() {
        eprintln!("[trace] regrip: the turn back up after the release failed; plain back-off");
    }
    let plain = *t_rel * Translation3::new(0.6, 0.0, 0.0);
    let _ = ctx.plan_and_move(&[*t_rel, plain], true);
    Ok(())
}

/// Of the second scan's points (first TCP frame), the clusters ([`crate::point_clusters`],
/// 0.1 m cells, at least 30 points) with a point within 0.1 m of the first
/// reconstruction's surface (`samples` about `com`): the stone's own surface, also where
/// the first reconstruction guessed it wrong by more, and none of what else the scan saw
/// apart from it (session 27, 12-stone s6: one merged scan added 0.7 m of surface that is
/// not the stone's).
pub fn attached_points(
    cloud: &[Point3<f64>],
    samples: &[Point3<f64>],
    com: &Point3<f64>,
) -> Vec<Point3<f64>> {
    let shifted: Vec<Point3<f64>> = samples.iter().map(|p| p + com.coords).collect();
    let Ok(tree) = icp_slam::PointTree::new(&shifted) else {
        return Vec::new();
    };
    crate::point_clusters(cloud, 0.1, 30)
        .into_iter()
        .filter(|cl| cl.iter().any(|p| tree.nearest(p).1.sqrt() < 0.1))
        .flatten()
        .collect()
}

/// The first scan's reconstruction and hold, as [`regrip_scan`] needs them.
pub struct FirstHold<'a> {
    /// The reconstruction, TCP frame of the first hold.
    pub mesh: &'a Mesh,
    /// Its centre of mass, TCP frame (the model frame's origin).
    pub com: Point3<f64>,
    /// Its mass, kg.
    pub mass: f64,
    /// The first grasp's pick pose (the stone is set down there).
    pub t_map_tcp_pick: Isometry3<f64>,
    /// The stone's segment points where it lay (the ground cut of the rescan).
    pub segpts: &'a [Point3<f64>],
    /// Least support of the second scan's fit to take its points.
    pub min_support: f64,
    /// The seed of the grasp planner's model.
    pub seed: u64,
}

/// The turned release pose: the first hold's orientation `r_pick` turned by `roll` about
/// the tool (TCP x) axis and then by `turn` about the TCP y (closing) axis (the jaws stay
/// side by side), placed so that the model's centre of mass lies over `centre_xy` and the
/// reconstruction's lowest vertex `clearance` above `ground_z`.
#[allow(clippy::too_many_arguments)]
pub fn turned_release(
    mesh: &Mesh,
    com: &Point3<f64>,
    r_pick: &UnitQuaternion<f64>,
    roll: f64,
    turn: f64,
    centre_xy: [f64; 2],
    ground_z: f64,
    clearance: f64,
) -> Isometry3<f64> {
    let r = r_pick
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), turn);
    let low = mesh
        .vertices
        .iter()
        .map(|v| (r * v).z)
        .fold(f64::INFINITY, f64::min);
    let c = r * com;
    Isometry3::from_parts(
        Translation3::new(
            centre_xy[0] - c.x,
            centre_xy[1] - c.y,
            ground_z + clearance - low,
        ),
        r,
    )
}

/// Sets the held stone (first hold) down turned on its side where it was picked, picks it
/// again and spins it: see the module documentation. Only the robot's data are read.
pub fn regrip_scan(
    ctx: &mut Ctx<'_>,
    first: &FirstHold<'_>,
    rec: &mut StoneRecord,
    timer: &mut StageTimer,
) -> Regrip {
    let trace = mission_sim::field::trace_enabled();
    // the model frame: the first TCP frame moved to the centre of mass
    let mut model = first.mesh.clone();
    let com = first.com.coords;
    model.map_vertices(|p| p - com);
    let Ok(object) = ObjectModel::new(
        model.vertices.clone(),
        model.triangles.clone(),
        0.04,
        first.seed,
    ) else {
        return Regrip::FirstHold("grasp model of the reconstruction failed".into());
    };
    let samples = mission_sim::field::sample_surface(&model, 0.04);
    // where the stone lay: its centre of mass at the first pick, and the ground there
    let c_pick = first.t_map_tcp_pick * first.com;
    let ground = crate::setdown_ground(&ctx.robot.map, first.segpts, &c_pick);
    let gz = ground
        .as_ref()
        .map(|g| g.height_at(c_pick.x, c_pick.y))
        .filter(|z| z.is_finite())
        .unwrap_or(ctx.robot.ground.offset / ctx.robot.ground.normal.z.max(0.1));
    // candidates: a quarter turn first, then less; the tool turned by 0 or 90 deg about its
    // axis first (which wrist joint the turn needs). Each: a transfer to the release
    // position 0.3 m up with the hold's orientation, then the turn along a straight path
    // down to the release pose (checked before it moves; a failed one leaves the arm
    // above); the first HEAP can make is taken
    let mut cands = Vec::new();
    for turn in [90.0, -90.0, 75.0, -75.0, 60.0, -60.0, 45.0, -45.0] {
        for roll in [0.0, 90.0] {
            cands.push((roll, turn));
        }
    }
    let mut why = String::from("no reachable turned set-down");
    let mut chosen = None;
    for (roll, turn) in cands {
        let t_rel = turned_release(
            first.mesh,
            &first.com,
            &first.t_map_tcp_pick.rotation,
            f64::to_radians(roll),
            f64::to_radians(turn),
            [c_pick.x, c_pick.y],
            gz,
            0.06,
        );
        if !ctx.robot.rig.reachable(&t_rel) {
            continue;
        }
        let above = Isometry3::from_parts(
            Translation3::from(t_rel.translation.vector + Vector3::z() * 0.3),
            first.t_map_tcp_pick.rotation,
        );
        if !ctx.robot.rig.reachable(&above) {
            continue;
        }
        let path = rotation_steps(&above, &t_rel);
        if let Err(e) = ctx.transfer_holding(&above, &[]) {
            why = format!("turned set-down transfer: {e}");
            continue;
        }
        if let Err(e) = ctx.plan_and_move(&path, true) {
            why = format!("turned set-down turn: {e}");
            continue;
        }
        chosen = Some((t_rel, roll, turn, path));
        break;
    }
    let Some((t_rel, roll, turn, path)) = chosen else {
        return Regrip::FirstHold(why);
    };
    if let Err(e) = turned_release_and_back_off(ctx, &t_rel, &path) {
        // the jaws opened where the arm was: the stone is on the ground near the release
        return Regrip::OnGround {
            why: format!("turned release: {e}"),
            t_map_model: t_rel * Translation3::from(com),
        };
    }
    mission_sim::field::settle_traced(&mut ctx.world.site, "turned set-down");
    // locate it on a rescan (the ground cut as the set-down's own-points fit)
    let guess = t_rel * Translation3::from(com);
    let c = Point3::from(guess.translation.vector);
    let scan = match ctx.robot.local_scan(ctx.world, &c, 1.5) {
        Ok(s) => s,
        Err(e) => {
            return Regrip::OnGround {
                why: format!("rescan after the turned set-down: {e}"),
                t_map_model: guess,
            };
        }
    };
    let own: Vec<Point3<f64>> = match &ground {
        Some(g) => scan
            .iter()
            .filter(|p| p.z > g.height_at(p.x, p.y) + 0.05)
            .copied()
            .collect(),
        None => scan.clone(),
    };
    let fit = [0.0, 0.03, 0.06]
        .iter()
        .filter_map(|dz| {
            let start = Translation3::new(0.0, 0.0, -dz) * guess;
            ctx.robot
                .relocalize_multistart(&samples, &own, &start, |_| true)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let mut t_map_model = fit.map_or(guess, |f| f.0);
    // the map around it from the rescan (the pick's grasp planning reads it)
    ctx.robot.map.retain(|p| (p - c).norm() > 1.2);
    ctx.robot.map.extend(scan);
    if trace {
        eprintln!(
            "[trace] regrip: turned set-down (roll {roll:.0} deg, turn {turn:.0} deg), located with rmse {}",
            fit.map_or("- (no fit)".to_string(), |f| format!("{:.4}", f.1))
        );
    }
    // the second pick on the first reconstruction
    ctx.robot.pick_own_points = own.clone();
    let mut obj = object;
    let mut t_pick = t_map_model;
    let picked = ctx.pick(
        &mut obj,
        &mut t_pick,
        &samples,
        None,
        first.mass,
        rec,
        timer,
    );
    t_map_model = t_pick;
    let g = match picked {
        Ok((PickEnd::Held, Some(g))) => g,
        Ok((PickEnd::Failed(r), _)) => {
            return Regrip::OnGround {
                why: format!("second pick: {r}"),
                t_map_model,
            };
        }
        Ok((PickEnd::Held, None)) => {
            return Regrip::OnGround {
                why: "second pick: no grasp".into(),
                t_map_model,
            };
        }
        Err(e) => {
            return Regrip::OnGround {
                why: format!("second pick: {e}"),
                t_map_model,
            };
        }
    };
    // the belief of the second hold: the model in the second TCP frame
    let t_tcp2_model_belief = g.t_map_tcp_pick.inverse() * t_map_model;
    let to_tcp1 = |t_tcp2_model: &Isometry3<f64>| {
        Isometry3::from(Translation3::from(com)) * t_tcp2_model.inverse()
    };
    let gripper = ctx.world.gripper_body.boxes.clone();
    let boxes2 = |t: &Isometry3<f64>| -> Vec<[Point3<f64>; 8]> {
        gripper.iter().map(|b| b.map(|p| t * p)).collect()
    };
    let spin = timer.time("regrip_spin_scan", || crate::spin_scan(ctx));
    let (cloud2, _) = match spin {
        Ok(x) => x,
        Err(e) => {
            let t = to_tcp1(&t_tcp2_model_belief);
            return Regrip::Held {
                boxes: boxes2(&t),
                t_tcp1_tcp2: t,
                cloud: Vec::new(),
                t_map_tcp_pick: g.t_map_tcp_pick,
                support: 0.0,
                why: Some(format!("second spin scan: {e}")),
            };
        }
    };
    let fit = crate::inhand_spin_fit(&ctx.robot.icp, &samples, &cloud2, &t_tcp2_model_belief);
    match fit {
        Some((t, _, support)) if support >= first.min_support => {
            let t1 = to_tcp1(&t);
            let moved: Vec<Point3<f64>> = cloud2.iter().map(|p| t1 * p).collect();
            Regrip::Held {
                boxes: boxes2(&t1),
                cloud: attached_points(&moved, &samples, &first.com),
                t_tcp1_tcp2: t1,
                t_map_tcp_pick: g.t_map_tcp_pick,
                support,
                why: None,
            }
        }
        f => {
            let t = to_tcp1(&f.map_or(t_tcp2_model_belief, |x| x.0));
            Regrip::Held {
                boxes: boxes2(&t),
                t_tcp1_tcp2: t,
                cloud: Vec::new(),
                t_map_tcp_pick: g.t_map_tcp_pick,
                support: f.map_or(0.0, |x| x.2),
                why: Some(format!(
                    "second scan's fit: {}",
                    f.map_or("none".to_string(), |x| format!(
                        "support {:.2} < {:.2}",
                        x.2, first.min_support
                    ))
                )),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WallMissionConfig;
    use crate::planprobe::{ShapeError, shape_error};
    use mission_sim::progress::Progress;
    use mission_sim::site::StoneId;

    /// One inventory step ([`crate::inventory_stone`]) of a lone 600 kg stone (site and
    /// stone of `seed`, laid in the flipping zone) with `--regrip-scan` on or off; the
    /// reconstruction's shape error against the true mesh (model frame; jaws = the first
    /// hold's gripper boxes, bottom = the 0.10 m the stone stood on before the pick), and
    /// whether the second hold's scan was used.
    fn inventory_shape(seed: u64, regrip: bool) -> (ShapeError, usize) {
        let cfg = WallMissionConfig {
            regrip_scan: regrip,
            ..WallMissionConfig::default()
        };
        let (site, stone) =
            crate::harness::lone_stone_site(&cfg, seed, 600.0, cfg.flip_zone, 0.4).unwrap();
        let (mut world, mut robot) = crate::harness::mapped_heap(&cfg, site, seed).unwrap();
        let t_stone0 = world.site.stone_pose(StoneId(0)).unwrap();
        // the segment: the map points on the true stone (set-up only)
        let true_pts: Vec<Point3<f64>> = mission_sim::field::sample_surface(&stone.mesh, 0.02)
            .iter()
            .map(|p| t_stone0 * p)
            .collect();
        let tree = icp_slam::PointTree::new(&true_pts).unwrap();
        let segpts: Vec<Point3<f64>> = robot
            .map
            .iter()
            .filter(|p| tree.nearest(p).1.sqrt() < 0.03)
            .copied()
            .collect();
        assert!(segpts.len() > 100, "{} segment points", segpts.len());
        let progress = Progress::new(1, true);
        let mut rec = StoneRecord::default();
        let mut timer = StageTimer::default();
        let inv = crate::inventory_stone(
            &mut world, &mut robot, 0, &progress, &segpts, &cfg, &mut rec, &mut timer,
        )
        .unwrap()
        .expect("the stone joins the inventory");
        let t_stone_model = inv.truth_stone_model.unwrap();
        let mi = t_stone_model.inverse();
        let mut truth = stone.mesh.clone();
        truth.map_vertices(|p| mi * p);
        let n_boxes = world.gripper_body.boxes.len();
        let boxes = &inv.gripper_boxes_model[..n_boxes];
        let lying = (t_stone0 * t_stone_model).rotation;
        let e = shape_error(&truth, &inv.mesh, boxes, 0.05, &lying, 0.10, 0.02).unwrap();
        // the second hold's boxes join the first's only when its scan was merged
        (e, inv.gripper_boxes_model.len() / n_boxes.max(1))
    }

    /// The second hold's scan measures what the first hold's jaws covered: the true surface
    /// there lies nearer the reconstruction (mean and p90), and the bottom and the rest do
    /// not get worse (session 27).
    #[test]
    fn the_regrip_scan_measures_under_the_first_jaws() {
        let (off, _) = inventory_shape(6, false);
        let (on, holds) = inventory_shape(6, true);
        assert_eq!(holds, 2, "the second hold's scan was merged");
        let (j0, j1) = (off.true_to_recon[1], on.true_to_recon[1]);
        eprintln!("off: {}\non: {}", off.line(), on.line());
        assert!(j0.n > 100 && j1.n > 100, "{j0:?} {j1:?}");
        assert!(
            j1.mean < 0.8 * j0.mean,
            "jaws mean {} -> {}",
            j0.mean,
            j1.mean
        );
        assert!(j1.p90 < 0.8 * j0.p90, "jaws p90 {} -> {}", j0.p90, j1.p90);
        for k in [0, 2] {
            let (a, b) = (off.true_to_recon[k], on.true_to_recon[k]);
            assert!(
                b.mean <= a.mean + 0.005,
                "region {k}: {} -> {}",
                a.mean,
                b.mean
            );
        }
    }

    #[test]
    fn points_apart_from_the_stone_are_left_out() {
        // the model: samples of a 0.6 m cube about its centre of mass at (0.1, 0, 0)
        let com = Point3::new(0.1, 0.0, 0.0);
        let mut samples = Vec::new();
        let mut cloud = Vec::new();
        for i in 0..=12 {
            for j in 0..=12 {
                let (a, b) = (-0.3 + 0.05 * i as f64, -0.3 + 0.05 * j as f64);
                samples.push(Point3::new(a, b, 0.3));
                // the scan: the cube's top, and its bottom 0.25 m lower than the model's
                cloud.push(com + Vector3::new(a, b, 0.3));
                cloud.push(com + Vector3::new(a, b, -0.55));
                // a blob 0.8 m away
                cloud.push(com + Vector3::new(a * 0.3 + 1.4, b * 0.3, 0.0));
            }
        }
        // the sides of the scan join its bottom to its top
        for k in 0..=17 {
            for i in 0..=12 {
                let z = 0.3 - 0.05 * k as f64;
                let a = -0.3 + 0.05 * i as f64;
                cloud.push(com + Vector3::new(a, -0.3, z));
            }
        }
        let kept = attached_points(&cloud, &samples, &com);
        assert!(
            kept.iter().all(|p| (p.x - com.x) < 1.0),
            "the blob is left out"
        );
        // the measured bottom, farther than 0.1 m from the model, is kept with the rest
        assert!(kept.iter().any(|p| (p.z + 0.55).abs() < 1e-9));
        assert_eq!(kept.len(), cloud.len() - 169);
    }

    #[test]
    fn the_turned_release_puts_the_centre_over_the_spot_and_the_bottom_above_the_ground() {
        let mesh = Mesh::convex_hull(&[
            Point3::new(-0.9, -0.3, -0.2),
            Point3::new(-0.1, -0.3, -0.2),
            Point3::new(-0.9, 0.3, -0.2),
            Point3::new(-0.1, 0.3, -0.2),
            Point3::new(-0.9, -0.3, 0.2),
            Point3::new(-0.1, -0.3, 0.2),
            Point3::new(-0.9, 0.3, 0.2),
            Point3::new(-0.1, 0.3, 0.2),
        ])
        .unwrap();
        let com = Point3::new(-0.5, 0.0, 0.0);
        // TCP x up at the pick
        let r = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z()).unwrap();
        let t = turned_release(
            &mesh,
            &com,
            &r,
            0.0,
            90f64.to_radians(),
            [3.0, 1.0],
            0.2,
            0.05,
        );
        let c = t * com;
        assert!((c.x - 3.0).abs() < 1e-9 && (c.y - 1.0).abs() < 1e-9, "{c}");
        let low = mesh
            .vertices
            .iter()
            .map(|v| (t * v).z)
            .fold(f64::INFINITY, f64::min);
        assert!((low - 0.25).abs() < 1e-9, "{low}");
        // a quarter turn: the tool axis is horizontal, the closing axis unchanged
        assert!((t.rotation * Vector3::x()).z.abs() < 1e-9);
        let y0 = r * Vector3::y();
        assert!((t.rotation * Vector3::y() - y0).norm() < 1e-9);
    }
}
