//! The robot in the loop, shared by the missions: the simulator side ([`World`]: site,
//! kinematic gripper body, slip model), the robot side ([`Robot`]: HEAP rig, LiDARs, map,
//! ICP — it never reads the site's truth) and the pick-and-place skills over both ([`Ctx`]:
//! IK-checked motions, transfers, grasp attempts with slip detection, re-localisation and
//! regrasp), plus the drone-cloud registration and small geometry helpers.
//!
//! Moved here from `examples/wall_mission` so that the wall and relocate missions run the
//! same machine code.

use grasp2jaw::{Gripper, ObjectModel, PlanRequest, Plane, PlannerParams, RankedGrasp, SiteInputs};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::adapters::IcpAlign;
use crate::error::{MoveError, SimError};
use crate::grasping::{
    CoupledClosing, GraspOutcome, JawFace, PointHash, SlipParams, Squeeze, closing_squeeze,
    grasp_coupled, measured_load, neighbour_points_extruded, neighbour_risk, predicted_squeeze,
    sensed_contacts,
};
use crate::heap_motion::{GripperBody, HeapRig, Motion, MotionParams, linear_polyline};
use crate::mesh::Mesh;
use crate::progress::Progress;
use crate::report::{StageTimer, StoneRecord};
use crate::sensors::{
    ExternalCloudParams, LidarModel, SweepLimits, crop_sphere, remove_inside_boxes, sweep,
    sweep_towards,
};
use crate::site::HitTarget;
use crate::site::{Site, StoneId};

/// Gneiss density the robot assumes for its models, kg/m³.
pub const DENSITY: f64 = 2700.0;

fn stage_err(stage: &'static str) -> impl Fn(String) -> SimError {
    move |reason| SimError::Stage { stage, reason }
}

/// Whether the environment variable `MISSION_SIM_TRACE` asks for timing traces on stderr.
pub fn trace_enabled() -> bool {
    std::env::var_os("MISSION_SIM_TRACE").is_some()
}

/// [`Site::settle_still`] with the default window (every stone moved < 1 cm and turned
/// < 0.02 rad over 1 s): the missions' settle after a release, a slip or a set-down.
/// With `MISSION_SIM_TRACE` set it prints the steps taken, whether the site settled, the
/// wall-clock time and the fastest stone to stderr.
///
/// The instantaneous-speed check ([`Site::settle`]) never passed in the missions: a
/// stone rocking in place at 0.03–0.08 m/s kept every settle at its 1200-step budget
/// (session 6), and the steps of all stones are the bulk of the inventory phase.
pub fn settle_traced(site: &mut Site, label: &str) -> crate::site::SettleReport {
    let t0 = std::time::Instant::now();
    let r = site.settle_still(&crate::site::StillParams::default());
    if trace_enabled() {
        let fastest = (0..site.stones().len())
            .filter_map(|k| {
                let (v, w) = site.stone_velocity(StoneId(k)).ok()?;
                let p = site.stone_pose(StoneId(k)).ok()?.translation.vector;
                Some((k, v.norm(), w.norm(), p))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        eprintln!(
            "[trace] settle ({label}): {} steps, settled {}, max speed {:.3} m/s, {:.2} s; fastest {:?}",
            r.steps,
            r.settled,
            r.max_linear_speed,
            t0.elapsed().as_secs_f64(),
            fastest.map(|(k, v, w, p)| (k, v, w, p.x, p.y, p.z))
        );
    }
    r
}

/// The simulator side: site, gripper body, slip model, seeded generator for physical chance.
pub struct World {
    /// The site with terrain and stones (truth).
    pub site: Site,
    /// The kinematic gripper body.
    pub gripper_body: GripperBody,
    /// Slip model.
    pub slip: SlipParams,
    /// The stone currently carried (truth) and its true pose in the TCP frame.
    pub carried: Option<(StoneId, Isometry3<f64>)>,
    /// Seeded generator for physical chance (slips).
    pub rng: ChaCha8Rng,
    /// The true machine: HEAP's kinematics with the base at its true pose in the site
    /// ([`World::t_world_base`]); the gripper body is posed at its forward kinematics of
    /// the robot's joints whenever the robot's belief of its base differs from the truth.
    machine: HeapRig,
}

/// The robot side: machine model, sensors, map. Never reads the site's truth.
pub struct Robot {
    /// HEAP kinematics and joints. Its base pose ([`HeapRig::t_world_base`]) is the robot's
    /// belief of where it stands in its map ([`Robot::t_map_base`]): every map-frame target
    /// the robot hands its rig (IK, reach, paths) goes into the base frame through it, and
    /// the LiDAR and TCP poses it reads are in the map.
    pub rig: HeapRig,
    /// Cabin LiDAR model.
    pub lidar: LidarModel,
    /// Grasp planner gripper.
    pub gripper: Gripper,
    /// Grasp planner parameters.
    pub grasp_params: PlannerParams,
    /// Motion parameters.
    pub motion: MotionParams,
    /// The fused map (world frame).
    pub map: Vec<Point3<f64>>,
    /// Ground plane from segmentation.
    pub ground: Plane,
    /// ICP adapter.
    pub icp: IcpAlign,
    /// Grasp attempts per stone and stage.
    pub max_attempts: usize,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Scans taken so far (each gets its own seed).
    pub scans: u64,
    /// Rules the pick loop applies to the planner's ranked grasps.
    pub pick_rules: PickRules,
    /// The stone's own sensed points (world frame) for the pick rules of the next
    /// [`Ctx::pick`], when the caller knows them (the initial grasp: the stone's segment):
    /// map points within 4 cm of them are the stone's, the others its neighbours'. Empty =
    /// the map's points within 6 cm of the model are the stone's. [`Ctx::pick`] empties it.
    pub pick_own_points: Vec<Point3<f64>>,
}

/// Rules of the pick loop ([`Ctx::pick`]) on top of the grasp planner's ranking.
#[derive(Debug, Clone, PartialEq)]
pub struct PickRules {
    /// Squeeze-line rule: grasps whose predicted squeeze line (the line between the planner's
    /// two contacts) leans more than `atan μ − margin` out of either flat pad's push direction
    /// ([`crate::grasping::predicted_squeeze`]) go after the others, in their order. A flat
    /// pad pushes along its normal, so such a squeeze holds by friction only if the real
    /// contacts lie better than planned. Radians; `None` = off.
    pub squeeze_cone_margin: Option<f64>,
    /// Next-best-grasp rule (§5.2.4): after a failed attempt (slip, miss or low load), the
    /// following attempts on the same stone try first the grasps that differ from every
    /// failed one — in the stone's frame, a TCP more than `.0` m away or turned more than
    /// `.1` rad (a half turn about the approach axis is the same grasp); similar grasps go
    /// last, in their order. `None` = off (every re-plan starts from its best rank).
    pub distinct_retry: Option<(f64, f64)>,
    /// Edge-contact rule: a flat pad meets an irregular stone at its highest point, which can
    /// lie anywhere across the pad's width, so the two real contacts may sit at opposite pad
    /// edges. The worst squeeze-line angle is then `atan(e / d)`, with `d` the planned
    /// contacts' distance along the closing axis and `e` the across-pad offset they could
    /// have: the model's extent along the TCP z axis at the contacts' depth, at most the jaw
    /// width. Grasps whose worst angle exceeds `atan μ − margin` go after the others, in
    /// their order. Radians; `None` = off.
    pub edge_squeeze_margin: Option<f64>,
    /// Neighbour rule: grasps whose open jaws' mouth holds map points of a neighbour, or whose
    /// stone, pushed by the planned closing shift plus this margin, would run into one
    /// ([`crate::grasping::neighbour_risk`]), go after the others, in their order. Neighbour
    /// points are the local map's points farther than 6 cm from the model of the stone (at
    /// every pose believed in this pick) and at least 10 cm above the local terrain
    /// ([`crate::grasping::neighbour_points`]). Metres (the margin for the mouth and the
    /// push); `None` = off.
    pub neighbour_clearance: Option<f64>,
    /// With the neighbour rule: the neighbours' map points are extruded down to the terrain
    /// ([`crate::grasping::neighbour_points_extruded`]), since the gaps between stones are
    /// not seen from the cabin.
    pub neighbour_extrude: bool,
    /// Sensed-contact squeeze rule: grasps whose squeeze line between the contacts predicted
    /// on the stone's own sensed points ([`crate::grasping::sensed_contacts`]: the map's
    /// points within 6 cm of the model, after a failed attempt the rescan's) leans more than
    /// `atan μ − margin` out of either pad's push direction go after the others, in their
    /// order; grasps whose pads see no sensed point pass. Radians; `None` = off.
    pub sensed_squeeze_margin: Option<f64>,
    /// Crop the pick site's map (the planner's collision environment, 3 m) and aim the
    /// rescan after a failed attempt (1.5 m) at the model's centroid at its pick pose. Off:
    /// at the origin of the model's frame, which for a model built in the map frame (the
    /// initial grasp on a segment's hull, pose = identity) is the map origin at the machine,
    /// so the planner then sees no neighbour of a stone farther than 3 m from the machine.
    pub crop_at_stone: bool,
    /// The planner takes the pick map's points inside the stone's model for the stone's own
    /// (grasp2jaw `CloudParams::own_inside`), not for obstacles: a segment hull extended to
    /// the ground encloses the stone's own map points and the old ground under it, and the
    /// coupled closing's first jaw sweeps into the stone's volume as it pushes it.
    pub own_inside: bool,
    /// The planner takes the pick map's points within this distance (m) of the model's
    /// surface for the stone's own (grasp2jaw `CloudParams::own_margin`); `None` = the
    /// planner's default (one environment voxel, 5 cm).
    pub own_margin: Option<f64>,
    /// Seen-contact rule: grasps whose two planned contacts (moved to the pick) do not both
    /// lie within this distance (m) of one of the pick's `samples` go after the others, in
    /// their order. The rule means "contacts on the part of the stone the robot saw" when the
    /// samples are the stone's sensed points (the relocate mission passes its object cloud;
    /// the wall mission passes surface samples of its model, where the rule is void).
    /// `None` = off.
    pub seen_contact_radius: Option<f64>,
    /// Tip-contact rule: grasps whose two planned contacts do not both lie within this
    /// distance (m, along the approach) above the jaw tips at their contact angles
    /// ([`planned_contact_tip_heights`]) go after the others, in their order. A pad meets the
    /// stone first where it is widest along the pad; with the contacts planned high on the
    /// pads, an unseen flank that is wider lower down meets the pads' lower part first, so
    /// the real contacts move to the tips and the squeeze line leans out of the friction cone.
    /// Contacts near the tips leave no pad below them. `None` = off.
    pub tip_contact_depth: Option<f64>,
    /// Centred closing ([`centred_grasp`]): which grasps are executed with the TCP moved along
    /// the closing axis by the planner's closing shift, so that the coupled jaws meet the
    /// stone where the planner expects it to end instead of pushing it there.
    pub centre_closing: CentreClosing,
    /// After a failed attempt, no grasp similar to a failed one (the thresholds of
    /// [`PickRules::distinct_retry`], 0.15 m / 20° without it) is tried again in this pick:
    /// when only such grasps are reachable, the pick ends without an attempt (the stone
    /// stays where it is for a later pick). `false`: similar grasps go last but are tried.
    pub no_similar_retry: bool,
    /// Re-localisation after a failed attempt from more starts ([`Robot::relocalize_after_miss`]):
    /// besides the belief, the belief moved onto the centroid of the rescan's points that are
    /// neither terrain nor a neighbour's, turned about the vertical by 0°, 90°, 180° and 270°;
    /// the fit that explains most of those points wins. `false`: one ICP from the belief.
    pub relocalize_part_starts: bool,
    /// Jaw-terrain rule: grasps whose jaws, at the pick pose with the approach opening and
    /// with their contact angles, come within this height (m) of the local terrain
    /// ([`jaw_terrain_clearance`], the terrain being the lowest map point of the 0.3 m columns
    /// around each jaw corner) go after the others, in their order. The planner takes the map
    /// points inside the stone's ground-extended model (and within its own margin) for the
    /// stone's, so a jaw planned to reach below the stone's lowest seen flank can meet the
    /// terrain that the planner did not see as an obstacle. `None` = off.
    pub jaw_terrain_clearance: Option<f64>,
}

/// Lowest terrain height (map frame `z`) over 0.3 m columns of a point set: the terrain
/// under a point is the lowest point of the 3 × 3 columns around it.
#[derive(Debug, Clone, Default)]
pub struct TerrainLows {
    low: std::collections::HashMap<(i64, i64), f64>,
}

impl TerrainLows {
    /// Column width, m.
    pub const COLUMN: f64 = 0.3;

    fn key(x: f64, y: f64) -> (i64, i64) {
        (
            (x / Self::COLUMN).floor() as i64,
            (y / Self::COLUMN).floor() as i64,
        )
    }

    /// The lowest point of every column of `map`.
    pub fn new(map: &[Point3<f64>]) -> Self {
        let mut low = std::collections::HashMap::new();
        for p in map {
            let e = low.entry(Self::key(p.x, p.y)).or_insert(f64::INFINITY);
            *e = p.z.min(*e);
        }
        TerrainLows { low }
    }

    /// Terrain height under `(x, y)`: the lowest point of the 3 × 3 columns around it, or
    /// `None` where none of them holds a point.
    pub fn height(&self, x: f64, y: f64) -> Option<f64> {
        let (i, j) = Self::key(x, y);
        let mut z0: Option<f64> = None;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(z) = self.low.get(&(i + di, j + dj)) {
                    z0 = Some(z0.map_or(*z, |a: f64| a.min(*z)));
                }
            }
        }
        z0
    }
}

/// How far (m) the lowest jaw corner of grasp `g` lies above the terrain under it
/// ([`TerrainLows::height`]), over both jaws at the pick pose, each at the approach's opening
/// angle and at its contact angle (the jaws sweep between the two while closing). Negative =
/// a corner below the terrain; `None` = no corner has a mapped column around it.
pub fn jaw_terrain_clearance(
    gripper: &Gripper,
    g: &RankedGrasp,
    terrain: &TerrainLows,
) -> Option<f64> {
    let jaws = [
        (grasp2jaw::Jaw::Left, g.contact_angles[0]),
        (grasp2jaw::Jaw::Right, g.contact_angles[1]),
    ];
    let mut lowest: Option<f64> = None;
    for (jaw, contact) in jaws {
        for theta in [g.opening_angle, contact] {
            for v in gripper.jaw(jaw, theta).vertices() {
                let w = g.t_map_tcp_pick * v;
                if let Some(z0) = terrain.height(w.x, w.y) {
                    let d = w.z - z0;
                    lowest = Some(lowest.map_or(d, |a: f64| a.min(d)));
                }
            }
        }
    }
    lowest
}

/// Which grasps [`PickRules::centre_closing`] centres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CentreClosing {
    /// None: every grasp is executed at the planner's TCP pose.
    #[default]
    Off,
    /// The grasps the neighbour rule flags whose centred variant it does not flag (with the
    /// neighbour rule on; without it, none).
    Flagged,
    /// Every grasp.
    All,
}

/// The grasp `g` with its pick and place TCP poses moved along the TCP `y` (closing) axis by
/// minus the planner's closing shift: the coupled jaws, closing from there, reach the
/// contacts the planner predicted after its push without pushing the modelled stone (the
/// stone ends in the same place relative to the TCP). Its `closing_shift` and
/// `closing_push` are 0; contacts, contact angles and opening are the planner's.
pub fn centred_grasp(g: &RankedGrasp) -> RankedGrasp {
    let s = Translation3::new(0.0, -g.closing_shift, 0.0);
    let mut c = g.clone();
    c.t_map_tcp_pick = g.t_map_tcp_pick * s;
    c.t_map_tcp_place = g.t_map_tcp_place * s;
    c.closing_shift = 0.0;
    c.closing_push = 0.0;
    c
}

