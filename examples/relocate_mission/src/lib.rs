//! The relocation mission of §4.5: map a field of large stones with HEAP, register a drone
//! cloud, segment the stones into pcseg's object inventory, then grasp (grasp2jaw) and move
//! every stone to user-given positions, round after round, without resetting the map; after
//! every release the stone is rescanned and its inventory entry realigned by ICP.
//!
//! [`run`] returns the [`Outcome`]: the report (also written to `report.json`), the final
//! inventory, and — for evaluation only, never read by the robot — the link between
//! inventory objects and simulated stones, from which [`centroid_errors`] scores tracking.
//!
//! ```no_run
//! let cfg = relocate_mission::RelocateConfig { stones: 3, rounds: 2, ..Default::default() };
//! let out = relocate_mission::run(&cfg).unwrap();
//! for (name, err) in relocate_mission::centroid_errors(&out) {
//!     println!("{name}: {err:.3} m");
//! }
//! ```

use std::path::PathBuf;
use std::time::Instant;

use grasp2jaw::{ObjectModel, Plane};
use mission_sim::SimError;
use mission_sim::field::{
    Ctx, DENSITY, PickEnd, Robot, World, convex_hull_mesh, ground_z_at, set_down, setup_heap,
};
use mission_sim::progress::{Progress, summary_table};
use mission_sim::report::{Report, StageTimer, StoneRecord, mean};
use mission_sim::sensors::{ExternalCloudParams, crop_sphere, external_cloud};
use mission_sim::site::{Site, SiteParams, StillParams, StoneId, TerrainParams};
use mission_sim::stones::{StoneParams, generate};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pcseg::inventory::Inventory;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Bad input or a stage the mission cannot route around.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RelocateError {
    /// Bad configuration.
    #[error("invalid input: {0}")]
    Input(String),
    /// The output folder cannot be written.
    #[error("cannot write the output folder {path}: {reason}")]
    Output {
        /// The folder.
        path: String,
        /// Why.
        reason: String,
    },
    /// A simulation or library call failed.
    #[error("{0}")]
    Sim(#[from] SimError),
}

/// Mission configuration; `Default` = §4.5: 7 stones of 0.5–1 m³, 4 rounds.
#[derive(Debug, Clone, PartialEq)]
pub struct RelocateConfig {
    /// Stones in the field (at most 8).
    pub stones: usize,
    /// Relocation rounds (every stone moves once per round).
    pub rounds: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Stone volume range, m³.
    pub volume_range: [f64; 2],
    /// User-given target positions (x, y) in the site frame, at least `stones` of them,
    /// ≥ 1.8 m apart; rounds alternate between these and the stones' initial positions.
    /// `None`: eight positions behind the machine.
    pub targets: Option<Vec<[f64; 2]>>,
    /// Grasp samples per plan.
    pub grasp_samples: usize,
    /// Grasp attempts per move before giving up.
    pub max_grasp_attempts: usize,
    /// Yaw step of the mapping swing, rad.
    pub swing_step: f64,
    /// Terrain undulation (standard deviation of height), m.
    pub terrain_amplitude: f64,
    /// Check every carry of a held stone against the mapped stones and guard the physics
    /// (`mission_sim::carry`); `false` = session 11's unchecked kinematic carry.
    pub carry_check: bool,
    /// Clearance of the carry check, m (`mission_sim::carry::CarryCheck::clearance`;
    /// 0 = no sweep test, the physics guard stays).
    pub carry_clearance: f64,
    /// Turn the tool straight down before each move (a strongly tilted release can leave
    /// the arm where every later transfer fails); `false` = session 11.
    pub unwind_tool: bool,
    /// The slip model's pushing jaw keeps the contact normal of its first touch
    /// (`SlipParams::pusher_normal_at_stall = false`, session 11).
    pub first_touch_normal: bool,
    /// Grasp model = convex hull of the object cloud and its projection onto the ground
    /// (session 11); `false`: the hull of the object cloud alone (the mass estimate still
    /// uses the hull down to the ground).
    pub grasp_hull_to_ground: bool,
    /// With [`RelocateConfig::grasp_hull_to_ground`]: the cloud's ground projection is
    /// scaled by this factor about the centroid's vertical (a footprint the stone rests on,
    /// narrower than its seen outline), so the unseen lower flanks of the grasp model slope
    /// in from the lowest seen points instead of falling straight down; the seen points stay
    /// in the hull. 1 = straight down (sessions 11–16). Default 0.7 (session 17, dev seeds
    /// 4–6). The mass estimate keeps the straight hull.
    pub grasp_footprint: f64,
    /// After the lift, scan the held stone and re-localize it in the jaws (the closing may
    /// have pushed it), so that the inventory follows where it really is; `false` = the
    /// planned grasp relation is believed. On since session 16 (dev seeds 4–6 with the stick
    /// look, the prior gate, park recovery and the neighbour rule, see the README); off in
    /// sessions 12–15 after a launch on seed 1 that the guarded lift and the lowering to
    /// contact now prevent.
    pub inhand_relocalize: bool,
    /// Lower the held stone until it touches its support before the jaws open (at the
    /// place and when a stone is put back); `false` = session 12: release where the place
    /// stroke ended (3 cm above the planned place, or wherever the stroke stopped).
    pub lower_to_contact: bool,
    /// After an accepted realignment, replace the object's cloud by the fitted cloud
    /// without its points in seen free space plus the rescan's part of the object
    /// (session 14); `false`: the cloud is only moved (session 13).
    pub rebuild_cloud: bool,
    /// Before the first round, rescan every object where it was segmented and clean its
    /// cloud the same way ([`RelocateConfig::rebuild_cloud`]'s rebuild, the segment being
    /// the fitted cloud: it has not moved); `false` (default): the segment as it is. Off:
    /// on dev seeds 4–6 (session 14) it ended fewer stones within 5 cm of the truth
    /// (14 of 21 against 17) and placed fewer (7 against 9 relocated every round).
    pub initial_look: bool,
    /// Add one sweep of the stick LiDAR, from wherever the arm is (above the stone after a
    /// release, beside it in the jaws after the lift), to every rescan of a realignment and
    /// of the in-hand re-localization: a second viewpoint that constrains the fit. `false`:
    /// the cabin LiDARs only (session 14). Default on (session 16).
    pub stick_look: bool,
    /// Gate on the prior, m: a realignment whose fit is not accepted is still applied when
    /// it explains the rescan better than the prior (session 13), unless this gate is set
    /// and the fit moves the centroid farther than this from where the robot believed the
    /// stone (after a move: the TCP at the release times the grasp's relation). `None`: no
    /// gate. Default 0.15 m (session 16, dev seeds 4–6).
    pub prior_gate: Option<f64>,
    /// The pick loop's rules on top of the grasp planner's ranking
    /// ([`mission_sim::field::PickRules`]; default: its default, `distinct_retry` on, plus
    /// `neighbour_clearance` 0.1 m since session 16 and `tip_contact_depth` 0.15 m since
    /// session 18).
    pub pick_rules: mission_sim::field::PickRules,
    /// With [`RelocateConfig::rebuild_cloud`]: the rescan's points are merged into the
    /// cloud only after a fit that explains at least this fraction of the object's part of
    /// the rescan; after a fit that explains less, the rebuild only drops the cloud's points
    /// in seen free space. `None`: always merged (session 14).
    pub rebuild_min_explained: Option<f64>,
    /// Park the arm once and re-plan when a transfer from the current pose fails
    /// (`mission_sim::recover`, `MotionParams::recovery` to the start configuration);
    /// `false`: no recovery (session 14). Default on (session 16).
    pub park_recovery: bool,
    /// After a pick with a failed attempt (the jaws may have pushed the stone into a
    /// neighbour), rescan and realign every other object whose centroid lies within this
    /// distance (m) of the picked one, once the pick's move has ended; their tracked claims
    /// follow those realignments. `None` (default): only the moved object is realigned.
    pub realign_neighbours: Option<f64>,
    /// Acceptance near the belief, m: a realignment fit that the strict bounds reject is
    /// still accepted (applied, the object tracked, its cloud rebuilt) when it moves the
    /// centroid at most this far from where the robot believed the stone and it explains
    /// the rescan (≥ 50 % of the object's part, inlier rms < 3 cm, ≥ 100 local points) with
    /// at most 25 % of its cloud points near the part (within 0.3 m of it) in seen free space
    /// (`near_belief_fit`). Two sources then agree: the arm's motion with the in-hand scan,
    /// and the rescan. Default 0.2 m since session 25 (dev seeds 11–17: objects tracked 45
    /// against 40, grasps held 175 / 213 against 177 / 216, README); `None`: the strict
    /// bounds only (sessions 13–24).
    pub near_belief_accept: Option<f64>,
    /// (session 26) Far-fit check: a realignment fit the strict bounds accept is rejected
    /// when it moves the centroid more than [`FAR_FIT_MOVE`] from the belief and explains
    /// less than this fraction of the rescan part ([`far_fit_rejected`]; rejected, the
    /// prior gate then keeps it from being applied). Session 26's trace of dev seeds 11–17:
    /// accepted fits that moved > 0.3 m were wrong at explained 0.55–0.74 and right at 0.85
    /// / 0.99. `None` (default): off.
    pub far_fit_min_explained: Option<f64>,
    /// When a transfer fails and the put-back then fails too (the jaws open where the arm
    /// stopped, "dropped on the way back"), the stone is believed where the arm opened the
    /// jaws (the TCP then times the grasp relation) and realigned there; `false` (default):
    /// believed at the put-back pose (sessions 12–25; session 25's dev seed 17 with
    /// `--near-belief-accept 0.2`: r4 dropped near its target, 13 m from that belief).
    pub belief_at_drop: bool,
    /// (session 27) Final look: after the last round, rescan and realign every object where
    /// the robot believes it (as the second look before a pick does); its claim (tracked or
    /// not) is that realignment's. Nothing is moved. Stones creep after their last
    /// realignment while the other stones are moved (session 27's trace of `--jaw-terrain
    /// 0.02` on dev seeds 4–17: 8 claims 5–11 cm off were stones that had moved 2–10 cm
    /// since their last accepted realignment). `false` (default): the claims of the last
    /// round stand.
    pub final_look: bool,
    /// (session 27) With [`RelocateConfig::final_look`]: a final-look fit that moves the
    /// centroid less than this (m) is not applied; the belief stays and its own score decides
    /// the claim. The final looks of session 27's `--final-look` runs on dev seeds 11–15
    /// (stones that had not moved) explained 0.97–1.00 of the rescan at the belief and
    /// moved it 0.002–0.029 m, twice making a claim within 5 cm one outside. `None`
    /// (default): every fit that ranks higher is applied, as in every other realignment.
    pub final_look_min_move: Option<f64>,
    /// Suppress terminal output.
    pub quiet: bool,
}

impl Default for RelocateConfig {
    fn default() -> Self {
        RelocateConfig {
            stones: 7,
            rounds: 4,
            seed: 1,
            out: PathBuf::from("target/missions/relocate-1"),
            volume_range: [0.5, 1.0],
            targets: None,
            grasp_samples: 600,
            max_grasp_attempts: 3,
            swing_step: 2f64.to_radians(),
            terrain_amplitude: 0.05,
            carry_check: true,
            carry_clearance: mission_sim::carry::CarryCheck::default().clearance,
            unwind_tool: true,
            first_touch_normal: false,
            grasp_hull_to_ground: true,
            // session 17, dev seeds 4–6 (README)
            grasp_footprint: 0.7,
            inhand_relocalize: true,
            lower_to_contact: true,
            rebuild_cloud: true,
            initial_look: false,
            stick_look: true,
            prior_gate: Some(0.15),
            pick_rules: mission_sim::field::PickRules {
                neighbour_clearance: Some(0.1),
                // session 18, dev seeds 4–6 (README)
                tip_contact_depth: Some(0.15),
                // session 24: held 364 / 420 grasps against 344 / 436, tracked 86 against 82
                // over seeds 4–17 (README)
                centre_closing: mission_sim::field::CentreClosing::All,
                ..mission_sim::field::PickRules::default()
            },
            park_recovery: true,
            rebuild_min_explained: None,
            realign_neighbours: None,
            // session 25, dev seeds 11–17 (README)
            near_belief_accept: Some(0.2),
            far_fit_min_explained: None,
            belief_at_drop: false,
            final_look: false,
            final_look_min_move: None,
            quiet: false,
        }
    }
}

/// The initial stone field: two staggered arcs in front of the machine (inside HEAP's
/// straight-down reach, `cargo run -p mission-sim --example reach_map`). The outer arc is at
/// 6.1 m: at 6.5 m (until session 6) a grasp off the stone's centre put the pre-grasp pose at
/// r ≈ 6.8 m, beyond the stick's limit for a vertical approach, so no stone of the outer
/// arc could ever be picked. Its slots sit between the inner ones (≥ 1.8 m from each).
pub fn field_slots() -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for (r, angles) in [
        (4.6f64, [-40.0f64, -13.0, 13.0, 40.0]),
        (6.1, [-26.0, 0.0, 26.0, 52.0]),
    ] {
        for a in angles {
            let a = a.to_radians();
            out.push([r * a.cos(), r * a.sin()]);
        }
    }
    out
}

