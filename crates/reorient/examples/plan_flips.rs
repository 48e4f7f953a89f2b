//! Measures the reorientation planner on seeded stones and executes every planned flip in
//! rapier.
//!
//! `cargo run --release -p reorient --example plan_flips -- --stones 50 --seed 1`
//!
//! By default (since session 11) the flip ends on a cradle of posts (`--bed posts`,
//! [`reorient::PostCradle::default()`], changed with `--posts-count`, `--posts-radius`,
//! `--posts-height`, `--posts-tip`); `--bed trench` uses the library's default flipping bed
//! (`FlipBed::default()`, a trench; `--bed-depth`, `--bed-flank-deg`, `--bed-bottom`,
//! `--bed-end-deg`, `--bed-bottom-length`, `--bed-slot` change it); `--flat` flips onto the
//! flat pad. The intermediate
//! search uses the re-release check at 2 cm by default (`--rerelease H`, 0 = off);
//! `--robust-tilt-deg`, `--robust-shift`, `--attempts`, `--max-pert-deg` are further options.
//!
//! `--grasp-port on` (default `off`) adds the grasp-generator port
//! ([`reorient::plan_reorientation_generating`]): when the desired grasp is infeasible at a
//! settled pose, the planner asks the generator below, which is the same top-grasp generator
//! that produced the desired grasp (`top_grasps` at the placement orientation, `--yaws`,
//! `--tilt`), filtered by the same pick check at the settled pose. It sees only the
//! placement orientation and the settled pose it is asked about — nothing the mission would
//! not know.
//!
//! Stones come from `fixtures/stones/boulders/manifest.json` (binary PLY meshes) if it
//! exists, otherwise from `reorient::synthetic::stone` (convex, labelled "synthetic").
//! The two port adapters below are EXAMPLE ADAPTERS, not the mission's: a polyhedral
//! gripper-vs-ground/object check and an annulus/tilt reach model.

#![recursion_limit = "256"]

/// The bed when `--bed` is not given (session 11: the posts, by the README's rule).
const DEFAULT_BED: &str = "posts";

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reorient::*;

// ---------------------------------------------------------------- stone loading

type Mesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

fn read_ply(path: &Path) -> Result<Mesh, String> {
    let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let end = data
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or("no end_header")?;
    let header = std::str::from_utf8(&data[..end]).map_err(|e| e.to_string())?;
    let (mut nv, mut nf) = (0usize, 0usize);
    for l in header.lines() {
        let w: Vec<_> = l.split_whitespace().collect();
        if w.len() == 3 && w[0] == "element" {
            let n = w[2].parse().map_err(|_| "bad count")?;
            match w[1] {
                "vertex" => nv = n,
                "face" => nf = n,
                _ => {}
            }
        }
    }
    if !header.contains("binary_little_endian") {
        return Err("only binary_little_endian PLY is supported".into());
    }
    let mut p = end + 11;
    let f32_at = |p: usize| -> Result<f32, String> {
        data.get(p..p + 4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| "truncated".to_string())
    };
    let mut v = Vec::with_capacity(nv);
    for _ in 0..nv {
        v.push(Point3::new(
            f32_at(p)? as f64,
            f32_at(p + 4)? as f64,
            f32_at(p + 8)? as f64,
        ));
        p += 12;
    }
    let mut t = Vec::with_capacity(nf);
    for _ in 0..nf {
        let k = *data.get(p).ok_or("truncated")? as usize;
        p += 1;
        let mut idx = Vec::with_capacity(k);
        for _ in 0..k {
            let b = data.get(p..p + 4).ok_or("truncated")?;
            idx.push(i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u32);
            p += 4;
        }
        for j in 1..k.saturating_sub(1) {
            t.push([idx[0], idx[j], idx[j + 1]]);
        }
    }
    Ok((v, t))
}

struct Stone {
    id: String,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    density: f64,
}

fn load_boulders(over: Option<&String>) -> Option<Vec<Stone>> {
    let dir: PathBuf = match over {
        Some(d) => PathBuf::from(d),
        None => [
            env!("CARGO_MANIFEST_DIR"),
            "..",
            "..",
            "fixtures",
            "stones",
            "boulders",
        ]
        .iter()
        .collect(),
    };
    let text = std::fs::read_to_string(dir.join("manifest.json")).ok()?;
    let list: serde_json::Value = serde_json::from_str(&text).ok()?;
    let mut out = Vec::new();
    for e in list.as_array()? {
        let file = e.get("file")?.as_str()?;
        let density = e
            .get("density_kg_m3")
            .and_then(|d| d.as_f64())
            .unwrap_or(2700.0);
        match read_ply(&dir.join(file)) {
            Ok((vertices, triangles)) => out.push(Stone {
                id: e
                    .get("id")
                    .and_then(|i| i.as_str())
                    .unwrap_or(file)
                    .to_string(),
                vertices,
                triangles,
                density,
            }),
            Err(err) => eprintln!("skipping {file}: {err}"),
        }
    }
    (!out.is_empty()).then_some(out)
}