impl Default for PickRules {
    fn default() -> Self {
        PickRules {
            squeeze_cone_margin: None,
            // on since session 14 (dev seeds 4 and 6, mission-sim README)
            distinct_retry: Some((0.15, 20f64.to_radians())),
            edge_squeeze_margin: None,
            neighbour_clearance: None,
            neighbour_extrude: true,
            sensed_squeeze_margin: None,
            crop_at_stone: false,
            own_inside: false,
            own_margin: None,
            seen_contact_radius: None,
            tip_contact_depth: None,
            centre_closing: CentreClosing::Off,
            no_similar_retry: false,
            relocalize_part_starts: false,
            jaw_terrain_clearance: None,
        }
    }
}

impl PickRules {
    /// The planner's grasps in the order the pick loop tries them (stable: the grasps that
    /// pass every rule first, then the rest).
    ///
    /// `samples` are points on the object model (object frame) at `t_pick` (map frame).
    pub fn order<'g>(
        &self,
        gripper: &Gripper,
        grasps: &'g [RankedGrasp],
        t_pick: &Isometry3<f64>,
        samples: &[Point3<f64>],
    ) -> Vec<&'g RankedGrasp> {
        let cone = gripper.params().friction.atan();
        let squeeze_ok = |g: &RankedGrasp| match self.squeeze_cone_margin {
            None => true,
            Some(m) => predicted_squeeze(gripper, g).is_some_and(|s| s.worst() <= cone - m),
        };
        let edge_ok = |g: &RankedGrasp| match self.edge_squeeze_margin {
            None => true,
            Some(m) => {
                worst_edge_squeeze(gripper, g, t_pick, samples).is_some_and(|a| a <= cone - m)
            }
        };
        if self.squeeze_cone_margin.is_none() && self.edge_squeeze_margin.is_none() {
            return grasps.iter().collect();
        }
        let (mut good, bad): (Vec<_>, Vec<_>) =
            grasps.iter().partition(|g| squeeze_ok(g) && edge_ok(g));
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {} grasps pass the squeeze-line / edge-contact rules",
                good.len(),
                grasps.len()
            );
        }
        good.extend(bad);
        good
    }

    /// [`PickRules::neighbour_clearance`]: `order` with the grasps that may meet a neighbour
    /// moved to the end. `surface` are points on the model at its pick pose (world frame),
    /// `neighbours` the hashed [`neighbour_points`](crate::grasping::neighbour_points).
    /// Grasps are checked in order until 8 clear ones are found; the unchecked rest keeps
    /// its place before the flagged ones.
    pub fn clear_of_neighbours<'g>(
        &self,
        gripper: &Gripper,
        order: Vec<&'g RankedGrasp>,
        surface: &[Point3<f64>],
        neighbours: &PointHash,
    ) -> Vec<&'g RankedGrasp> {
        let Some(margin) = self.neighbour_clearance else {
            return order;
        };
        let n = order.len();
        let (mut clear, mut flagged, mut rest) = (Vec::new(), Vec::new(), Vec::new());
        for g in order {
            if clear.len() >= 8 {
                rest.push(g);
                continue;
            }
            let risk = neighbour_risk(
                gripper,
                &g.t_map_tcp_pick,
                g.opening_angle,
                g.closing_shift,
                surface,
                neighbours,
                margin,
            );
            if risk.clear(NEIGHBOUR_TOLERANCE) {
                clear.push(g);
            } else {
                flagged.push(g);
            }
        }
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: neighbour rule flagged {} of {} checked grasps ({n} in all)",
                flagged.len(),
                clear.len() + flagged.len()
            );
        }
        clear.extend(rest);
        clear.extend(flagged);
        clear
    }

    /// [`PickRules::sensed_squeeze_margin`]: `order` with the grasps whose squeeze line on the
    /// stone's sensed points (`stone`, world frame) leans out of the friction cone moved to
    /// the end.
    pub fn sensed_squeeze<'g>(
        &self,
        gripper: &Gripper,
        order: Vec<&'g RankedGrasp>,
        stone: &[Point3<f64>],
    ) -> Vec<&'g RankedGrasp> {
        let Some(margin) = self.sensed_squeeze_margin else {
            return order;
        };
        let cone = gripper.params().friction.atan();
        let n = order.len();
        let (mut good, bad): (Vec<_>, Vec<_>) = order.into_iter().partition(|g| {
            sensed_contacts(gripper, &g.t_map_tcp_pick, g.opening_angle, stone)
                .and_then(|c| c.squeeze(gripper))
                .is_none_or(|s| s.worst() <= cone - margin)
        });
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {n} grasps pass the sensed-contact squeeze rule",
                good.len()
            );
        }
        good.extend(bad);
        good
    }

    /// [`PickRules::seen_contact_radius`]: `order` with the grasps whose planned contacts at
    /// the pick are not both near a seen point moved to the end. `seen` are the hashed seen
    /// points at the pick (world frame), hashed with a cell of at least the radius.
    pub fn seen_contacts<'g>(
        &self,
        order: Vec<&'g RankedGrasp>,
        seen: &PointHash,
    ) -> Vec<&'g RankedGrasp> {
        let Some(r) = self.seen_contact_radius else {
            return order;
        };
        let n = order.len();
        let (mut good, bad): (Vec<_>, Vec<_>) = order
            .into_iter()
            .partition(|g| pick_contacts(g).iter().all(|c| seen.any_within(c, r)));
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {n} grasps have both planned contacts within {r:.2} m of a seen point",
                good.len()
            );
        }
        good.extend(bad);
        good
    }

    /// [`PickRules::tip_contact_depth`]: `order` with the grasps whose planned contacts are
    /// not both within the depth above the jaw tips moved to the end.
    pub fn tip_contacts<'g>(
        &self,
        gripper: &Gripper,
        order: Vec<&'g RankedGrasp>,
    ) -> Vec<&'g RankedGrasp> {
        let Some(depth) = self.tip_contact_depth else {
            return order;
        };
        let n = order.len();
        let (mut good, bad): (Vec<_>, Vec<_>) = order.into_iter().partition(|g| {
            planned_contact_tip_heights(gripper, g)
                .iter()
                .all(|h| *h <= depth)
        });
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {n} grasps have both planned contacts within {depth:.2} m of the jaw tips",
                good.len()
            );
        }
        good.extend(bad);
        good
    }

    /// [`PickRules::jaw_terrain_clearance`]: `order` with the grasps whose jaws come within
    /// the clearance of `terrain` moved to the end (grasps over unmapped columns pass).
    pub fn clear_of_terrain<'g>(
        &self,
        gripper: &Gripper,
        order: Vec<&'g RankedGrasp>,
        terrain: &TerrainLows,
    ) -> Vec<&'g RankedGrasp> {
        let Some(clearance) = self.jaw_terrain_clearance else {
            return order;
        };
        let n = order.len();
        let (mut good, bad): (Vec<_>, Vec<_>) = order.into_iter().partition(|g| {
            jaw_terrain_clearance(gripper, g, terrain).is_none_or(|d| d >= clearance)
        });
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {n} grasps keep their jaws {clearance:.2} m above the terrain",
                good.len()
            );
        }
        good.extend(bad);
        good
    }

    /// [`PickRules::distinct_retry`]: `order` (grasps of the object at `t_pick`) with the
    /// grasps similar to one of `failed` (TCP poses in the object frame) moved to the end.
    pub fn after_failures<'g>(
        &self,
        order: Vec<&'g RankedGrasp>,
        t_pick: &Isometry3<f64>,
        failed: &[Isometry3<f64>],
    ) -> Vec<&'g RankedGrasp> {
        if self.distinct_retry.is_none() || failed.is_empty() {
            return order;
        }
        let similar = |g: &RankedGrasp| self.similar_to_failed(g, t_pick, failed);
        let n = order.len();
        let (mut fresh, old): (Vec<_>, Vec<_>) = order.into_iter().partition(|g| !similar(g));
        if trace_enabled() {
            eprintln!(
                "[trace] pick rules: {} of {n} grasps differ from the {} failed ones",
                fresh.len(),
                failed.len()
            );
        }
        fresh.extend(old);
        fresh
    }
}

impl PickRules {
    /// Whether grasp `g` (object at `t_pick`) is similar to one of `failed` (TCP poses in the
    /// object frame): a TCP within the [`PickRules::distinct_retry`] distance and turn (0.15 m
    /// and 20° when that rule is off; a half turn about the approach axis is the same grasp).
    pub fn similar_to_failed(
        &self,
        g: &RankedGrasp,
        t_pick: &Isometry3<f64>,
        failed: &[Isometry3<f64>],
    ) -> bool {
        let (dist, turn) = self.distinct_retry.unwrap_or((0.15, 20f64.to_radians()));
        let half = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let t = t_pick.inverse() * g.t_map_tcp_pick;
        failed.iter().any(|f| {
            let d = (t.translation.vector - f.translation.vector).norm();
            let a = t
                .rotation
                .angle_to(&f.rotation)
                .min(t.rotation.angle_to(&(f.rotation * half)));
            d <= dist && a <= turn
        })
    }

    /// [`PickRules::centre_closing`] applied to the planner's grasps (same order): with
    /// [`CentreClosing::Flagged`], a grasp the neighbour rule flags (`surface`, `neighbours`
    /// as in [`PickRules::clear_of_neighbours`]) is replaced by its [`centred_grasp`] if the
    /// rule does not flag that one; with [`CentreClosing::All`], every grasp with a closing
    /// shift of at least 1 cm is. Returns the grasps and how many were centred.
    pub fn centred(
        &self,
        gripper: &Gripper,
        grasps: &[RankedGrasp],
        surface: &[Point3<f64>],
        neighbours: &PointHash,
    ) -> (Vec<RankedGrasp>, usize) {
        let mut n = 0;
        let out = grasps
            .iter()
            .map(|g| {
                if g.closing_shift.abs() < 0.01 {
                    return g.clone();
                }
                let c = centred_grasp(g);
                let take = match (self.centre_closing, self.neighbour_clearance) {
                    (CentreClosing::Off, _) | (CentreClosing::Flagged, None) => false,
                    (CentreClosing::All, _) => true,
                    (CentreClosing::Flagged, Some(margin)) => {
                        let clear = |h: &RankedGrasp| {
                            neighbour_risk(
                                gripper,
                                &h.t_map_tcp_pick,
                                h.opening_angle,
                                h.closing_shift,
                                surface,
                                neighbours,
                                margin,
                            )
                            .clear(NEIGHBOUR_TOLERANCE)
                        };
                        !clear(g) && clear(&c)
                    }
                };
                if take {
                    n += 1;
                    c
                } else {
                    g.clone()
                }
            })
            .collect();
        (out, n)
    }
}

/// The planner's two contacts of `g` moved with the object from the place to the pick (world
/// frame).
pub fn pick_contacts(g: &RankedGrasp) -> [Point3<f64>; 2] {
    let t = g.t_map_tcp_pick * g.t_map_tcp_place.inverse();
    [t * g.contacts_place[0].point, t * g.contacts_place[1].point]
}

/// How far (m, along the approach axis, TCP `x`) each of the planner's two contacts of `g`
/// lies above its jaw's tip at the planned contact angle (negative: beyond the tip).
pub fn planned_contact_tip_heights(gripper: &Gripper, g: &RankedGrasp) -> [f64; 2] {
    let inv = g.t_map_tcp_place.inverse();
    let h = |k: usize| (inv * g.contacts_place[k].point).x - gripper.tip_x(g.contact_angles[k]);
    [h(0), h(1)]
}

/// How far from the believed centroid [`Robot::relocalize_after_miss`] looks for the stone, m.
pub const MISS_SEARCH_RADIUS: f64 = 1.0;