/// The default targets: [`field_slots`] turned by 180° (behind the machine).
pub fn default_targets() -> Vec<[f64; 2]> {
    field_slots().into_iter().map(|[x, y]| [-x, -y]).collect()
}

impl RelocateConfig {
    /// Checks the configuration.
    ///
    /// # Errors
    /// [`RelocateError::Input`] naming the field.
    pub fn validate(&self) -> Result<(), RelocateError> {
        let bad = |m: String| Err(RelocateError::Input(m));
        if self.stones == 0 || self.stones > field_slots().len() {
            return bad(format!(
                "stones must be 1..={}, got {}",
                field_slots().len(),
                self.stones
            ));
        }
        if self.rounds == 0 {
            return bad("rounds must be >= 1".into());
        }
        let [a, b] = self.volume_range;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b) {
            return bad(format!("volume_range must be 0 < a <= b, got {a}..{b}"));
        }
        if self.grasp_samples == 0 || self.max_grasp_attempts == 0 {
            return bad("grasp_samples and max_grasp_attempts must be >= 1".into());
        }
        if !(self.swing_step.is_finite() && self.swing_step > 1e-3) {
            return bad(format!(
                "swing_step must be > 1e-3 rad, got {}",
                self.swing_step
            ));
        }
        if !self.carry_clearance.is_finite() {
            return bad("carry_clearance must be finite".into());
        }
        if !(self.grasp_footprint.is_finite()
            && self.grasp_footprint > 0.0
            && self.grasp_footprint <= 1.0)
        {
            return bad(format!(
                "grasp_footprint must be in (0, 1], got {}",
                self.grasp_footprint
            ));
        }
        if let Some(r) = self.pick_rules.seen_contact_radius
            && !(r.is_finite() && r > 0.0)
        {
            return bad(format!("seen contact radius must be > 0 m, got {r}"));
        }
        if let Some(d) = self.pick_rules.tip_contact_depth
            && !d.is_finite()
        {
            return bad(format!("tip contact depth must be finite, got {d}"));
        }
        if let Some(d) = self.pick_rules.jaw_terrain_clearance
            && !d.is_finite()
        {
            return bad(format!("jaw terrain clearance must be finite, got {d}"));
        }
        if let Some(r) = self.realign_neighbours
            && !(r.is_finite() && r > 0.0)
        {
            return bad(format!(
                "neighbour realignment radius must be > 0 m, got {r}"
            ));
        }
        if let Some(m) = self.near_belief_accept
            && !(m.is_finite() && m > 0.0)
        {
            return bad(format!(
                "near-belief acceptance distance must be > 0 m, got {m}"
            ));
        }
        if let Some(m) = self.final_look_min_move
            && !(m.is_finite() && m > 0.0)
        {
            return bad(format!("final-look minimum move must be > 0 m, got {m}"));
        }
        if let Some(f) = self.far_fit_min_explained
            && !(f.is_finite() && (0.0..=1.0).contains(&f))
        {
            return bad(format!(
                "far-fit explained fraction must be in [0, 1], got {f}"
            ));
        }
        if !(self.terrain_amplitude.is_finite() && self.terrain_amplitude >= 0.0) {
            return bad("terrain_amplitude must be finite and >= 0".into());
        }
        let t = self.target_positions();
        if t.len() < self.stones {
            return bad(format!("{} targets for {} stones", t.len(), self.stones));
        }
        for (i, p) in t.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                return bad(format!("target {i} is not finite: {p:?}"));
            }
            let r = p[0].hypot(p[1]);
            if !(3.5..=7.0).contains(&r) {
                return bad(format!(
                    "target {i} at {p:?} is {r:.2} m from the machine; HEAP reaches 3.5–7 m"
                ));
            }
            for (j, q) in t.iter().enumerate().skip(i + 1) {
                if (p[0] - q[0]).hypot(p[1] - q[1]) < 1.8 {
                    return bad(format!("targets {i} and {j} are closer than 1.8 m"));
                }
            }
            for (j, q) in field_slots().iter().enumerate().take(self.stones) {
                if (p[0] - q[0]).hypot(p[1] - q[1]) < 1.8 {
                    return bad(format!(
                        "target {i} is closer than 1.8 m to the initial stone {j}"
                    ));
                }
            }
        }
        Ok(())
    }

    /// The target positions in use.
    pub fn target_positions(&self) -> Vec<[f64; 2]> {
        self.targets.clone().unwrap_or_else(default_targets)
    }
}

/// Evaluation link between an inventory object and the simulated stone it was segmented
/// from (simulator truth; the robot never reads it).
#[derive(Debug, Clone)]
pub struct TruthLink {
    /// Inventory id.
    pub inventory_id: u64,
    /// The simulated stone.
    pub stone: StoneId,
    /// Its name.
    pub name: String,
    /// The object's centroid in the stone's own frame at the time of segmentation: the
    /// material point that the inventory centroid tracks.
    pub centroid_in_stone: Point3<f64>,
}

/// Everything a run leaves behind.
pub struct Outcome {
    /// The report (also in `report.json`).
    pub report: Report,
    /// The robot's inventory at the end.
    pub inventory: Inventory,
    /// The simulated site at the end (truth).
    pub site: Site,
    /// Inventory ↔ simulated stone links (truth, for evaluation).
    pub truth: Vec<TruthLink>,
    /// Inventory ids the robot believes it knows at the end: the last realignment of each
    /// (after its last move, or a second look before it) was accepted.
    pub tracked_ids: Vec<u64>,
}

/// For every tracked object: the distance between the inventory centroid and the true
/// position of the same material point of its stone, m (simulator truth).
pub fn centroid_errors(o: &Outcome) -> Vec<(String, f64)> {
    o.truth
        .iter()
        .filter_map(|l| {
            let obj = o.inventory.get(l.inventory_id)?;
            let t = o.site.stone_pose(l.stone).ok()?;
            Some((
                l.name.clone(),
                (obj.centroid - t * l.centroid_in_stone).norm(),
            ))
        })
        .collect()
}

/// The inventory centroid of object `id`.
fn cloud_centroid_of(inv: &Inventory, id: u64) -> Option<Point3<f64>> {
    inv.get(id).map(|o| o.centroid)
}

/// Lowest 30 % of the map heights in an annulus around `c` (the ground next to a stone).
fn local_ground(map: &[Point3<f64>], c: &Point3<f64>, fallback: f64) -> f64 {
    let mut z: Vec<f64> = map
        .iter()
        .filter(|p| {
            let d = (p.xy() - c.xy()).norm();
            (0.9..1.6).contains(&d) && (p.z - c.z).abs() < 1.5
        })
        .map(|p| p.z)
        .collect();
    if z.len() < 10 {
        return fallback;
    }
    z.sort_by(f64::total_cmp);
    z[(z.len() as f64 * 0.3) as usize]
}

/// The realignment ICP, run from the partial rescan onto the object cloud (and inverted):
/// every scan point has a true partner in the cloud, while cloud points on sides the rescan
/// does not see would pull a cloud-onto-scan ICP sideways.
struct ScanOntoModel<'a>(&'a mission_sim::adapters::IcpAlign);

impl pcseg::registration::Align for ScanOntoModel<'_> {
    fn align(
        &self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> pcseg::registration::AlignResult {
        // the adapter's own alignment with the roles swapped, its result inverted (on a
        // refinement error it returns the initial guess, `initial⁻¹` here, so `initial`)
        let r = pcseg::registration::Align::align(self.0, target, source, &initial.inverse());
        pcseg::registration::AlignResult {
            converged: r.converged,
            transform: r.transform.inverse(),
        }
    }
}

/// Scan points that belong to the object near its predicted cloud (neighbours and ground go).
fn near_cloud(
    scan: &[Point3<f64>],
    cloud: &[Point3<f64>],
    radius: f64,
    ground: f64,
) -> Vec<Point3<f64>> {
    let Ok(tree) = icp_slam::PointTree::new(cloud) else {
        return Vec::new();
    };
    scan.iter()
        .filter(|p| p.z > ground + 0.08 && tree.nearest(p).1.sqrt() < radius)
        .copied()
        .collect()
}

/// One sweep of HEAP's stick LiDAR at the current joints, only the rays into the sphere
/// (`centre`, `radius`), self-filtered like the cabin scans (heap-model's self filter and
/// the gripper boxes at the TCP): a second viewpoint on a stone next to the tool, which the
/// cabin LiDARs see from one side only. `None` if the sweep returned nothing there.
fn stick_scan_rays(
    robot: &mut Robot,
    world: &mut World,
    centre: &Point3<f64>,
    radius: f64,
) -> Result<Option<mission_sim::field::ScanRays>, SimError> {
    let e = |x: String| SimError::Stage {
        stage: "stick scan",
        reason: x,
    };
    let tcp = robot.rig.tcp_pose().map_err(|x| e(x.to_string()))?;
    world
        .gripper_body
        .set_pose(&mut world.site, &tcp)
        .map_err(|x| e(x.to_string()))?;
    world.site.refresh_queries();
    let poses = robot.rig.lidar_poses().map_err(|x| e(x.to_string()))?;
    let seed = robot.next_seed();
    let lim = mission_sim::sensors::SweepLimits {
        max_range: 14.0,
        decimate: 1,
    };
    let scan = mission_sim::sensors::sweep_towards(
        &world.site,
        &robot.lidar,
        &poses[2],
        &lim,
        centre,
        radius,
        seed,
    )?;
    let sf = robot.rig.self_filter(0.1).map_err(|x| e(x.to_string()))?;
    let boxes: Vec<_> = world.gripper_body.boxes.iter().map(|b| (tcp, *b)).collect();
    let pts = mission_sim::sensors::remove_inside_boxes(
        &sf.filter(&scan.points),
        &boxes,
        world.gripper_body.filter_margin,
    );
    let pts = crop_sphere(&pts, centre, radius);
    Ok((!pts.is_empty()).then(|| (scan.origin(), pts)))
}

/// [`set_down`] with the carry's force limit and physics guard: a guarded transfer to
/// `t_release` (no stroke), release, back off 0.6 m, settle. If the transfer fails the
/// stone is released where it is and the error returned.
fn set_down_guarded(
    ctx: &mut Ctx<'_>,
    t_release: &Isometry3<f64>,
    scene: &mission_sim::carry::CarryScene<'_>,
    check: &mission_sim::carry::CarryCheck,
    lower: bool,
) -> Result<(), String> {
    let r = mission_sim::carry::transfer_clear(ctx, t_release, &[], scene, check);
    let r = match r {
        Ok(at) if lower => Ok(lower_onto_support(ctx, at)),
        other => other,
    };
    ctx.world.release().map_err(|e| e.to_string())?;
    if let Ok(at) = &r {
        let back = at * Translation3::new(0.6, 0.0, 0.0);
        let _ = ctx.plan_and_move(&[*at, back], true);
    }
    mission_sim::field::settle_traced(&mut ctx.world.site, "set down");
    r.map(|_| ()).map_err(String::from)
}