fn synthetic_stones(seed: u64, n: usize) -> Vec<Stone> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    (0..n)
        .map(|i| {
            let a = Vector3::new(
                rng.random_range(0.45..0.75),
                rng.random_range(0.35..0.55),
                rng.random_range(0.25..0.4),
            );
            let (vertices, triangles) = synthetic::stone(rng.random(), a, 0.12, 160);
            Stone {
                id: format!("syn{i:03}"),
                vertices,
                triangles,
                density: 2700.0,
            }
        })
        .collect()
}

// ---------------------------------------------------------------- EXAMPLE ADAPTERS

/// EXAMPLE ADAPTER for the reach port: annulus around the chassis whose outer radius
/// grows with the approach tilt (low, near-horizontal approaches only close to the
/// chassis), TCP height limits, and low tilts must face away from the chassis.
struct AnnulusReach {
    t_world_base: Isometry3<f64>,
}

impl Reach for AnnulusReach {
    fn reachable(&self, t_world_tcp: &Isometry3<f64>, _opening: f64) -> bool {
        let t = self.t_world_base.inverse() * t_world_tcp;
        let p = t.translation.vector;
        let a = t.rotation * Vector3::z();
        let tilt = (-a.z).clamp(-1.0, 1.0).asin(); // below horizontal
        let r = p.x.hypot(p.y);
        if tilt < -0.17 || p.z < -0.5 || p.z > 5.0 {
            return false;
        }
        let r_max = 4.0 + 5.0 * tilt.max(0.0).sin();
        if r < 1.8 || r > r_max {
            return false;
        }
        // near-horizontal approaches must point away from the chassis
        let h = Vector3::new(a.x, a.y, 0.0);
        if tilt < std::f64::consts::FRAC_PI_4 && h.norm() > 1e-6 {
            let radial = Vector3::new(p.x, p.y, 0.0).normalize();
            if h.normalize().dot(&radial) < 0.3 {
                return false;
            }
        }
        true
    }
}

/// EXAMPLE ADAPTER for the grasp port: the crate's own polyhedral gripper must clear the
/// flat ground (at the grasp and 0.5 m back along the approach, slightly more open) and not
/// penetrate the object; the TCP must satisfy the reach model.
struct PolyhedralGraspCheck<'a> {
    gripper: &'a GripperGeometry,
    /// The site's solid ground (world frame): flat, or flat with the flipping bed.
    ground: SolidGround,
    reach: &'a AnnulusReach,
}

impl GraspCheck for PolyhedralGraspCheck<'_> {
    fn check(
        &self,
        object: &ObjectModel,
        t_world_object: &Isometry3<f64>,
        grasp: &Grasp,
    ) -> Verdict {
        let ground = self.ground.transformed(&t_world_object.inverse());
        // cheap half-space test first (on flat ground most infeasible grasps hit it)
        if gripper_plane_clearance(
            self.gripper,
            grasp.opening,
            &grasp.t_object_tcp,
            &ground.planes,
        ) < 0.01
        {
            return Verdict::Collides;
        }
        let (clear, obj) = gripper_ground_clearance(
            self.gripper,
            grasp.opening,
            &grasp.t_object_tcp,
            object,
            &ground,
        );
        if clear < 0.01 || obj.is_none() {
            return Verdict::Collides;
        }
        let back = grasp.t_object_tcp * Translation3::new(0.0, 0.0, -0.5);
        let (clear, obj) = gripper_ground_clearance(
            self.gripper,
            (grasp.opening + 0.1).min(self.gripper.max_opening),
            &back,
            object,
            &ground,
        );
        if clear < 0.01 || obj.is_none() {
            return Verdict::Collides;
        }
        if !self
            .reach
            .reachable(&(t_world_object * grasp.t_object_tcp), grasp.opening)
        {
            return Verdict::Unreachable;
        }
        Verdict::Feasible
    }
}

// ---------------------------------------------------------------- scenario

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    // uniform (Shoemake)
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let q = nalgebra::Quaternion::new(
        (1.0 - u1).sqrt() * (2.0 * PI * u2).sin(),
        (1.0 - u1).sqrt() * (2.0 * PI * u2).cos(),
        u1.sqrt() * (2.0 * PI * u3).sin(),
        u1.sqrt() * (2.0 * PI * u3).cos(),
    );
    UnitQuaternion::from_quaternion(q)
}