/// The clusters [`Robot::relocalize_after_miss`] tries, nearest first: pcseg's Euclidean
/// clusters (8 cm links, at least 30 points) of `part` whose centroid lies within
/// [`MISS_SEARCH_RADIUS`] of `belief`, each as (distance, centroid, points).
pub fn miss_clusters(
    part: &[Point3<f64>],
    belief: &Point3<f64>,
) -> Vec<(f64, Point3<f64>, Vec<Point3<f64>>)> {
    let params = pcseg::cluster::ClusterParams {
        tolerance: 0.08,
        min_points: 30,
        max_points: usize::MAX,
    };
    let Ok(clustering) = pcseg::cluster::euclidean_clustering(part, &params) else {
        return Vec::new();
    };
    let mut out: Vec<(f64, Point3<f64>, Vec<Point3<f64>>)> = clustering
        .clusters
        .into_iter()
        .filter_map(|idx| {
            let k: Vec<Point3<f64>> = idx.iter().map(|&i| part[i]).collect();
            let m = k.len() as f64;
            let cc = Point3::from(k.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / m);
            let d = (cc - belief).norm();
            (d <= MISS_SEARCH_RADIUS).then_some((d, cc, k))
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Neighbour points a grasp may meet before [`PickRules::neighbour_clearance`] flags it
/// (stray map noise).
const NEIGHBOUR_TOLERANCE: usize = 2;

/// Map points closer than this to the model of the stone are its own (m).
const OWN_RADIUS: f64 = 0.06;

/// Map points closer than this to the stone's segment are its own (m).
const SEGMENT_RADIUS: f64 = 0.04;

/// Map points lower than this above the local terrain are terrain (m).
const GROUND_CLEARANCE: f64 = 0.1;

/// Margin around the gripper boxes of [`Robot::without_swept_gripper`], m.
pub const SWEPT_GRIPPER_MARGIN: f64 = 0.1;

/// Margin of the robot's self-filter on registered drone points, m: the drone's range noise
/// (σ 1 cm) and the registration error (a few cm) leave the robot's surface that uncertain.
pub const DRONE_SELF_MARGIN: f64 = 0.1;

/// Points on cells of edge `cell`: one (the first) per occupied cell.
fn thin(points: &[Point3<f64>], cell: f64) -> Vec<Point3<f64>> {
    let mut seen = std::collections::HashSet::new();
    points
        .iter()
        .filter(|p| {
            seen.insert((
                (p.x / cell).floor() as i64,
                (p.y / cell).floor() as i64,
                (p.z / cell).floor() as i64,
            ))
        })
        .copied()
        .collect()
}

/// A pose as (x, y, z, qx, qy, qz, qw) for reports.
pub fn pose7(t: &Isometry3<f64>) -> [f64; 7] {
    let v = t.translation.vector;
    let q = t.rotation.coords;
    [v.x, v.y, v.z, q.x, q.y, q.z, q.w]
}

/// How far (degrees) turning a body from orientation `from` to `to` tilts its vertical: a
/// grasp tilted a from vertical at the pick is tilted at least this − a at the place.
/// ([`drystone_planner::wall::vertical_tilt`] in degrees.)
pub fn vertical_tilt_deg(from: &UnitQuaternion<f64>, to: &UnitQuaternion<f64>) -> f64 {
    drystone_planner::wall::vertical_tilt(from, to).to_degrees()
}

/// TCP orientation pointing straight down (TCP x up, approach −z), closing axis turned by `yaw`.
pub fn down_rotation(yaw: f64) -> UnitQuaternion<f64> {
    // TCP x up (approach −z), closing axis y turned by yaw
    let r0 = UnitQuaternion::rotation_between(&Vector3::x(), &Vector3::z())
        .unwrap_or_else(UnitQuaternion::identity);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * r0
}

impl Robot {
    /// A fresh seed for the next scan.
    pub fn next_seed(&mut self) -> u64 {
        self.scans += 1;
        self.seed.wrapping_mul(1_000_003).wrapping_add(self.scans)
    }

    /// Sweeps both cabin LiDARs at the current joints (gripper body posed at the TCP),
    /// returns self-filtered world points. `focus` limits the rays to a sphere.
    pub fn cabin_scan(
        &mut self,
        world: &mut World,
        focus: Option<(Point3<f64>, f64)>,
    ) -> Result<Vec<Point3<f64>>, SimError> {
        Ok(self
            .cabin_scan_rays(world, focus)?
            .into_iter()
            .flat_map(|(_, p)| p)
            .collect())
    }

    /// [`Robot::cabin_scan`] with each LiDAR's points kept apart with its origin (the
    /// sensor position the robot knows from its kinematics): the rays, for free-space
    /// tests. The same points in the same order as `cabin_scan`.
    pub fn cabin_scan_rays(
        &mut self,
        world: &mut World,
        focus: Option<(Point3<f64>, f64)>,
    ) -> Result<Vec<ScanRays>, SimError> {
        let e = stage_err("scan");
        self.pose_gripper_body(world)?;
        let tcp = self.rig.tcp_pose().map_err(|x| e(x.to_string()))?;
        // the rays leave the true LiDAR poses; the robot reads the returns in its sensors'
        // frames and places them in its map through its belief of its base
        let poses = world.lidar_poses(&mut self.rig)?;
        let to_map = world.map_from_site(&self.rig);
        let mut per_lidar = Vec::new();
        for (k, pose) in poses.iter().take(2).enumerate() {
            let seed = self.next_seed();
            let lim = SweepLimits {
                max_range: 14.0,
                decimate: if focus.is_none() && k == 0 { 3 } else { 1 },
            };
            let scan = match focus {
                Some((c, r)) => sweep_towards(&world.site, &self.lidar, pose, &lim, &c, r, seed),
                None => sweep(&world.site, &self.lidar, pose, &lim, seed),
            }
            .map_err(|x| e(x.to_string()))?;
            match to_map {
                None => per_lidar.push((scan.origin(), scan.points)),
                Some(t) => per_lidar.push((
                    t * scan.origin(),
                    scan.points.iter().map(|p| t * p).collect(),
                )),
            }
        }
        // machine points: heap-model's self-filter, and the gripper boxes we know
        let sf = self.rig.self_filter(0.1).map_err(|x| e(x.to_string()))?;
        let boxes: Vec<_> = world.gripper_body.boxes.iter().map(|b| (tcp, *b)).collect();
        Ok(per_lidar
            .into_iter()
            .map(|(o, pts)| {
                let margin = world.gripper_body.filter_margin;
                (o, remove_inside_boxes(&sf.filter(&pts), &boxes, margin))
            })
            .collect())
    }

    /// Swings the cabin around `yaws` and scans at every yaw, then turns back: the joints
    /// and the gripper body (which every scan poses at the TCP it scans from) are back at
    /// the pose before the swing, also when a scan fails, so a later sensor (the drone's
    /// survey) sees the gripper where the robot's joints say it is.
    ///
    /// # Errors
    /// A scan failed (the joints and the gripper body are restored first).
    pub fn swing(
        &mut self,
        world: &mut World,
        yaws: &[f64],
        focus: Option<(Point3<f64>, f64)>,
    ) -> Result<Vec<Point3<f64>>, SimError> {
        let q0 = self.rig.q.clone();
        let mut all = Vec::new();
        let mut failed = None;
        for &y in yaws {
            self.rig.set_yaw(y);
            match self.cabin_scan(world, focus) {
                Ok(p) => all.extend(p),
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
        self.rig.q = q0;
        self.pose_gripper_body(world)?;
        match failed {
            Some(e) => Err(e),
            None => Ok(all),
        }
    }

    /// Poses the gripper body in the site at the TCP of the rig's current joints (at the
    /// true base pose, [`World::tcp_pose`]).
    ///
    /// # Errors
    /// Forward kinematics or a bad pose.
    pub fn pose_gripper_body(&mut self, world: &mut World) -> Result<(), SimError> {
        let e = stage_err("scan");
        let tcp = world.tcp_pose(&mut self.rig)?;
        world
            .gripper_body
            .set_pose(&mut world.site, &tcp)
            .map_err(|x| e(x.to_string()))?;
        world.site.refresh_queries();
        Ok(())
    }

    /// Points of `pts` (map frame) that are not on the robot as it stands now: outside
    /// heap-model's self-filter at the current joints (collision primitives + `margin`) and
    /// outside `gripper`'s boxes at the current TCP (+ `margin`). Returns the kept points
    /// and how many the self-filter and the gripper boxes removed. This is the robot's own
    /// knowledge of its pose, as a real machine filters itself out of another sensor's
    /// cloud taken while it stood still.
    ///
    /// # Errors
    /// Forward kinematics or the self-filter failed, or a negative margin.
    pub fn without_robot_points(
        &mut self,
        gripper: &GripperBody,
        pts: &[Point3<f64>],
        margin: f64,
    ) -> Result<(Vec<Point3<f64>>, usize, usize), SimError> {
        let e = stage_err("self-filter");
        let sf = self.rig.self_filter(margin).map_err(|x| e(x.to_string()))?;
        let tcp = self.rig.tcp_pose().map_err(|x| e(x.to_string()))?;
        let off: Vec<Point3<f64>> = pts
            .iter()
            .filter(|p| !sf.is_on_machine(p))
            .copied()
            .collect();
        let n_machine = pts.len() - off.len();
        let boxes: Vec<_> = gripper.boxes.iter().map(|b| (tcp, *b)).collect();
        let kept = remove_inside_boxes(&off, &boxes, margin);
        let n_gripper = off.len() - kept.len();
        Ok((kept, n_machine, n_gripper))
    }

    /// Cabin yaw that faces the map point `p`: its azimuth about the yaw axis in the base
    /// frame the robot believes it stands in ([`Robot::t_map_base`]).
    pub fn yaw_of(&self, p: &Point3<f64>) -> f64 {
        self.rig.yaw_towards(p)
    }

    /// The robot's belief of its base pose in its map (the pose of its rig's base,
    /// [`HeapRig::t_world_base`]; identity unless the robot walked or was set up elsewhere).
    pub fn t_map_base(&self) -> Isometry3<f64> {
        self.rig.t_world_base()
    }

    /// Sets the robot's belief of its base pose in its map (after a re-localisation): its
    /// rig's base moves there, the joints stay. The machine in the site does not move.
    pub fn set_t_map_base(&mut self, t_map_base: Isometry3<f64>) {
        self.rig.set_base(t_map_base);
    }

    /// A map point's horizontal distance r from the base axis and its height z, both in the
    /// base frame the robot believes it stands in (the terms of reach in the texts).
    pub fn r_z_in_base(&self, p: &Point3<f64>) -> (f64, f64) {
        let b = self.rig.point_to_base(p);
        (b.coords.xy().norm(), b.z)
    }

    /// [`Robot::local_scan`] with the rays kept (each LiDAR sweep's origin and its points,
    /// cropped to the sphere): the same points in the same order as `local_scan`.
    pub fn local_scan_rays(
        &mut self,
        world: &mut World,
        centre: &Point3<f64>,
        radius: f64,
    ) -> Result<Vec<ScanRays>, SimError> {
        let y0 = self.yaw_of(centre);
        let q0 = self.rig.q.clone();
        let mut all = Vec::new();
        for k in -4..=4 {
            self.rig.set_yaw(y0 + k as f64 * 2.5f64.to_radians());
            match self.cabin_scan_rays(world, Some((*centre, radius))) {
                Ok(r) => all.extend(r),
                Err(e) => {
                    self.rig.q = q0;
                    return Err(e);
                }
            }
        }
        self.rig.q = q0;
        Ok(all
            .into_iter()
            .map(|(o, p)| (o, crop_sphere(&p, centre, radius)))
            .collect())
    }

    /// Local rescan around `centre` with a small cabin swing.
    pub fn local_scan(
        &mut self,
        world: &mut World,
        centre: &Point3<f64>,
        radius: f64,
    ) -> Result<Vec<Point3<f64>>, SimError> {
        // raise the arm out of the way: keep joints, just scan (the gripper is filtered)
        let y0 = self.yaw_of(centre);
        let yaws: Vec<f64> = (-4..=4)
            .map(|k| y0 + k as f64 * 2.5f64.to_radians())
            .collect();
        // swing only changes the yaw; the arm pose is whatever it is
        let pts = self.swing(world, &yaws, Some((*centre, radius)))?;
        Ok(crop_sphere(&pts, centre, radius))
    }

    /// ICP of a stone model (samples) onto scan points: returns the refined `t_map_model`.
    pub fn relocalize(
        &self,
        samples: &[Point3<f64>],
        scan: &[Point3<f64>],
        guess: &Isometry3<f64>,
    ) -> Option<(Isometry3<f64>, f64)> {
        relocalize_with(&self.icp, samples, scan, guess)
    }

    /// [`Robot::relocalize`] from the guess and from 23 more orientations about the model's
    /// centre; see [`relocalize_multistart`].
    pub fn relocalize_multistart(
        &self,
        samples: &[Point3<f64>],
        scan: &[Point3<f64>],
        guess: &Isometry3<f64>,
        accept: impl Fn(&Isometry3<f64>) -> bool,
    ) -> Option<(Isometry3<f64>, f64)> {
        relocalize_multistart(&self.icp, samples, scan, guess, accept)
    }

    /// Re-localisation after a failed attempt ([`PickRules::relocalize_part_starts`]): ICP
    /// ([`relocalize_with`]) from `guess`; if that finds no fit, from `guess` moved onto the
    /// centroid of each cluster ([`miss_clusters`]) of the `scan` points more than 15 cm
    /// above the ground plane, turned about the vertical through the samples'
    /// centroid by 0°, 90°, 180° and 270°. Of one cluster's fits the one that explains most
    /// of the cluster's points (within 3 cm) wins; the first cluster with a fit ends the
    /// search. `None` if nothing fits.
    pub fn relocalize_after_miss(
        &self,
        samples: &[Point3<f64>],
        scan: &[Point3<f64>],
        guess: &Isometry3<f64>,
    ) -> Option<(Isometry3<f64>, f64)> {
        if let Some(f) = self.relocalize(samples, scan, guess) {
            return Some(f);
        }
        let n = samples.len().max(1) as f64;
        let c_model = Point3::from(samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
        let c_world = guess * c_model;
        let part: Vec<Point3<f64>> = scan
            .iter()
            .filter(|p| self.ground.distance(p) > 0.15)
            .copied()
            .collect();
        for (d, cc, k) in miss_clusters(&part, &c_world) {
            let mut best: Option<(Isometry3<f64>, f64, usize)> = None;
            for quarter in 0..4 {
                let turn = UnitQuaternion::from_axis_angle(
                    &Vector3::z_axis(),
                    quarter as f64 * std::f64::consts::FRAC_PI_2,
                );
                // model centroid onto the cluster's, turned about the vertical through it
                let rot = turn * guess.rotation;
                let start = Isometry3::from_parts(
                    Translation3::from(cc.coords - rot * c_model.coords),
                    rot,
                );
                let Some((t, rmse)) = relocalize_with(&self.icp, samples, scan, &start) else {
                    continue;
                };
                let world: Vec<Point3<f64>> = samples.iter().map(|p| t * p).collect();
                let hash = PointHash::new(&world, 0.03);
                let explained = k.iter().filter(|p| hash.any_within(p, 0.03)).count();
                if best.as_ref().is_none_or(|b| explained > b.2) {
                    best = Some((t, rmse, explained));
                }
            }
            if let Some((t, rmse, explained)) = best {
                if trace_enabled() {
                    eprintln!(
                        "[trace] re-localisation after the miss: cluster {d:.2} m from the belief ({} points, {explained} explained), moved {:.2} m, rmse {rmse:.3}",
                        k.len(),
                        (t * c_model - c_world).norm()
                    );
                }
                return Some((t, rmse));
            }
        }
        None
    }

    /// The grasp planner's gripper jaws closing from `theta` in 1° steps, for the slip model
    /// ([`crate::grasping::jaw_faces`]).
    pub fn jaw_faces(&self, theta: f64, fr: &SlipParams) -> [JawFace; 2] {
        crate::grasping::jaw_faces(&self.gripper, theta, fr)
    }
}

/// One LiDAR sweep as rays: the sensor origin and the returns (world frame).
pub type ScanRays = (Point3<f64>, Vec<Point3<f64>>);

/// Free-space test of a model pose against the rays of a scan: the fraction of the
/// model's surface points (world frame) that lie in front of the returns of the rays
/// that passed them by more than `margin` (the beams went through where the model would
/// be), among the points some ray passed by. Rays are bucketed by direction per origin in
/// cells of `cell` rad; a model point is violating when even the nearest return of its
/// cell is farther than the point by `margin` (so a cell on a silhouette, with returns
/// from the stone and from behind it, does not count against it). Returns
/// (violating fraction, points tested); (0, 0) when no ray passed near the model.
pub fn free_space_violation(
    rays: &[ScanRays],
    points: &[Point3<f64>],
    cell: f64,
    margin: f64,
) -> (f64, usize) {
    use std::collections::HashMap;
    let key = |d: &Vector3<f64>| -> (i64, i64) {
        let az = d.y.atan2(d.x);
        let el = d.z.atan2(d.xy().norm());
        ((az / cell).floor() as i64, (el / cell).floor() as i64)
    };
    let mut tested = vec![false; points.len()];
    let mut bad = vec![false; points.len()];
    for (o, pts) in rays {
        // nearest return per direction cell
        let mut far: HashMap<(i64, i64), f64> = HashMap::new();
        for p in pts {
            let d = p - o;
            let r = d.norm();
            if r < 1e-6 {
                continue;
            }
            let e = far.entry(key(&d)).or_insert(f64::INFINITY);
            *e = e.min(r);
        }
        for (i, m) in points.iter().enumerate() {
            let d = m - o;
            let r = d.norm();
            if r < 1e-6 {
                continue;
            }
            if let Some(&f) = far.get(&key(&d)) {
                tested[i] = true;
                if f > r + margin {
                    bad[i] = true;
                }
            }
        }
    }
    let n = tested.iter().filter(|t| **t).count();
    if n == 0 {
        return (0.0, 0);
    }
    (bad.iter().filter(|b| **b).count() as f64 / n as f64, n)
}

/// ICP of a stone model (`samples`, model frame) onto `scan` (world) from `guess`: the
/// refined `t_map_model` and its RMSE, or `None` when too few points are near the model or
/// the fit is poor (RMSE ≥ 5 cm, inliers ≤ 50 %).
pub fn relocalize_with(
    icp: &IcpAlign,
    samples: &[Point3<f64>],
    scan: &[Point3<f64>],
    guess: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, f64)> {
    if scan.len() < 30 || samples.len() < 10 {
        return None;
    }
    // keep the scan points near the model at the guess (neighbours and ground go)
    let world_samples: Vec<Point3<f64>> = samples.iter().map(|p| guess * p).collect();
    let tree = icp_slam::PointTree::new(&world_samples).ok()?;
    let near: Vec<Point3<f64>> = scan
        .iter()
        .filter(|p| tree.nearest(p).1.sqrt() < 0.2)
        .copied()
        .collect();
    if near.len() < 30 {
        return None;
    }
    // source: scan (partial view), target: the full model surface (model frame)
    let r = icp.refine(&near, samples, &guess.inverse()).ok()?;
    let ok = r.rmse < 0.05
        && r.inlier_ratio > 0.5
        && !matches!(r.status, icp_slam::IcpStatus::TooFewCorrespondences { .. });
    ok.then(|| (r.transform.inverse(), r.rmse))
}

/// The 24 rotations that map the principal axes of `samples` onto themselves up to sign
/// and order (the rotation group of a box), as rotations in the model frame (about the
/// samples' centroid when conjugated with its translation); the identity first.
pub fn principal_box_rotations(samples: &[Point3<f64>]) -> Vec<UnitQuaternion<f64>> {
    let n = samples.len().max(1) as f64;
    let c = samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = samples.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
        a + (p.coords - c) * (p.coords - c).transpose()
    }) / n;
    let mut axes = cov.symmetric_eigen().eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    let r_pa = UnitQuaternion::from_matrix(&axes);
    let mut out = vec![UnitQuaternion::identity()];
    for perm in [
        [0, 1, 2],
        [1, 2, 0],
        [2, 0, 1],
        [1, 0, 2],
        [0, 2, 1],
        [2, 1, 0],
    ] {
        for signs in 0..8u8 {
            let mut m = nalgebra::Matrix3::zeros();
            for (row, &col) in perm.iter().enumerate() {
                m[(row, col)] = if signs >> row & 1 == 1 { -1.0 } else { 1.0 };
            }
            if m.determinant() < 0.0 {
                continue;
            }
            let g = r_pa * UnitQuaternion::from_matrix(&m) * r_pa.inverse();
            if g.angle() > 1e-6 {
                out.push(g);
            }
        }
    }
    out
}

/// [`relocalize_with`] from `guess` and from `guess` turned about the samples' centroid by each
/// of [`principal_box_rotations`] (24 starts): ICP alone keeps a wrong orientation when the
/// guess is more than a few tens of degrees off, e.g. after a placed stone tipped over.
/// Results that `accept` rejects (e.g. a model deep in the terrain) are dropped; of the
/// rest the lowest RMSE wins, and within 2 mm of it the one closest in rotation to `guess`.
pub fn relocalize_multistart(
    icp: &IcpAlign,
    samples: &[Point3<f64>],
    scan: &[Point3<f64>],
    guess: &Isometry3<f64>,
    accept: impl Fn(&Isometry3<f64>) -> bool,
) -> Option<(Isometry3<f64>, f64)> {
    let n = samples.len().max(1) as f64;
    let c = Translation3::from(samples.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let fits: Vec<(Isometry3<f64>, f64)> = principal_box_rotations(samples)
        .iter()
        .filter_map(|r| {
            // turned about the samples' centroid
            let start = guess * c * r * c.inverse();
            relocalize_with(icp, samples, scan, &start)
        })
        .filter(|(t, _)| accept(t))
        .collect();
    let best = fits.iter().map(|f| f.1).fold(f64::INFINITY, f64::min);
    fits.into_iter()
        .filter(|f| f.1 <= best + 0.002)
        .min_by(|a, b| {
            let da = a.0.rotation.angle_to(&guess.rotation);
            let db = b.0.rotation.angle_to(&guess.rotation);
            da.total_cmp(&db)
        })
}

impl World {
    /// The base's true pose in the site (simulator truth; the robot never reads it).
    pub fn t_world_base(&self) -> Isometry3<f64> {
        self.machine.t_world_base()
    }

    /// Moves the machine's true base to `t_world_base` (the simulator side of a walk; the
    /// robot's belief is not changed).
    pub fn set_t_world_base(&mut self, t_world_base: Isometry3<f64>) {
        self.machine.set_base(t_world_base);
    }

    /// Whether the robot's rig stands where the machine truly stands (its belief is the
    /// truth, bit for bit): then its poses are used as they are.
    fn belief_is_truth(&self, rig: &HeapRig) -> bool {
        rig.t_world_base() == self.machine.t_world_base()
    }

    /// The transform from the site into the robot's map that its belief implies: belief ·
    /// truth⁻¹ (`None` when the belief is the truth).
    pub fn map_from_site(&self, rig: &HeapRig) -> Option<Isometry3<f64>> {
        (!self.belief_is_truth(rig))
            .then(|| rig.t_world_base() * self.machine.t_world_base().inverse())
    }

    /// The TCP's true pose in the site at the joints of `rig` (the robot's rig): the true base
    /// · FK(q) ([`HeapRig::tcp_pose`] of `rig` itself while its base is the truth).
    ///
    /// # Errors
    /// Forward kinematics failed.
    pub fn tcp_pose(&mut self, rig: &mut HeapRig) -> Result<Isometry3<f64>, SimError> {
        if self.belief_is_truth(rig) {
            return rig.tcp_pose();
        }
        self.machine.q.clone_from(&rig.q);
        self.machine.tcp_pose()
    }

    /// The cabin and stick LiDARs' true poses in the site at the joints of `rig` (as
    /// [`World::tcp_pose`]).
    ///
    /// # Errors
    /// Forward kinematics failed.
    pub fn lidar_poses(&mut self, rig: &mut HeapRig) -> Result<[Isometry3<f64>; 3], SimError> {
        if self.belief_is_truth(rig) {
            return rig.lidar_poses();
        }
        self.machine.q.clone_from(&rig.q);
        self.machine.lidar_poses()
    }

    /// Where the TCP truly is when the robot's rig reached `planned` (its map frame) with the
    /// joints `rig.q`: `planned` itself while the belief is the truth (the IK met it within
    /// 1e-6), else the true base · FK(q).
    ///
    /// # Errors
    /// Forward kinematics failed.
    pub fn reached(
        &mut self,
        rig: &mut HeapRig,
        planned: &Isometry3<f64>,
    ) -> Result<Isometry3<f64>, SimError> {
        if self.belief_is_truth(rig) {
            return Ok(*planned);
        }
        self.tcp_pose(rig)
    }

    /// The TCP's true pose in the site at sample `k` of `motion`: the planned pose while the
    /// motion's base ([`Motion::t_world_base`]) is the true one, else the true base ·
    /// FK(`motion.q[k]`).
    ///
    /// # Errors
    /// `k` out of range, or forward kinematics failed.
    pub fn motion_tcp(&mut self, motion: &Motion, k: usize) -> Result<Isometry3<f64>, SimError> {
        let e = stage_err("execute");
        if motion.t_world_base == self.machine.t_world_base() {
            return motion
                .tcp
                .get(k)
                .copied()
                .ok_or_else(|| e(format!("sample {k} of {}", motion.tcp.len())));
        }
        let q = motion
            .q
            .get(k)
            .ok_or_else(|| e(format!("joints of sample {k} of {}", motion.q.len())))?;
        self.machine.q.clone_from(q);
        self.machine.tcp_pose()
    }

    /// Executes a verified motion in the site: gripper (and a carried stone) follow the TCP
    /// samples ([`World::motion_tcp`]: the true base · FK(q)), physics stepped only while
    /// carrying.
    pub fn execute(&mut self, motion: &Motion) -> Result<(), SimError> {
        let e = stage_err("execute");
        for k in 0..motion.tcp.len() {
            let t = &self.motion_tcp(motion, k)?;
            self.gripper_body
                .set_pose(&mut self.site, t)
                .map_err(|x| e(x.to_string()))?;
            if let Some((id, t_tcp_stone)) = self.carried {
                self.site
                    .move_carried_stone(id, &(t * t_tcp_stone))
                    .map_err(|x| e(x.to_string()))?;
                self.site.step();
            }
        }
        self.site.refresh_queries();
        Ok(())
    }

    /// Releases the carried stone (it becomes dynamic); returns which one it was.
    ///
    /// The arm stops before the jaws open: the stone is held still for one step first, so
    /// it starts at rest instead of keeping the velocity of the last kinematic motion
    /// sample (≈ 0.25 m per physics step, i.e. > 10 m/s, which flung released stones).
    pub fn release(&mut self) -> Result<Option<StoneId>, SimError> {
        let e = stage_err("release");
        if let Some((id, _)) = self.carried.take() {
            let t = self.site.stone_pose(id).map_err(|x| e(x.to_string()))?;
            self.site
                .move_carried_stone(id, &t)
                .map_err(|x| e(x.to_string()))?;
            self.site.step();
            self.site
                .set_stone_carried(id, false)
                .map_err(|x| e(x.to_string()))?;
            self.gripper_body
                .open_jaws(&mut self.site)
                .map_err(|x| e(x.to_string()))?;
            return Ok(Some(id));
        }
        Ok(None)
    }
}

/// What a pick attempt loop ended with.
pub enum PickEnd {
    /// Holding a stone (the robot believes it is the intended one).
    Held,
    /// Gave up after the attempts.
    Failed(String),
}

/// (session 24) What grasp planning and the reach filter found for one pick, before any
/// motion ([`Ctx::grasp_check`]; [`Ctx::pick`] makes the same check at every attempt).
#[derive(Debug, Clone)]
pub struct GraspCheck {
    /// The planner's grasps, best first.
    pub grasps: Vec<RankedGrasp>,
    /// Those HEAP reaches at pick, pre-grasp and place, in the pick rules' order (at most 4).
    pub reachable: Vec<RankedGrasp>,
    /// Why the others were left out: pick IK at the tool tilt / pitch limits, pick IK
    /// otherwise, pre-grasp IK, place IK.
    pub why: [usize; 4],
    /// Grasps left out as similar to a failed one (`no_similar_retry`).
    pub similar: usize,
}

impl GraspCheck {
    /// Whether a pick would have a grasp to try.
    pub fn passes(&self) -> bool {
        !self.reachable.is_empty()
    }

    /// Why no grasp is reachable, in the pick's words, with `tail` (e.g. where the stone
    /// lies) before the closing parenthesis.
    pub fn unreachable_reason(&self, tail: &str) -> String {
        unreachable_reason(self.grasps.len(), &self.why, tail)
    }
}

/// "none of `n` grasps is reachable by HEAP (…)" with the counts of [`GraspCheck::why`] and
/// `tail` before the closing parenthesis.
fn unreachable_reason(n: usize, why: &[usize; 4], tail: &str) -> String {
    format!(
        "none of {n} grasps is reachable by HEAP (pick IK at the tool tilt/pitch limits {}, pick IK otherwise {}, pre-grasp IK {}, place IK {}{tail})",
        why[0], why[1], why[2], why[3]
    )
}

/// One pick attempt's inputs taken from the map ([`Ctx::pick`]).
struct AttemptInputs {
    /// Where the local map is cropped (and the rescan after a failed attempt aimed).
    c: Point3<f64>,
    /// The local map (3 m around `c`).
    map: Vec<Point3<f64>>,
    /// The model's surface samples at the pick, thinned to 0.1 m.
    surface: Vec<Point3<f64>>,
    /// The neighbours' map points.
    neighbours: PointHash,
    /// The stone's own sensed points.
    stone_pts: Vec<Point3<f64>>,
    /// The model's surface samples at the pick for the seen-contact rule.
    seen: PointHash,
}

/// The place site of a grasp plan: target pose, map points, other models, ground.
pub type PlaceSite<'a> = (
    &'a Isometry3<f64>,
    &'a [Point3<f64>],
    &'a [Vec<Point3<f64>>],
    Plane,
);

/// The world, the robot and the progress display, for the pick-and-place skills.
pub struct Ctx<'a> {
    /// The simulator side.
    pub world: &'a mut World,
    /// The robot side.
    pub robot: &'a mut Robot,
    /// Terminal progress.
    pub progress: &'a Progress,
}

impl Ctx<'_> {
    /// Plans a motion through `waypoints` (Hermite spline, or straight lines if `linear`),
    /// checks it with IK and executes it; an IK or reach failure is a
    /// [`MoveError::Unreachable`] naming the sample (nothing moved).
    ///
    /// While a stone is carried the motion runs with the arm's force limit and the physics
    /// guard ([`crate::carry::execute_guarded`] with the default [`crate::carry::CarryCheck`]):
    /// when the carried stone would press into another stone the arm stops there, the
    /// joints reached are kept and the error is [`MoveError::CarryStopped`]. (Session 31:
    /// before, only the transfers of [`crate::carry::transfer_clear`] were guarded; the
    /// place's transfer came here and drove a carried stone into the wall's top, launching
    /// two placed stones off the site.)
    pub fn plan_and_move(
        &mut self,
        waypoints: &[Isometry3<f64>],
        linear: bool,
    ) -> Result<(), MoveError> {
        let motion = if linear {
            let path = linear_polyline(waypoints, self.robot.motion.samples_per_m);
            self.robot.rig.check(path, &self.robot.motion)
        } else {
            self.robot.rig.plan(waypoints, &self.robot.motion)
        }
        .map_err(|f| {
            // r and z about the base; the approach in the map (its vertical)
            let p = f.p_base_tcp;
            let app = f.t_world_tcp.rotation * -Vector3::x();
            MoveError::Unreachable(format!(
                "sample {} at r {:.2} m, z {:.2} m, approach z {:.2}: {}",
                f.sample,
                p.xy().norm(),
                p.z,
                app.z,
                f.reason
            ))
        })?;
        if self.world.carried.is_none() {
            self.world.execute(&motion)?;
            self.robot.rig.commit(&motion);
            return Ok(());
        }
        crate::carry::run_guarded(self, &motion, &crate::carry::CarryCheck::default()).map(|_| ())
    }

    /// Like [`Ctx::plan_and_move`] along straight lines, but with the carried stone's load
    /// watched: the motion stops at the first sample where the carried stone would press
    /// into another stone deeper than `contact_depth` (HEAP feels that as a load change in
    /// its cylinders, §4.5.3). Returns how many of the path samples were executed and
    /// whether it stopped early. Without a carried stone it is `plan_and_move`.
    ///
    /// Only the translation along the path is checked (the carried stone's rotation is
    /// that of the current pose), which holds for the straight place strokes it is for.
    ///
    /// # Errors
    /// An IK or reach failure anywhere on the path (checked before moving), as
    /// `plan_and_move`.
    pub fn move_until_contact(
        &mut self,
        waypoints: &[Isometry3<f64>],
        contact_depth: f64,
    ) -> Result<(usize, bool), MoveError> {
        let per_m = self.robot.motion.samples_per_m;
        self.stroke(waypoints, per_m, contact_depth, false)
    }

    /// Like [`Ctx::move_until_contact`], but the path is sampled every `step` metres and
    /// the carried stone's contact with anything solid counts (terrain, stones, other
    /// bodies; [`Site::stone_contact_shifted`]): the motion ends at the last sample where
    /// the carried stone presses no deeper than `contact_depth`. With the motion's coarse
    /// sampling (4 per metre) a stroke stops up to 25 cm short of the contact; this one
    /// stops within `step` of it. Returns the samples executed and whether it stopped early.
    ///
    /// # Errors
    /// A `step` that is not positive and finite; an IK or reach failure anywhere on the
    /// path (checked before moving).
    pub fn move_until_touch(
        &mut self,
        waypoints: &[Isometry3<f64>],
        step: f64,
        contact_depth: f64,
    ) -> Result<(usize, bool), MoveError> {
        if !(step.is_finite() && step > 0.0) {
            return Err(MoveError::Other(format!("move_until_touch: step {step} m")));
        }
        self.stroke(waypoints, 1.0 / step, contact_depth, true)
    }

    /// The stroke shared by [`Ctx::move_until_contact`] (stones only) and
    /// [`Ctx::move_until_touch`] (`solid`: terrain and other bodies count too): the
    /// path sampled `per_m` times a metre, IK-checked whole, executed up to the last
    /// sample where the carried stone presses no deeper than `contact_depth`.
    fn stroke(
        &mut self,
        waypoints: &[Isometry3<f64>],
        per_m: f64,
        contact_depth: f64,
        solid: bool,
    ) -> Result<(usize, bool), MoveError> {
        let path = linear_polyline(waypoints, per_m);
        let mut motion = self
            .robot
            .rig
            .check(path, &self.robot.motion)
            .map_err(|f| MoveError::Unreachable(f.to_string()))?;
        let n = motion.tcp.len();
        let mut stop = n;
        if let Some((id, t_tcp_stone)) = self.world.carried {
            self.world.site.refresh_queries();
            let now = self.world.site.stone_pose(id)?;
            for k in 0..n {
                // where the carried stone truly goes (the true base · FK(q))
                let t = &self.world.motion_tcp(&motion, k)?;
                let shift = (t * t_tcp_stone).translation.vector - now.translation.vector;
                let site = &self.world.site;
                let d = if solid {
                    site.stone_contact_shifted(id, &shift)
                } else {
                    site.stone_penetration_shifted(id, &shift)
                }?;
                if d > contact_depth {
                    stop = k.max(1);
                    break;
                }
            }
            if trace_enabled() && stop < n {
                self.trace_stroke_stop(id, &now, &(&motion.tcp[stop], &motion.tcp[n - 1]), n);
            }
        }
        motion.tcp.truncate(stop);
        motion.q.truncate(stop);
        self.world.execute(&motion)?;
        self.robot.rig.commit(&motion);
        Ok((stop, stop < n))
    }

    /// (session 21, `MISSION_SIM_TRACE` only) What the carried stone `id` touches where a
    /// stroke stopped (`tcps.0`, the first sample that pressed too deep) and what it would
    /// overlap at the stroke's end (`tcps.1`): each solid with its depth and the contact's
    /// height over the stone's centre there, and how far (and how high) the stop is from the
    /// end (simulator truth).
    fn trace_stroke_stop(
        &self,
        id: StoneId,
        now: &Isometry3<f64>,
        tcps: &(&Isometry3<f64>, &Isometry3<f64>),
        n: usize,
    ) {
        let Some((_, t_tcp_stone)) = self.world.carried else {
            return;
        };
        let site = &self.world.site;
        let name = |t: &crate::site::HitTarget| match t {
            crate::site::HitTarget::Terrain => "terrain".to_string(),
            crate::site::HitTarget::Stone(s) => site
                .stones()
                .get(s.0)
                .map_or_else(|| format!("stone {}", s.0), |x| x.name.clone()),
            crate::site::HitTarget::Other(t) => format!("body {t}"),
        };
        let at = |t: &Isometry3<f64>| {
            let c = (t * t_tcp_stone).translation.vector;
            let list = site
                .stone_contacts_shifted(id, &(c - now.translation.vector))
                .map(|v| {
                    v.iter()
                        .map(|(t, d, p)| {
                            format!("{} {:.3} m deep at dz {:+.2}", name(t), d, p.z - c.z)
                        })
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_else(|e| e.to_string());
            (
                c,
                if list.is_empty() {
                    "nothing".into()
                } else {
                    list
                },
            )
        };
        let (c_stop, touch) = at(tcps.0);
        let (c_end, at_end) = at(tcps.1);
        eprintln!(
            "[trace] stroke stop {}: sample of {n}, {:.3} m from the stroke's end ({:+.3} m above it); touches {touch}; at the end it would overlap {at_end}",
            site.stones().get(id.0).map_or("?", |s| s.name.as_str()),
            (c_stop - c_end).norm(),
            c_stop.z - c_end.z
        );
    }

    /// Lowers the carried stone straight down (world −z) from the current TCP until it
    /// touches its support ([`Ctx::move_until_touch`] with `step`), at most `max_depth`;
    /// returns how far it went down (m). Used before the jaws open, so a stone is set on
    /// its support instead of dropped.
    ///
    /// # Errors
    /// As [`Ctx::move_until_touch`]; a TCP pose that cannot be read.
    pub fn lower_until_touch(
        &mut self,
        max_depth: f64,
        step: f64,
        contact_depth: f64,
    ) -> Result<f64, MoveError> {
        let here = self.robot.rig.tcp_pose()?;
        let down = Isometry3::from_parts(
            Translation3::from(here.translation.vector - Vector3::z() * max_depth),
            here.rotation,
        );
        self.move_until_touch(&[here, down], step, contact_depth)?;
        let now = self.robot.rig.tcp_pose()?;
        Ok(here.translation.z - now.translation.z)
    }

    /// Transfer from the current TCP to `goal`: lift, swing at a transport height, descend;
    /// the transport height is lowered step by step until IK accepts the whole path. With
    /// [`MotionParams::recovery`] set, a transfer that fails from the current pose is tried
    /// once more after parking the arm ([`Ctx::transfer_after_park`]).
    pub fn transfer(&mut self, goal: &Isometry3<f64>) -> Result<(), MoveError> {
        match self.transfer_from_here(goal) {
            Err(e) if e.is_unreachable() && self.robot.motion.recovery.is_some() => {
                self.transfer_after_park(goal, e)
            }
            r => r,
        }
    }

    /// [`Ctx::transfer`] from the current joints only (no recovery). A transport height
    /// whose path HEAP cannot follow ([`MoveError::Unreachable`], nothing moved) gives way to
    /// the next lower one; a motion that moved and then stopped (the carried stone met
    /// another, [`MoveError::CarryStopped`]) or faulted ends the transfer there.
    pub fn transfer_from_here(&mut self, goal: &Isometry3<f64>) -> Result<(), MoveError> {
        let cur = self.robot.rig.tcp_pose()?;
        let mut last = MoveError::Unreachable(String::new());
        for h in [4.2, 3.7, 3.2, 2.7, 2.2] {
            let mp = MotionParams {
                transport_height: h,
                ..self.robot.motion.clone()
            };
            match self.plan_and_move(&self.robot.rig.transfer_waypoints(&cur, goal, &mp), false) {
                Ok(()) => return Ok(()),
                Err(e) if e.is_unreachable() => last = e,
                Err(e) => return Err(e),
            }
        }
        Err(last)
    }

    /// Moves from the current TCP to the pre-grasp pose and strokes in, closes the jaws,
    /// lifts and reads the load cell. Returns how the attempt ended ([`GraspTry::held`]: the
    /// load says "held"); the kind of failure is the simulator's diagnosis for the report.
    pub fn try_grasp(
        &mut self,
        g: &RankedGrasp,
        expected_mass: f64,
        rec: &mut StoneRecord,
    ) -> Result<GraspTry, String> {
        let t_grasp = g.t_map_tcp_pick;
        let pre = t_grasp * Translation3::new(g.travel + 0.3, 0.0, 0.0);
        self.transfer(&pre)?;
        self.plan_and_move(&[pre, t_grasp], true)?;
        // the jaws close where the TCP truly is (the planned pose while the belief is true)
        let t_jaws = self
            .world
            .reached(&mut self.robot.rig, &t_grasp)
            .map_err(|e| e.to_string())?;
        rec.grasp_attempts += 1;
        let jaws = self.robot.jaw_faces(g.opening_angle, &self.world.slip);
        // HEAP's linked jaws: one actuator, both jaws at one angle (§4.4)
        let (out, closing) = grasp_coupled(
            &mut self.world.site,
            &t_jaws,
            &jaws,
            &self.world.slip,
            &mut self.world.rng,
        )
        .map_err(|e| e.to_string())?;
        // the jaws stay where the closing stopped (the robot reads that angle from its jaw
        // actuator): the gripper body and the self-filter follow them
        if !matches!(out, GraspOutcome::Missed { .. }) {
            let closed = g.opening_angle - closing.stage as f64 * jaws[0].angle_step;
            self.world
                .gripper_body
                .set_jaw_angle(&mut self.world.site, closed)
                .map_err(|e| e.to_string())?;
        }
        let push = closing.push.norm();
        let squeeze = closing.jaw_force_n / 1e3;
        let predicted = predicted_squeeze(&self.robot.gripper, g);
        let real = closing_squeeze(&t_jaws, &closing);
        let contact_error = contact_error(g, &t_jaws, &closing);
        if trace_enabled() {
            let deg = |s: Option<Squeeze>| s.map(|s| s.to_string()).unwrap_or_else(|| "-".into());
            let inv = g.t_map_tcp_place.inverse();
            let planned: Vec<[f64; 3]> = g
                .contacts_place
                .iter()
                .map(|c| {
                    let q = inv * c.point;
                    [q.x, q.y, q.z]
                })
                .collect();
            let real_pts: Vec<[f64; 3]> = closing
                .contacts
                .iter()
                .flatten()
                .map(|c| {
                    let q = t_jaws.inverse() * c.point;
                    [q.x, q.y, q.z]
                })
                .collect();
            // what the robot's map holds within 0.1 m of each real contact (diagnosis only)
            let seen: Vec<usize> = closing
                .contacts
                .iter()
                .flatten()
                .map(|c| crop_sphere(&self.robot.map, &c.point, 0.1).len())
                .collect();
            eprintln!(
                "[trace] grasp rank {}: map points within 0.1 m of the real contacts {seen:?}; shift {:.2} m",
                g.rank, g.closing_shift
            );
            eprintln!(
                "[trace] grasp rank {}: planned squeeze {}, real {}, contact error {:?}; planned contacts (TCP) {planned:.2?}, real {real_pts:.2?}, opening {:.1} deg, contact angles {:.1}/{:.1} deg, approach z {:.2}",
                g.rank,
                deg(predicted),
                deg(real),
                contact_error,
                g.opening_angle.to_degrees(),
                g.contact_angles[0].to_degrees(),
                g.contact_angles[1].to_degrees(),
                (t_grasp.rotation * -Vector3::x()).z
            );
        }
        match &out {
            GraspOutcome::Held { margin, .. } => self.progress.note(&format!(
                "jaws closed: held (load margin {margin:.2}, {squeeze:.0} kN per jaw, pushed {push:.2} m)"
            )),
            GraspOutcome::Slipped { margin, .. } => self.progress.note(&format!(
                "jaws closed: slipped (load margin {margin:.2}, {squeeze:.0} kN per jaw, pushed {push:.2} m)"
            )),
            GraspOutcome::Missed { reason } => self
                .progress
                .note(&format!("jaws closed: missed ({reason})")),
        }
        // lift 0.8 m; a slipping stone is lifted 0.3 m and drops
        match &out {
            GraspOutcome::Held {
                stone, t_tcp_stone, ..
            } => {
                self.world
                    .site
                    .set_stone_carried(*stone, true)
                    .map_err(|e| e.to_string())?;
                self.world.carried = Some((*stone, *t_tcp_stone));
            }
            GraspOutcome::Slipped { stone, .. } => {
                let t_world_stone = self
                    .world
                    .site
                    .stone_pose(*stone)
                    .map_err(|e| e.to_string())?;
                self.world
                    .site
                    .set_stone_carried(*stone, true)
                    .map_err(|e| e.to_string())?;
                self.world.carried = Some((*stone, t_jaws.inverse() * t_world_stone));
            }
            GraspOutcome::Missed { .. } => {}
        }
        let lift_h = if matches!(out, GraspOutcome::Slipped { .. }) {
            0.3
        } else {
            0.5
        };
        let up = Isometry3::from_parts(
            Translation3::from(t_grasp.translation.vector + Vector3::z() * lift_h),
            t_grasp.rotation,
        );
        // with the arm's force limit and the physics guard, as a transfer (carry.rs)
        let lifted =
            crate::carry::move_guarded(self, &[t_grasp, up], &crate::carry::CarryCheck::default())
                .map(|_| ());
        if matches!(out, GraspOutcome::Slipped { .. }) {
            self.world.release().map_err(|e| e.to_string())?;
            settle_traced(&mut self.world.site, "after grasp");
        }
        if let Err(e) = lifted {
            // cannot lift: put it back down where it is
            if self.world.release().map_err(|e| e.to_string())?.is_some() {
                settle_traced(&mut self.world.site, "after grasp");
            }
            return Err(e.into());
        }
        let held = self.world.carried.map(|c| c.0);
        let load = measured_load(
            &self.world.site,
            held,
            &self.world.slip,
            &mut self.world.rng,
        );
        let ok = load > 0.5 * expected_mass * 9.81;
        if ok {
            rec.grasp_successes += 1;
        } else if !matches!(out, GraspOutcome::Missed { .. }) {
            rec.slips += 1;
            self.progress.note(&format!(
                "slip detected (load {:.0} N, expected {:.0} N)",
                load,
                expected_mass * 9.81
            ));
        }
        let cone = self.world.slip.friction.atan();
        let attempt = if ok {
            GraspTry::Held
        } else {
            match &out {
                GraspOutcome::Missed { reason } => GraspTry::Missed {
                    kind: miss_kind(&closing),
                    reason: reason.clone(),
                    contact_error,
                },
                GraspOutcome::Slipped { margin, .. } => GraspTry::Slipped {
                    margin: *margin,
                    cone,
                    squeeze: real,
                    predicted,
                    contact_error,
                },
                GraspOutcome::Held { .. } => GraspTry::LowLoad {
                    load_n: load,
                    expected_n: expected_mass * 9.81,
                },
            }
        };
        if !ok {
            self.progress
                .note(&format!("grasp failed: {}", attempt.describe()));
            // the load says "not held": HEAP opens the jaws, and whatever they do hold drops
            // (session 31: a low load on a stone lighter than expected left it carried, and
            // the next attempt's moves pushed it through the stock field, or, guarded,
            // stalled every later motion of the mission)
            if self.world.release().map_err(|e| e.to_string())?.is_some() {
                settle_traced(&mut self.world.site, "after grasp");
            }
        }
        Ok(attempt)
    }

    /// Map points within `r` of `c`.
    pub fn local_map(&self, c: &Point3<f64>, r: f64) -> Vec<Point3<f64>> {
        crop_sphere(&self.robot.map, c, r)
    }

    /// One pick attempt's inputs from the map (attempt `attempt` of [`Ctx::pick`]): where
    /// the local map is cropped, the stone's surface samples at `t_pick`, its neighbours'
    /// points, its own sensed points and the seen-contact hash. `own` gathers the stone's
    /// model points over the attempts (the neighbour rule).
    #[allow(clippy::too_many_arguments)]
    fn attempt_inputs(
        &self,
        object: &ObjectModel,
        t_pick: &Isometry3<f64>,
        samples: &[Point3<f64>],
        attempt: usize,
        segment: &[Point3<f64>],
        own: &mut Vec<Point3<f64>>,
        last_scan: Option<&[Point3<f64>]>,
    ) -> AttemptInputs {
        let c = if self.robot.pick_rules.crop_at_stone {
            *t_pick * object.centroid()
        } else {
            Point3::from(t_pick.translation.vector)
        };
        let map = self.local_map(&c, 3.0);
        let surface: Vec<Point3<f64>> = samples.iter().map(|p| *t_pick * p).collect();
        let neighbours = if self.robot.pick_rules.neighbour_clearance.is_some() || trace_enabled() {
            let r = if segment.is_empty() || attempt > 0 {
                own.extend(surface.iter().copied());
                OWN_RADIUS
            } else {
                // the segment's points are map points: only those and their duplicates
                own.extend(segment.iter().copied());
                SEGMENT_RADIUS
            };
            PointHash::new(
                &neighbour_points_extruded(
                    &map,
                    own,
                    r,
                    GROUND_CLEARANCE,
                    self.robot.pick_rules.neighbour_extrude,
                ),
                0.05,
            )
        } else {
            PointHash::default()
        };
        // the stone's own sensed points: the map's near the model, after a failed
        // attempt the rescan's (the map still shows the stone where it was first seen)
        let stone_pts: Vec<Point3<f64>> = if attempt == 0 && !segment.is_empty() {
            segment.to_vec()
        } else {
            let near = PointHash::new(&surface, OWN_RADIUS);
            last_scan
                .unwrap_or(&map)
                .iter()
                .filter(|p| near.any_within(p, OWN_RADIUS))
                .copied()
                .collect()
        };
        let seen = match self.robot.pick_rules.seen_contact_radius {
            Some(r) => PointHash::new(&surface, r.max(0.01)),
            None if trace_enabled() => PointHash::new(&surface, 0.05),
            None => PointHash::default(),
        };
        let surface = thin(&surface, 0.1);
        if trace_enabled() {
            eprintln!(
                "[trace] pick: {} neighbour points (extruded: {}) of {} map points within 3 m",
                neighbours.points().count(),
                self.robot.pick_rules.neighbour_extrude,
                map.len()
            );
        }
        AttemptInputs {
            c,
            map,
            surface,
            neighbours,
            stone_pts,
            seen,
        }
    }

    /// Grasp planning at pick and place (grasp2jaw) and the reach filter of one pick attempt
    /// ([`Ctx::pick`]'s, no motion): the planner's grasps and those of them, in the pick
    /// rules' order, whose pick, pre-grasp and place poses HEAP reaches (at most 4). `Err`:
    /// the planner's error or its no-grasp reason, as [`Ctx::pick`] reports them.
    #[allow(clippy::too_many_arguments)]
    fn plan_reachable(
        &mut self,
        object: &ObjectModel,
        t_pick: &Isometry3<f64>,
        samples: &[Point3<f64>],
        place: Option<PlaceSite<'_>>,
        attempt: usize,
        inputs: &AttemptInputs,
        failed_tcp: &[Isometry3<f64>],
        timer: &mut StageTimer,
    ) -> Result<GraspCheck, String> {
        let req_place = place.map(|(t, m, models, g)| SiteInputs {
            map: m,
            models,
            ground: Some(g),
            t_map_object: *t,
        });
        let pick_site = SiteInputs {
            map: &inputs.map,
            models: &[],
            ground: Some(self.robot.ground),
            t_map_object: *t_pick,
        };
        // without a place: the grasps are detected on the stone where it lies; with
        // `crop_at_stone` the neighbours enter the pick-collision test only (as the map
        // cropped at the machine left them out of both before)
        let free_site = if self.robot.pick_rules.crop_at_stone {
            SiteInputs {
                map: &[],
                ..pick_site
            }
        } else {
            pick_site
        };
        let mut params = self.robot.grasp_params.clone();
        params.seed = params.seed.wrapping_add(attempt as u64);
        params.cloud.own_inside |= self.robot.pick_rules.own_inside;
        if let Some(m) = self.robot.pick_rules.own_margin {
            params.cloud.own_margin = Some(m);
        }
        let plan = timer.time("grasp_planning", || {
            grasp2jaw::plan_grasps(
                &self.robot.gripper,
                &params,
                &PlanRequest {
                    object,
                    pick: pick_site,
                    place: req_place.unwrap_or(free_site),
                },
            )
        });
        let plan = match plan {
            Ok(p) => p,
            Err(e) => return Err(format!("grasp planning error: {e}")),
        };
        if let Some(r) = plan.no_grasp {
            if let Ok(dir) = std::env::var("MISSION_SIM_DUMP_GRASP") {
                dump_grasp_request(
                    &dir,
                    object,
                    &pick_site,
                    &req_place.unwrap_or(pick_site),
                    &format!("{r:?}"),
                );
            }
            return Err(format!("no grasp: {r:?}"));
        }
        // only grasps whose pick (and place) poses HEAP can reach, with their strokes
        let mut reachable = Vec::new();
        // why the others were left out: [pick IK at the tool_tilt / tool_pitch limits,
        // pick IK otherwise, pre-grasp IK, place IK]. There is no tilt pre-filter:
        // heap-model's IK with heap.urdf's joint limits (tool_tilt ±0.7 rad,
        // tool_pitch −1.9..1.3 rad) decides how far the approach may tilt
        let mut why = [0usize; 4];
        // grasps left out as similar to a failed one (`no_similar_retry`)
        let mut similar = 0usize;
        let rules = &self.robot.pick_rules;
        let centred_plan;
        let grasps: &[RankedGrasp] = if rules.centre_closing == CentreClosing::Off {
            &plan.grasps
        } else {
            let (c, n) = rules.centred(
                &self.robot.gripper,
                &plan.grasps,
                &inputs.surface,
                &inputs.neighbours,
            );
            if trace_enabled() {
                eprintln!(
                    "[trace] pick rules: {n} of {} grasps centred on their closing shift ({:?})",
                    plan.grasps.len(),
                    rules.centre_closing
                );
            }
            centred_plan = c;
            &centred_plan
        };
        let terrain = if rules.jaw_terrain_clearance.is_some() {
            TerrainLows::new(&inputs.map)
        } else {
            TerrainLows::default()
        };
        let order = rules.after_failures(
            rules.clear_of_terrain(
                &self.robot.gripper,
                rules.clear_of_neighbours(
                    &self.robot.gripper,
                    rules.seen_contacts(
                        rules.tip_contacts(
                            &self.robot.gripper,
                            rules.sensed_squeeze(
                                &self.robot.gripper,
                                rules.order(&self.robot.gripper, grasps, t_pick, samples),
                                &inputs.stone_pts,
                            ),
                        ),
                        &inputs.seen,
                    ),
                    &inputs.surface,
                    &inputs.neighbours,
                ),
                &terrain,
            ),
            t_pick,
            failed_tcp,
        );
        if trace_enabled()
            && let Some((t, ..)) = place
        {
            // how far the planned rotation from the pick tilts the vertical: a grasp
            // tilted a at the pick and b at the place has a + b >= this
            let forced = vertical_tilt_deg(&t_pick.rotation, &t.rotation);
            eprintln!(
                "[trace] pick reach: planned rotation from the pick {:.0} deg, tilts the vertical {forced:.0} deg; stone at r {:.2} m, goal r {:.2} z {:.2} m",
                t_pick.rotation.angle_to(&t.rotation).to_degrees(),
                self.robot.r_z_in_base(&t_pick.translation.vector.into()).0,
                self.robot.r_z_in_base(&t.translation.vector.into()).0,
                self.robot.r_z_in_base(&t.translation.vector.into()).1
            );
        }
        for g in order {
            if reachable.len() >= 4 {
                break;
            }
            if self.robot.pick_rules.no_similar_retry
                && self
                    .robot
                    .pick_rules
                    .similar_to_failed(g, t_pick, failed_tcp)
            {
                similar += 1;
                continue;
            }
            let why_before = why;
            let pre = g.t_map_tcp_pick * Translation3::new(g.travel + 0.3, 0.0, 0.0);
            let mut ok = match self.robot.rig.ik(&g.t_map_tcp_pick, None) {
                Ok(_) => true,
                Err(e) => {
                    if e.contains("tool_tilt") || e.contains("tool_pitch") {
                        why[0] += 1;
                    } else {
                        why[1] += 1;
                    }
                    false
                }
            };
            if ok && !self.robot.rig.reachable(&pre) {
                why[2] += 1;
                ok = false;
            }
            if ok && place.is_some() {
                let t_place = g.t_map_tcp_place;
                let pre_place = t_place * Translation3::new(0.5, 0.0, 0.0);
                ok = self.robot.rig.reachable(&t_place) && self.robot.rig.reachable(&pre_place);
                if !ok {
                    why[3] += 1;
                }
            }
            if trace_enabled() {
                let tilt = |t: &Isometry3<f64>| {
                    (t.rotation * Vector3::x())
                        .z
                        .clamp(-1.0, 1.0)
                        .acos()
                        .to_degrees()
                };
                let at = |t: &Isometry3<f64>| self.robot.r_z_in_base(&t.translation.vector.into());
                let (pr, pz) = at(&g.t_map_tcp_pick);
                let (qr, qz) = at(&g.t_map_tcp_place);
                eprintln!(
                    "[trace] pick reach: grasp {} {}: pick r {pr:.2} z {pz:.2} tilt {:.0} deg; place r {qr:.2} z {qz:.2} tilt {:.0} deg",
                    if ok { "ok" } else { "out" },
                    (0..4)
                        .find(|&k| why[k] > why_before[k])
                        .map_or("reachable", |k| {
                            ["pick-tilt", "pick-ik", "pre-grasp", "place"][k]
                        }),
                    tilt(&g.t_map_tcp_pick),
                    tilt(&g.t_map_tcp_place)
                );
            }
            if ok {
                reachable.push(g.clone());
            }
        }
        Ok(GraspCheck {
            grasps: plan.grasps,
            reachable,
            why,
            similar,
        })
    }

    /// (session 24) The check [`Ctx::pick`] makes before it moves HEAP, on its own: grasp2jaw
    /// grasps for `object` at `t_pick` and at `place`, and the reach filter, with what the
    /// machine knows (map, the believed pose, the model); nothing moves and the robot's
    /// `pick_own_points` are left for the next pick. It agrees with the first attempt of
    /// [`Ctx::pick`] on the same inputs: `Ok` with no reachable grasp where the pick would
    /// report "none of N grasps is reachable by HEAP", `Err` with the pick's
    /// "no grasp: …" / "grasp planning error: …" text.
    ///
    /// # Errors
    /// The grasp planner's error or its no-grasp reason, as text.
    pub fn grasp_check(
        &mut self,
        object: &ObjectModel,
        t_pick: &Isometry3<f64>,
        samples: &[Point3<f64>],
        place: Option<PlaceSite<'_>>,
    ) -> Result<GraspCheck, String> {
        let segment = self.robot.pick_own_points.clone();
        let mut own = Vec::new();
        let inputs = self.attempt_inputs(object, t_pick, samples, 0, &segment, &mut own, None);
        let mut timer = StageTimer::default();
        self.plan_reachable(object, t_pick, samples, place, 0, &inputs, &[], &mut timer)
    }

    /// Plans grasps for `object` at `t_pick` (and the same pose as "place" when `place` is
    /// None) and tries them best first, re-localizing after each failure.
    #[allow(clippy::too_many_arguments)]
    pub fn pick(
        &mut self,
        object: &mut ObjectModel,
        t_pick: &mut Isometry3<f64>,
        samples: &[Point3<f64>],
        place: Option<PlaceSite<'_>>,
        expected_mass: f64,
        rec: &mut StoneRecord,
        timer: &mut StageTimer,
    ) -> Result<(PickEnd, Option<RankedGrasp>), SimError> {
        let mut last_reason = String::from("no attempt");
        // one diagnosis per failed grasp attempt, for the final reason
        let mut failures: Vec<String> = Vec::new();
        // failed grasps' TCP poses in the object frame (next-best-grasp rule)
        let mut failed_tcp: Vec<Isometry3<f64>> = Vec::new();
        // the stone's model at every pose believed in this pick (its map points stay where
        // it was first seen), for the neighbour rule
        let mut own: Vec<Point3<f64>> = Vec::new();
        let mut last_scan: Option<Vec<Point3<f64>>> = None;
        let segment = std::mem::take(&mut self.robot.pick_own_points);
        for attempt in 0..self.robot.max_attempts {
            let inputs = self.attempt_inputs(
                object,
                t_pick,
                samples,
                attempt,
                &segment,
                &mut own,
                last_scan.as_deref(),
            );
            let checked = self.plan_reachable(
                object,
                t_pick,
                samples,
                place,
                attempt,
                &inputs,
                &failed_tcp,
                timer,
            );
            let GraspCheck {
                grasps,
                reachable,
                why,
                similar,
            } = match checked {
                Ok(c) => c,
                Err(f) => return Ok((PickEnd::Failed(f), None)),
            };
            let AttemptInputs {
                c,
                map,
                surface,
                neighbours,
                stone_pts,
                seen,
                ..
            } = inputs;
            let cost_medians = rec.grasp_costs.add_plan(&grasps);
            // try the ranked grasps (best first) until one can be executed
            let mut tried_motion = 0;
            let mut outcome = None;
            if reachable.is_empty() && similar > 0 {
                return Ok((
                    PickEnd::Failed(format!(
                        "only grasps similar to the failed ones are reachable ({similar} left out); {}",
                        failures.join("; ")
                    )),
                    None,
                ));
            }
            if reachable.is_empty() {
                return Ok((
                    PickEnd::Failed(unreachable_reason(
                        grasps.len(),
                        &why,
                        &format!(
                            "; stone at r {:.2} m",
                            self.robot.r_z_in_base(&t_pick.translation.vector.into()).0
                        ),
                    )),
                    None,
                ));
            }
            for g in reachable.iter() {
                if trace_enabled() {
                    eprintln!(
                        "[trace] pick truth: {}",
                        mouth_truth(&self.world.site, &self.robot.gripper, g, &surface)
                    );
                }
                let tried = timer.time("pick", || self.try_grasp(g, expected_mass, rec));
                let class = tried
                    .as_ref()
                    .map_or_else(|_| "motion".into(), GraspTry::class);
                rec.grasp_costs.add_try(cost_medians, g, &class);
                if trace_enabled()
                    && let Ok(t) = &tried
                {
                    let m = self.robot.pick_rules.neighbour_clearance.unwrap_or(0.1);
                    let risk = neighbour_risk(
                        &self.robot.gripper,
                        &g.t_map_tcp_pick,
                        g.opening_angle,
                        g.closing_shift,
                        &surface,
                        &neighbours,
                        m,
                    );
                    let sensed = sensed_contacts(
                        &self.robot.gripper,
                        &g.t_map_tcp_pick,
                        g.opening_angle,
                        &stone_pts,
                    );
                    let seen_at: Vec<bool> = pick_contacts(g)
                        .iter()
                        .map(|c| seen.any_within(c, 0.05))
                        .collect();
                    let above: Vec<f64> = pick_contacts(g)
                        .iter()
                        .map(|c| self.robot.ground.distance(c))
                        .collect();
                    eprintln!(
                        "[trace] attempt {}: planned contacts within 0.05 m of a seen sample {seen_at:?}, {above:.2?} m above the ground plane, {:.2?} m above the jaw tips; jaws {:.3?} m above the local terrain",
                        rec.grasp_attempts,
                        planned_contact_tip_heights(&self.robot.gripper, g),
                        jaw_terrain_clearance(&self.robot.gripper, g, &TerrainLows::new(&map))
                    );
                    eprintln!(
                        "[trace] attempt {}: {}; neighbour points in the mouth {}, push hits {} (margin {m:.2} m, shift {:.2} m); sensed contacts (TCP) {:.2?}, sensed squeeze {}, {} stone points",
                        rec.grasp_attempts,
                        t.class(),
                        risk.in_mouth,
                        risk.push_hits,
                        g.closing_shift,
                        sensed.map(|c| c.points.map(|p| [p.x, p.y, p.z])),
                        sensed
                            .and_then(|c| c.squeeze(&self.robot.gripper))
                            .map(|s| format!("{s} worst {:.1} deg", s.worst().to_degrees()))
                            .unwrap_or_else(|| "-".into()),
                        stone_pts.len()
                    );
                }
                match tried {
                    Ok(GraspTry::Held) => {
                        outcome = Some(g.clone());
                        break;
                    }
                    Ok(t) => {
                        last_reason = t.describe();
                        failures.push(t.describe());
                        failed_tcp.push(t_pick.inverse() * g.t_map_tcp_pick);
                        break;
                    }
                    Err(m) => {
                        tried_motion += 1;
                        last_reason = m;
                    }
                }
            }
            if let Some(g) = outcome {
                return Ok((PickEnd::Held, Some(g)));
            }
            if tried_motion >= reachable.len() {
                // every grasp failed in motion: no point in re-planning the same
                return Ok((
                    PickEnd::Failed(format!("no executable grasp: {last_reason}")),
                    None,
                ));
            }
            // slip or miss: re-localize the stone, then the next attempt re-plans
            let scan = timer.time("rescan", || self.robot.local_scan(self.world, &c, 1.5))?;
            let fit = if self.robot.pick_rules.relocalize_part_starts {
                self.robot.relocalize_after_miss(samples, &scan, t_pick)
            } else {
                self.robot.relocalize(samples, &scan, t_pick)
            };
            if let Some((t, _)) = fit {
                *t_pick = t;
            }
            last_scan = Some(scan);
            let _ = &object;
        }
        Ok((
            PickEnd::Failed(if failures.is_empty() {
                format!(
                    "gave up after {} attempts: {last_reason}",
                    self.robot.max_attempts
                )
            } else {
                format!(
                    "gave up after {} attempts: {}",
                    self.robot.max_attempts,
                    failures.join("; ")
                )
            }),
            None,
        ))
    }
}

/// The worst squeeze-line angle of grasp `g` if its two contacts sit at opposite edges of the
/// pads ([`PickRules::edge_squeeze_margin`]), rad: `atan(e / d)` with `d` the planned
/// contacts' distance along the TCP y (closing) axis and `e` the model's extent along TCP z
/// among the `samples` (object frame, object at `t_pick`) that lie between the contacts' TCP
/// x ± 0.1 m, clipped to the jaw width. `None` if the contacts coincide along y.
pub fn worst_edge_squeeze(
    gripper: &Gripper,
    g: &RankedGrasp,
    t_pick: &Isometry3<f64>,
    samples: &[Point3<f64>],
) -> Option<f64> {
    let inv = g.t_map_tcp_place.inverse();
    let c = [
        inv * g.contacts_place[0].point,
        inv * g.contacts_place[1].point,
    ];
    let d = (c[1].y - c[0].y).abs();
    if d < 1e-6 {
        return None;
    }
    let hw = gripper.params().jaw_width / 2.0;
    let (x0, x1) = (c[0].x.min(c[1].x) - 0.1, c[0].x.max(c[1].x) + 0.1);
    let t = g.t_map_tcp_pick.inverse() * t_pick;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in samples {
        let q = t * p;
        if q.x >= x0 && q.x <= x1 && q.z.abs() <= hw {
            lo = lo.min(q.z);
            hi = hi.max(q.z);
        }
    }
    let e = if hi >= lo { hi - lo } else { 2.0 * hw };
    Some((e / d).atan())
}

/// Trace only (reads the simulator's truth): where the true stones near a grasp lie in its
/// TCP frame before the jaws close, against the believed model. For the stone nearest to the
/// model (`surface`, map frame) and every other stone within 0.5 m of the open mouth: its
/// vertices' extent in TCP x (along the approach; the jaw tips at `tip_x`), y (closing) and
/// z (jaw width), the count inside the open mouth, and for the nearest one the believed
/// model's centroid and top against the truth.
pub fn mouth_truth(
    site: &Site,
    gripper: &Gripper,
    g: &RankedGrasp,
    surface: &[Point3<f64>],
) -> String {
    let inv = g.t_map_tcp_pick.inverse();
    let gp = gripper.params();
    let tip = gripper.tip_x(g.opening_angle);
    let half_open = gripper.aperture(g.opening_angle) / 2.0;
    let hw = gp.jaw_width / 2.0;
    let n = surface.len().max(1) as f64;
    let mc = Point3::from(surface.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n);
    let mtop = surface
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut rows: Vec<(f64, String)> = Vec::new();
    let mut nearest: Option<(f64, usize)> = None;
    for (k, st) in site.stones().iter().enumerate() {
        let Ok(t) = site.stone_pose(StoneId(k)) else {
            continue;
        };
        let world: Vec<Point3<f64>> = st.mesh.vertices.iter().map(|v| t * v).collect();
        let c = t * st.mass.com;
        let d = (c.coords - mc.coords).xy().norm();
        if nearest.is_none_or(|x| d < x.0) {
            nearest = Some((d, k));
        }
        let local: Vec<Point3<f64>> = world.iter().map(|p| inv * p).collect();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        let mut inside = 0usize;
        for q in &local {
            lo = lo.inf(&q.coords);
            hi = hi.sup(&q.coords);
            if q.x >= tip && q.x <= gp.tcp_to_palm && q.y.abs() <= half_open && q.z.abs() <= hw {
                inside += 1;
            }
        }
        // distance from the open mouth box to the stone's extent box
        let gap = |a: f64, b: f64, l: f64, h: f64| (a - h).max(l - b).max(0.0);
        let dm = Vector3::new(
            gap(lo.x, hi.x, tip, gp.tcp_to_palm),
            gap(lo.y, hi.y, -half_open, half_open),
            gap(lo.z, hi.z, -hw, hw),
        )
        .norm();
        if dm > 0.5 && d > 0.5 {
            continue;
        }
        let model = if d < 0.5 {
            let top = world.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
            format!(
                ", model centroid off {:.2} m, model top {:+.2} m vs true",
                d,
                mtop - top
            )
        } else {
            String::new()
        };
        rows.push((
            d,
            format!(
                "stone {k} x [{:.2}, {:.2}] y [{:.2}, {:.2}] z [{:.2}, {:.2}], {inside} of {} vertices in the mouth, {dm:.2} m from it{model}",
                lo.x,
                hi.x,
                lo.y,
                hi.y,
                lo.z,
                hi.z,
                local.len()
            ),
        ));
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    format!(
        "rank {} (mouth x [{tip:.2}, {:.2}] y +-{half_open:.2} z +-{hw:.2}; nearest true stone {:?}): {}",
        g.rank,
        gp.tcp_to_palm,
        nearest.map(|x| x.1),
        rows.into_iter().map(|r| r.1).collect::<Vec<_>>().join("; ")
    )
}

/// Why the jaws did not close on one stone ([`GraspTry::Missed`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissKind {
    /// The jaws touched two different bodies (a neighbour inside the jaws).
    TwoBodies,
    /// The pushed stone ran into a neighbour and stalled the actuator.
    PushedIntoNeighbour,
    /// A jaw met the terrain (or another non-stone body) first.
    Terrain,
    /// The first jaw could not push the stone (too heavy for the closing torque).
    TooHeavyToPush,
    /// One jaw or both touched nothing: the stone is not where the robot believed.
    Empty,
}

impl MissKind {
    fn label(self) -> &'static str {
        match self {
            MissKind::TwoBodies => "jaws touch two bodies",
            MissKind::PushedIntoNeighbour => "pushed stone ran into a neighbour",
            MissKind::Terrain => "a jaw met the terrain",
            MissKind::TooHeavyToPush => "stone too heavy to push",
            MissKind::Empty => "jaws closed on nothing (pose error)",
        }
    }
}

fn miss_kind(c: &CoupledClosing) -> MissKind {
    if let Some(s) = &c.stall {
        if s.contains("ran into a neighbour") {
            return MissKind::PushedIntoNeighbour;
        }
        if s.contains("cannot push") {
            return MissKind::TooHeavyToPush;
        }
        return MissKind::Terrain;
    }
    match (c.contacts[0], c.contacts[1]) {
        (Some(a), Some(b)) if a.target != b.target => MissKind::TwoBodies,
        (Some(a), Some(b))
            if !matches!(a.target, HitTarget::Stone(_))
                || !matches!(b.target, HitTarget::Stone(_)) =>
        {
            MissKind::Terrain
        }
        _ => MissKind::Empty,
    }
}

/// Largest distance between a planned and a real jaw contact (TCP frame, across the closing
/// axis only: the coupled push moves contacts along TCP y), m; `None` unless both touched.
fn contact_error(g: &RankedGrasp, t_grasp: &Isometry3<f64>, c: &CoupledClosing) -> Option<f64> {
    let inv_plan = g.t_map_tcp_place.inverse();
    let inv_real = t_grasp.inverse();
    let mut worst: Option<f64> = None;
    for k in 0..2 {
        let real = c.contacts[k]?;
        let p = inv_plan * g.contacts_place[k].point;
        let r = inv_real * real.point;
        let e = ((p.x - r.x).powi(2) + (p.z - r.z).powi(2)).sqrt();
        worst = Some(worst.map_or(e, |w: f64| w.max(e)));
    }
    worst
}

/// How one grasp attempt ended ([`Ctx::try_grasp`]). The failure kinds are the simulator's
/// diagnosis for the report and the log; the robot itself only sees "held" or not (the load
/// cell).
#[derive(Debug, Clone, PartialEq)]
pub enum GraspTry {
    /// The load cell reads the expected weight.
    Held,
    /// The jaws did not close on one stone.
    Missed {
        /// Which kind of miss.
        kind: MissKind,
        /// What the jaws touched.
        reason: String,
        /// Planned vs real contact distance, m, if both jaws touched.
        contact_error: Option<f64>,
    },
    /// The jaws closed on one stone, but it slipped while lifting.
    Slipped {
        /// Load margin of the real contacts (0: squeeze line outside the friction cone).
        margin: f64,
        /// Friction cone half angle of the slip model, rad.
        cone: f64,
        /// Squeeze geometry of the real contacts.
        squeeze: Option<Squeeze>,
        /// Squeeze geometry the planner's contacts predicted.
        predicted: Option<Squeeze>,
        /// Planned vs real contact distance, m.
        contact_error: Option<f64>,
    },
    /// The jaws held a stone, but the load is below half the expected weight (a smaller or
    /// another stone than believed).
    LowLoad {
        /// Measured load, N.
        load_n: f64,
        /// Expected load, N.
        expected_n: f64,
    },
}

impl GraspTry {
    /// Whether the load cell said "held".
    pub fn held(&self) -> bool {
        matches!(self, GraspTry::Held)
    }

    /// Short class of the attempt: `held`, `miss: <kind>`, `slip: outside friction cone`,
    /// `slip: pose error`, `slip: low margin`, `slip: drawn`, `low load`.
    pub fn class(&self) -> String {
        match self {
            GraspTry::Held => "held".into(),
            GraspTry::Missed { kind, .. } => format!("miss: {}", kind.label()),
            GraspTry::Slipped {
                margin,
                contact_error,
                ..
            } => {
                if *margin <= 0.0 {
                    if contact_error.is_some_and(|e| e > POSE_ERROR_M) {
                        "slip: outside friction cone, pose error".into()
                    } else {
                        "slip: outside friction cone".into()
                    }
                } else if *margin < 1.0 {
                    "slip: low margin".into()
                } else {
                    "slip: drawn".into()
                }
            }
            GraspTry::LowLoad { .. } => "low load".into(),
        }
    }

    /// One-line diagnosis: the class and its numbers.
    pub fn describe(&self) -> String {
        let err = |e: &Option<f64>| {
            e.map(|e| format!(", contacts {e:.2} m from the planned"))
                .unwrap_or_default()
        };
        let sq = |s: &Option<Squeeze>| s.map(|s| s.to_string()).unwrap_or_else(|| "?".into());
        match self {
            GraspTry::Held => "held".into(),
            GraspTry::Missed {
                reason,
                contact_error,
                ..
            } => format!("{} ({reason}{})", self.class(), err(contact_error)),
            GraspTry::Slipped {
                margin,
                cone,
                squeeze,
                predicted,
                contact_error,
            } => format!(
                "{} (margin {margin:.2}; squeeze {} vs cone {:.1} deg; planned {}{})",
                self.class(),
                sq(squeeze),
                cone.to_degrees(),
                sq(predicted),
                err(contact_error)
            ),
            GraspTry::LowLoad { load_n, expected_n } => format!(
                "{} ({load_n:.0} N of {expected_n:.0} N expected)",
                self.class()
            ),
        }
    }
}

/// Planned and real contacts further apart than this (m) make a slip a pose (or model) error.
const POSE_ERROR_M: f64 = 0.1;

/// Diagnostic: writes a failed grasp-planning request as JSON into `dir` (object mesh,
/// pick and place sites). Enabled by the environment variable `MISSION_SIM_DUMP_GRASP`;
/// replay with `cargo run -p mission-sim --example grasp_replay -- FILE`.
fn dump_grasp_request(
    dir: &str,
    object: &ObjectModel,
    pick: &SiteInputs<'_>,
    place: &SiteInputs<'_>,
    reason: &str,
) {
    let pts = |v: &[Point3<f64>]| -> Vec<[f64; 3]> { v.iter().map(|p| [p.x, p.y, p.z]).collect() };
    let site = |s: &SiteInputs<'_>| {
        serde_json::json!({
            "map": pts(s.map),
            "models": s.models.iter().map(|m| pts(m)).collect::<Vec<_>>(),
            "ground": s.ground.map(|g| [g.normal.x, g.normal.y, g.normal.z, g.offset]),
            "t_map_object": pose7(&s.t_map_object),
        })
    };
    let v = serde_json::json!({
        "reason": reason,
        "vertices": pts(object.vertices()),
        "triangles": object.triangles(),
        "mass": object.mass(),
        "pick": site(pick),
        "place": site(place),
    });
    let _ = std::fs::create_dir_all(dir);
    let n = std::fs::read_dir(dir).map(|d| d.count()).unwrap_or(0);
    let path = std::path::Path::new(dir).join(format!("grasp-{n:03}.json"));
    let _ = std::fs::write(path, v.to_string());
}

/// The map without the points that the object model at `t_map_object` explains as its own:
/// points inside the model's surface or less than `margin` outside it (signed distance to the
/// nearest model sample along that sample's outward normal; only points within 0.3 m of a
/// sample are tested).
///
/// The grasp planner removes environment points within one voxel of the model's samples,
/// but a model that is larger than the stone (the convex hull of a partial scan, a hull
/// extended down to the ground) encloses the stone's own points in its concavities and the
/// old ground points under its footprint; left in, every grasp "collides" with them.
pub fn without_object_points(
    map: &[Point3<f64>],
    object: &ObjectModel,
    t_map_object: &Isometry3<f64>,
    margin: f64,
) -> Vec<Point3<f64>> {
    let pts: Vec<Point3<f64>> = object.points().iter().map(|p| t_map_object * p).collect();
    let nrm: Vec<Vector3<f64>> = object
        .normals()
        .iter()
        .map(|n| t_map_object.rotation * n)
        .collect();
    if pts.is_empty() {
        return map.to_vec();
    }
    let reach = 0.3;
    let (mut lo, mut hi) = (pts[0], pts[0]);
    for p in &pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let lo = lo - Vector3::repeat(reach);
    let hi = hi + Vector3::repeat(reach);
    map.iter()
        .filter(|p| {
            if (0..3).any(|i| p[i] < lo[i] || p[i] > hi[i]) {
                return true;
            }
            let mut best = (f64::INFINITY, 0usize);
            for (k, q) in pts.iter().enumerate() {
                let d = (*p - q).norm_squared();
                if d < best.0 {
                    best = (d, k);
                }
            }
            if best.0 > reach * reach {
                return true;
            }
            (*p - pts[best.1]).dot(&nrm[best.1]) >= margin
        })
        .copied()
        .collect()
}

/// Convex hull of points as a closed mesh, `None` if degenerate.
pub fn convex_hull_mesh(points: &[Point3<f64>]) -> Option<Mesh> {
    Mesh::convex_hull(points).ok()
}

/// Samples a mesh surface at about `spacing` (voxel-thinned), e.g. for ICP.
pub fn sample_surface(mesh: &Mesh, spacing: f64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let n = ((area / (spacing * spacing)).ceil() as usize).max(1);
        let k = ((n as f64).sqrt().ceil() as usize).max(1);
        for i in 0..k {
            for j in 0..k - i {
                let u = (i as f64 + 1.0 / 3.0) / k as f64;
                let v = (j as f64 + 1.0 / 3.0) / k as f64;
                out.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    pcseg::filters::voxel_grid(&out, spacing, 1)
        .map(|r| r.0)
        .unwrap_or(out)
}

/// Median height of the ground points of a segmentation.
pub fn ground_z_at(seg: &pcseg::segment::Segmentation, pts: &[Point3<f64>]) -> f64 {
    let z: Vec<f64> = seg.ground.iter().map(|&i| pts[i].z).collect();
    crate::report::median(&z)
}

/// Registers the drone cloud into the LiDAR map: pcseg's segment-based registration with the
/// icp-slam ICP port first; if it is not accepted, ICP from the survey's georeferencing prior
/// (the drone frame known to ~0.3 m / 3°).
pub fn register_external(
    robot: &Robot,
    drone: &[Point3<f64>],
    p: &ExternalCloudParams,
    seed: u64,
) -> Result<(Isometry3<f64>, String), String> {
    let reg = pcseg::registration::register(
        drone,
        &robot.map,
        &pcseg::registration::RegistrationParams::default(),
        &robot.icp,
    );
    if let Ok(r) = &reg
        && r.status == pcseg::registration::RegistrationStatus::Success
    {
        return Ok((
            r.transform,
            format!("pcseg segment registration accepted (rmse {:.3} m)", r.rmse),
        ));
    }
    let why = match &reg {
        Ok(r) => format!("{:?}", r.status),
        Err(e) => e.to_string(),
    };
    // prior: the true offset perturbed, as a georeferenced survey would give it
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e0);
    let t = p.t_site_drone();
    let prior = Isometry3::from_parts(
        Translation3::from(
            t.translation.vector
                + Vector3::new(
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.1..0.1),
                ),
        ),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-0.05..0.05))
            * t.rotation,
    );
    let (src, _) = pcseg::filters::voxel_grid(drone, 0.15, 1).map_err(|e| e.to_string())?;
    let (tgt, _) = pcseg::filters::voxel_grid(&robot.map, 0.08, 1).map_err(|e| e.to_string())?;
    let icp = IcpAlign {
        config: icp_slam::IcpConfig {
            max_correspondence_distance: 1.0,
            min_correspondence_distance: 0.08,
            ..icp_slam::IcpConfig::default()
        },
        normal_k: 10,
    };
    let r = icp.refine(&src, &tgt, &prior).map_err(|e| e.to_string())?;
    if r.inlier_ratio > 0.3 && r.rmse < 0.06 {
        Ok((
            r.transform,
            format!(
                "pcseg registration not accepted ({why}); ICP from the survey prior: rmse {:.3} m, inliers {:.2}",
                r.rmse, r.inlier_ratio
            ),
        ))
    } else {
        Err(format!(
            "pcseg: {why}; ICP from prior: rmse {:.3}, inliers {:.2}",
            r.rmse, r.inlier_ratio
        ))
    }
}