/// Lowers the held stone straight down from `at` until it touches its support (terrain or
/// another stone: the load on HEAP's cylinders drops), at most 0.4 m in 1 cm steps
/// ([`Ctx::lower_until_touch`]), so that the jaws open over a stone that rests instead of
/// dropping it. Returns the TCP pose reached (`at` if the lowering could not move).
fn lower_onto_support(ctx: &mut Ctx<'_>, at: Isometry3<f64>) -> Isometry3<f64> {
    match ctx.lower_until_touch(0.4, 0.01, 0.005) {
        Ok(dz) => {
            if mission_sim::field::trace_enabled() {
                eprintln!("[trace] set down: lowered {dz:.3} m to contact before the release");
            }
            ctx.robot.rig.tcp_pose().unwrap_or(at)
        }
        Err(e) => {
            if mission_sim::field::trace_enabled() {
                eprintln!("[trace] set down: no lowering ({e})");
            }
            at
        }
    }
}

/// Turns the tool back to pointing straight down, from wherever the last move left it:
/// a transfer lifts the tool with its current tilt, and from a release at a strongly tilted
/// approach that lift can leave HEAP's tool-pitch range, which would fail every later
/// transfer from the same pose (dev seed 4: 23 of 28 moves). Tries a spline to a
/// straight-down pose 0.4–1.2 m above the tool, then the same as a transfer; leaves the arm
/// where it is if none is reachable (the next transfer then reports why).
fn unwind_tool(ctx: &mut Ctx<'_>) {
    let Ok(cur) = ctx.robot.rig.tcp_pose() else {
        return;
    };
    if (cur.rotation * -Vector3::x()).z < -0.985 {
        return; // within 10 deg of straight down
    }
    let y = cur.rotation * Vector3::y();
    let yaw = y.y.atan2(y.x) - std::f64::consts::FRAC_PI_2;
    for dz in [0.4, 0.8, 1.2] {
        let up = Isometry3::from_parts(
            Translation3::from(cur.translation.vector + Vector3::z() * dz),
            mission_sim::field::down_rotation(yaw),
        );
        if ctx.plan_and_move(&[cur, up], false).is_ok() || ctx.transfer(&up).is_ok() {
            return;
        }
    }
}

/// What one move ended with.
struct MoveEnd {
    moved: bool,
    /// The realignment's verdict, `None` when nothing was rescanned (the move stopped
    /// before touching the stone).
    tracked: Option<bool>,
    deviation: Option<f64>,
    /// Neighbours realigned after a pick with a failed attempt
    /// ([`RelocateConfig::realign_neighbours`]): (object, accepted).
    neighbours: Vec<(u64, bool)>,
}

struct Mission {
    /// Re-localize the held stone in the jaws after the lift ([`Mission::relocalize_in_hand`]).
    inhand_relocalize: bool,
    /// Grasp model down to the ground (see [`RelocateConfig::grasp_hull_to_ground`]).
    grasp_hull_to_ground: bool,
    /// [`RelocateConfig::grasp_footprint`].
    grasp_footprint: f64,
    /// Turn the tool straight down before each move ([`unwind_tool`]).
    unwind: bool,
    /// Lower the stone to contact before a release ([`lower_onto_support`]).
    lower_to_contact: bool,
    /// Rebuild an object's cloud after an accepted realignment ([`rebuilt_cloud`]).
    rebuild_cloud: bool,
    /// Add a stick-LiDAR sweep to every rescan ([`RelocateConfig::stick_look`]).
    stick_look: bool,
    /// [`RelocateConfig::prior_gate`].
    prior_gate: Option<f64>,
    /// [`RelocateConfig::rebuild_min_explained`].
    rebuild_min_explained: Option<f64>,
    /// [`RelocateConfig::realign_neighbours`].
    realign_neighbours: Option<f64>,
    /// [`RelocateConfig::near_belief_accept`].
    near_belief_accept: Option<f64>,
    /// [`RelocateConfig::far_fit_min_explained`].
    far_fit_min_explained: Option<f64>,
    /// [`RelocateConfig::belief_at_drop`].
    belief_at_drop: bool,
    /// Simulation faults seen (physics guard), for the report.
    faults: Vec<String>,
    carry_check: bool,
    carry_clearance: f64,
    world: World,
    robot: Robot,
    inventory: Inventory,
    progress: Progress,
    /// Evaluation links, read only to print the realignment trace under
    /// `MISSION_SIM_TRACE` (never by the robot's decisions).
    trace_truth: Vec<TruthLink>,
}