/// Top grasps at the placement orientation: vertical approach, jaws closing horizontally;
/// the jaw tips must stay above a plane halfway between the stone's lowest point and its
/// centre of mass (in the wall the lower part is embedded among neighbours); one per
/// closing yaw (`n_yaws` over 180 deg), ranked by the distance of the contact axis to the
/// centre of mass (best first).
fn top_grasps(
    m: &ObjectModel,
    r_place: UnitQuaternion<f64>,
    gripper: &GripperGeometry,
    cfg: &RegraspConfig,
    n_yaws: usize,
    tilt: f64,
) -> Vec<Grasp> {
    let t_place = Isometry3::from_parts(Translation3::identity(), r_place);
    let inv = t_place.inverse();
    let low = m.lowest_height(&t_place);
    let com_z = (t_place * m.com()).z;
    let support = Plane::horizontal(low + 0.5 * (com_z - low)).transformed(&inv);
    let com = m.com();
    // approach directions (world): straight down, and with `tilt` > 0 also tilted by
    // `tilt` towards 6 azimuths (the end-effector's tilt tolerance at placement)
    let mut dirs = vec![(0.0, -Vector3::z())];
    if tilt > 0.0 {
        for j in 0..6 {
            let az = j as f64 * PI / 3.0;
            dirs.push((
                tilt,
                Vector3::new(tilt.sin() * az.cos(), tilt.sin() * az.sin(), -tilt.cos()),
            ));
        }
    }
    let mut all: Vec<(f64, f64, Grasp)> = Vec::new();
    for (t, d) in dirs {
        let approach = inv.rotation * d;
        for k in 0..n_yaws {
            let yaw = k as f64 * PI / n_yaws as f64;
            let y_world = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
            let y = inv.rotation * y_world;
            if let Ok(g) = grasp_along(m, gripper, cfg, &[support], &approach, &y, &com) {
                all.push((t, g.com_axis_distance, g.grasp));
            }
        }
    }
    // vertical approaches first, then by distance of the contact axis to the COM
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    all.into_iter().map(|x| x.2).collect()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str, d: u64| -> u64 {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let n_stones = get("--stones", 50) as usize;
    let seed = get("--seed", 1);
    let compare = get("--compare", 1) as usize;
    let n_ranked = get("--ranked", 1) as usize;
    // end-effector tilt tolerance at placement (deg): top grasps may approach up to this far
    // from the vertical
    let tilt = (get("--tilt", 0) as f64).to_radians();
    let n_yaws = get("--yaws", 12) as usize;
    let decomp = args.iter().any(|a| a == "--decomp");
    let verbose = args.iter().any(|a| a == "--verbose");
    // `--attempts-log`: one line per intermediate drop (settled, supported, verdict,
    // re-release, approach tilt of the desired grasp at the settled pose)
    let attempts_log = args.iter().any(|a| a == "--attempts-log");
    let uniform_placement = !args.iter().any(|a| a == "--stable-placement");
    let upper_bound = args.iter().any(|a| a == "--upper-bound");
    // `--only K`: plan only stone K of the seeded sequence (the same stone, placement and
    // initial pose as in the full run; the others are drawn but not planned), for diagnosis
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse::<usize>().ok());
    let fixtures = args
        .iter()
        .position(|a| a == "--fixtures")
        .and_then(|i| args.get(i + 1));
    let (pool, source) = match load_boulders(fixtures) {
        Some(p) => (p, "fixtures/stones/boulders"),
        None => (synthetic_stones(seed, 64), "synthetic"),
    };
    let approx = if decomp {
        CollisionApprox::ConvexDecomposition { resolution: 32 }
    } else {
        CollisionApprox::ConvexHull
    };
    let gripper = GripperGeometry::heap_like();
    let mut cfg = ReorientConfig::default();
    cfg.flip.zone_in_base = [0.0, 4.0];
    // the flipping bed (default: `FlipBed::default()`, a 0.4 m deep V-groove with 30°
    // flanks beside the pad); `--flat` flips onto the flat pad as in the dissertation
    let flat = args.iter().any(|a| a == "--flat");
    if !flat {
        let mut bed = FlipBed::default();
        let getf = |k: &str| {
            args.iter()
                .position(|a| a == k)
                .and_then(|i| args.get(i + 1))
                .and_then(|s| s.parse::<f64>().ok())
        };
        if let Some(d) = getf("--bed-depth") {
            bed.depth = d;
        }
        if let Some(a) = getf("--bed-flank-deg") {
            bed.flank_angle = a.to_radians();
        }
        if let Some(w) = getf("--bed-bottom") {
            bed.bottom_width = w;
        }
        if let Some(a) = getf("--bed-end-deg") {
            bed.end_flank_angle = (a > 0.0).then(|| a.to_radians());
        }
        if let Some(l) = getf("--bed-bottom-length") {
            bed.bottom_length = l;
        }
        if let Some(w) = getf("--bed-slot") {
            bed.slot_width = w;
        }
        let bed_kind = args
            .iter()
            .position(|a| a == "--bed")
            .and_then(|i| args.get(i + 1))
            .map_or(DEFAULT_BED, String::as_str);
        if !matches!(bed_kind, "posts" | "trench") {
            eprintln!("plan_flips: --bed must be posts or trench, not {bed_kind}");
            std::process::exit(2);
        }
        if bed_kind == "posts" {
            let mut p = PostCradle::default();
            if let Some(n) = getf("--posts-count") {
                p.count = n as usize;
            }
            if let Some(r) = getf("--posts-radius") {
                p.circle_radius = r;
            }
            if let Some(h) = getf("--posts-height") {
                p.height = h;
            }
            if let Some(r) = getf("--posts-tip") {
                p.tip_radius = r;
            }
            bed.posts = Some(p);
        }
        cfg.flip.bed = Some(bed);
    }
    let site_ground = match &cfg.flip.bed {
        Some(b) => b.solid_world(&cfg.flip.t_world_base, cfg.flip.ground_height),
        None => SolidGround::flat(cfg.flip.ground_height),
    };
    if let Some(d) = args
        .iter()
        .position(|a| a == "--max-drop")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse::<f64>().ok())
    {
        cfg.regrasp.max_drop_offset = d;
        cfg.regrasp.drop_offset_steps = (d / 0.04).ceil() as usize;
    }
    cfg.intermediate.feasible_to_compare = compare;
    // robustness margins of the plan-time grasp check (the after-execution check is nominal)
    let getf = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse::<f64>().ok())
    };
    if let Some(d) = getf("--robust-tilt-deg") {
        cfg.intermediate.robust_tilt = d.to_radians();
    }
    if let Some(d) = getf("--robust-shift") {
        cfg.intermediate.robust_shift = d;
    }
    // intermediate search budget (default: 30 drops, perturbations up to 90 deg)
    if let Some(n) = getf("--attempts") {
        cfg.intermediate.max_attempts = n.max(1.0) as usize;
    }
    // reproducibility check of a feasible intermediate pose: released again from 2 cm (the
    // flip's release gap) it must come back (`--rerelease 0` turns it off)
    cfg.intermediate.rerelease_height = getf("--rerelease").unwrap_or(0.02);
    if let Some(d) = getf("--max-pert-deg") {
        cfg.intermediate.max_perturbation = d.to_radians();
    }
    // rest-pose search before the perturbed drops (`--rest-poses 0`: session-4 search only)
    if let Some(n) = getf("--rest-poses") {
        cfg.intermediate.rest_pose_candidates = n.max(0.0) as usize;
    }
    // (session 10) `--force-flip on|off` (default on): plan a flip even when the first
    // intermediate pose needs none, so every stone is a flip problem; the natural count
    // (plans whose first pose needed no flip) is reported as `no_flip_needed_natural`
    cfg.force_flip = args
        .iter()
        .position(|a| a == "--force-flip")
        .and_then(|i| args.get(i + 1))
        .is_none_or(|v| v != "off");
    // (session 10) `--landing-shift M`: shifted releases onto posts (default 0.003 m, 0 = off)
    if let Some(d) = getf("--landing-shift") {
        cfg.post_landing_shift = d;
    }
    // (session 11) `--recentre N`: re-centring steps of the reorientation grasp when one jaw
    // stops short (default 2, 0 = the session-10 grasp)
    if let Some(n) = getf("--recentre") {
        cfg.regrasp.recentre_steps = n.max(0.0) as usize;
    }
    // (session 11) `--max-tilt-from-vertical DEG`: the reorientation grasp's approach at most
    // this far from the vertical at the pick and the release (default off)
    if let Some(d) = getf("--max-tilt-from-vertical") {
        cfg.regrasp.max_approach_tilt = Some(d.to_radians());
    }
    // (session 10) `--cradle-margin M`: centre of mass inside the posts' contact triangle
    if let Some(d) = getf("--cradle-margin") {
        cfg.intermediate.cradle_com_margin = d;
    }
    let reach = AnnulusReach {
        t_world_base: cfg.flip.t_world_base,
    };
    let grasp_port = args
        .iter()
        .position(|a| a == "--grasp-port")
        .and_then(|i| args.get(i + 1))
        .is_some_and(|v| v == "on");
    let mut regenerated_plans = 0usize;
    let mut initial_has_generated = 0usize;
    let mut generator_after_exec = 0usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut feasible = 0usize;
    let mut within = 0usize;
    let mut grasp_free_after = 0usize;
    let mut executed = 0usize;
    let mut times = Vec::new();
    let mut flip_angles = Vec::new();
    let mut exec_err = Vec::new();
    let mut failures: BTreeMap<String, usize> = BTreeMap::new();
    let mut not_needed_repicks = 0usize;
    let mut natural_no_flip = 0usize;
    let mut zone_drift_1cm = 0usize;
    let mut initial_already_feasible = 0usize;
    let mut model_seconds = Vec::new();
    let mut drops = Vec::new();
    let mut two_flips = 0usize;
    let mut no_flip = 0usize;
    let mut desired_rank: BTreeMap<usize, usize> = BTreeMap::new();
    let (mut ub_found, mut ub_tested) = (0usize, 0usize);
    let mut placement_redraws = 0usize;
    let mut fail_rest_tilt = Vec::new();
    let mut fail_rest_clearance = Vec::new();
    let mut fail_rest_most_clear = Vec::new();
    for i in 0..n_stones {
        let st = &pool[rng.random_range(0..pool.len())];
        let t_model = Instant::now();
        let m = match ObjectModel::new(
            st.vertices.clone(),
            st.triangles.clone(),
            st.density,
            approx,
        ) {
            Ok(m) => m,
            Err(e) => {
                *failures.entry(format!("bad_mesh:{e}")).or_default() += 1;
                continue;
            }
        };
        model_seconds.push(t_model.elapsed().as_secs_f64());
        // random desired placement orientation and its top grasp. Default: uniform on SO(3)
        // (the scenario: the planner may ask for any orientation);
        // `--stable-placement` draws a physically stable orientation (random drop, settled)
        // tilted by up to 15 deg and yawed at random instead.
        let mut desired = None;
        for _ in 0..10 {
            let r_place = if uniform_placement {
                random_rotation(&mut rng)
            } else {
                let r = random_rotation(&mut rng);
                let s = settle(
                    &m,
                    &Ground::default(),
                    &Isometry3::from_parts(Translation3::new(0.0, 0.0, 2.0), r),
                    &cfg.intermediate.settle,
                )
                .expect("settle");
                let tilt_axis = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.0,
                );
                let tilt = UnitQuaternion::from_scaled_axis(
                    tilt_axis.try_normalize(1e-9).unwrap_or(Vector3::x())
                        * rng.random_range(0.0..15f64.to_radians()),
                );
                let yaw =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-PI..PI));
                tilt * yaw * s.t_world_object.rotation
            };
            // the placement planner's stand-in keeps the session-10 grasp (no re-centring),
            // so the desired grasps, and with them the 50 problems, are unchanged
            let place_cfg = RegraspConfig {
                recentre_steps: 0,
                ..cfg.regrasp
            };
            let gs = top_grasps(&m, r_place, &gripper, &place_cfg, n_yaws, tilt);
            if !gs.is_empty() {
                desired = Some(gs);
                break;
            }
            placement_redraws += 1;
        }
        let Some(mut ranked) = desired else {
            *failures.entry("no_desired_grasp".into()).or_default() += 1;
            continue;
        };
        // the single desired grasp is the best-ranked top grasp; `--ranked N` hands the
        // planner the N best
        // every top grasp at the placement orientation (the generator's list, computed
        // once: it depends only on the placement orientation)
        let all_top = ranked.clone();
        ranked.truncate(n_ranked.max(1));
        let desired = ranked[0];
        // initial pose: dropped in a random orientation 5-7 m from the chassis; re-picked
        // while the desired grasp is already feasible there (no reorientation needed)
        let pick_check = PolyhedralGraspCheck {
            gripper: &gripper,
            ground: SolidGround::flat(0.0),
            reach: &reach,
        };
        let mut t0 = Isometry3::identity();
        for attempt in 0..10 {
            let r = random_rotation(&mut rng);
            let ang: f64 = rng.random_range(-FRAC_PI_2..FRAC_PI_2);
            let dist: f64 = rng.random_range(5.0..7.0);
            let r_iso = Isometry3::from_parts(Translation3::identity(), r);
            let c = r_iso * m.com();
            let start = Isometry3::from_parts(
                Translation3::new(
                    dist * ang.cos() - c.x,
                    dist * ang.sin() - c.y,
                    0.05 - m.lowest_height(&r_iso),
                ),
                r,
            );
            let s =
                settle(&m, &Ground::default(), &start, &cfg.intermediate.settle).expect("settle");
            t0 = s.t_world_object;
            if ranked
                .iter()
                .all(|g| pick_check.check(&m, &t0, g) != Verdict::Feasible)
            {
                break;
            }
            if attempt < 9 {
                not_needed_repicks += 1;
            } else if only.is_none_or(|k| k == i) {
                // the tenth pick is kept although a desired grasp is feasible there
                initial_already_feasible += 1;
            }
        }
        if only.is_some_and(|k| k != i) {
            continue;
        }
        let check_final = PolyhedralGraspCheck {
            gripper: &gripper,
            ground: site_ground.clone(),
            reach: &reach,
        };
        cfg.intermediate.seed = seed.wrapping_mul(1000).wrapping_add(i as u64);
        // EXAMPLE ADAPTER for the grasp-generator port: the placement grasp planner asked
        // again at a settled pose = the top grasps at the placement orientation that also pass
        // the pick check at that pose, in their placement rank. Only the best one is returned
        // (the search stops at the first feasible grasp in rank order): without robustness
        // margins the planner uses only the first grasp of the list, so this gives the same
        // plans as the full list, with fewer port calls.
        let generator = |o: &ObjectModel, t: &Isometry3<f64>| -> Vec<Grasp> {
            all_top
                .iter()
                .find(|g| check_final.check(o, t, g) == Verdict::Feasible)
                .copied()
                .into_iter()
                .collect()
        };
        if grasp_port
            && all_top
                .iter()
                .any(|g| pick_check.check(&m, &t0, g) == Verdict::Feasible)
        {
            // the same stones are planned in both scenarios; counted, not skipped
            initial_has_generated += 1;
        }
        let plan = if grasp_port {
            plan_reorientation_generating(
                &m,
                &t0,
                0.0,
                &ranked,
                &gripper,
                &check_final,
                &generator,
                &reach,
                &cfg,
            )
        } else {
            plan_reorientation_ranked(&m, &t0, 0.0, &ranked, &gripper, &check_final, &reach, &cfg)
        }
        .expect("valid input");
        times.push(plan.seconds);
        if plan.no_flip_needed_first {
            natural_no_flip += 1;
        }
        if attempts_log {
            for (k, a) in plan.intermediate.attempts.iter().enumerate() {
                let ap = a.t_world_object.rotation * desired.approach().into_inner();
                eprintln!(
                    "  {i} drop {k}: settled {} supported {} verdict {:?} rerelease {:?} tilt {:.1} deg",
                    a.settled,
                    a.supported,
                    a.verdict,
                    a.rerelease_ok,
                    (-ap.z).clamp(-1.0, 1.0).acos().to_degrees()
                );
            }
        }
        if verbose {
            eprintln!(
                "{i} {} attempts {} (first: settled {} e {:.2e} J/kg after {:.1} s) failure {:?} t {:.3}s",
                st.id,
                plan.intermediate.attempts.len(),
                plan.intermediate.attempts[0].settled,
                plan.intermediate.attempts[0].energy_per_kg,
                plan.intermediate.attempts[0].sim_time,
                plan.failure,
                plan.seconds
            );
        }
        drops.push(plan.intermediate.attempts.len() as f64);
        if !plan.is_feasible()
            && let (Some(PlanFailure::NoIntermediatePose(_)), Some(bed)) =
                (plan.failure, &cfg.flip.bed)
            && bed.posts.is_none()
        {
            // diagnostic: the groove rest poses of this stone (64 seeded starts, independent
            // of the planner's), the one with the smallest desired-approach tilt, and the
            // gripper's clearance to the site ground there
            let g = Groove::of_bed(bed, &cfg.flip.t_world_base, cfg.flip.ground_height);
            let mut r2 = ChaCha8Rng::seed_from_u64(7);
            let starts: Vec<_> = (0..64).map(|_| random_rotation(&mut r2)).collect();
            let rests = groove_rest_poses(&m, &g, &starts);
            let all: Vec<(f64, f64)> = rests
                .iter()
                .map(|r| {
                    let t = r.t_world_object;
                    let a = t.rotation * desired.approach().into_inner();
                    let gr = site_ground.transformed(&t.inverse());
                    let (c, _) = gripper_ground_clearance(
                        &gripper,
                        desired.opening,
                        &desired.t_object_tcp,
                        &m,
                        &gr,
                    );
                    ((-a.z).clamp(-1.0, 1.0).acos().to_degrees(), c)
                })
                .collect();
            let best = all.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0));
            let most_clear = all.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max);
            if let Some((tilt, c)) = best {
                fail_rest_tilt.push(tilt);
                fail_rest_clearance.push(c);
                fail_rest_most_clear.push(most_clear);
                if verbose {
                    eprintln!(
                        "   groove: {} rest poses; smallest approach tilt {tilt:.1} deg, gripper clearance there {c:.3} m",
                        rests.len()
                    );
                }
            }
        }
        if !plan.is_feasible() {
            if verbose {
                let rp: Vec<_> = plan
                    .intermediate
                    .attempts
                    .iter()
                    .filter(|a| a.rest_pose.is_some())
                    .collect();
                let poses = rest_poses(&m).expect("valid model");
                let min_tilt = poses
                    .iter()
                    .map(|p| p.tilt_from_down(&desired.approach()))
                    .fold(f64::INFINITY, f64::min);
                // diagnostic: the same rest poses on the flat pad at the zone centre
                let zone = cfg.flip.t_world_base
                    * Point3::new(cfg.flip.zone_in_base[0], cfg.flip.zone_in_base[1], 0.0);
                let mut pad_ok = 0usize;
                let mut pad_best = f64::INFINITY;
                for p in &poses {
                    for j in 0..8 {
                        let r = UnitQuaternion::from_axis_angle(
                            &Vector3::z_axis(),
                            j as f64 * PI / 4.0,
                        ) * p.rotation;
                        let ri = Isometry3::from_parts(Translation3::identity(), r);
                        let c = ri * m.com();
                        let t = Isometry3::from_parts(
                            Translation3::new(zone.x - c.x, zone.y - c.y, -m.lowest_height(&ri)),
                            r,
                        );
                        if check_final.check(&m, &t, &desired) == Verdict::Feasible {
                            pad_ok += 1;
                            pad_best = pad_best.min(p.tilt_from_down(&desired.approach()));
                        }
                    }
                }
                eprintln!(
                    "   flat pad: {pad_ok} (face, yaw) feasible, best tilt {:.1} deg",
                    pad_best.to_degrees()
                );
                eprintln!(
                    "   rest poses: {} stable, min approach tilt {:.1} deg; {} candidates dropped: settled {}, supported {}, feasible {}",
                    poses.len(),
                    min_tilt.to_degrees(),
                    rp.len(),
                    rp.iter().filter(|a| a.settled).count(),
                    rp.iter().filter(|a| a.supported).count(),
                    rp.iter()
                        .filter(|a| a.verdict == Some(Verdict::Feasible))
                        .count(),
                );
                // diagnostics: per settled drop, the desired approach's angle from the
                // vertical and the gripper's ground clearance at the grasp
                for a in plan
                    .intermediate
                    .attempts
                    .iter()
                    .filter(|a| a.settled)
                    .take(6)
                {
                    let t = a.t_world_object;
                    let ap = t.rotation * desired.approach().into_inner();
                    let gr = site_ground.transformed(&t.inverse());
                    let (c, o) = gripper_ground_clearance(
                        &gripper,
                        desired.opening,
                        &desired.t_object_tcp,
                        &m,
                        &gr,
                    );
                    let xw = t.rotation * (desired.t_object_tcp.rotation * Vector3::x());
                    let sup = support_on_ground(&m, &t, &site_ground, 0.01).ok();
                    eprintln!(
                        "   drop: approach {:.1} deg off vertical, closing axis z {:.2}, clearance {:.3}, obj {:?}, supported {} {:?}",
                        (-ap.z).clamp(-1.0, 1.0).acos().to_degrees(),
                        xw.z,
                        c,
                        o.map(|d| (d * 1000.0).round() / 1000.0),
                        a.supported,
                        sup
                    );
                }
            }
            if plan.failure == Some(PlanFailure::NoFlipNeeded) {
                no_flip += 1;
            }
            if upper_bound && let Some(PlanFailure::NoIntermediatePose(_)) = plan.failure {
                // would many more, uniformly perturbed drops find a settled pose at which the
                // desired grasp is feasible?
                let mut ub = cfg.intermediate;
                ub.max_attempts = 60;
                ub.max_perturbation = PI;
                ub.drop_xy = [0.0, 4.0];
                let out = find_intermediate_pose(
                    &m,
                    &Ground::default(),
                    &desired,
                    &check_final,
                    None,
                    &ub,
                )
                .expect("valid input");
                if out.t_world_object.is_some() {
                    ub_found += 1;
                }
                ub_tested += 1;
            }
            *failures
                .entry(plan.failure.map(|f| f.name()).unwrap_or_default())
                .or_default() += 1;
            continue;
        }
        feasible += 1;
        if plan.flips.len() == 2 {
            two_flips += 1;
        }
        if let Some(k) = plan.desired_index {
            *desired_rank.entry(k).or_default() += 1;
        }
        let after = plan.after_flip.expect("a feasible plan records its grasp");
        if after.source == GraspSource::Regenerated {
            regenerated_plans += 1;
        }
        let used = after.grasp;
        // execute every flip in rapier from its planned zone pose; the chain counts as
        // within 10 deg only if every flip lands within 10 deg of its plan
        let mut ok = true;
        let mut last = None;
        for f in &plan.flips {
            let ex = simulate_flip_on(
                &m,
                &f.sequence,
                &f.regrasp.grasp.t_object_tcp,
                f.regrasp.grasp.opening,
                &gripper,
                &Ground::Solid(site_ground.clone()),
                &ExecuteConfig::default(),
            )
            .expect("valid input");
            if ex.zone_drift > 0.01 {
                zone_drift_1cm += 1;
            }
            flip_angles.push(f.regrasp.flip_angle.to_degrees());
            exec_err.push(ex.orientation_error.to_degrees());
            ok &= ex.orientation_error <= 10f64.to_radians();
            if verbose {
                eprintln!(
                    "   flip {:.1} deg, exec err {:.2} deg, pos err {:.3} m, first {:?}, drop {:.2}",
                    f.regrasp.flip_angle.to_degrees(),
                    ex.orientation_error.to_degrees(),
                    ex.position_error,
                    f.regrasp.first_contact,
                    f.regrasp.drop_offset
                );
            }
            last = Some(ex);
        }
        executed += 1;
        let ex = last.expect("a feasible plan has a flip");
        if ok {
            within += 1;
            if check_final.check(&m, &ex.t_world_object, &used) == Verdict::Feasible {
                grasp_free_after += 1;
            }
            if grasp_port && !generator(&m, &ex.t_world_object).is_empty() {
                generator_after_exec += 1;
            }
        }
    }
    let n = if only.is_some() {
        1.0
    } else {
        n_stones.max(1) as f64
    };
    let fails: serde_json::Map<String, serde_json::Value> = failures
        .into_iter()
        .map(|(k, v)| (k, serde_json::Value::from(v)))
        .collect();
    let out = serde_json::json!({
        "stones": n_stones,
        "source": source,
        "collision_approx": if decomp { "convex_decomposition" } else { "convex_hull" },
        "flip_onto": match &cfg.flip.bed {
            Some(b) => serde_json::json!({"bed": {"depth_m": b.depth, "flank_deg": b.flank_angle.to_degrees(), "bottom_width_m": b.bottom_width, "length_m": b.length, "centre_in_base": b.centre_in_base, "end_flank_deg": b.end_flank_angle.map(|a| a.to_degrees()), "bottom_length_m": b.bottom_length, "slot_width_m": b.slot_width, "posts": b.posts.map(|p| serde_json::json!({"count": p.count, "circle_radius_m": p.circle_radius, "height_m": p.height, "tip_radius_m": p.tip_radius}))}}),
            None => serde_json::json!("flat_pad"),
        },
        "seed": seed,
        "placement_orientations": if uniform_placement { "uniform_so3" } else { "stable_tilted_15deg" },
        "feasible_fraction": feasible as f64 / n,
        "feasible_or_no_flip_needed_fraction": (feasible + no_flip) as f64 / n,
        "plan_seconds_median": median(&mut times),
        "model_build_seconds_median": median(&mut model_seconds),
        "executed_within_10deg_fraction": if executed > 0 { within as f64 / executed as f64 } else { 0.0 },
        "executed_within_10deg_and_desired_grasp_free_fraction": if executed > 0 { grasp_free_after as f64 / executed as f64 } else { 0.0 },
        "grasp_port": if grasp_port { "on" } else { "off" },
        "grasp_after_flip_regenerated_plans": regenerated_plans,
        "executed_within_10deg_and_generator_has_a_grasp_fraction": if grasp_port && executed > 0 { serde_json::json!(generator_after_exec as f64 / executed as f64) } else { serde_json::Value::Null },
        "initial_pose_already_has_a_top_grasp": if grasp_port { serde_json::json!(initial_has_generated) } else { serde_json::Value::Null },
        "executed_orientation_error_deg_median": median(&mut exec_err),
        "flip_angle_deg_median": median(&mut flip_angles),
        "initial_pose_repicks_because_no_flip_needed": not_needed_repicks,
        "placement_redraws_because_no_top_grasp": placement_redraws,
        "drops_per_plan_median": median(&mut drops),
        "ranked_desired_grasps": n_ranked.max(1),
        "rerelease_height_m": cfg.intermediate.rerelease_height,
        "robust_tilt_deg": cfg.intermediate.robust_tilt.to_degrees(),
        "robust_shift_m": cfg.intermediate.robust_shift,
        "placement_tilt_tolerance_deg": tilt.to_degrees(),
        "closing_yaws": n_yaws,
        "desired_rank_used": desired_rank.iter().map(|(k, v)| (k.to_string(), serde_json::Value::from(*v))).collect::<serde_json::Map<_, _>>(),
        "two_flip_plans": two_flips,
        "upper_bound_60_uniform_drops": if upper_bound { serde_json::json!({"tested": ub_tested, "found": ub_found}) } else { serde_json::Value::Null },
        "failures": fails,
        "force_flip": cfg.force_flip,
        "executed_flips_zone_drift_over_1cm": zone_drift_1cm,
        "post_landing_shift_m": cfg.post_landing_shift,
        "regrasp_recentre_steps": cfg.regrasp.recentre_steps,
        "max_tilt_from_vertical_deg": cfg.regrasp.max_approach_tilt.map(f64::to_degrees),
        "no_flip_needed_natural": serde_json::json!({
            "first_intermediate_pose_needs_no_flip": natural_no_flip,
            "desired_grasp_feasible_at_initial_pose": initial_already_feasible,
        }),
        "rest_pose_candidates": cfg.intermediate.rest_pose_candidates,
        "no_intermediate_pose_groove_rest_diagnostic": serde_json::json!({
            "stones": fail_rest_tilt.len(),
            "smallest_approach_tilt_deg_median": median(&mut fail_rest_tilt.clone()),
            "smallest_approach_tilt_deg_min": fail_rest_tilt.iter().copied().fold(f64::INFINITY, f64::min),
            "gripper_clearance_there_m_median": median(&mut fail_rest_clearance),
            "gripper_clearance_there_m_max": fail_rest_clearance.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            "largest_gripper_clearance_over_rest_poses_m_median": median(&mut fail_rest_most_clear.clone()),
            "stones_with_a_rest_pose_clear_by_1cm": fail_rest_most_clear.iter().filter(|c| **c >= 0.01).count(),
        }),
    });
    println!("{out}");
}