/// Moves the held stone to `t_release` (TCP), releases it, backs off and lets it settle.
pub fn set_down(ctx: &mut Ctx<'_>, t_release: &Isometry3<f64>) -> Result<(), String> {
    set_down_holding(ctx, t_release, &[])
}

/// [`set_down`] with the held stone's model points in the TCP frame (`held_tcp`, the
/// robot's belief), which a park move of the transfer's recovery checks
/// ([`Ctx::transfer_holding`]).
///
/// # Errors
/// As [`set_down`]: the release pose cannot be reached, or the transfer stopped because
/// the carried stone met another one ([`MoveError::CarryStopped`], [`Ctx::plan_and_move`]): the
/// stone is dropped from where the arm is; or the release fails. [`set_down_guarded`]
/// instead takes a stop on contact as the place and releases there.
pub fn set_down_holding(
    ctx: &mut Ctx<'_>,
    t_release: &Isometry3<f64>,
    held_tcp: &[Point3<f64>],
) -> Result<(), String> {
    if let Err(e) = ctx.transfer_holding(t_release, held_tcp) {
        drop_where_held(ctx)?;
        return Err(e.into());
    }
    release_and_back_off(ctx, t_release)?;
    settle_traced(&mut ctx.world.site, "set down");
    Ok(())
}