impl Mission {
    /// The inventory's objects other than `id` whose centroid lies within 3.5 m of `c`:
    /// the neighbours whose clouds explain their own points of a rescan there.
    fn objects_near<'a>(
        &'a self,
        id: u64,
        c: &'a Point3<f64>,
    ) -> impl Iterator<Item = &'a pcseg::inventory::Object> + 'a {
        self.inventory
            .objects()
            .iter()
            .filter(move |o| o.id != id && (o.centroid - c).norm() < 3.5)
    }

    /// Diagnostic: with `MISSION_SIM_TRACE` set, the true position of the material point
    /// that object `id`'s centroid tracks (evaluation only).
    fn trace_truth_point(&self, id: u64) -> Option<Point3<f64>> {
        if !mission_sim::field::trace_enabled() {
            return None;
        }
        let l = self.trace_truth.iter().find(|l| l.inventory_id == id)?;
        let t = self.world.site.stone_pose(l.stone).ok()?;
        Some(t * l.centroid_in_stone)
    }

    /// Diagnostic: with `MISSION_SIM_TRACE` set, the distance of object `id`'s inventory
    /// centroid from the truth (evaluation only; nothing the robot decides depends on it).
    fn trace_error(&self, id: u64) -> Option<f64> {
        if !mission_sim::field::trace_enabled() {
            return None;
        }
        let l = self.trace_truth.iter().find(|l| l.inventory_id == id)?;
        let obj = self.inventory.get(id)?;
        let t = self.world.site.stone_pose(l.stone).ok()?;
        Some((obj.centroid - t * l.centroid_in_stone).norm())
    }

    /// Diagnostic: with `MISSION_SIM_TRACE` set, the true pose of every linked stone (empty
    /// otherwise; evaluation only).
    fn trace_poses(&self) -> Vec<(String, Isometry3<f64>)> {
        if !mission_sim::field::trace_enabled() {
            return Vec::new();
        }
        self.trace_truth
            .iter()
            .filter_map(|l| Some((l.name.clone(), self.world.site.stone_pose(l.stone).ok()?)))
            .collect()
    }

    /// Diagnostic: prints the stones other than `moving` that moved more than 1 cm since
    /// `before` ([`Mission::trace_poses`]), with the phase `what` (evaluation only).
    fn trace_moved_since(&self, before: &[(String, Isometry3<f64>)], moving: &str, what: &str) {
        for ((name, b), (_, a)) in before.iter().zip(self.trace_poses()) {
            let d = (a.translation.vector - b.translation.vector).norm();
            if name != moving && d > 0.01 {
                eprintln!(
                    "[truth] {what} of {moving}: {name} moved {d:.3} m, turned {:.1} deg",
                    (a.rotation * b.rotation.inverse()).angle().to_degrees()
                );
            }
        }
    }

    /// Grasps inventory object `id`, moves it to `target` (x, y) and realigns it.
    fn move_object(
        &mut self,
        id: u64,
        target: [f64; 2],
        rec: &mut StoneRecord,
        timer: &mut StageTimer,
    ) -> Result<MoveEnd, SimError> {
        let fail = MoveEnd {
            moved: false,
            tracked: None,
            deviation: None,
            neighbours: Vec::new(),
        };
        let failed_before = rec.grasp_attempts - rec.grasp_successes;
        let Some(obj) = self.inventory.get(id) else {
            rec.reason = Some(format!("object {id} not in the inventory"));
            return Ok(fail);
        };
        let cloud = obj.cloud.clone();
        let c = obj.centroid;
        let g_pick = local_ground(&self.robot.map, &c, c.z - 0.4);
        let tp = Point3::new(target[0], target[1], c.z);
        let g_place = local_ground(&self.robot.map, &tp, g_pick);
        // grasp model: hull of the object cloud and its ground projection, in an object
        // frame O at the centroid (pick's local map and re-localisation scan are centred
        // on the object pose): t_map_o0 = translation to c
        let t_map_o0 =
            Isometry3::from_parts(Translation3::from(c.coords), UnitQuaternion::identity());
        let cloud_o: Vec<Point3<f64>> = cloud.iter().map(|p| Point3::from(p - c)).collect();
        let mut hull_pts = cloud_o.clone();
        hull_pts.extend(cloud_o.iter().map(|p| Point3::new(p.x, p.y, g_pick - c.z)));
        let Some(hull) = convex_hull_mesh(&hull_pts) else {
            rec.reason = Some("object hull degenerate".into());
            return Ok(fail);
        };
        let expected_mass = hull.mass_properties(DENSITY).map(|m| m.mass).unwrap_or(0.0) * 0.5;
        // the grasp model: the hull down to the ground (session 11), or the hull of the seen
        // cloud alone, whose lower sides follow the stone's seen flanks instead of vertical
        // walls down to the ground that an undercut stone does not have
        let grasp_hull = if self.grasp_hull_to_ground {
            let f = self.grasp_footprint;
            if (f - 1.0).abs() > 1e-9 {
                let mut pts = cloud_o.clone();
                pts.extend(
                    cloud_o
                        .iter()
                        .map(|p| Point3::new(p.x * f, p.y * f, g_pick - c.z)),
                );
                convex_hull_mesh(&pts).unwrap_or(hull)
            } else {
                hull
            }
        } else {
            match convex_hull_mesh(&cloud_o) {
                Some(h) => h,
                None => hull,
            }
        };
        let mut object = match ObjectModel::new(
            grasp_hull.vertices.clone(),
            grasp_hull.triangles.clone(),
            0.04,
            self.robot.grasp_params.seed,
        ) {
            Ok(o) => o,
            Err(e) => {
                rec.reason = Some(format!("object model: {e}"));
                return Ok(fail);
            }
        };
        // place: the same orientation, translated onto the target's ground
        let t_place = Isometry3::from_parts(
            Translation3::new(target[0], target[1], c.z + g_place - g_pick),
            UnitQuaternion::identity(),
        );
        let place_c = t_place * Point3::origin();
        let place_map = crop_sphere(&self.robot.map, &place_c, 3.0);
        let models: Vec<Vec<Point3<f64>>> = self
            .objects_near(id, &place_c)
            .map(|o| o.cloud.clone())
            .collect();
        let ground_place =
            Plane::new(Vector3::z(), Point3::new(0.0, 0.0, g_place)).map_err(|e| {
                SimError::Stage {
                    stage: "place",
                    reason: e.to_string(),
                }
            })?;
        let mut t_pick = t_map_o0;
        // the object's own segment is not an obstacle to its grasp: take it out of the map
        // (the rescan after the move rebuilds the map there)
        if let Ok(tree) = icp_slam::PointTree::new(&cloud) {
            self.robot
                .map
                .retain(|p| p.z < g_pick + 0.08 || tree.nearest(p).1.sqrt() > 0.1);
        }
        let poses_at_start = self.trace_poses();
        let mut ctx = Ctx {
            world: &mut self.world,
            robot: &mut self.robot,
            progress: &self.progress,
        };
        if self.unwind {
            unwind_tool(&mut ctx);
        }
        let (end, grasp) = ctx.pick(
            &mut object,
            &mut t_pick,
            &cloud_o,
            Some((&t_place, &place_map, &models, ground_place)),
            expected_mass,
            rec,
            timer,
        )?;
        // the pick's lift carries the stone without the carry's force limit: a stone it
        // flung is a fault, named here
        if let Err(e) = mission_sim::carry::check_speeds(
            &self.world.site,
            self.world.carried.map(|c| c.0),
            mission_sim::carry::CarryCheck::default().max_stone_speed,
        ) {
            self.faults
                .push(format!("{}: after the pick: {e}", rec.name));
        }
        self.trace_moved_since(&poses_at_start, &rec.name, "pick");
        let poses_after_pick = self.trace_poses();
        // the stone was found at d · (inventory cloud) (d = identity unless re-localised)
        let d = t_pick * t_map_o0.inverse();
        let Some(g) = grasp else {
            if let PickEnd::Failed(r) = end {
                rec.reason = Some(format!("pick: {r}"));
            }
            // a failed attempt may have moved the stone: take over pick's re-localisation
            // (grasp at identity + release at d applies d), then realign
            if d.translation.vector.norm() > 1e-9 || d.rotation.angle() > 1e-9 {
                let _ = self.inventory.grasp(id, Isometry3::identity());
                let _ = self.inventory.release(id, d);
            }
            let tracked = self
                .realign_at(id, &(d * c), g_pick, None, timer)?
                .is_some();
            let neighbours = self.realign_neighbours(id, &(d * c), failed_before, rec, timer)?;
            return Ok(MoveEnd {
                tracked: Some(tracked),
                neighbours,
                ..fail
            });
        };
        // the closing may have pushed the stone: look at it in the jaws and take the pose
        // the scan shows (falls back to the planned relation if the fit is poor)
        let d = if self.inhand_relocalize {
            self.relocalize_in_hand(&cloud_o, &t_map_o0, d, &g.t_map_tcp_pick, timer)?
        } else {
            d
        };
        // the stone was at d · (inventory cloud) when the jaws closed on it
        self.inventory
            .grasp(id, d.inverse() * g.t_map_tcp_pick)
            .map_err(|e| SimError::Stage {
                stage: "inventory",
                reason: e.to_string(),
            })?;
        // transfer to the place pose (planned by grasp2jaw for the object at t_place)
        let release = Isometry3::from_parts(
            Translation3::from(g.t_map_tcp_place.translation.vector + Vector3::z() * 0.03),
            g.t_map_tcp_place.rotation,
        );
        let approach = release.rotation * -Vector3::x();
        let pre = Isometry3::from_parts(
            Translation3::from(release.translation.vector - approach * 0.4 + Vector3::z() * 0.3),
            release.rotation,
        );
        let mut ctx = Ctx {
            world: &mut self.world,
            robot: &mut self.robot,
            progress: &self.progress,
        };
        self.progress.show("relocate", 0, "transfer + place");
        // what the robot believes it holds: the object cloud where it was found (d), seen
        // from the grasp; the obstacles of the carry: every other object's cloud
        let t_tcp_map = g.t_map_tcp_pick.inverse();
        let held_tcp: Vec<Point3<f64>> = cloud.iter().map(|p| t_tcp_map * (d * p)).collect();
        let obstacles: Vec<Point3<f64>> = self
            .inventory
            .objects()
            .iter()
            .filter(|o| o.id != id)
            .flat_map(|o| o.cloud.iter().copied())
            .collect();
        let scene = mission_sim::carry::CarryScene {
            held_tcp: &held_tcp,
            obstacles: &obstacles,
        };
        let check = mission_sim::carry::CarryCheck {
            clearance: self.carry_clearance,
            ..Default::default()
        };
        let moved = if self.carry_check {
            timer.time("transfer", || {
                mission_sim::carry::transfer_clear(&mut ctx, &pre, &[pre, release], &scene, &check)
            })
        } else {
            timer
                .time("transfer", || ctx.transfer(&pre))
                .and_then(|_| timer.time("place", || ctx.plan_and_move(&[pre, release], true)))
                .map(|_| release)
        };
        let mut dropped = false;
        let (released_at, ok) = match moved {
            Ok(reached) => {
                let reached = if self.lower_to_contact {
                    lower_onto_support(&mut ctx, reached)
                } else {
                    reached
                };
                ctx.world.release()?;
                let back = reached * Translation3::new(0.8, 0.0, 0.0);
                let _ = ctx.plan_and_move(&[reached, back], true);
                timer.time("settle", || {
                    mission_sim::field::settle_traced(&mut ctx.world.site, "released")
                });
                (reached, true)
            }
            Err(e) => {
                // put it back where it came from
                rec.reason = Some(format!("transfer/place: {e}"));
                let back = Isometry3::from_parts(
                    Translation3::from(g.t_map_tcp_pick.translation.vector + Vector3::z() * 0.05),
                    g.t_map_tcp_pick.rotation,
                );
                let put_back = if self.carry_check {
                    set_down_guarded(&mut ctx, &back, &scene, &check, self.lower_to_contact)
                } else {
                    set_down(&mut ctx, &back)
                };
                let mut believed = back;
                if put_back.is_err() {
                    rec.reason = Some(format!("transfer/place: {e}; dropped on the way back"));
                    // the jaws opened where the arm stopped
                    if self.belief_at_drop
                        && let Ok(at) = ctx.robot.rig.tcp_pose()
                    {
                        dropped = true;
                        believed = at;
                        if mission_sim::field::trace_enabled() {
                            eprintln!(
                                "[realign] dropped on the way back: believed at the TCP ({:.2}, {:.2}, {:.2}), not at the put-back pose ({:.2}, {:.2}, {:.2})",
                                at.translation.x,
                                at.translation.y,
                                at.translation.z,
                                back.translation.x,
                                back.translation.y,
                                back.translation.z
                            );
                        }
                    }
                }
                (believed, false)
            }
        };
        self.trace_moved_since(&poses_after_pick, &rec.name, "transfer and release");
        // simulator side: a stone flung by the physics is a fault, never silent
        if let Err(e) =
            mission_sim::carry::check_speeds(&self.world.site, None, check.max_stone_speed)
        {
            let why = format!("after the release: {e}");
            rec.reason = Some(match rec.reason.take() {
                Some(r) => format!("{r}; {why}"),
                None => why,
            });
            self.faults
                .push(format!("{}: after the release: {e}", rec.name));
        }
        // remove the object's old points from the map (it is no longer there)
        if let Ok(tree) = icp_slam::PointTree::new(&cloud) {
            self.robot
                .map
                .retain(|p| p.z < g_pick + 0.08 || tree.nearest(p).1.sqrt() > 0.12);
        }
        let predicted = self
            .inventory
            .release(id, released_at)
            .map_err(|e| SimError::Stage {
                stage: "inventory",
                reason: e.to_string(),
            })?
            * c;
        let g_here = if ok {
            g_place
        } else if dropped {
            local_ground(&self.robot.map, &predicted, g_pick)
        } else {
            g_pick
        };
        let realigned = self.realign_at(id, &predicted, g_here, None, timer)?;
        let deviation = realigned.map(|c2| (c2 - predicted).norm());
        let neighbours = self.realign_neighbours(id, &(d * c), failed_before, rec, timer)?;
        Ok(MoveEnd {
            moved: ok,
            tracked: Some(realigned.is_some()),
            deviation,
            neighbours,
        })
    }

    /// [`RelocateConfig::realign_neighbours`]: after a pick of object `id` at `picked_at`
    /// with a failed attempt (the record's failed attempts grew from `failed_before`), the
    /// other objects within the radius of `picked_at` are realigned where the robot
    /// believes them. Returns (object, accepted) per realigned neighbour.
    fn realign_neighbours(
        &mut self,
        id: u64,
        picked_at: &Point3<f64>,
        failed_before: usize,
        rec: &StoneRecord,
        timer: &mut StageTimer,
    ) -> Result<Vec<(u64, bool)>, SimError> {
        let Some(radius) = self.realign_neighbours else {
            return Ok(Vec::new());
        };
        if rec.grasp_attempts - rec.grasp_successes <= failed_before {
            return Ok(Vec::new());
        }
        let near: Vec<(u64, Point3<f64>)> = self
            .inventory
            .objects()
            .iter()
            .filter(|o| o.id != id && (o.centroid - picked_at).norm() <= radius)
            .map(|o| (o.id, o.centroid))
            .collect();
        let mut out = Vec::new();
        for (n, c) in near {
            let g = local_ground(&self.robot.map, &c, c.z - 0.4);
            self.progress.note(&format!(
                "realigning neighbour {n} after a failed attempt on {}",
                rec.name
            ));
            let ok = self.realign_at(n, &c, g, None, timer)?.is_some();
            out.push((n, ok));
        }
        Ok(out)
    }

    /// A first look at object `id` before it is ever moved: a local rescan where it was
    /// segmented; its cloud (the map's segment, at its true place) becomes
    /// [`rebuilt_cloud`] of the segment and the rescan (points the rescan's beams passed
    /// dropped, the rescan's part that touches the segment added). Returns the cloud sizes
    /// before and after, `None` if the rescan left too little to rebuild.
    fn initial_look(
        &mut self,
        id: u64,
        timer: &mut StageTimer,
    ) -> Result<Option<(usize, usize)>, SimError> {
        let Some(obj) = self.inventory.get(id) else {
            return Ok(None);
        };
        let (c, cloud) = (obj.centroid, obj.cloud.clone());
        let ground = local_ground(&self.robot.map, &c, c.z - 0.4);
        let rays = timer.time("rescan", || {
            self.robot.local_scan_rays(&mut self.world, &c, 1.6)
        })?;
        let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        let others: Vec<Point3<f64>> = self
            .objects_near(id, &c)
            .flat_map(|o| o.cloud.iter().copied())
            .collect();
        let part = object_part(&scan, &others, &c, ground);
        let Some(new_cloud) = rebuilt_cloud(&cloud, &part, &rays, true) else {
            return Ok(None);
        };
        let sizes = (cloud.len(), new_cloud.len());
        self.inventory
            .replace_cloud(id, new_cloud)
            .map_err(|e| SimError::Stage {
                stage: "inventory",
                reason: e.to_string(),
            })?;
        if mission_sim::field::trace_enabled() {
            let stray = free_space_mask(&rays, &cloud, 0.5f64.to_radians(), 0.05);
            eprintln!(
                "[realign] id {id}: first look: {} of {} segment points in seen free space, cloud {} -> {} points",
                stray.iter().filter(|b| **b).count(),
                cloud.len(),
                sizes.0,
                sizes.1
            );
        }
        Ok(Some(sizes))
    }

    /// A second look at object `id` where the robot believes it is (its last realignment
    /// was rejected, or the final look): rescan and realign there ([`Mission::realign_at`]).
    /// `why` names the look in the trace; `min_move`: a fit that moves the centroid less than
    /// this is not applied (the belief's own score decides). Returns whether the fit (or the
    /// kept belief) was accepted.
    fn look_again(
        &mut self,
        id: u64,
        why: &str,
        min_move: Option<f64>,
        timer: &mut StageTimer,
    ) -> Result<bool, SimError> {
        let Some(c) = self.inventory.get(id).map(|o| o.centroid) else {
            return Ok(false);
        };
        let g = local_ground(&self.robot.map, &c, c.z - 0.4);
        if mission_sim::field::trace_enabled() {
            eprintln!("[realign] id {id}: {why}");
        }
        Ok(self.realign_at(id, &c, g, min_move, timer)?.is_some())
    }

    /// The held stone's pose at the grasp as the robot sees it in the jaws: a local scan
    /// around where the lifted stone should be, ICP of the object cloud (`cloud_o`, frame O
    /// placed at `t_map_o0` in the inventory) onto it, mapped back through the arm's own
    /// motion since the grasp (`t_grasp` → current TCP). Returns the corrected `d` (stone
    /// = d · inventory cloud at the grasp), or `d` unchanged if the fit is poor.
    fn relocalize_in_hand(
        &mut self,
        cloud_o: &[Point3<f64>],
        t_map_o0: &Isometry3<f64>,
        d: Isometry3<f64>,
        t_grasp: &Isometry3<f64>,
        timer: &mut StageTimer,
    ) -> Result<Isometry3<f64>, SimError> {
        let Ok(t_up) = self.robot.rig.tcp_pose() else {
            return Ok(d);
        };
        let to_now = t_up * t_grasp.inverse();
        let guess = to_now * d * t_map_o0;
        let centre = Point3::from(guess.translation.vector);
        let mut scan = timer.time("rescan", || {
            self.robot.local_scan(&mut self.world, &centre, 1.5)
        })?;
        if self.stick_look
            && let Some((_, p)) = timer.time("rescan", || {
                stick_scan_rays(&mut self.robot, &mut self.world, &centre, 1.5)
            })?
        {
            scan.extend(p);
        }
        let fit = self.robot.relocalize(cloud_o, &scan, &guess);
        if mission_sim::field::trace_enabled() {
            match &fit {
                Some((e, rms)) => eprintln!(
                    "[realign] in hand: {} scan points, rms {rms:.3} m, shift {:.3} m",
                    scan.len(),
                    (e.translation.vector - guess.translation.vector).norm()
                ),
                None => eprintln!("[realign] in hand: {} scan points, no fit", scan.len()),
            }
        }
        Ok(match fit {
            Some((e, rms))
                if rms < 0.03 && (e.translation.vector - guess.translation.vector).norm() < 0.6 =>
            {
                to_now.inverse() * e * t_map_o0.inverse()
            }
            _ => d,
        })
    }

    /// Rescans around `centre` (the predicted centroid), updates the map there and realigns
    /// object `id` on the scan ([`choose_fit`]: ICP from the predicted pose and from
    /// starts shifted and turned about it, each fit scored by how much of the object's part
    /// of the rescan it explains and how little of it lies where the beams saw free space).
    /// The best fit is applied if it explains the rescan better than the prediction does;
    /// returns the new centroid if it also passes [`FitScore::accepted`].
    fn realign_at(
        &mut self,
        id: u64,
        centre: &Point3<f64>,
        ground: f64,
        min_move: Option<f64>,
        timer: &mut StageTimer,
    ) -> Result<Option<Point3<f64>>, SimError> {
        self.progress.show("relocate", 0, "rescan + realign");
        let mut rays = timer.time("rescan", || {
            self.robot.local_scan_rays(&mut self.world, centre, 1.6)
        })?;
        // the map takes the cabin LiDARs' points only: the stick LiDAR hangs next to the
        // tool, whose parts its self-filter may miss (measurement seed 3, session 16: a
        // mapped point 2.9 m up where the tool hangs, likely the tool's, blocked every
        // later park move)
        self.robot.map.retain(|p| (p - centre).norm() > 1.2);
        self.robot
            .map
            .extend(rays.iter().flat_map(|(_, p)| p.iter().copied()));
        let mut stick_points = 0;
        if self.stick_look
            && let Some(r) = timer.time("rescan", || {
                stick_scan_rays(&mut self.robot, &mut self.world, centre, 1.6)
            })?
        {
            stick_points = r.1.len();
            rays.push(r);
        }
        let scan: Vec<Point3<f64>> = rays.iter().flat_map(|(_, p)| p.iter().copied()).collect();
        let Some(obj) = self.inventory.get(id) else {
            return Ok(None);
        };
        let cloud = obj.cloud.clone();
        // the other objects' clouds near here explain their own points of the rescan
        let others: Vec<Point3<f64>> = self
            .objects_near(id, centre)
            .flat_map(|o| o.cloud.iter().copied())
            .collect();
        let seg = object_part(&scan, &others, centre, ground);
        let err_prior = self.trace_error(id);
        if seg.len() < 30 {
            if let Some(e) = err_prior {
                eprintln!(
                    "[realign] id {id}: scan {} object part {} -> too few (prior err {e:.3} m)",
                    scan.len(),
                    seg.len()
                );
            }
            return Ok(None);
        }
        let icp = self.robot.icp.clone();
        let truth = self.trace_truth_point(id);
        let chosen = timer.time("realign", || {
            choose_fit(&icp, &cloud, &seg, &rays, centre, truth)
        });
        let Some((t, score, prior)) = chosen else {
            return Ok(None);
        };
        if let (Some(tp), Some(c0)) = (truth, cloud_centroid_of(&self.inventory, id)) {
            eprintln!(
                "[realign] id {id}: fit err {:.3} m; {}",
                (t * c0 - tp).norm(),
                free_space_where(&cloud, &t, &seg, &rays)
            );
        }
        // the prior: where the robot believed the stone before this rescan (after a move:
        // the TCP at the release times the grasp's relation); a fit that is not accepted
        // and moves the centroid farther than the gate from it is not applied
        let c0 = cloud_centroid_of(&self.inventory, id).unwrap_or(*centre);
        let moved_by = (t * c0 - c0).norm();
        // a look that asks whether the stone moved (`min_move`) keeps the belief under a
        // fit that moves the centroid less than that
        let mut better = score.rank() > prior.rank() && min_move.is_none_or(|m| moved_by >= m);
        let mut ok = if better {
            score.accepted()
        } else {
            prior.accepted()
        };
        // acceptance near the belief: the fit (else the belief itself) explains the rescan
        // and stays near where the robot believed the stone
        let mut near_belief = false;
        if !ok && let Some(m) = self.near_belief_accept {
            if moved_by <= m && near_belief_fit(&score, &cloud, &t, &seg, &rays) {
                (better, ok, near_belief) = (true, true, true);
            } else if near_belief_fit(&prior, &cloud, &Isometry3::identity(), &seg, &rays) {
                (better, ok, near_belief) = (false, true, true);
            }
        }
        let far_rejected = ok
            && better
            && !near_belief
            && far_fit_rejected(moved_by, score.explained, self.far_fit_min_explained);
        ok &= !far_rejected;
        let score_used = if better { score } else { prior };
        let gated = better && !ok && self.prior_gate.is_some_and(|g| moved_by > g);
        if better && !gated {
            self.inventory
                .transform(id, &t)
                .map_err(|e| SimError::Stage {
                    stage: "realign",
                    reason: e.to_string(),
                })?;
        }
        // an accepted fit: the stored cloud becomes what the robot now knows of the stone —
        // the fitted cloud without its points in seen free space, plus the rescan's part
        // that belongs to it (so stray points do not accumulate round after round)
        let mut rebuilt = None;
        if ok && self.rebuild_cloud {
            let fitted = self
                .inventory
                .get(id)
                .map(|o| o.cloud.clone())
                .unwrap_or_default();
            // a fit that explains only part of the rescan (the side the cloud never saw) is
            // the least sure: its new points would carry its error into the cloud for good
            let merge = self
                .rebuild_min_explained
                .is_none_or(|f| score_used.explained >= f);
            if let Some(new_cloud) = rebuilt_cloud(&fitted, &seg, &rays, merge) {
                rebuilt = Some((fitted.len(), new_cloud.len()));
                self.inventory
                    .replace_cloud(id, new_cloud)
                    .map_err(|e| SimError::Stage {
                        stage: "realign",
                        reason: e.to_string(),
                    })?;
            }
        }
        if let (Some((a, b)), true) = (rebuilt, mission_sim::field::trace_enabled()) {
            eprintln!("[realign] id {id}: cloud rebuilt {a} -> {b} points");
        }
        if let (Some(e0), Some(e1)) = (err_prior, self.trace_error(id)) {
            eprintln!(
                "[realign] id {id}: scan {} (stick {stick_points}) part {}; prior {prior}; best {score}; shift {:.3} m; moved {moved_by:.3} m; {} ; err prior {e0:.3} -> {e1:.3} m",
                scan.len(),
                seg.len(),
                t.translation.vector.norm(),
                if near_belief {
                    "ACCEPT (near belief)"
                } else if far_rejected {
                    "reject (far fit, low explained)"
                } else if ok {
                    "ACCEPT"
                } else if gated {
                    "reject, not applied (prior gate)"
                } else {
                    "reject"
                },
            );
        }
        Ok(ok
            .then(|| self.inventory.get(id).map(|o| o.centroid))
            .flatten())
    }
}