/// Opens the jaws where the arm is and lets the site settle: what a set-down does when HEAP
/// cannot reach its release pose (the caller records the drop).
///
/// # Errors
/// The release fails.
pub fn drop_where_held(ctx: &mut Ctx<'_>) -> Result<(), String> {
    ctx.world.release().map_err(|e| e.to_string())?;
    settle_traced(&mut ctx.world.site, "set down");
    Ok(())
}

/// Opens the jaws with the TCP at `at` and backs the gripper 0.6 m off along the TCP's x
/// axis (a back-off that fails is ignored: the stone is down). The caller settles.
///
/// # Errors
/// The release fails.
pub fn release_and_back_off(ctx: &mut Ctx<'_>, at: &Isometry3<f64>) -> Result<(), String> {
    ctx.world.release().map_err(|e| e.to_string())?;
    let back = at * Translation3::new(0.6, 0.0, 0.0);
    let _ = ctx.plan_and_move(&[*at, back], true);
    Ok(())
}

/// (session 22) [`set_down_holding`] as a guarded motion: the transfer to `t_release` (the
/// same transport heights and path as [`Ctx::transfer`]) runs with the arm's force limit
/// ([`crate::carry::transfer_clear`] without mapped obstacles, i.e.
/// [`crate::carry::execute_guarded`]): when the carried (kinematic) stone would press into
/// another stone the arm stops there and the stone is released where it is, instead of
/// being pushed through the other one with unlimited force. A transfer HEAP cannot reach
/// from the current joints is tried once more after parking ([`Ctx::park_holding`] with
/// `held_tcp`), as [`Ctx::transfer_holding`] does. Returns the reason the descent stopped
/// early, if it did.
///
/// # Errors
/// The release pose cannot be reached (the stone is dropped from where the arm is), the
/// physics guard fired, or the release fails.
pub fn set_down_guarded(
    ctx: &mut Ctx<'_>,
    t_release: &Isometry3<f64>,
    held_tcp: &[Point3<f64>],
) -> Result<Option<String>, String> {
    let check = crate::carry::CarryCheck::default();
    let scene = crate::carry::CarryScene {
        held_tcp,
        obstacles: &[],
    };
    let mut r = crate::carry::transfer_clear(ctx, t_release, &[], &scene, &check);
    if let Err(e) = &r
        && e.is_unreachable()
        && ctx.robot.motion.recovery.is_some()
    {
        let first = e.clone();
        r = ctx.after_park_holding(first, held_tcp, |ctx| {
            crate::carry::transfer_clear(ctx, t_release, &[], &scene, &check)
        });
    }
    let stopped = match r {
        Ok(_) => None,
        Err(e) if e.is_carry_stopped() => Some(e.to_string()),
        Err(e) => {
            drop_where_held(ctx)?;
            return Err(e.into());
        }
    };
    if trace_enabled()
        && let Some(why) = &stopped
    {
        eprintln!("[trace] guarded set-down stopped before the release pose: {why}");
    }
    let here = match stopped {
        None => *t_release,
        Some(_) => ctx.robot.rig.tcp_pose().map_err(|e| e.to_string())?,
    };
    release_and_back_off(ctx, &here)?;
    settle_traced(&mut ctx.world.site, "set down");
    Ok(stopped)
}

/// HEAP in a site: adds the kinematic gripper body (tag 1) with the arm parked gripper-down
/// at `park` (site frame), and returns the simulator side and the robot side. `seed` drives
/// the sensor noise, the slip draws and the grasp planner. The base stands at the site
/// origin ([`setup_heap_at`] with the identity).
///
/// # Errors
/// The park pose is unreachable or the gripper body cannot be added.
pub fn setup_heap(
    site: Site,
    park: &Point3<f64>,
    grasp_samples: usize,
    max_attempts: usize,
    seed: u64,
) -> Result<(World, Robot), SimError> {
    setup_heap_at(
        site,
        park,
        grasp_samples,
        max_attempts,
        seed,
        &Isometry3::identity(),
    )
}

/// [`setup_heap`] with the base at `t_world_base` in the site: the machine's true base and
/// the robot's belief ([`Robot::t_map_base`]) both start there (the robot's map frame is
/// the site's frame). `park` is in the site frame.
///
/// # Errors
/// The park pose is unreachable from that base or the gripper body cannot be added.
pub fn setup_heap_at(
    mut site: Site,
    park: &Point3<f64>,
    grasp_samples: usize,
    max_attempts: usize,
    seed: u64,
    t_world_base: &Isometry3<f64>,
) -> Result<(World, Robot), SimError> {
    let e = stage_err("setup");
    let gripper = Gripper::heap();
    let theta_open = gripper.params().max_opening_angle;
    let mut rig = HeapRig::heap()?;
    if *t_world_base != Isometry3::identity() {
        rig.set_base(*t_world_base);
    }
    let park = Isometry3::from_parts(Translation3::from(park.coords), down_rotation(0.0));
    rig.q = rig
        .ik(&park, None)
        .map_err(|x| e(format!("park pose unreachable: {x}")))?;
    let tcp0 = rig.tcp_pose()?;
    // the jaws start open; `Ctx::try_grasp` poses them where the closing stopped and
    // `World::release` opens them again
    let gripper_body = GripperBody::with_jaws(&mut site, 1, &gripper, theta_open, &tcp0)?;
    let world = World {
        site,
        gripper_body,
        slip: SlipParams {
            // the grasp planner's gripper knows HEAP's closing-torque limit (0 = unknown)
            max_closing_torque_nm: if gripper.params().max_closing_torque > 0.0 {
                gripper.params().max_closing_torque
            } else {
                SlipParams::default().max_closing_torque_nm
            },
            ..SlipParams::default()
        },
        carried: None,
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed),
        machine: rig.clone(),
    };
    let robot = Robot {
        rig,
        lidar: LidarModel::vlp16(),
        gripper,
        grasp_params: PlannerParams {
            num_samples: grasp_samples,
            seed,
            // grasp2jaw's default closing model is the coupled one-DoF model of HEAP's
            // mechanically linked jaws (§4.4), which `grasping::grasp_coupled` simulates
            ..PlannerParams::default()
        },
        motion: MotionParams {
            approach_height: 0.5,
            ..MotionParams::default()
        },
        map: Vec::new(),
        ground: Plane::new(Vector3::z(), Point3::origin()).map_err(|x| e(x.to_string()))?,
        icp: IcpAlign::default(),
        max_attempts,
        seed,
        scans: 0,
        pick_rules: PickRules::default(),
        pick_own_points: Vec::new(),
    };
    Ok((world, robot))
}