/// How far (m) a fit must move the centroid for [`far_fit_rejected`] to look at it.
pub const FAR_FIT_MOVE: f64 = 0.3;

/// [`RelocateConfig::far_fit_min_explained`]'s test: a fit that moves the centroid more
/// than [`FAR_FIT_MOVE`] and explains less than `min_explained` of the rescan part is
/// rejected. `None`: never.
pub fn far_fit_rejected(moved_by: f64, explained: f64, min_explained: Option<f64>) -> bool {
    min_explained.is_some_and(|f| moved_by > FAR_FIT_MOVE && explained < f)
}

/// [`RelocateConfig::near_belief_accept`]'s test of the object `cloud` at the fit `t`
/// (scored `score` on the object's part `seg` of the rescan `rays`): at least half of the
/// part explained, inlier rms < 3 cm, ≥ 100 rescan points within 25 cm, and of the cloud's
/// points within 0.3 m of the part that a beam tested, at most 25 % in seen free space (0.5°
/// cells, 5 cm margin). Cloud points farther from the part are left out: a stale piece of
/// the cloud (a neighbour merged into the segment, session 25's dev seed 17) says nothing of
/// the fit, and the rebuild after the acceptance drops it. Set on the traces of dev seeds 11,
/// 12 and 17 (session 25): fits within 5 cm of the truth rejected by the strict bounds had
/// 10–23 % of the cloud in free space, and the wrong fits of 0.24–0.58 m moved the centroid
/// 0.24–0.94 m from the belief.
fn near_belief_fit(
    score: &FitScore,
    cloud: &[Point3<f64>],
    t: &Isometry3<f64>,
    seg: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
) -> bool {
    if score.local_points < 100 || score.explained < 0.5 || score.rms >= 0.03 {
        return false;
    }
    let Ok(tree) = icp_slam::PointTree::new(seg) else {
        return false;
    };
    let near: Vec<Point3<f64>> = cloud
        .iter()
        .map(|p| t * p)
        .filter(|p| tree.nearest(p).1.sqrt() < 0.3)
        .collect();
    let (free, n) =
        mission_sim::field::free_space_violation(rays, &near, 0.5f64.to_radians(), 0.05);
    n >= 20 && free <= 0.25
}

/// Diagnostic (trace only): where the points of `cloud` at the fit `t` that lie in seen
/// free space are, by their distance to the object's part of the rescan `seg`.
fn free_space_where(
    cloud: &[Point3<f64>],
    t: &Isometry3<f64>,
    seg: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
) -> String {
    let moved: Vec<Point3<f64>> = cloud.iter().map(|p| t * p).collect();
    let mask = free_space_mask(rays, &moved, 0.5f64.to_radians(), 0.05);
    let Ok(tree) = icp_slam::PointTree::new(seg) else {
        return "free space: no part".into();
    };
    let mut n = [0usize; 3];
    for (p, _) in moved.iter().zip(&mask).filter(|(_, b)| **b) {
        let d = tree.nearest(p).1.sqrt();
        n[if d < 0.1 {
            0
        } else if d < 0.3 {
            1
        } else {
            2
        }] += 1;
    }
    format!(
        "free-space points by distance to the part <0.1/0.1-0.3/>0.3 m: {}/{}/{} of {}",
        n[0],
        n[1],
        n[2],
        cloud.len()
    )
}