impl Robot {
    /// The mapping swing: the cabin turns a full circle in `step` increments, both cabin
    /// LiDARs sweep at every yaw, the self-filtered points are fused with the known HEAP
    /// pose, the points in the space the gripper swept are left out
    /// ([`Robot::without_swept_gripper`]) and the rest is thinned to a 4 cm voxel grid.
    /// Returns (map, raw point count before that filter, yaw count).
    ///
    /// # Errors
    /// A sensor or filter call failed.
    pub fn swing_map(
        &mut self,
        world: &mut World,
        step: f64,
    ) -> Result<(Vec<Point3<f64>>, usize, usize), SimError> {
        if !(step.is_finite() && step > 1e-3) {
            return Err(SimError::param(
                "swing step",
                format!("must be > 1e-3 rad, got {step}"),
            ));
        }
        let n_yaw = (std::f64::consts::TAU / step).round() as usize;
        let yaws: Vec<f64> = (0..n_yaw)
            .map(|k| -std::f64::consts::PI + k as f64 * step)
            .collect();
        let raw = self.swing(world, &yaws, None)?;
        let n_raw = raw.len();
        let raw = self.without_swept_gripper(world, &raw, &yaws)?;
        if trace_enabled() {
            eprintln!(
                "[trace] mapping swing: {} of {n_raw} points in the space the gripper swept left out",
                n_raw - raw.len()
            );
        }
        let (map, _) = pcseg::filters::voxel_grid(&raw, 0.04, 1)
            .map_err(|x| stage_err("mapping")(x.to_string()))?;
        Ok((map, n_raw, yaws.len()))
    }