/// Which of `points` lie where a beam of `rays` passed them by more than `margin` (the
/// scanner saw free space there): per origin, the nearest return per direction cell of
/// `cell` rad in azimuth and elevation.
fn free_space_mask(
    rays: &[mission_sim::field::ScanRays],
    points: &[Point3<f64>],
    cell: f64,
    margin: f64,
) -> Vec<bool> {
    let key = |d: &Vector3<f64>| {
        (
            (d.y.atan2(d.x) / cell).floor() as i64,
            (d.z.atan2(d.xy().norm()) / cell).floor() as i64,
        )
    };
    let mut bad = vec![false; points.len()];
    for (o, returns) in rays {
        let mut nearest: std::collections::HashMap<(i64, i64), f64> =
            std::collections::HashMap::new();
        for p in returns {
            let d = p - o;
            let r = d.norm();
            if r > 1e-6 {
                let e = nearest.entry(key(&d)).or_insert(f64::INFINITY);
                *e = e.min(r);
            }
        }
        for (b, m) in bad.iter_mut().zip(points) {
            let d = m - o;
            let r = d.norm();
            if r > 1e-6 && nearest.get(&key(&d)).is_some_and(|&f| f > r + margin) {
                *b = true;
            }
        }
    }
    bad
}

/// The object cloud after an accepted realignment: the `fitted` cloud without its points in
/// seen free space (0.5° cells, 5 cm margin, as [`FitScore`]), plus the clusters (8 cm
/// links) of the rescan's object part `seg` that touch the fitted cloud (a point within
/// 5 cm), on a 3 cm voxel grid so the cloud does not grow round after round; with `merge`
/// false only the points in seen free space go. `None` if fewer than 100 points would be
/// left.
fn rebuilt_cloud(
    fitted: &[Point3<f64>],
    seg: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    merge: bool,
) -> Option<Vec<Point3<f64>>> {
    let stray = free_space_mask(rays, fitted, 0.5f64.to_radians(), 0.05);
    let mut pts: Vec<Point3<f64>> = fitted
        .iter()
        .zip(&stray)
        .filter(|(_, s)| !**s)
        .map(|(p, _)| *p)
        .collect();
    if !merge {
        if pts.len() < 100 {
            return None;
        }
        let (down, _) = pcseg::filters::voxel_grid(&pts, 0.03, 1).ok()?;
        return (down.len() >= 100).then_some(down);
    }
    let tree = icp_slam::PointTree::new(fitted).ok()?;
    let clusters = pcseg::cluster::euclidean_clustering(
        seg,
        &pcseg::cluster::ClusterParams {
            tolerance: 0.08,
            min_points: 1,
            max_points: usize::MAX,
        },
    )
    .ok()?;
    for c in &clusters.clusters {
        if c.iter().any(|&i| tree.nearest(&seg[i]).1.sqrt() < 0.05) {
            pts.extend(c.iter().map(|&i| seg[i]));
        }
    }
    if pts.len() < 100 {
        return None;
    }
    let (down, _) = pcseg::filters::voxel_grid(&pts, 0.03, 1).ok()?;
    (down.len() >= 100).then_some(down)
}

/// The object's part of a rescan: points above the ground (`ground` + 15 cm) within 1.3 m
/// (horizontally) of the predicted centroid that no other object's cloud explains (more
/// than 10 cm from it).
fn object_part(
    scan: &[Point3<f64>],
    others: &[Point3<f64>],
    centre: &Point3<f64>,
    ground: f64,
) -> Vec<Point3<f64>> {
    let tree = icp_slam::PointTree::new(others).ok();
    scan.iter()
        .filter(|p| {
            p.z > ground + 0.15
                && (p.xy() - centre.xy()).norm() < 1.3
                && tree.as_ref().is_none_or(|t| t.nearest(p).1.sqrt() > 0.1)
        })
        .copied()
        .collect()
}

/// How well an object cloud at a pose fits the object's part of a rescan.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FitScore {
    /// Fraction of the object's part of the rescan within 5 cm of the cloud.
    explained: f64,
    /// Of the rescan points within 25 cm of the cloud (those it could own), the fraction
    /// within 5 cm.
    local_inliers: f64,
    /// Rescan points within 25 cm of the cloud.
    local_points: usize,
    /// RMS distance of the inliers (within 5 cm), m.
    rms: f64,
    /// Fraction of the cloud's points lying where the rescan's beams saw free space
    /// ([`mission_sim::field::free_space_violation`], 0.5° cells, 5 cm margin).
    free_space: f64,
}

impl FitScore {
    fn of(
        cloud: &[Point3<f64>],
        seg: &[Point3<f64>],
        rays: &[mission_sim::field::ScanRays],
    ) -> FitScore {
        let bad = FitScore {
            explained: 0.0,
            local_inliers: 0.0,
            local_points: 0,
            rms: f64::INFINITY,
            free_space: 1.0,
        };
        let Ok(tree) = icp_slam::PointTree::new(cloud) else {
            return bad;
        };
        let d: Vec<f64> = seg.iter().map(|p| tree.nearest(p).1.sqrt()).collect();
        let inl: Vec<f64> = d.iter().copied().filter(|x| *x < 0.05).collect();
        let local = d.iter().filter(|x| **x < 0.25).count();
        let rms = (inl.iter().map(|x| x * x).sum::<f64>() / inl.len().max(1) as f64).sqrt();
        let (free, n) =
            mission_sim::field::free_space_violation(rays, cloud, 0.5f64.to_radians(), 0.05);
        FitScore {
            explained: inl.len() as f64 / d.len().max(1) as f64,
            local_inliers: inl.len() as f64 / local.max(1) as f64,
            local_points: local,
            rms,
            free_space: if n < 20 { 0.0 } else { free },
        }
    }

    /// Ranking of candidate fits: the rescan explained, less the cloud in free space.
    fn rank(&self) -> f64 {
        self.explained - 2.0 * self.free_space
    }

    /// Whether the fit is good enough to claim the object tracked: at least half of the
    /// object's part of the rescan on the cloud (the rest are faces the inventory cloud
    /// never saw: a stone moved behind the machine shows its other side), inliers within
    /// 3 cm rms, at most 10 % of the cloud in seen free space (13.5 % if the cloud
    /// explains ≥ 85 % of the part). Set on dev seeds 4–6 (session 13): fits 0.14–0.7 m
    /// off the truth had free space ≥ 0.14, fits within 1 cm of it 0.04–0.21; fits 5–11 cm
    /// off (6 of about 60 accepted) are not told apart by these numbers.
    fn accepted(&self) -> bool {
        let free_max = if self.explained >= 0.85 { 0.135 } else { 0.1 };
        self.local_points >= 100
            && self.explained >= 0.5
            && self.rms < 0.03
            && self.free_space <= free_max
    }

    /// A fit worth keeping over the starts of a later stage (turned, tipped): the
    /// robot prefers the explanation that moves the stone least.
    fn plausible(&self) -> bool {
        self.local_points >= 100
            && self.explained >= 0.5
            && self.rms < 0.03
            && self.free_space <= 0.25
    }
}

impl std::fmt::Display for FitScore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "expl {:.2} local {:.2} of {} rms {:.3} free {:.3}",
            self.explained, self.local_inliers, self.local_points, self.rms, self.free_space
        )
    }
}

/// The realignment: ICP of the object `cloud` (at its predicted pose) onto the object's
/// part of the rescan `seg`, in stages, each tried only if the one before gave no accepted
/// fit, and its best taken only if it ranks clearly higher (by 0.05):
/// 1. from the prediction and from it shifted ±0.3 m and onto the part's centroid (the
///    jaws push a stone 0.1–0.4 m while closing, so the prediction is often that far off);
/// 2. the same turned ±30°, ±90° and 180° about the vertical through `centre`;
/// 3. the turns of the cloud's principal box (a stone that tipped on release).
///
/// Each fit is scored ([`FitScore`]). Returns the best transform, its score and the
/// prediction's own score; `None` if no start had enough points near it. `truth` (trace
/// only): the true position of the cloud's centroid, to print every stage's best against.
fn choose_fit(
    icp: &mission_sim::adapters::IcpAlign,
    cloud: &[Point3<f64>],
    seg: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    centre: &Point3<f64>,
    truth: Option<Point3<f64>>,
) -> Option<(Isometry3<f64>, FitScore, FitScore)> {
    let prior = FitScore::of(cloud, seg, rays);
    let seg_c = pcseg::centroid(seg);
    let cloud_c = pcseg::centroid(cloud);
    let about = |r: UnitQuaternion<f64>, shift: Vector3<f64>| {
        Translation3::from(centre.coords + shift) * r * Translation3::from(-centre.coords)
    };
    let to_seg = Vector3::new(seg_c.x - cloud_c.x, seg_c.y - cloud_c.y, 0.0);
    let mut shifts = vec![Vector3::zeros(), to_seg];
    for (dx, dy) in [
        (0.3, 0.0),
        (-0.3, 0.0),
        (0.0, 0.3),
        (0.0, -0.3),
        (0.3, 0.3),
        (0.3, -0.3),
        (-0.3, 0.3),
        (-0.3, -0.3),
    ] {
        shifts.push(Vector3::new(dx, dy, 0.0));
    }
    let stage1: Vec<Isometry3<f64>> = shifts
        .iter()
        .map(|v| about(UnitQuaternion::identity(), *v))
        .collect();
    let mut stage2 = Vec::new();
    for deg in [30.0f64, -30.0, 90.0, -90.0, 180.0] {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
        stage2.push(about(r, Vector3::zeros()));
        stage2.push(about(r, to_seg));
    }
    let c = Translation3::from(cloud_c.coords);
    let stage3: Vec<Isometry3<f64>> = mission_sim::field::principal_box_rotations(cloud)
        .into_iter()
        .skip(1)
        .flat_map(|r| {
            let turn = c * r * c.inverse();
            [Isometry3::from(turn), Translation3::from(to_seg) * turn]
        })
        .collect();
    let mut best: Option<(Isometry3<f64>, FitScore)> = None;
    for (k, starts) in [stage1, stage2, stage3].iter().enumerate() {
        if best.as_ref().is_some_and(|b| b.1.plausible()) {
            break;
        }
        let Some(b) = fit_from(icp, cloud, seg, rays, starts) else {
            continue;
        };
        if let Some(tp) = truth {
            eprintln!(
                "[realign]   stage {}: {} ; err {:.3} m",
                k + 1,
                b.1,
                (b.0 * cloud_c - tp).norm()
            );
        }
        if best
            .as_ref()
            .is_none_or(|cur| b.1.rank() > cur.1.rank() + if k == 0 { 0.0 } else { 0.15 })
        {
            best = Some(b);
        }
    }
    // polish: ICP once more from the best fit with only the rescan points within 10 cm of
    // it (the 30 cm neighbourhood of the starts holds ground and neighbours' points that
    // pull the fit sideways); kept unless it ranks lower
    if let Some((t, sc)) = best {
        let moved: Vec<Point3<f64>> = cloud.iter().map(|p| t * p).collect();
        let near = near_cloud(seg, &moved, 0.1, f64::NEG_INFINITY);
        if near.len() >= 30 {
            let r = pcseg::registration::Align::align(&ScanOntoModel(icp), cloud, &near, &t);
            let at: Vec<Point3<f64>> = cloud.iter().map(|p| r.transform * p).collect();
            let s2 = FitScore::of(&at, seg, rays);
            if let Some(tp) = truth {
                eprintln!(
                    "[realign]   polish: {s2} ; err {:.3} m",
                    (r.transform * cloud_c - tp).norm()
                );
            }
            if s2.rank() >= sc.rank() {
                best = Some((r.transform, s2));
            }
        }
    }
    best.map(|(t, s)| (t, s, prior))
}

/// ICP of `cloud` onto `seg` from each start (the scan points within 30 cm of the cloud at
/// the start as the source, [`ScanOntoModel`]); the fit with the best [`FitScore::rank`].
fn fit_from(
    icp: &mission_sim::adapters::IcpAlign,
    cloud: &[Point3<f64>],
    seg: &[Point3<f64>],
    rays: &[mission_sim::field::ScanRays],
    starts: &[Isometry3<f64>],
) -> Option<(Isometry3<f64>, FitScore)> {
    let mut best: Option<(Isometry3<f64>, FitScore)> = None;
    for start in starts {
        let moved: Vec<Point3<f64>> = cloud.iter().map(|p| start * p).collect();
        let near = near_cloud(seg, &moved, 0.3, f64::NEG_INFINITY);
        if near.len() < 30 {
            continue;
        }
        let r = pcseg::registration::Align::align(&ScanOntoModel(icp), cloud, &near, start);
        let at: Vec<Point3<f64>> = cloud.iter().map(|p| r.transform * p).collect();
        let s = FitScore::of(&at, seg, rays);
        if best.as_ref().is_none_or(|b| s.rank() > b.1.rank()) {
            best = Some((r.transform, s));
        }
    }
    best
}