    /// `pts` without the points inside the gripper boxes (+ [`SWEPT_GRIPPER_MARGIN`]) at the
    /// TCP of any of `yaws` (the other joints as they are): the space the gripper swept
    /// through during a swing held the gripper, so what a scan sees there is the gripper
    /// (a point just outside the scan's own gripper filter, session 17: 3 of 313 299 points
    /// of the wall mission's mapping swing, 2.8–3.0 m up). The joints are not changed.
    ///
    /// # Errors
    /// Forward kinematics failed.
    pub fn without_swept_gripper(
        &mut self,
        world: &World,
        pts: &[Point3<f64>],
        yaws: &[f64],
    ) -> Result<Vec<Point3<f64>>, SimError> {
        let q0 = self.rig.q.clone();
        let mut tcps = Vec::with_capacity(yaws.len());
        for &y in yaws {
            self.rig.set_yaw(y);
            match self.rig.tcp_pose() {
                Ok(t) => tcps.push(t),
                Err(x) => {
                    self.rig.q = q0;
                    return Err(stage_err("mapping")(x.to_string()));
                }
            }
        }
        self.rig.q = q0;
        // a bounding sphere of the boxes (TCP frame) picks the candidates cheaply
        let corners: Vec<Point3<f64>> =
            world.gripper_body.boxes.iter().flatten().copied().collect();
        let (lo, hi) = crate::sensors::corner_bounds(&corners);
        let centre = nalgebra::center(&lo, &hi);
        let radius = 0.5 * (hi - lo).norm() + SWEPT_GRIPPER_MARGIN;
        let boxes_at = |t: &Isometry3<f64>| {
            let boxes: Vec<_> = world.gripper_body.boxes.iter().map(|b| (*t, *b)).collect();
            crate::sensors::BoxSet::new(&boxes)
        };
        let all: Vec<_> = tcps.iter().map(boxes_at).collect();
        Ok(pts
            .iter()
            .filter(|p| {
                !tcps.iter().zip(&all).any(|(t, boxes)| {
                    (*p - t * centre).norm() < radius && boxes.contains(p, SWEPT_GRIPPER_MARGIN)
                })
            })
            .copied()
            .collect())
    }

    /// Registers the drone cloud (see [`register_external`]) and merges it into the map
    /// (4 cm voxel grid). With `robot` (the gripper body whose boxes the robot knows), the
    /// registered points on the robot are left out first ([`Robot::without_robot_points`]
    /// at the current joints, margin [`DRONE_SELF_MARGIN`]): the survey was flown while
    /// the machine stood at these joints. `None` merges every point (session 16). Returns a
    /// note on how it was registered and what was left out, or why it was not merged.
    ///
    /// # Errors
    /// Registration not accepted, or the filters failed (text).
    pub fn merge_external(
        &mut self,
        robot: Option<&GripperBody>,
        drone: &[Point3<f64>],
        p: &ExternalCloudParams,
        seed: u64,
    ) -> Result<String, String> {
        let (t, how) = register_external(self, drone, p, seed)?;
        let registered: Vec<Point3<f64>> = drone.iter().map(|q| t * q).collect();
        let (kept, removed) = match robot {
            Some(g) => {
                let (kept, n_machine, n_gripper) = self
                    .without_robot_points(g, &registered, DRONE_SELF_MARGIN)
                    .map_err(|x| x.to_string())?;
                let msg = format!(
                    "; left out {n_machine} points on the machine and {n_gripper} on the gripper"
                );
                (kept, msg)
            }
            None => (registered, String::new()),
        };
        if trace_enabled() {
            eprintln!(
                "[trace] external cloud: {} of {} registered points merged{removed}",
                kept.len(),
                drone.len()
            );
        }
        self.map.extend(kept);
        let (m, _) = pcseg::filters::voxel_grid(&self.map, 0.04, 1).map_err(|x| x.to_string())?;
        self.map = m;
        Ok(format!("external cloud: {how}{removed}"))
    }
}