/// Runs the mission.
///
/// # Errors
/// Bad input, an unwritable output folder, or a failure in site construction or mapping.
pub fn run(cfg: &RelocateConfig) -> Result<Outcome, RelocateError> {
    let t_start = Instant::now();
    cfg.validate()?;
    std::fs::create_dir_all(&cfg.out).map_err(|e| RelocateError::Output {
        path: cfg.out.display().to_string(),
        reason: e.to_string(),
    })?;
    let out_err = |e: SimError| RelocateError::Output {
        path: cfg.out.display().to_string(),
        reason: e.to_string(),
    };
    let mut report = Report {
        mission: "relocate".into(),
        seed: cfg.seed,
        stones_total: cfg.stones,
        rounds: Some(cfg.rounds),
        mapping: "cabin swing scans (2 VLP-16 at heap-model mounts, self-filtered) fused with the known HEAP pose; drone cloud registered by pcseg segment registration (icp-slam ICP port), ICP from the survey prior if that is rejected".into(),
        planner: "none (user-given target positions); grasps by grasp2jaw at pick and place".into(),
        ..Default::default()
    };
    report.write(&cfg.out).map_err(out_err)?;
    let progress = Progress::new(cfg.stones * cfg.rounds, cfg.quiet);

    // ---- the site (truth)
    let mut site = Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 18.0,
            size_y: 18.0,
            cell: 0.25,
            amplitude: cfg.terrain_amplitude,
            wavelength: 3.0,
            roughness: 0.02,
            seed: cfg.seed,
        },
        ..Default::default()
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    for (k, [x, y]) in field_slots().into_iter().enumerate().take(cfg.stones) {
        let v = rng.random_range(cfg.volume_range[0]..=cfg.volume_range[1]);
        let stone = generate(
            &StoneParams {
                mass_kg: v * DENSITY,
                ..Default::default()
            },
            cfg.seed.wrapping_mul(7919).wrapping_add(k as u64),
        )?;
        let yaw = rng.random_range(-3.1..3.1);
        site.lay_stone(&format!("r{k}"), &stone, x, y, yaw)?;
        report.stones.push(StoneRecord {
            name: format!("r{k}"),
            status: "skipped".into(),
            reason: Some("not segmented".into()),
            ..Default::default()
        });
    }
    site.settle_still(&StillParams {
        max_steps: 900,
        ..Default::default()
    });
    let (world, robot) = setup_heap(
        site,
        &Point3::new(4.5, 0.0, 3.0),
        cfg.grasp_samples,
        cfg.max_grasp_attempts,
        cfg.seed,
    )?;
    let mut world = world;
    let mut robot = robot;
    robot.pick_rules = cfg.pick_rules.clone();
    if cfg.park_recovery {
        robot.motion.recovery = Some(mission_sim::recover::ParkRecovery::to(robot.rig.q.clone()));
    }
    world.slip.pusher_normal_at_stall = !cfg.first_touch_normal;
    let mut m = Mission {
        faults: Vec::new(),
        stick_look: cfg.stick_look,
        prior_gate: cfg.prior_gate,
        rebuild_min_explained: cfg.rebuild_min_explained,
        realign_neighbours: cfg.realign_neighbours,
        near_belief_accept: cfg.near_belief_accept,
        far_fit_min_explained: cfg.far_fit_min_explained,
        belief_at_drop: cfg.belief_at_drop,
        inhand_relocalize: cfg.inhand_relocalize,
        lower_to_contact: cfg.lower_to_contact,
        rebuild_cloud: cfg.rebuild_cloud,
        grasp_hull_to_ground: cfg.grasp_hull_to_ground,
        grasp_footprint: cfg.grasp_footprint,
        unwind: cfg.unwind_tool,
        carry_check: cfg.carry_check,
        carry_clearance: cfg.carry_clearance,
        world,
        robot,
        inventory: Inventory::new(),
        progress,
        trace_truth: Vec::new(),
    };

    // ---- map, external cloud, segmentation
    let mut timer = StageTimer::default();
    m.progress.show("map", 0, "swing scan");
    let (map, raw, yaws) = timer.time("mapping", || {
        m.robot.swing_map(&mut m.world, cfg.swing_step)
    })?;
    m.progress.note(&format!(
        "map: {} points ({raw} raw) from {yaws} yaws",
        map.len()
    ));
    m.robot.map = map;
    m.progress.show("map", 0, "external cloud");
    let ext_p = ExternalCloudParams {
        spacing: 0.08,
        size: 16.0,
        ..Default::default()
    };
    let drone = external_cloud(&m.world.site, &ext_p, cfg.seed ^ 0xd0)?;
    match timer.time("registration", || {
        // the robot's own points (the gripper above all) are left out of the survey
        m.robot
            .merge_external(Some(&m.world.gripper_body), &drone, &ext_p, cfg.seed)
    }) {
        Ok(note) => report.notes.push(note),
        Err(why) => report
            .notes
            .push(format!("external cloud not merged: {why}")),
    }
    m.progress.show("map", 0, "segmentation");
    let field: Vec<Point3<f64>> = m
        .robot
        .map
        .iter()
        .filter(|p| (3.0..8.0).contains(&p.coords.xy().norm()))
        .copied()
        .collect();
    let seg = timer
        .time("segmentation", || {
            pcseg::segment::segment(
                &field,
                &pcseg::segment::SegmentParams {
                    ground_distance: 0.15,
                    min_points: 80,
                    cluster_tolerance: 0.12,
                    seed: cfg.seed,
                    ..Default::default()
                },
            )
        })
        .map_err(|e| SimError::Stage {
            stage: "segmentation",
            reason: e.to_string(),
        })?;
    if !seg.ground.is_empty()
        && let Ok(p) = Plane::new(
            Vector3::z(),
            Point3::new(0.0, 0.0, ground_z_at(&seg, &field)),
        )
    {
        m.robot.ground = p;
    }
    let mut truth = Vec::new();
    let mut order: Vec<(u64, usize)> = Vec::new();
    for s in &seg.segments {
        let pts: Vec<Point3<f64>> = s.indices.iter().map(|&i| field[i]).collect();
        let c = pcseg::centroid(&pts);
        let (lo, hi) = pts.iter().fold(
            (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN)),
            |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
        );
        // stone-sized clusters only (terrain remnants are flat and small)
        if (hi - lo).xy().norm() < 0.4 || hi.z - lo.z < 0.25 {
            continue;
        }
        let id = m.inventory.add(pts, None).map_err(|e| SimError::Stage {
            stage: "inventory",
            reason: e.to_string(),
        })?;
        // evaluation bookkeeping only: the simulated stone nearest to the segment
        let nearest = (0..cfg.stones)
            .filter_map(|k| {
                m.world
                    .site
                    .stone_pose(StoneId(k))
                    .ok()
                    .map(|t| (k, t, (t.translation.vector - c.coords).xy().norm()))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2));
        if let Some((k, t, d)) = nearest
            && d < 1.0
            && !truth.iter().any(|l: &TruthLink| l.stone == StoneId(k))
        {
            truth.push(TruthLink {
                inventory_id: id,
                stone: StoneId(k),
                name: format!("r{k}"),
                centroid_in_stone: t.inverse() * c,
            });
            report.stones[k].inventory_id = Some(id);
            report.stones[k].status = "inventory".into();
            report.stones[k].reason = None;
            order.push((id, k));
        } else {
            report.notes.push(format!(
                "segment {id} (centroid {:.2} {:.2} {:.2}) matches no stone",
                c.x, c.y, c.z
            ));
        }
    }
    m.trace_truth = truth.clone();
    m.progress.note(&format!(
        "segmentation: {} segments, {} objects in the inventory",
        seg.segments.len(),
        m.inventory.objects().len()
    ));
    report.notes.push(format!(
        "inventory: {} objects from {} segments ({} stones)",
        m.inventory.objects().len(),
        seg.segments.len(),
        cfg.stones
    ));
    for s in &mut report.stones {
        s.stage_seconds = timer.seconds.clone();
    }

    // ---- a first look at every object where it lies
    if cfg.initial_look {
        let mut looked = 0;
        for &(id, _) in &order {
            m.progress.show("map", 0, "first look");
            if let Ok(Some(_)) = m.initial_look(id, &mut timer) {
                looked += 1;
            }
        }
        report.notes.push(format!(
            "first look: {looked} of {} object clouds cleaned and completed by a rescan",
            order.len()
        ));
    }

    // ---- rounds
    let sets = [field_slots(), cfg.target_positions()];
    // the robot's current claim per object (its last realignment accepted), and whether
    // every realignment of it was accepted (session 13's strict count, for the notes)
    let mut tracked: Vec<bool> = vec![true; order.len()];
    let mut every_round: Vec<bool> = vec![true; order.len()];
    let mut second_looks = (0usize, 0usize);
    let mut moves_ok: Vec<usize> = vec![0; order.len()];
    let mut devs: Vec<Vec<f64>> = vec![Vec::new(); order.len()];
    let mut step = 0;
    for round in 0..cfg.rounds {
        let set = &sets[(round + 1) % 2];
        let mut taken: Vec<usize> = Vec::new();
        for (j, &(id, k)) in order.iter().enumerate() {
            step += 1;
            m.progress.show(
                "relocate",
                step,
                &format!("round {} stone {}", round + 1, k),
            );
            // stone j goes to slot (j + round/2) of the set, or the nearest free one
            let want = (j + round / 2) % set.len();
            let free = |s: usize, inv: &Inventory| {
                !taken.contains(&s)
                    && inv.objects().iter().all(|o| {
                        o.id == id
                            || (o.centroid.xy() - Point3::new(set[s][0], set[s][1], 0.0).xy())
                                .norm()
                                > 1.5
                    })
            };
            let Some(slot) = (0..set.len())
                .map(|d| (want + d) % set.len())
                .find(|&s| free(s, &m.inventory))
            else {
                report.stones[k].reason = Some(format!("round {}: no free target", round + 1));
                continue;
            };
            taken.push(slot);
            let mut rec = std::mem::take(&mut report.stones[k]);
            let mut st = StageTimer::default();
            // a stone whose last realignment was rejected: look at it again where the
            // robot believes it is before planning a grasp on that belief
            if !tracked[j] {
                m.progress.show("relocate", step, "second look");
                if let Ok(g) = m.look_again(id, "second look before the pick", None, &mut st) {
                    second_looks.0 += 1;
                    if g {
                        second_looks.1 += 1;
                        tracked[j] = true;
                    }
                }
            }
            let res = m.move_object(id, set[slot], &mut rec, &mut st);
            for (key, v) in st.seconds {
                *rec.stage_seconds.entry(key).or_default() += v;
            }
            match res {
                Ok(e) => {
                    if e.moved {
                        moves_ok[j] += 1;
                    } else {
                        taken.retain(|&s| s != slot);
                    }
                    if let Some(t) = e.tracked {
                        tracked[j] = t;
                        every_round[j] &= t;
                    }
                    if let Some(d) = e.deviation {
                        devs[j].push(d);
                    }
                    for (n, ok) in e.neighbours {
                        if let Some(i) = order.iter().position(|&(o, _)| o == n) {
                            tracked[i] = ok;
                            every_round[i] &= ok;
                        }
                    }
                }
                Err(e) => {
                    rec.reason = Some(format!("round {}: {e}", round + 1));
                    tracked[j] = false;
                    every_round[j] = false;
                }
            }
            rec.status = if moves_ok[j] == round + 1 {
                "placed"
            } else {
                "failed"
            }
            .into();
            if rec.status == "placed" {
                rec.reason = None;
            } else if rec.reason.is_none() {
                rec.reason = Some(format!("moved {} of {} times", moves_ok[j], round + 1));
            }
            rec.placement_deviation_m = (!devs[j].is_empty()).then(|| mean(&devs[j]));
            if let Some(o) = m.inventory.get(id) {
                let c = o.centroid;
                rec.refined_pose = Some([c.x, c.y, c.z, 0.0, 0.0, 0.0, 1.0]);
            }
            m.progress.note(&format!(
                "round {} {} -> {} {}",
                round + 1,
                rec.name,
                rec.status,
                rec.reason.clone().unwrap_or_default()
            ));
            report.stones[k] = rec;
            m.progress.finish_item();
            report.objects_tracked = Some(tracked.iter().filter(|t| **t).count());
            report.wall_clock_s = t_start.elapsed().as_secs_f64();
            report.aggregate();
            let _ = report.write(&cfg.out);
        }
    }
    // ---- final look: every object realigned where the robot believes it
    if cfg.final_look {
        let mut looks = (0usize, 0usize);
        for (j, &(id, k)) in order.iter().enumerate() {
            m.progress
                .show("relocate", step, &format!("final look, stone {k}"));
            let mut st = StageTimer::default();
            // a look that fails (a simulation error) leaves the claim as it was
            if let Ok(g) = m.look_again(id, "final look", cfg.final_look_min_move, &mut st) {
                looks.0 += 1;
                looks.1 += usize::from(g);
                tracked[j] = g;
            }
            for (key, v) in st.seconds {
                *report.stones[k].stage_seconds.entry(key).or_default() += v;
            }
        }
        report.notes.push(format!(
            "final look: {} objects realigned after the last round, {} accepted",
            looks.0, looks.1
        ));
    }
    // ---- final stability check (truth)
    let ids: Vec<StoneId> = truth.iter().map(|l| l.stone).collect();
    let before: Vec<_> = ids
        .iter()
        .filter_map(|&i| m.world.site.stone_pose(i).ok())
        .collect();
    for _ in 0..300 {
        m.world.site.step();
    }
    let max_disp = ids
        .iter()
        .zip(&before)
        .filter_map(|(&i, b)| {
            let a = m.world.site.stone_pose(i).ok()?;
            Some((a.translation.vector - b.translation.vector).norm())
        })
        .fold(0.0, f64::max);
    report.max_settle_displacement_m = max_disp;
    // evaluation note (truth): which stones still moved, from where to where
    for (l, b) in truth.iter().zip(&before) {
        if let Ok(a) = m.world.site.stone_pose(l.stone) {
            let d = (a.translation.vector - b.translation.vector).norm();
            if d > 0.01 {
                let (p, q) = (b.translation.vector, a.translation.vector);
                report.notes.push(format!(
                    "final settle (truth): {} moved {d:.3} m, ({:.2}, {:.2}, {:.2}) -> ({:.2}, {:.2}, {:.2}), turned {:.1} deg",
                    l.name,
                    p.x,
                    p.y,
                    p.z,
                    q.x,
                    q.y,
                    q.z,
                    (a.rotation * b.rotation.inverse()).angle().to_degrees()
                ));
            }
        }
    }
    if let Err(e) = mission_sim::carry::check_speeds(&m.world.site, None, 10.0) {
        m.faults.push(format!("final settle: {e}"));
    }
    for f in &m.faults {
        report.notes.push(format!("simulation fault: {f}"));
    }
    report.stable = !ids.is_empty() && max_disp <= 0.02 && m.faults.is_empty();
    let _ = m.world.site.export(&cfg.out.join("as_built.obj"));
    let _ = m.world.site.export(&cfg.out.join("as_built.ply"));
    report.notes.push(
        "simplified: the gripper body is a sensor (never pushes stones); a carried stone is kinematic; HEAP's base and legs are not bodies in the site".into(),
    );
    report.objects_tracked = Some(tracked.iter().filter(|t| **t).count());
    report.notes.push(format!(
        "objects_tracked: {} of {} with their last realignment accepted; {} with every realignment accepted; second looks at lost objects: {} ({} accepted)",
        tracked.iter().filter(|t| **t).count(),
        tracked.len(),
        every_round.iter().filter(|t| **t).count(),
        second_looks.0,
        second_looks.1
    ));
    report.complete = true;
    report.wall_clock_s = t_start.elapsed().as_secs_f64();
    report.aggregate();
    report.write(&cfg.out).map_err(out_err)?;
    let tracked_ids = order
        .iter()
        .zip(&tracked)
        .filter(|(_, t)| **t)
        .map(|((id, _), _)| *id)
        .collect();
    let o = Outcome {
        report,
        inventory: m.inventory,
        site: m.world.site,
        truth,
        tracked_ids,
    };
    if !cfg.quiet {
        eprintln!("{}", summary(&o.report));
    }
    Ok(o)
}

/// The end-of-mission summary table.
pub fn summary(r: &Report) -> String {
    let rows = vec![
        ("stones".to_string(), r.stones_total.to_string()),
        ("rounds".to_string(), r.rounds.unwrap_or(0).to_string()),
        (
            "relocated every round".to_string(),
            r.stones_placed.to_string(),
        ),
        (
            "objects tracked".to_string(),
            r.objects_tracked.unwrap_or(0).to_string(),
        ),
        (
            "grasps held / attempts".to_string(),
            format!("{} / {}", r.grasp_successes, r.grasp_attempts),
        ),
        ("slips".to_string(), r.slips.to_string()),
        (
            "realignment correction mean".to_string(),
            format!("{:.3} m", r.placement_deviation_mean_m),
        ),
        ("stable".to_string(), r.stable.to_string()),
        ("wall clock".to_string(), format!("{:.0} s", r.wall_clock_s)),
    ];
    summary_table(&rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_fit_check_rejects_only_far_fits_that_explain_little() {
        // session 26's accepted far fits: wrong at explained 0.55–0.74, right at 0.85 / 0.99
        assert!(far_fit_rejected(0.5, 0.74, Some(0.8)));
        assert!(!far_fit_rejected(0.5, 0.85, Some(0.8)));
        // a near fit is never looked at, however little it explains
        assert!(!far_fit_rejected(0.2, 0.55, Some(0.8)));
        // off
        assert!(!far_fit_rejected(0.5, 0.55, None));
        // the config refuses a fraction outside [0, 1]
        let cfg = RelocateConfig {
            far_fit_min_explained: Some(1.5),
            ..RelocateConfig::default()
        };
        assert!(cfg.validate().is_err());
    }

    /// A patch of the plane x = `x`, 1 m × 1 m about (y, z) = (0, 1), on a 2 cm grid.
    fn patch(x: f64, dy: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for i in 0..50 {
            for k in 0..50 {
                v.push(Point3::new(
                    x,
                    dy - 0.5 + 0.02 * i as f64,
                    0.5 + 0.02 * k as f64,
                ));
            }
        }
        v
    }

    #[test]
    fn rebuilt_cloud_drops_points_in_seen_free_space_and_keeps_touching_scan_parts() {
        // the scanner at the origin sees a face at x = 5; the stored cloud holds that face
        // plus stray points at x = 4 in front of it, where the beams passed
        let origin = Point3::origin();
        let face = patch(5.0, 0.0);
        let rays: Vec<mission_sim::field::ScanRays> = vec![(origin, face.clone())];
        let mut fitted: Vec<Point3<f64>> = face.iter().step_by(3).copied().collect();
        // (well inside the face's cone of rays)
        let stray: Vec<Point3<f64>> = (0..30)
            .map(|i| Point3::new(4.0, -0.3 + 0.02 * i as f64, 0.7 + 0.01 * i as f64))
            .collect();
        fitted.extend(&stray);
        let mask = free_space_mask(&rays, &fitted, 0.5f64.to_radians(), 0.05);
        assert_eq!(mask.iter().filter(|b| **b).count(), stray.len());
        assert!(mask[..fitted.len() - stray.len()].iter().all(|b| !*b));
        // the rescan's part: the seen face extended by a strip the cloud never held, and a
        // separate blob 1 m away that does not touch the cloud
        let mut seg = face.clone();
        seg.extend(patch(5.0, 0.9).into_iter().filter(|p| p.y > 0.5));
        let blob: Vec<Point3<f64>> = patch(5.0, 2.5).into_iter().step_by(7).collect();
        seg.extend(&blob);
        let out = rebuilt_cloud(&fitted, &seg, &rays, true).expect("enough points");
        assert!(
            out.iter().all(|p| (p.x - 5.0).abs() < 1e-9),
            "stray points left"
        );
        assert!(
            out.iter().any(|p| p.y > 1.2),
            "the new strip was not merged"
        );
        assert!(
            out.iter().all(|p| p.y < 1.5),
            "the separate blob was merged"
        );
        // on a 3 cm grid: fewer points than the 2 cm input of the same area
        assert!(out.len() < seg.len() - blob.len());
        // without the merge (a fit that explained too little of the rescan): the strays go,
        // nothing of the rescan comes in
        let clean = rebuilt_cloud(&fitted, &seg, &rays, false).expect("enough points");
        assert!(clean.iter().all(|p| (p.x - 5.0).abs() < 1e-9));
        assert!(
            clean.iter().all(|p| p.y <= 0.5 + 1e-9),
            "rescan points merged"
        );
    }

    /// Points of the plane x = `x` in front of the seen face (well inside its cone of rays
    /// from the origin): 30 × 20 on a 2 cm grid.
    fn stale_piece(x: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for i in 0..30 {
            for k in 0..20 {
                v.push(Point3::new(
                    x,
                    -0.3 + 0.02 * i as f64,
                    0.7 + 0.02 * k as f64,
                ));
            }
        }
        v
    }

    #[test]
    fn near_belief_fit_leaves_out_a_stale_piece_far_from_the_rescan_only() {
        // the scanner at the origin sees a face at x = 5 (the object's part of the rescan);
        // the cloud holds that face and a stale piece where the beams passed
        let origin = Point3::origin();
        let face = patch(5.0, 0.0);
        let rays: Vec<mission_sim::field::ScanRays> = vec![(origin, face.clone())];
        let id = Isometry3::identity();
        let with = |x: f64| {
            let mut c: Vec<Point3<f64>> = face.iter().step_by(3).copied().collect();
            c.extend(stale_piece(x));
            c
        };
        // the piece 1 m in front of the face (a neighbour merged into the segment): the
        // strict bounds reject the fit (42 % of the cloud in free space), the near-belief
        // test leaves the piece out and accepts it
        let far = with(4.0);
        let s = FitScore::of(&far, &face, &rays);
        assert!(s.explained > 0.99 && s.rms < 0.02, "{s}");
        assert!(s.free_space > 0.4 && !s.accepted(), "{s}");
        assert!(near_belief_fit(&s, &far, &id, &face, &rays));
        // the same piece 15 cm in front of the face is near the rescan: it counts, and the
        // fit is refused
        let near = with(4.85);
        let s = FitScore::of(&near, &face, &rays);
        assert!(s.free_space > 0.4 && !s.accepted(), "{s}");
        assert!(!near_belief_fit(&s, &near, &id, &face, &rays));
        // the clean cloud 4 cm off the face along the beams: inliers too far (rms >= 3 cm)
        let clean: Vec<Point3<f64>> = face.iter().step_by(3).copied().collect();
        let off = Isometry3::translation(-0.04, 0.0, 0.0);
        let moved: Vec<Point3<f64>> = clean.iter().map(|p| off * p).collect();
        let s = FitScore::of(&moved, &face, &rays);
        assert!(s.rms >= 0.03, "{s}");
        assert!(!near_belief_fit(&s, &clean, &off, &face, &rays));
        // and the clean cloud on the face passes both
        let s = FitScore::of(&clean, &face, &rays);
        assert!(s.accepted() && near_belief_fit(&s, &clean, &id, &face, &rays));
    }
}
