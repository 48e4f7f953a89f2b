//! Double-faced dry-stone wall planner (§7.2.3 of the dissertation): where the next
//! stone goes.
//!
//! # API
//!
//! - [`WallTarget`]: the goal — outer goal-face meshes + a top surface
//!   ([`WallTarget::from_goal_surfaces`]), or the straight battered wall of §7.3
//!   ([`WallTarget::double_faced`]).
//! - [`AsBuilt`]: what stands now — the terrain as an [`ElevationMap`] (e.g. from the
//!   mission's LiDAR map, [`ElevationMap::from_points`]) and the placed stones
//!   ([`PlacedWallStone`]: a [`WallStone`] and its pose).
//! - [`WallStone`]: an inventory stone (id, closed mesh in any frame, density), prepared
//!   once (cleaning, mass properties, convex hull, VSA faces and edges).
//! - [`WallConfig`]: one flat parameter set, `Default` from the dissertation where it
//!   gives values, validated.
//! - [`plan_next_stone`]`(&target, &as_built, &inventory, &cfg, &mut ports)` →
//!   [`WallPlan`]: status, chosen stone index, `t_world_stone` (pose of the stone's mesh
//!   frame in the world), `placement_direction` (unit, the direction the stone moves
//!   into its pose), cost terms, equilibrium margin and a report for every candidate
//!   with the reason it was kept or dropped.
//! - [`WallPorts`]: descriptor (FPFH) and ICP ports with built-in defaults
//!   ([`DefaultPorts`]).
//!
//! # Method
//!
//! 1. Ground = terrain ⊕ placed stones (their convex hulls rasterised, highest surface
//!    wins) as one elevation map with an owner per node.
//! 2. Rim path per goal face: for evenly spaced u along the face, the point where the
//!    ground meets the face. Keypoints: the face ends and every change of owner along the
//!    rim (between two stones, stone meets ground). Candidate rim points are those within
//!    `keypoint_radius` of a keypoint and no higher than `rim_height_band` above the
//!    lowest of them (the wall rises evenly, filled from the ends).
//! 3. Fit estimation: descriptors at stone edge midpoints and at rim points (the ideal
//!    fitting surface there: ground with flipped normals + the goal face above the
//!    rim), k nearest stone edges per rim point; for each match both edge orientations
//!    and both adjacent faces as the outer face: the outer face normal is turned onto the
//!    goal-face normal and the edge onto the rim tangent.
//! 4. Geometric fit (the built-in refinement): the stone is pushed out to touch the goal
//!    face, kept inside the wall's ends, and dropped onto the ground map; shifts along
//!    the rim are tried and the best kept. Then [`WallPorts::align`] may refine it.
//!    Two orientation rules per match: the dissertation's (outer face onto the goal
//!    face, edge onto the rim) and a resting one (bottom face straight down, edge onto
//!    the rim's horizontal tangent).
//!    Beyond the dissertation, two more generators ([`CandidateRoute`]): *resting* (each
//!    stone on its largest stable hull facets, a large face outward, at the lowest rim
//!    points) and *valley* ("one over two": each resting orientation slid along the rim,
//!    at the goal face and `valley_inset` behind it, to the local minima of its resting
//!    CoM height on the ground map — the hollows between the stones below).
//! 5. Heuristics: inside the target (faces, ends, top), d/h > 0.5 (eq. 7.1), the CoM
//!    over the polygon of hull vertices touching the ground map (beyond the
//!    dissertation: a cheap static pre-check), inward, not too steep top (eq. 7.2).
//!    A fit that fails only the support check is rested on the ground map (beyond the
//!    dissertation: quasi-static tipping about its support until the CoM is over the
//!    support polygon, at most `max_rest_angle`), pushed back to the goal face and
//!    checked again. Geometry uses a light hull (support vertices of 160 directions,
//!    a few mm inside the convex hull); physics uses the full hull.
//! 6. Cost: gap volume under the stone and between its outer face and the goal face
//!    (per unit stone volume), the share of its face projection farther than 10 cm from
//!    the goal face, the rim height, and optionally the rotation from the stone's
//!    current orientation.
//! 7. The best `max_physics_candidates` are settled in rapier with their neighbours;
//!    those that do not come to rest, move too far or push neighbours (beyond how far
//!    they move when the as-built wall settles alone) are dropped; the
//!    rest get a limit-analysis equilibrium margin (friction cones, Clarabel) that must
//!    be ≥ `min_margin` and adds a cost below `margin_target`.
//!    When nothing survives, the next untried rim points are planned with the height
//!    band doubled (up to `band_widenings` times). If the geometric survivors leave room
//!    in the pre-screen, the lowest fits that failed only the ground-map support check
//!    are simulated too (`physics_support`): rapier's contacts see side contacts with
//!    neighbours that the elevation map cannot.
//! 8. Whole-wall check (`verify_candidates`): the cheapest survivors are settled with
//!    every placed stone dynamic; one that moves any stone more than the wall moves on
//!    its own, or leaves a stone creeping, is dropped (`CandidateOutcome::WallMoved`).
//!    The survivors then get the long check (`final_check_time`, 5 s, against the wall
//!    alone over 5 s); the first that passes is chosen. Physics simulates each stone as
//!    its convex hull with nearly coplanar facets snapped to planes
//!    ([`WallStone::with_physics_shape`]), so a flat face rests on its whole polygon.
//!    [`WallPlan::stone_stages`] says how far each stone's candidates got.
//! 9. The cheapest survivor wins; its placement direction is the least occluded of a
//!    fan of approach directions (ray marching against the ground map).
//!
//! ```
//! use drystone_planner::mesh::StoneMesh;
//! use drystone_planner::wall::{
//!     plan_next_stone, AsBuilt, DefaultPorts, ElevationMap, WallConfig, WallPlanStatus,
//!     WallStone, WallTarget,
//! };
//! use nalgebra::{Isometry3, Vector3};
//! let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
//! let terrain = ElevationMap::flat(-1.0, -2.0, 3.0, 2.0, 0.1, 0.0).unwrap();
//! let as_built = AsBuilt { terrain, placed: vec![] };
//! let stones = vec![
//!     WallStone::new("a", &StoneMesh::cuboid(Vector3::new(0.5, 0.4, 0.3)), 2700.0).unwrap(),
//! ];
//! let cfg = WallConfig { max_physics_candidates: 2, ..WallConfig::default() };
//! let plan = plan_next_stone(&target, &as_built, &stones, &cfg, &mut DefaultPorts).unwrap();
//! assert_eq!(plan.status, WallPlanStatus::Planned);
//! assert_eq!(plan.stone, Some(0));
//! // the box rests on the terrain
//! let z = plan.t_world_stone.translation.vector.z;
//! assert!(z > 0.1 && z < 0.3, "{z}");
//! ```

mod contacts;
mod diagnose;
mod eval;
mod maps;
mod planner;
mod ports;
mod target;
mod world;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

pub use diagnose::{FailureStage, FitSupport, StoneStage, stage_counts};
pub use eval::{
    FaceDeviation, WallSettle, assembly_of, face_deviation, settle_wall, settle_wall_tilted,
    wall_equilibrium,
};
pub use maps::ElevationMap;
pub use planner::{plan_next_stone, rim_path, terrain_roughness};
pub use ports::{AlignJob, AlignResult, DefaultPorts, SPFH_LEN, WallPorts, spfh};
pub use target::{GoalFace, SurfaceMesh, WallTarget};

use crate::error::{PlannerError, Result};
use crate::faces::{FaceConfig, FacePartition, partition_faces};
use crate::mesh::{MassProperties, StoneMesh};
use crate::physics::PhysStone;

/// Parameters of the wall planner. `Default` uses the dissertation's values where it
/// gives them (k ≈ 10, d/h > 0.5, e_z·n_top > 0.7, 10 cm face tolerance) and documented
/// engineering choices elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallConfig {
    /// Node spacing of the ground elevation map (m).
    pub ground_cell: f64,
    /// Margin of the ground map around the target's plan extent (m).
    pub ground_margin: f64,
    /// Spacing of the rim samples along each face (m).
    pub rim_spacing: f64,
    /// How far inside the face the ground under the rim is read (m).
    pub rim_inset: f64,
    /// Rim points farther than this (along the face) from every keypoint are dropped (m).
    pub keypoint_radius: f64,
    /// Rim points higher than the lowest candidate rim point plus this are dropped (m).
    pub rim_height_band: f64,
    /// When no candidate survives, the planner tries the next rim points (not tried
    /// yet) with the height band doubled, up to this many times.
    pub band_widenings: usize,
    /// Maximum rim points per face kept for matching (lowest first).
    pub max_rim_points_per_face: usize,
    /// VSA normal deviation for the stone faces (rad).
    pub face_deviation: f64,
    /// Smallest VSA face usable as the outer face or as the bottom face (m²).
    pub min_face_area: f64,
    /// Descriptor neighbourhood radius (m).
    pub descriptor_radius: f64,
    /// k nearest stone edges per rim point (0 = all edges, no descriptor pruning).
    pub knn_k: usize,
    /// The other face of the matched edge must point down at least this much
    /// (−n·e_z ≥ value) to be a bottom face.
    pub min_bottom_down: f64,
    /// Add resting candidates: every stone on each of its `max_rest_faces` largest
    /// statically stable hull facets, each large face turned outward, at every selected
    /// rim point (beyond the dissertation's descriptor matches).
    pub rest_candidates: bool,
    /// Stable hull facets tried per stone for the resting candidates.
    pub max_rest_faces: usize,
    /// Resting orientations of a stone closer than this are merged (rad).
    pub rest_dedupe_angle: f64,
    /// Lowest selected rim points per face used for the resting candidates.
    pub rest_rim_points: usize,
    /// Valley candidates (beyond the dissertation; "one over two"): each resting
    /// orientation is slid along the rim over the ground map and placed at the local
    /// minima of its resting centre-of-mass height, i.e. in the hollows between the
    /// stones below, instead of only at rim points.
    pub valley_candidates: bool,
    /// Step of the slide along the rim (m); each minimum is refined to a quarter of it.
    pub valley_step: f64,
    /// The slide covers this far (along the face) on either side of every selected rim
    /// point (m).
    pub valley_reach: f64,
    /// Lowest local minima kept per (stone, orientation, face, inset).
    pub valley_minima: usize,
    /// Step between the insets from the goal face tried besides 0 (m; the stone is
    /// moved this far into the wall, across the rim, per level, see
    /// `valley_inset_steps`); 0 = none.
    pub valley_inset: f64,
    /// Number of inset levels behind the goal face: `valley_inset`, 2 × `valley_inset`,
    /// … (the slide then covers a grid across the wall, not only along its face).
    pub valley_inset_steps: usize,
    /// Grid spacing of the gap-volume and face-distance rasters (m).
    pub score_cell: f64,
    /// Shifts tried along the rim tangent during the geometric fit (m, ± this, in
    /// `fit_shift_steps` steps each side).
    pub fit_shift: f64,
    /// Number of shift steps on each side (0 = no shifting).
    pub fit_shift_steps: usize,
    /// The outermost point of the stone is placed this far outside the goal face (m).
    pub face_offset: f64,
    /// Largest allowed protrusion beyond any goal face, wall end or the top (m).
    pub face_tolerance: f64,
    /// Hull vertices within this height above the ground map count as touching (m).
    pub support_tolerance: f64,
    /// The CoM must project this far inside the polygon of touching vertices (m; may be
    /// negative to allow a little overhang).
    pub support_margin: f64,
    /// Rest unsupported fits on the ground map (quasi-static tipping, beyond the
    /// dissertation) instead of only rejecting them.
    pub rest_unsupported: bool,
    /// Also rest the unsupported fits of the resting route (stable facet at a rim
    /// point); when false, and valley candidates are on, those fits are only kept if
    /// supported as fitted (the valley route covers their hollows far more cheaply).
    pub rest_resting_route: bool,
    /// Largest rotation of the resting step (rad); beyond it the fit is dropped.
    pub max_rest_angle: f64,
    /// Eq. 7.1: minimum d/h between the rim point and the centroid.
    pub min_d_over_h: f64,
    /// Eq. 7.2: minimum e_z · n_top.
    pub min_top_up: f64,
    /// Eq. 7.2: minimum e_y · n_top (0 in the dissertation).
    pub min_top_inward: f64,
    /// Face-distance tolerance used in the "farther than" cost term (m; §7.3: 10 cm).
    pub face_accuracy: f64,
    /// Weight of the gap volume under the stone per stone volume.
    pub w_gap_under: f64,
    /// Weight of the gap volume between outer face and goal face per stone volume.
    pub w_gap_face: f64,
    /// Weight of the share of the face projection farther than `face_accuracy`.
    pub w_face_miss: f64,
    /// Weight of the rim height above the lowest candidate rim point (per m).
    pub w_height: f64,
    /// Weight of the rotation angle from the stone's current orientation (per rad);
    /// 0 disables (the dissertation has no such term; outlook §8.4).
    pub w_rotation: f64,
    /// Weight of the tilt of the stone's vertical from its current orientation (per rad;
    /// session 21, 0 = off): `WallCostTerms::tilt_rad`, the angle between the world
    /// vertical and the stone's current vertical carried to the planned orientation.
    /// Unlike `w_rotation` it charges no yaw (a yaw costs a grasp nothing; a tilt forces
    /// a tilted grasp at pick or at place).
    pub w_tilt: f64,
    /// Largest tilt of the stone's vertical (rad; session 21): fitted poses tilted more
    /// from the stone's current orientation are dropped before physics
    /// (`CandidateOutcome::Tilted`, counted in `WallPlanStats::tilted`). Default π (off:
    /// no tilt exceeds it); no effect on stones without a current orientation.
    pub max_tilt: f64,
    /// Weight of the size term `1 − V / V_max` (V_max = the largest stone of the
    /// inventory passed to the call): the largest stones go into the lowest courses,
    /// as a waller builds (beyond the dissertation, session 6; 0 = off).
    pub w_size: f64,
    /// Weight of the margin shortfall below `margin_target`.
    pub w_margin: f64,
    /// Equilibrium margin (lateral load factor) below which a cost is added.
    pub margin_target: f64,
    /// Smallest accepted equilibrium margin (reject below).
    pub min_margin: f64,
    /// Run the equilibrium check on settled candidates.
    pub use_equilibrium: bool,
    /// Number of cheapest candidates simulated in rapier.
    pub max_physics_candidates: usize,
    /// Cheapest distinct candidates pre-screened by a short simulation (0 = off).
    pub prescreen_candidates: usize,
    /// ICP refinement through [`WallPorts::align_batch`] for at most this many geometric
    /// survivors, the cheapest first (0 = every survivor, the behaviour until session 33).
    /// Session 33: on a seed-5 mission request (1120 survivors) 32 refinements converged
    /// and 3 lowered a cost (at cost ranks 506–982), while the refinements were most of
    /// the call's time; the physics screens take the 64 cheapest. No effect with ports
    /// that do not align.
    pub align_candidates: usize,
    /// Simulated time of the pre-screen (s): candidates moving or rotating more than
    /// `max_settle_move` / `max_settle_rotation` within it are dropped.
    pub prescreen_time: f64,
    /// Physics rounds: when none of a batch of `max_physics_candidates` is feasible,
    /// the next batch is simulated, up to this many batches.
    pub max_physics_rounds: usize,
    /// Settling time per candidate (s).
    pub settle_time: f64,
    /// Physics time step (s).
    pub dt: f64,
    /// Coulomb friction between stones and with the terrain.
    pub friction: f64,
    /// Largest accepted displacement of the candidate while settling (m).
    pub max_settle_move: f64,
    /// Largest accepted rotation of the candidate while settling (rad).
    pub max_settle_rotation: f64,
    /// Largest accepted displacement of a neighbour while the candidate settles (m).
    pub max_neighbour_move: f64,
    /// Speed below which the candidate counts as at rest at the end (m/s).
    pub rest_speed: f64,
    /// Contact gap kept for the equilibrium check (m).
    pub contact_gap: f64,
    /// When fewer geometric survivors than `prescreen_candidates` exist, fill the
    /// pre-screen with the lowest fits that failed only the ground-map support check,
    /// and let physics (the real contact set, side contacts with neighbours included)
    /// and the equilibrium check judge them (beyond the dissertation).
    pub physics_support: bool,
    /// Whole-wall check (beyond the dissertation): the cheapest feasible candidates,
    /// at most this many, are settled for `settle_time` with every placed stone dynamic;
    /// the first that moves no stone (itself included) more than `max_neighbour_move`
    /// beyond the wall's own settling, and leaves no stone creeping faster than `max_wall_creep`
    /// beyond it, wins (0 = off: the cheapest feasible wins).
    pub verify_candidates: usize,
    /// Largest accepted extra speed of any stone over the last quarter of the
    /// whole-wall check (m/s; 0.004 = 2 cm in 5 s).
    pub max_wall_creep: f64,
    /// Return the settled pose (true) or the fitted pose (false).
    pub return_settled_pose: bool,
    /// Length of the long whole-wall check of the candidate about to be chosen (s;
    /// 0 = off): the wall with the candidate is settled this long (every stone dynamic)
    /// and compared with the wall alone over the same time; slow collapses that start
    /// after the `settle_time` checks show up here.
    pub final_check_time: f64,
    /// Largest displacement of any stone in the long check beyond the wall's own (m);
    /// the candidate's own displacement counts in full.
    pub max_final_move: f64,
    /// Feasible candidates (cheapest first) that may go through the long check before
    /// the call gives up.
    pub final_check_candidates: usize,
    /// Absolute long check (session 11): the long check judges every stone's own
    /// displacement against `max_final_move` and its mean speed over the last quarter
    /// of `final_check_time` against `max_final_creep`, with no credit for how far the
    /// wall alone moves (the baseline). The wall with the candidate is first settled
    /// for `settle_time`, then put at rest where it is in a fresh rapier world and run
    /// for `final_check_time` with sleeping disabled (rapier puts a slowly creeping
    /// stone to sleep, which stops it); displacements count from the first start. A
    /// stone that already creeps in the as-built wall then fails every candidate
    /// instead of being subtracted away. Default on (session 11; off = session 10's
    /// check against the wall alone).
    pub final_check_absolute: bool,
    /// Largest late speed of any stone in the absolute long check (m/s; 0.0005 =
    /// 2.5 mm in 5 s).
    pub max_final_creep: f64,
    /// Face-quad contacts in every wall rapier world (candidate settling, pre-screen,
    /// whole-wall checks, evaluation): support faces of the planar hulls are the
    /// largest-area 4-corner quads of the face polygon
    /// ([`crate::tower::contact::FaceQuadDispatcher`]) instead of parry's first four
    /// corners (beyond the dissertation; session 6).
    pub face_quads: bool,
    /// Equilibrium contacts from the faces of the physics shapes (face polygons clipped
    /// against each other, corners on faces, terrain under the stone; see
    /// `wall::contacts`) instead of rapier's one manifold per pair (beyond the
    /// dissertation; session 6).
    pub polygon_contacts: bool,
    /// When no simulated candidate is feasible, the cheapest this many that slid or
    /// rolled are simulated on for `roll_time`, and those that come to rest inside the
    /// target are judged again from their rest pose (`CandidateRoute::Rolled`; 0 = off;
    /// beyond the dissertation, session 6).
    pub roll_candidates: usize,
    /// Simulated time of the roll (s).
    pub roll_time: f64,
    /// Damping (1/s, linear and angular) of the candidate body while the rolled
    /// candidates run on for `roll_time` (session 24; 0 = undamped = sessions 6–23): a
    /// damped stone that tips or slides off its fit comes to rest in the nearest
    /// pocket instead of tumbling off the wall, as a stone lowered and released
    /// slowly would. Damping changes no static equilibrium, and each rest pose found
    /// is settled again undamped with every check. Default 0 = off.
    pub roll_damping: f64,
    /// Seat candidates (session 6, beyond the dissertation; `CandidateRoute::Seat`): each
    /// stone's stable facets set onto the exposed near-horizontal top facets of the
    /// placed stones' physics shapes, and onto the midpoints of pairs of them.
    pub seat_candidates: bool,
    /// Largest tilt of a seat facet from horizontal (rad).
    pub seat_tilt: f64,
    /// Smallest seat facet area (m²).
    pub seat_min_area: f64,
    /// Two facets of different stones closer than this form a pair seat (m).
    pub seat_pair_distance: f64,
    /// Lowest seats kept per call.
    pub seat_max: usize,
    /// Yaw angles sampled per seat and stone facet.
    pub seat_yaws: usize,
    /// Course rule (session 7, beyond the dissertation; the way wallers build, course by
    /// course): the course level is the lowest point of the *fillable* rim profile over
    /// the whole length of every goal face (each rim height replaced by the highest rim
    /// height within ± `course_window` / 2 along its face, so a hole narrower than a
    /// stone does not hold the course down); only rim points whose fillable height is
    /// within `course_band` of it are selected (spread ≥ 2 rim spacings apart), and a
    /// candidate whose lowest point lies more than `course_band` above the course level
    /// is dropped (`CandidateOutcome::AboveCourse`); the height cost term then measures
    /// the stone's lowest point above the course level. The band widenings (see
    /// `band_widenings`) double `course_band` too. Default **off**: measured in session 7
    /// it placed fewer stones than without it (see the README, Status).
    pub course_rule: bool,
    /// Height band of the course rule above the course level (m).
    pub course_band: f64,
    /// Window of the fillable rim profile along the face (m).
    pub course_window: f64,
    /// Weight of the course size term (session 7; "big stones go low"): the remaining
    /// inventory ranked by volume, largest first; the stones whose larger neighbours in
    /// the ranking hold less than the course's share φ of the inventory volume (φ = target
    /// volume in the slab from the course level up one typical stone height ÷ target
    /// volume above the course level) cost nothing, smaller ones up to this weight,
    /// linearly in their volume rank beyond φ. Needs `course_rule`; 0 = off.
    pub w_course_size: f64,
    /// Where the course rule reads the course level (session 8): `true` = on the ground
    /// map over the whole wall section (median ground height of the section nodes in
    /// windows `course_section_window` long along the wall; level = the lowest incomplete
    /// window; a candidate is dropped when the median ground height under its footprint
    /// lies more than `course_band` above the level, and its height cost is that height
    /// above the level); `false` = session 7's rim profile. Only used with `course_rule`.
    pub course_section: bool,
    /// Window length along the wall of the section course profile (m; one stone).
    pub course_section_window: f64,
    /// Percentile (in [0, 1)) of the incomplete windows' heights that is the section
    /// course level (session 9): 0 = the lowest window (session 8's rule, the default);
    /// e.g. 0.2 = the height below which a fifth of the incomplete windows lie, so a
    /// hole one window wide that no stone can fill does not hold the level down. Lower
    /// spots stay fillable (the band only bounds how far above the level a stone sits).
    pub course_section_percentile: f64,
    /// Hearting candidates (session 8, beyond the dissertation; `CandidateRoute::Hearting`):
    /// stones that touch neither goal face, set into the interior gaps of the section
    /// whose face strips stand at least `hearting_min_depth` above them, scored without
    /// the face terms but with the constant `hearting_cost`.
    pub hearting_candidates: bool,
    /// Most hearting points per call (lowest first).
    pub hearting_points: usize,
    /// A ground node is interior when it lies at least this far inside every goal face (m).
    pub hearting_clearance: f64,
    /// Both face strips must stand at least this much above a hearting point (m).
    pub hearting_min_depth: f64,
    /// Cost of a hearting candidate in place of the face terms (gap and miss share).
    pub hearting_cost: f64,
    /// Hearting as the last resort (session 8): when every band widening found no
    /// solution, one more pass over all rim points at the widest band with the hearting
    /// candidates added (whatever `hearting_candidates` says). Default off.
    pub hearting_fallback: bool,
    /// Largest share of hearting candidates in any prefix of the cost-ranked list that
    /// feeds the physics pre-screen and the physics batches (session 9): when the next
    /// cheapest candidate is a hearting one and taking it would lift the hearting share
    /// above this, the next face candidate goes first (while any is left). 1 = no bound
    /// (session 8's behaviour, the default).
    pub hearting_share: f64,
    /// "Big stones first" (session 9; dry-stone practice puts the largest stones in the
    /// foundation courses): while the lowest rim point of the call lies less than
    /// `big_first_height` above the bottom of the goal faces, a first pass considers only
    /// the stones whose volume is at least this quantile (in [0, 1)) of the volumes of
    /// the stones passed to the call; if it finds no solution, the call continues with
    /// every stone as without the rule. 0 = off (the default).
    pub big_first_quantile: f64,
    /// Height above the bottom of the goal faces below which `big_first_quantile` applies (m).
    pub big_first_height: f64,
    /// Stones on edge (session 10, beyond the dissertation; the way wallers set long
    /// stones in the narrow upper courses): for every stone whose middle principal extent
    /// (its width lying flat) is at least `edge_width_ratio` of the target's width at the
    /// top, extra resting orientations with a stable facet near the middle principal axis
    /// down and a large face near the smallest principal axis outward (long axis along
    /// the wall, thinnest extent across it), fitted by the resting, valley and gap routes
    /// with every usual check; a fit is kept only where the stone lying flat would be too
    /// wide (flat width ≥ `edge_width_ratio` × the target width at the fit's lowest point
    /// plus the stone's thickness). Default off.
    pub edge_candidates: bool,
    /// Flat width ÷ target width from which a stone also gets its on-edge orientations.
    pub edge_width_ratio: f64,
    /// Gap bedding (session 10, beyond the dissertation; `CandidateRoute::Gap`): where the
    /// rim passes from one placed stone to another (with at most `gap_max_width` of lower
    /// ground between them), within `valley_reach` along the face of a selected rim
    /// point, at any height, every resting orientation long enough to bear `gap_bearing`
    /// on each side is set with its centre of mass over the middle of the gap, pushed to
    /// the goal face and dropped onto the ground map, so its base spans both neighbours.
    /// Default off.
    pub gap_candidates: bool,
    /// Widest gap of lower ground between the two neighbours that is bridged (m).
    pub gap_max_width: f64,
    /// Least length of the stone along the face beyond the gap on each side (m).
    pub gap_bearing: f64,
    /// Narrow-hole skipping (session 11): a rim point is not selected when on both
    /// sides, within this distance along its face, the rim rises more than
    /// `hole_skip_depth` above it (or the face ends): a hole (often the sliver under the
    /// battered face at the foot of a stone) that no stone fits. Unless that leaves no
    /// rim point. 0 = off (the default).
    pub hole_skip_width: f64,
    /// Least rise of the rim on both sides of a skipped hole (m).
    pub hole_skip_depth: f64,
    /// Across the wall (session 11, with `hole_skip_width` > 0): a rim point is also
    /// skipped when the ground rises more than `hole_skip_depth` above it within this
    /// distance inward of its inset: the sliver between a stone standing back from the
    /// battered face and the face (m; 0 = no across test).
    pub hole_skip_across: f64,
    /// Settle the given as-built wall once before the checks (session 12, for a wall
    /// whose poses are measured, e.g. the wall mission's: a stone a few millimetres
    /// above its support or slightly penetrating a neighbour): the placed stones (all
    /// dynamic, the terrain fixed) are simulated for `settle_time` and the call plans on
    /// the settled poses (ground map, rim, the wall-alone baseline, every candidate's
    /// settling and whole-wall checks start from them). How far the wall moved is
    /// reported in `WallPlanStats::as_built_settle` and, without a solution, in the
    /// reason. Default off.
    pub settle_as_built: bool,
    /// Diagnosis of the ground-map support test (session 12; changes no decision): per
    /// rim band, up to this many fits that the test rejected (spread evenly over the
    /// list of such fits) are judged by the later stages anyway — top normal / course,
    /// candidate settle, whole-wall and long check — and counted in
    /// `WallPlanStats::support_probe`. 0 = off (the default).
    pub support_probe: usize,
    /// Bottom-surface support (session 12): a fit whose hull vertices fail the
    /// ground-map support test is accepted when its whole lowest surface, rasterised on
    /// the ground map's grid, touches the ground (within `support_tolerance`) over a
    /// polygon that holds the CoM `support_margin` inside (a flat bottom resting on a
    /// neighbour's ridge touches it between its vertices). Default off.
    pub bottom_support: bool,
    /// Rounds of whole-wall checks (session 12): when none of the cheapest
    /// `verify_candidates` feasible candidates passes both the whole-wall and the long
    /// check (the long check runs on at most `final_check_candidates` of those that pass
    /// the first), the next `verify_candidates` feasible ones in cost order go through
    /// both checks, up to this many rounds. 1 = session 11's behaviour (the default).
    pub wall_check_rounds: usize,
    /// Whole-wall check budget per rim band (session 17; 0 = off, the default): the
    /// rounds of whole-wall checks (see `wall_check_rounds`) go on over the feasible
    /// candidates in cost order until this many went through the short whole-wall check
    /// in the band (or the list ends), whatever `wall_check_rounds` says. With the
    /// rounds alone a band whose cheapest candidate passes the short check but fails the
    /// long one checks only that one.
    pub wall_check_budget: usize,
    /// Least number of feasible candidates the physics rounds collect before they stop
    /// (session 13): the rounds of `max_physics_candidates` settles go on until this
    /// many came to rest feasibly or `max_physics_rounds` is reached. 1 = stop at the
    /// first round with a feasible candidate (the behaviour before session 13, the
    /// default).
    pub min_feasible: usize,
    /// Rescue pass (session 13): when every pass of a call (the base band, its
    /// widenings, the hearting fallback) found nothing, one more pass over every rim
    /// point (already-tried ones included) at the widest band, with the search budgets
    /// multiplied by this factor: `max_rim_points_per_face`, `rest_rim_points`,
    /// `prescreen_candidates`, `max_physics_rounds`, `roll_candidates`,
    /// `final_check_candidates`; `wall_check_rounds` becomes the factor + 1 and
    /// `min_feasible` `verify_candidates` × `wall_check_rounds`, so the physics rounds
    /// go on past the first feasible candidate. The physics thresholds are unchanged.
    /// 0 = off (the default).
    pub rescue_budget: usize,
    /// Start every candidate settle at contact (session 13): before it is simulated the
    /// candidate is lifted 0.1 m and cast straight down onto the neighbours and the
    /// terrain (parry shape cast on the physics shapes), so it starts neither
    /// penetrating a neighbour (the ground map is a 5 cm grid over the hull vertices and
    /// can miss a neighbour's ridge) nor hanging above its support (dropped with speed).
    /// Kept at the fitted pose if it overlaps something even when lifted or nothing is
    /// within 5 cm below. Default off.
    pub contact_start: bool,
    /// Whole-wall checks from the candidate's settled state (session 13): the short and
    /// the long whole-wall check start the placed stones that were dynamic in the
    /// candidate's settle at the poses that settle left them in (with
    /// `return_settled_pose`, the candidate starts from its settled pose; without this
    /// its neighbours start from their as-built poses, so the two can overlap by up to
    /// the neighbour's move in the settle). Moves are measured from those start poses.
    /// Default **on** since session 13 (dev seeds 4/5/6 of `plan_wall`: 28/31/26
    /// placed, 22/29/28 without it).
    pub wall_check_from_settled: bool,
    /// Whole-wall checks for the first stone too (session 14): with no stone placed yet
    /// the cheapest feasible candidates still go through the short and the long
    /// whole-wall check (the candidate alone on the terrain, from its settled pose), so
    /// a first stone still sliding at up to `rest_speed` when its settle ends is not
    /// chosen. Off: the cheapest feasible candidate is the first stone unchecked
    /// (session 13 and before).
    pub wall_check_first: bool,
    /// Rapier's contact clustering in the wall's physics worlds (session 14): on, the
    /// manifolds of the terrain's triangles under a stone are merged into one cluster of
    /// at most 4 points per contact plane (rapier's default). On a rough terrain map
    /// (a triangle mesh) that leaves a stone at rest in its settle creeping at about
    /// 1 mm/s in every later run (dev dump b5, true meshes on the site's terrain: the
    /// first stone moves 2.7 / 2.3 / 2.5 mm in three 2 s runs, 1.7 / 0.0 / 0.0 mm
    /// without clustering), over `max_final_creep`, so the long check refuses every
    /// candidate. Off by default since session 14; a flat or planar terrain (a slab)
    /// and the stones (convex) are not affected: rapier 0.36 clusters only the pairs with
    /// more than one manifold (a convex shape against a triangle mesh), and every other
    /// pair of the wall's worlds has one, so stone-on-stone contacts are never clustered
    /// (session 15: flat `plan_wall --seed 4` bit-identical with it on and off).
    pub terrain_contact_clustering: bool,
    /// The candidate settle's regional terrain collider as in session 13 where the
    /// region is planar (session 16, the flat-drop bisection): nodes every
    /// `max(cell, 5 cm)` from the region's corner with bilinearly interpolated heights,
    /// i.e. a slab centred on the region, instead of the block of the map's own nodes
    /// (session 14; the same plane as a slab with another centre and size). A region
    /// that is not planar is the block of the map's own nodes either way (a resample
    /// there is off the whole map's triangles). **On** by default since session 16
    /// (flat `plan_wall` dev seeds 4 / 5 / 6 / 7: 28 / 31 / 26 / 23 placed, off 22 / 17 /
    /// 28 / 20; measured once on seeds 1 / 2 / 3: 25 / 22 / 24, off 28 / 25 / 23).
    pub resampled_region_collider: bool,
    /// Credit for the wall's own motion in the absolute long check (session 16): a
    /// candidate the absolute check refuses because a placed stone moved or crept is run
    /// against the wall alone in the same check (once per call); a placed stone that
    /// alone moves more than `max_final_move` (creeps faster than `max_final_creep`)
    /// may then move up to `max_neighbour_move` more (creep up to `max_final_creep`
    /// faster) than alone. The candidate itself is judged absolutely. Off by default.
    pub final_check_credit: bool,
    /// Rapier's contact recycling in the whole-wall checks only (session 16; m, 0 =
    /// off): a contact pair whose relative pose drifted less than this since its last
    /// full narrow-phase update keeps its contact points instead of being recomputed.
    /// These runs read back poses only, not contacts; on a rough map (a triangle mesh)
    /// the narrow phase against every terrain triangle is most of their cost. The
    /// candidate settle, whose contacts feed the equilibrium check, is not affected.
    /// Off by default.
    pub wall_check_recycling: f64,
    /// Longer settle for a candidate still moving at the end of its settle (session 16;
    /// s, 0 = off): a candidate settle (not the pre-screen or the roll) that ends within
    /// `max_settle_move` and `max_settle_rotation` but with its speed over the last
    /// quarter above `max_wall_creep` (though perhaps below `rest_speed`) runs this
    /// much longer, and is judged on the pose and the speed (last quarter of the
    /// extension) where it then is. A stone still sliding at up to `rest_speed` counted
    /// as at rest and then moved in the whole-wall check that starts from its settled
    /// pose. Off by default.
    pub settle_extend: f64,
    /// Weight of the course-aware stone order (session 14; "heavy stones low, light ones
    /// high"): a candidate costs `w_course_mass · ((1 − μ)(1 − ζ) + μ ζ)` more, with μ
    /// the stone's mass rank among the stones passed to the call (0 the lightest, 1 the
    /// heaviest; 1 when only one stone is left) and ζ the height of its rim point above
    /// the bottom of the goal faces ÷ the faces' height, clamped to [0, 1]. At ζ = ½ the
    /// term is ½ for every stone. Independent of `course_rule`. 0 = off (the default).
    pub w_course_mass: f64,
    /// Weight of the course-aware reserve (session 27; a fraction in [0, 1), 0 = off, the
    /// default): a stone whose flat width (its middle principal extent: long axis along
    /// the wall, shortest vertical) is wider than the goal faces are apart above some
    /// height z_d (its deadline; the faces' depth is read at the middle of the first face)
    /// is a reserve stone, and each of its candidates costs `1 − w_reserve · (1 − r)`
    /// times its total, with r = (z_d − z) / (z_top − z) clamped to [0, 1], z the
    /// candidate's centre-of-mass height and z_top the top of the goal faces: the share of
    /// the height still left above the candidate in which the stone can still lie flat.
    /// A stone that fits flat under the top is never a reserve stone; the discount grows as
    /// the build nears a reserve stone's deadline. Why: the heavy (wide) stones cost about
    /// twice the chosen ones in the low courses (mostly the face-miss share of their larger
    /// rounded faces), are never simulated there, and are what is left when the narrow top
    /// can no longer take them.
    pub w_reserve: f64,
    /// Face-miss share without the open top edge (session 27; default false = off): the
    /// face-miss share a candidate is charged (`w_face_miss`) leaves out the nodes of its
    /// face projection that are set back by more than `face_accuracy` above the highest
    /// node of their column that is within `face_accuracy` (or protrudes), i.e.
    /// `face_miss_fraction − face_open_top_fraction` of [`WallCostTerms`]. That edge lies
    /// above the rim the stone leaves, so the built-face measure does not count it until
    /// the next course, whose stones can cover it. Why: a larger rounded stone has a
    /// larger share of its projection set back at its rounded top, and pays for it in
    /// every low course.
    pub face_miss_open_top: bool,
    /// Face-miss share at a size-scaled tolerance (session 27; default false = off): a
    /// stone larger than the median of the stones passed to the call has its face-miss
    /// share (and its set-back and open-top shares) measured at `face_accuracy ·
    /// (V ÷ V_median)^⅓` instead of `face_accuracy`. Why: on a rounded face the share
    /// within a fixed tolerance falls as the stone grows (a sphere of radius R touching the
    /// goal face is within `a` of it over a disc of radius √(2Ra − a²), a share ≈ 2a/R), so
    /// at a fixed 10 cm the term charges size as well as shape.
    pub face_miss_scaled: bool,
    /// Placement check (session 14): with `wall_check_from_settled`, a candidate that
    /// passed the long whole-wall check also goes through it with its neighbours at
    /// their as-built poses (as a placement at the returned settled pose starts them)
    /// and is refused (`CandidateOutcome::WallMoved`) if that run exceeds
    /// `max_final_move` / `max_final_creep` (`max_wall_creep` without
    /// `final_check_absolute`). Default off. Session 15, flat `plan_wall --stones 40
    /// --final 5`: dev seeds 4 / 5 / 6 / 7 23 / 26 / 28 / 23 placed with it, 22 / 17 / 28 /
    /// 20 without; measurement seeds 1 / 2 / 3 25 / 25 / 23 with, 28 / 25 / 23 without. It
    /// also refuses every candidate next to a stone whose given pose is off its support
    /// by more than `max_final_move` (a measured as-built pose; test
    /// `settling_the_as_built_wall_first_forgives_a_stone_given_above_its_support`).
    pub placement_check: bool,
    /// Support-first physics order (session 19; m, 0 = off): the geometric survivors
    /// whose CoM projects at least this far inside the polygon of their light-hull
    /// vertices touching the ground map (`FitSupport::com_inside_m` at the fitted pose)
    /// go first into the physics pre-screen and batches, in cost order; the others
    /// (nearer the polygon's edge, outside it or without a polygon, the physics-support
    /// filler included) follow in their old order. Session 18's flat seed 4: 55 % of
    /// the simulated candidates with the CoM >= 5 cm inside came to rest, 17 % at 2-5 cm.
    pub support_first_com: f64,
    /// Inward slide of fitted poses (session 20; m, 0 = off): a geometric survivor (or
    /// physics-support fit) whose CoM projects less than this far inside the polygon of
    /// its light-hull vertices touching the ground map (`FitSupport::com_inside_m`) is
    /// slid horizontally in 2 cm steps, up to `slide_max`, inward from its goal face,
    /// diagonally inward or along the face, and dropped onto the ground map at each
    /// step (never lifted by more than one step); the first pose with the CoM at least
    /// this far inside that passes the geometric tests replaces the fit before physics
    /// (its cost terms recomputed, its place in the cost order kept). Session 18's flat
    /// seed 4 table: 76 % of the simulated fits with the CoM >= 10 cm inside came to
    /// rest, 40 % at 5-10 cm, 17-24 % below 5 cm.
    pub slide_com: f64,
    /// Longest inward slide (m) of `slide_com`; default 0.1.
    pub slide_max: f64,
    /// Contact recycling of the whole-wall checks on rough terrain only (session 19; m,
    /// 0 = off): when `wall_check_recycling` is 0 and [`terrain_roughness`] of the
    /// as-built terrain under the target exceeds `rough_terrain_rms`, the call runs its
    /// whole-wall checks as with `wall_check_recycling` = this value. Default 0.002 m
    /// (session 18, rough dev seeds 4-9 with 0.002: 26 / 22 / 25 / 17 / 20 / 24 placed
    /// against 17 / 22 / 3 / 17 / 20 / 14 without; on flat ground it lost, session 17).
    pub rough_check_recycling: f64,
    /// Roughness above which the terrain counts as rough for `rough_check_recycling`
    /// (m, RMS of the terrain's heights about their least-squares plane under the
    /// target; default 0.002 m: a flat map gives 0).
    pub rough_terrain_rms: f64,
    /// Plan robustness check (session 22; 0 = off, the default): before its whole-wall
    /// check, a feasible candidate is settled again from this many perturbed starts (at
    /// most 8, taken in the order tilt about +x, shift +x, tilt about −y, shift −y, tilt
    /// about −x, shift −x, tilt about +y, shift +y; tilts of `robust_tilt` about the
    /// centre of mass, horizontal shifts of `robust_shift`, each then started at contact
    /// as with `contact_start`, no equilibrium check) and refused
    /// (`CandidateOutcome::NotRobust`) when a start does not come to rest (final speed
    /// above `rest_speed`) or ends farther than `robust_max_move` from the candidate's
    /// settled pose. A model of the robot's pose and shape errors: a plan that rests
    /// only for the exact reconstruction falls for the true stone.
    pub robust_variants: usize,
    /// Tilt of the robustness starts (rad; default 4°).
    pub robust_tilt: f64,
    /// Horizontal shift of the robustness starts (m; default 0.025).
    pub robust_shift: f64,
    /// Largest distance of a robustness start's end from the candidate's settled
    /// centre of mass (m; default 0.05).
    pub robust_max_move: f64,
    /// The drop fallback (session 25; default 12, 0 = off): when every pass of a call
    /// (base band, its widenings, the hearting fallback, the rescue pass) found nothing,
    /// one more pass whose only candidates are every stone in each of its resting
    /// orientations dropped with its CoM over each of the `drop_fallback` lowest
    /// ground-map nodes inside the target (at least `drop_spacing` apart in plan), lowest
    /// first, rested on the ground map if unsupported and judged as hearting stones
    /// (inside the target, top normal, physics); its physics rounds (twice
    /// `max_physics_rounds`) go on until `drop_checks` candidates came to rest, and its
    /// whole-wall checks until `drop_checks` feasible candidates went through the short
    /// check; one that failed that check only on its own displacement is checked again
    /// from where it came to rest. A call that
    /// plans without it is unchanged, so a build goes on at least as far as without it.
    pub drop_fallback: usize,
    /// Least plan distance between two drop points of the drop fallback (m; default 0.3).
    pub drop_spacing: f64,
    /// Whole-wall check budget of the drop fallback pass (feasible candidates through the
    /// short check; default 12).
    pub drop_checks: usize,
    /// Stones on edge over the drop points (session 28; default off; acts only with
    /// `drop_fallback` > 0): when the drop fallback pass found nothing too, one more pass
    /// like it whose only candidates are the stones wider than the target at a drop point
    /// (middle principal extent ≥ the target's depth at the drop point's height plus the
    /// stone's smallest extent) in 8 on-edge orientations: the smallest principal axis
    /// across the wall (both signs), the longest along the wall or upright (both signs);
    /// dropped, rested on the ground map and judged as the drop fallback's candidates
    /// (`CandidateReport::on_edge` marks them). A call that plans without it is unchanged.
    pub edge_drop: bool,
    /// Which stones the on-edge drop pass stands on edge (session 28; default false): false,
    /// those wider than the target's depth at the drop point's height plus their
    /// smallest extent (as `edge_drop` says); true, those wider than the target's depth
    /// at the top of the goal faces, at every drop point (the drop points lie low, where
    /// the first rule admits none: session 28, seed 1).
    pub edge_drop_top: bool,
}

impl Default for WallConfig {
    fn default() -> Self {
        Self {
            ground_cell: 0.05,
            ground_margin: 1.0,
            rim_spacing: 0.1,
            rim_inset: 0.05,
            keypoint_radius: 0.6,
            rim_height_band: 0.3,
            band_widenings: 3,
            max_rim_points_per_face: 8,
            face_deviation: 25f64.to_radians(),
            min_face_area: 0.02,
            descriptor_radius: 0.25,
            knn_k: 10,
            min_bottom_down: 0.3,
            rest_candidates: true,
            max_rest_faces: 3,
            rest_dedupe_angle: 20f64.to_radians(),
            rest_rim_points: 8,
            valley_candidates: true,
            valley_step: 0.1,
            valley_reach: 0.5,
            valley_minima: 3,
            valley_inset: 0.1,
            valley_inset_steps: 1,
            score_cell: 0.1,
            fit_shift: 0.2,
            fit_shift_steps: 2,
            face_offset: 0.0,
            face_tolerance: 0.05,
            support_tolerance: 0.02,
            support_margin: 0.02,
            rest_unsupported: true,
            rest_resting_route: true,
            max_rest_angle: 40f64.to_radians(),
            min_d_over_h: 0.5,
            min_top_up: 0.7,
            min_top_inward: 0.0,
            face_accuracy: 0.10,
            w_gap_under: 1.0,
            w_gap_face: 1.0,
            w_face_miss: 0.5,
            w_height: 0.5,
            w_rotation: 0.0,
            w_tilt: 0.0,
            max_tilt: std::f64::consts::PI,
            w_size: 0.0,
            w_margin: 1.0,
            margin_target: 0.2,
            min_margin: 0.03,
            use_equilibrium: true,
            max_physics_candidates: 12,
            max_physics_rounds: 4,
            prescreen_candidates: 64,
            align_candidates: 256,
            prescreen_time: 0.4,
            settle_time: 1.5,
            dt: 1.0 / 100.0,
            friction: 0.6,
            max_settle_move: 0.05,
            max_settle_rotation: 5f64.to_radians(),
            max_neighbour_move: 0.005,
            rest_speed: 0.02,
            contact_gap: 0.005,
            physics_support: true,
            verify_candidates: 3,
            max_wall_creep: 0.004,
            return_settled_pose: true,
            final_check_time: 5.0,
            max_final_move: 0.01,
            final_check_candidates: 3,
            final_check_absolute: true,
            max_final_creep: 0.0005,
            settle_as_built: false,
            support_probe: 0,
            bottom_support: false,
            wall_check_rounds: 1,
            wall_check_budget: 0,
            min_feasible: 1,
            rescue_budget: 0,
            contact_start: false,
            wall_check_from_settled: true,
            wall_check_first: false,
            terrain_contact_clustering: false,
            resampled_region_collider: true,
            final_check_credit: false,
            wall_check_recycling: 0.0,
            settle_extend: 0.0,
            w_course_mass: 0.0,
            w_reserve: 0.0,
            face_miss_open_top: false,
            face_miss_scaled: false,
            placement_check: false,
            support_first_com: 0.0,
            slide_com: 0.0,
            slide_max: 0.1,
            rough_check_recycling: 0.002,
            rough_terrain_rms: 0.002,
            face_quads: true,
            polygon_contacts: true,
            roll_candidates: 12,
            roll_time: 2.0,
            roll_damping: 0.0,
            seat_candidates: true,
            seat_tilt: 30f64.to_radians(),
            seat_min_area: 0.01,
            seat_pair_distance: 0.8,
            seat_max: 16,
            seat_yaws: 4,
            course_rule: false,
            course_band: 0.3,
            course_window: 0.4,
            w_course_size: 0.5,
            course_section: true,
            course_section_window: 0.6,
            course_section_percentile: 0.0,
            hearting_candidates: false,
            hearting_points: 8,
            hearting_clearance: 0.15,
            hearting_min_depth: 0.2,
            hearting_cost: 0.25,
            hearting_fallback: false,
            hearting_share: 1.0,
            big_first_quantile: 0.0,
            big_first_height: 1.0,
            edge_candidates: false,
            edge_width_ratio: 0.8,
            gap_candidates: false,
            gap_max_width: 0.3,
            gap_bearing: 0.15,
            hole_skip_width: 0.0,
            hole_skip_depth: 0.15,
            hole_skip_across: 0.3,
            robust_variants: 0,
            robust_tilt: 4f64.to_radians(),
            robust_shift: 0.025,
            robust_max_move: 0.05,
            drop_fallback: 12,
            drop_spacing: 0.3,
            drop_checks: 12,
            edge_drop: false,
            edge_drop_top: false,
        }
    }
}

impl WallConfig {
    /// Checks every range.
    ///
    /// # Errors
    /// [`PlannerError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = [
            ("ground_cell", self.ground_cell),
            ("rim_spacing", self.rim_spacing),
            ("score_cell", self.score_cell),
            ("keypoint_radius", self.keypoint_radius),
            ("rim_height_band", self.rim_height_band),
            ("face_deviation", self.face_deviation),
            ("descriptor_radius", self.descriptor_radius),
            ("face_accuracy", self.face_accuracy),
            ("settle_time", self.settle_time),
            ("dt", self.dt),
            ("friction", self.friction),
            ("max_settle_move", self.max_settle_move),
            ("max_settle_rotation", self.max_settle_rotation),
            ("max_neighbour_move", self.max_neighbour_move),
            ("rest_speed", self.rest_speed),
            ("valley_step", self.valley_step),
            ("max_wall_creep", self.max_wall_creep),
            ("course_band", self.course_band),
            ("course_section_window", self.course_section_window),
        ];
        crate::error::check_positive(&pos)?;
        let nonneg = [
            ("ground_margin", self.ground_margin),
            ("rim_inset", self.rim_inset),
            ("min_face_area", self.min_face_area),
            ("fit_shift", self.fit_shift),
            ("valley_reach", self.valley_reach),
            ("final_check_time", self.final_check_time),
            ("max_final_move", self.max_final_move),
            ("wall_check_recycling", self.wall_check_recycling),
            ("support_first_com", self.support_first_com),
            ("slide_com", self.slide_com),
            ("slide_max", self.slide_max),
            ("rough_check_recycling", self.rough_check_recycling),
            ("rough_terrain_rms", self.rough_terrain_rms),
            ("settle_extend", self.settle_extend),
            ("valley_inset", self.valley_inset),
            ("rest_dedupe_angle", self.rest_dedupe_angle),
            ("face_tolerance", self.face_tolerance),
            ("min_d_over_h", self.min_d_over_h),
            ("w_gap_under", self.w_gap_under),
            ("w_gap_face", self.w_gap_face),
            ("w_face_miss", self.w_face_miss),
            ("w_height", self.w_height),
            ("w_rotation", self.w_rotation),
            ("w_tilt", self.w_tilt),
            ("max_tilt", self.max_tilt),
            ("w_margin", self.w_margin),
            ("w_size", self.w_size),
            ("margin_target", self.margin_target),
            ("contact_gap", self.contact_gap),
            ("support_tolerance", self.support_tolerance),
            ("prescreen_time", self.prescreen_time),
            ("roll_time", self.roll_time),
            ("roll_damping", self.roll_damping),
            ("seat_tilt", self.seat_tilt),
            ("seat_min_area", self.seat_min_area),
            ("seat_pair_distance", self.seat_pair_distance),
            ("max_rest_angle", self.max_rest_angle),
            ("course_window", self.course_window),
            ("w_course_size", self.w_course_size),
            ("w_course_mass", self.w_course_mass),
            ("hearting_clearance", self.hearting_clearance),
            ("hearting_min_depth", self.hearting_min_depth),
            ("hearting_cost", self.hearting_cost),
            ("big_first_height", self.big_first_height),
            ("edge_width_ratio", self.edge_width_ratio),
            ("gap_max_width", self.gap_max_width),
            ("gap_bearing", self.gap_bearing),
            ("hole_skip_width", self.hole_skip_width),
            ("hole_skip_depth", self.hole_skip_depth),
            ("hole_skip_across", self.hole_skip_across),
            ("max_final_creep", self.max_final_creep),
            ("robust_tilt", self.robust_tilt),
            ("robust_shift", self.robust_shift),
            ("robust_max_move", self.robust_max_move),
            ("drop_spacing", self.drop_spacing),
        ];
        crate::error::check_non_negative(&nonneg)?;
        crate::error::check_range(
            &[
                ("face_offset", self.face_offset),
                ("min_margin", self.min_margin),
                ("support_margin", self.support_margin),
            ],
            |_| true,
            "must be finite",
        )?;
        crate::error::check_range(
            &[
                ("course_section_percentile", self.course_section_percentile),
                ("big_first_quantile", self.big_first_quantile),
                ("w_reserve", self.w_reserve),
            ],
            |v| (0.0..1.0).contains(&v),
            "a fraction in [0, 1)",
        )?;
        crate::error::check_range(
            &[("hearting_share", self.hearting_share)],
            |v| v > 0.0 && v <= 1.0,
            "a fraction in (0, 1]",
        )?;
        crate::error::check_range(
            &[
                ("min_bottom_down", self.min_bottom_down),
                ("min_top_up", self.min_top_up),
                ("min_top_inward", self.min_top_inward),
            ],
            |v| (-1.0..=1.0).contains(&v),
            "a cosine in [-1, 1]",
        )?;
        if self.max_rim_points_per_face == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "max_rim_points_per_face",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if self.max_physics_candidates == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "max_physics_candidates",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if self.max_physics_rounds == 0 {
            return Err(PlannerError::InvalidConfig {
                field: "max_physics_rounds",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if self.dt > self.settle_time {
            return Err(PlannerError::InvalidConfig {
                field: "dt",
                value: self.dt.to_string(),
                reason: "must not exceed settle_time",
            });
        }
        Ok(())
    }
}

/// The tilt of a stone's vertical (rad, in [0, π]) when it turns from orientation
/// `current` to `planned` (both of its mesh frame in the world): the angle between the
/// world vertical ẑ and `planned · current⁻¹ · ẑ`, the stone's current vertical carried
/// to the planned orientation. A pure yaw (about ẑ) gives 0, a quarter roll π/2.
pub fn vertical_tilt(current: &UnitQuaternion<f64>, planned: &UnitQuaternion<f64>) -> f64 {
    let v = (planned * current.inverse()) * Vector3::z();
    v.z.clamp(-1.0, 1.0).acos()
}

/// An inventory stone, prepared for planning.
#[derive(Clone)]
pub struct WallStone {
    /// Identifier (e.g. fixture or inventory id).
    pub id: String,
    /// Density (kg/m³).
    pub density: f64,
    /// Current orientation of the stone's mesh frame in the world, if known (used by the
    /// rotation cost term).
    pub current_orientation: Option<UnitQuaternion<f64>>,
    /// The cleaned mesh in the caller's mesh frame.
    mesh: StoneMesh,
    /// Mass properties in the mesh frame.
    mass: MassProperties,
    /// Mesh re-centred at the centre of mass (same orientation).
    centred: StoneMesh,
    /// Convex hull of `centred` (physics: candidate settling and [`settle_wall`]).
    hull: StoneMesh,
    /// A lighter convex hull inside `hull` (support vertices of `LITE_DIRECTIONS`
    /// directions; within a few mm of it): the planner's geometry (fit, resting,
    /// ground raster, scoring).
    lite: StoneMesh,
    /// Points on `lite` (its vertices and triangle centroids) for the resting step.
    lite_samples: Vec<Vector3<f64>>,
    /// Physics shape of `hull` (built once).
    phys: PhysStone,
    /// Area-weighted vertex normals of `centred`.
    normals: Vec<Vector3<f64>>,
    /// VSA faces and edges of `centred`.
    faces: FacePartition,
    /// Statically stable resting faces of the hull on a plane: outward unit normals,
    /// largest first.
    rest_normals: Vec<Vector3<f64>>,
    /// A fixed body when placed (see [`WallStone::anchored`]).
    anchored: bool,
}

impl std::fmt::Debug for WallStone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WallStone")
            .field("id", &self.id)
            .field("mass", &self.mass.mass)
            .field("faces", &self.faces.faces.len())
            .finish()
    }
}

/// Hull facets within this angle (and the offset) of one plane are snapped to it in the
/// physics shape.
const PLANAR_ANGLE: f64 = 3.0 * std::f64::consts::PI / 180.0;

impl WallStone {
    /// Default planarisation offset of the physics shape (m): facets within 3° and this
    /// distance of one plane become one exact plane.
    pub const PLANAR_OFFSET: f64 = 0.003;

    /// Prepares a stone: cleans the mesh (must then be closed), computes its mass
    /// properties at `density`, its convex hull and its VSA faces (default
    /// [`FaceConfig`], 25°).
    ///
    /// # Errors
    /// Degenerate or open meshes, a bad density, a flat hull.
    pub fn new(id: impl Into<String>, mesh: &StoneMesh, density: f64) -> Result<Self> {
        Self::with_face_deviation(
            id,
            mesh,
            density,
            FaceConfig::default().max_normal_deviation,
        )
    }

    /// As [`WallStone::new`] with a given VSA normal deviation (rad).
    ///
    /// # Errors
    /// As [`WallStone::new`].
    pub fn with_face_deviation(
        id: impl Into<String>,
        mesh: &StoneMesh,
        density: f64,
        face_deviation: f64,
    ) -> Result<Self> {
        Self::with_physics_shape(id, mesh, density, face_deviation, Some(Self::PLANAR_OFFSET))
    }

    /// As [`WallStone::with_face_deviation`], choosing the physics shape: `Some(offset)`
    /// = the convex hull with facets within 3° and `offset` (m) of one plane snapped to
    /// that plane (the default, [`WallStone::PLANAR_OFFSET`]; the shape then exceeds the
    /// hull by about `offset` at most), `None` = the plain convex hull (as before
    /// session 5). Planner geometry always uses the hull.
    ///
    /// # Errors
    /// As [`WallStone::new`]; also a negative or non-finite `offset`.
    pub fn with_physics_shape(
        id: impl Into<String>,
        mesh: &StoneMesh,
        density: f64,
        face_deviation: f64,
        planar_offset: Option<f64>,
    ) -> Result<Self> {
        let id = id.into();
        if let Some(o) = planar_offset
            && !(o.is_finite() && o >= 0.0)
        {
            return Err(PlannerError::InvalidConfig {
                field: "planar_offset",
                value: o.to_string(),
                reason: "must be finite and >= 0",
            });
        }
        let tag = |e: PlannerError| match e {
            PlannerError::InvalidMesh { reason, .. } => PlannerError::InvalidMesh {
                what: format!("wall stone {id}"),
                reason,
            },
            PlannerError::NotWatertight { open_edges, .. } => PlannerError::NotWatertight {
                what: format!("wall stone {id}"),
                open_edges,
            },
            other => other,
        };
        let mesh = mesh.cleaned(1e-7).map_err(tag)?;
        let open = mesh.open_edge_count();
        if open > 0 {
            return Err(PlannerError::NotWatertight {
                what: format!("wall stone {id}"),
                open_edges: open,
            });
        }
        let mass = mesh.mass_properties(density).map_err(tag)?;
        let centred = mesh.transformed(&Isometry3::translation(
            -mass.com.x,
            -mass.com.y,
            -mass.com.z,
        ));
        let hull = hull_of(&centred).map_err(tag)?;
        let normals = centred.vertex_normals(Vector3::z());
        let faces = partition_faces(
            &centred,
            &FaceConfig {
                max_normal_deviation: face_deviation,
                ..FaceConfig::default()
            },
        )
        .map_err(tag)?;
        let rest_normals = rest_faces(&hull, 0.02);
        let lite = lite_hull(&hull, LITE_DIRECTIONS).map_err(tag)?;
        let mut lite_samples: Vec<Vector3<f64>> = lite.vertices.iter().map(|v| v.coords).collect();
        for t in 0..lite.triangles.len() {
            let [a, b, c] = lite.corners(t);
            lite_samples.push((a.coords + b.coords + c.coords) / 3.0);
        }
        let mp = MassProperties {
            com: Point3::origin(),
            ..mass
        };
        let phys = match planar_offset {
            Some(offset) => {
                // flat faces snapped to exact planes (see `tower::facets::planar_hull`):
                // parry's manifold then spans a whole face instead of one facet
                let shape = crate::tower::facets::planar_hull(&hull, PLANAR_ANGLE, offset)
                    .and_then(|pts| {
                        hull_of(&StoneMesh {
                            vertices: pts,
                            triangles: Vec::new(),
                        })
                        .ok()
                    })
                    .unwrap_or_else(|| hull.clone());
                PhysStone::new(&shape, mp).map_err(tag)?
            }
            None => PhysStone::new(&hull, mp).map_err(tag)?,
        };
        Ok(Self {
            anchored: false,
            rest_normals,
            lite,
            lite_samples,
            phys,
            id,
            density,
            current_orientation: None,
            mesh,
            mass,
            centred,
            hull,
            normals,
            faces,
        })
    }

    /// The cleaned mesh in the caller's mesh frame.
    pub fn mesh(&self) -> &StoneMesh {
        &self.mesh
    }

    /// Mass properties (in the mesh frame).
    pub fn mass(&self) -> &MassProperties {
        &self.mass
    }

    /// VSA faces and edges (in the centre-of-mass frame: mesh frame shifted by −CoM).
    pub fn faces(&self) -> &FacePartition {
        &self.faces
    }

    /// Outward normals of the hull facets the stone rests on stably on a plane
    /// (centre-of-mass frame), largest facet first.
    pub fn rest_normals(&self) -> &[Vector3<f64>] {
        &self.rest_normals
    }

    /// Convex hull in the centre-of-mass frame.
    pub fn hull(&self) -> &StoneMesh {
        &self.hull
    }

    /// Pose of the centre-of-mass frame for a mesh-frame pose.
    pub fn com_pose(&self, t_world_stone: &Isometry3<f64>) -> Isometry3<f64> {
        t_world_stone * Isometry3::translation(self.mass.com.x, self.mass.com.y, self.mass.com.z)
    }

    /// Mesh-frame pose for a centre-of-mass-frame pose.
    pub fn mesh_pose(&self, t_world_com: &Isometry3<f64>) -> Isometry3<f64> {
        t_world_com * Isometry3::translation(-self.mass.com.x, -self.mass.com.y, -self.mass.com.z)
    }

    /// The stone marked as anchored (`true`) or not (session 18): a placed stone
    /// ([`AsBuilt::placed`]) that is anchored is a fixed body in the planner's
    /// simulations — candidate settles, the wall-alone baseline, the whole-wall and long
    /// checks, [`settle_wall`] and `WallConfig::settle_as_built` — so it never moves there
    /// (the caller trusts its measured pose). Read only for placed stones; a new stone is
    /// not anchored ([`WallStone::new`]).
    #[must_use]
    pub fn anchored(mut self, anchored: bool) -> Self {
        self.anchored = anchored;
        self
    }

    /// Whether the stone is anchored (see [`WallStone::anchored`]).
    pub fn is_anchored(&self) -> bool {
        self.anchored
    }

    /// The stone with a simpler physics shape (session 34): the hull of the fewest of the
    /// shape's vertices that leaves none of them more than `tol` (m) outside a face plane
    /// (a greedy tolerance hull; the shape only shrinks, by at most about `tol`). Rapier's
    /// collision tests scan every vertex and face, so a reconstruction's hull of ~1000
    /// vertices steps several times slower than one of ~100. Geometry (hull, light hull,
    /// faces) is unchanged.
    ///
    /// # Errors
    /// A negative or non-finite `tol`; a shape that spans no volume.
    pub fn with_physics_tolerance(mut self, tol: f64) -> Result<Self> {
        self.phys = self.phys.simplified(tol)?;
        Ok(self)
    }

    /// Number of vertices of the physics shape (the convex polyhedron rapier steps).
    pub fn physics_vertex_count(&self) -> usize {
        self.phys
            .shape
            .as_convex_polyhedron()
            .map_or(0, |p| p.points().len())
    }
}

/// Hull facets (coplanar triangles merged within 5°) on which the convex hull, whose
/// origin is its centre of mass, rests stably on a plane: the CoM projects inside the
/// facet polygon by at least `margin`. Outward normals, largest facet first.
fn rest_faces(hull: &StoneMesh, margin: f64) -> Vec<Vector3<f64>> {
    use crate::support::SupportPolygon;
    let n_tri = hull.triangles.len();
    let mut order: Vec<usize> = (0..n_tri).collect();
    let area: Vec<f64> = (0..n_tri).map(|t| hull.area_normal(t).norm()).collect();
    order.sort_by(|&a, &b| area[b].total_cmp(&area[a]).then(a.cmp(&b)));
    let mut used = vec![false; n_tri];
    let cos5 = 5f64.to_radians().cos();
    let mut out: Vec<(f64, Vector3<f64>)> = Vec::new();
    for &t in &order {
        if used[t] || area[t] <= 0.0 {
            continue;
        }
        let n0 = hull.area_normal(t) / area[t];
        let mut sum = Vector3::zeros();
        let mut a = 0.0;
        for &u in &order {
            if !used[u] && area[u] > 0.0 && (hull.area_normal(u) / area[u]).dot(&n0) >= cos5 {
                used[u] = true;
                sum += hull.area_normal(u);
                a += area[u];
            }
        }
        let Some(n) = sum.try_normalize(1e-15) else {
            continue;
        };
        let d = hull
            .vertices
            .iter()
            .map(|v| v.coords.dot(&n))
            .fold(f64::NEG_INFINITY, f64::max);
        let pts: Vec<Point3<f64>> = hull
            .vertices
            .iter()
            .filter(|v| v.coords.dot(&n) >= d - 0.003)
            .copied()
            .collect();
        let stable = SupportPolygon::from_points(&pts, 1e-4, &-n)
            .is_some_and(|sp| sp.contains_projection(&Point3::origin(), &n, margin));
        if stable {
            out.push((a, n));
        }
    }
    out.sort_by(|x, y| y.0.total_cmp(&x.0));
    out.into_iter().map(|(_, n)| n).collect()
}

/// Number of directions whose support vertices span the light hull.
const LITE_DIRECTIONS: usize = 160;

/// The convex hull of the support vertices of `n` evenly spread directions (a Fibonacci
/// sphere): an inner approximation of `hull` with far fewer vertices (for a rounded
/// 0.7 m stone and 160 directions within ≈ 5 mm). Hulls with at most `n` vertices are
/// returned unchanged.
fn lite_hull(hull: &StoneMesh, n: usize) -> Result<StoneMesh> {
    if hull.vertices.len() <= n {
        return Ok(hull.clone());
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut keep = vec![false; hull.vertices.len()];
    for k in 0..n {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let a = golden * k as f64;
        let d = Vector3::new(r * a.cos(), r * a.sin(), z);
        let best = (0..hull.vertices.len())
            .max_by(|&i, &j| {
                hull.vertices[i]
                    .coords
                    .dot(&d)
                    .total_cmp(&hull.vertices[j].coords.dot(&d))
            })
            .unwrap_or(0);
        keep[best] = true;
    }
    let pts: Vec<Point3<f64>> = hull
        .vertices
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(v, _)| *v)
        .collect();
    hull_of(&StoneMesh {
        vertices: pts,
        triangles: Vec::new(),
    })
}

fn hull_of(m: &StoneMesh) -> Result<StoneMesh> {
    use rapier3d_f64::math::Vector;
    let pts: Vec<Vector> = m.vertices.iter().map(crate::convert::pt_to_glam).collect();
    let (v, t) = rapier3d_f64::parry::transformation::convex_hull(&pts);
    if t.len() < 4 {
        return Err(PlannerError::InvalidMesh {
            what: "stone".into(),
            reason: "convex hull is degenerate".into(),
        });
    }
    StoneMesh::new(v.into_iter().map(crate::convert::pt_from_glam).collect(), t)
}

/// A stone standing in the wall.
#[derive(Debug, Clone)]
pub struct PlacedWallStone {
    /// The stone.
    pub stone: WallStone,
    /// Pose of its mesh frame in the world (as measured after placement).
    pub t_world_stone: Isometry3<f64>,
}

/// The as-built state: terrain and placed stones.
#[derive(Debug, Clone)]
pub struct AsBuilt {
    /// Terrain heights (without the placed stones), e.g. from the mission's LiDAR map.
    pub terrain: ElevationMap,
    /// Stones already in the wall.
    pub placed: Vec<PlacedWallStone>,
}

/// Outcome of a planning call.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum WallPlanStatus {
    /// A stone and pose were found.
    Planned,
    /// No candidate survived; `WallPlan::reason` says why.
    NoSolution,
}

/// Cost terms of one candidate (all ≥ 0; `total` is the weighted sum).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct WallCostTerms {
    /// Gap volume under the stone (m³).
    pub gap_under_m3: f64,
    /// Gap volume between the outer face and the goal face over the face projection (m³).
    pub gap_face_m3: f64,
    /// Share of the outer-face projection farther than `face_accuracy` from the goal face.
    pub face_miss_fraction: f64,
    /// Share of the outer-face projection set back (behind the goal face) by more than
    /// `face_accuracy` (session 27; the rest of `face_miss_fraction` protrudes).
    pub face_setback_fraction: f64,
    /// Share of the outer-face projection set back by more than `face_accuracy` above the
    /// highest point of its column (up the face) that is within `face_accuracy` or
    /// protrudes (session 27): the open top edge, which lies above the rim the stone
    /// leaves and which the next course can cover (see `WallConfig::face_miss_open_top`).
    pub face_open_top_fraction: f64,
    /// Mean distance of the outer face from the goal face over its projection (m).
    pub face_mean_distance_m: f64,
    /// Rim height above the lowest candidate rim point (m).
    pub height_m: f64,
    /// Rotation from the current orientation (rad; 0 if unknown).
    pub rotation_rad: f64,
    /// Tilt of the stone's vertical from its current orientation (rad, in [0, π]; 0 if
    /// unknown; session 21): see [`vertical_tilt`].
    pub tilt_rad: f64,
    /// Equilibrium margin shortfall below `margin_target` (0 before physics).
    pub margin_shortfall: f64,
    /// 1 − (stone volume ÷ largest inventory volume): the size term (session 6).
    pub size_shortfall: f64,
    /// Height of the stone's lowest point above the course level (m; course rule,
    /// session 7; 0 when the rule is off).
    pub course_height_m: f64,
    /// Course size term in [0, 1] (session 7; see `WallConfig::w_course_size`).
    pub course_size_shortfall: f64,
    /// Course mass term in [0, 1] (session 14; see `WallConfig::w_course_mass`; 0 when
    /// the weight is 0).
    pub course_mass: f64,
    /// Hearting cost in place of the face terms (session 8; 0 for face candidates; see
    /// `WallConfig::hearting_cost`).
    pub hearting: f64,
    /// Reserve discount in [0, 1) (session 27; see `WallConfig::w_reserve`): `total` is
    /// the weighted sum times 1 − this (0 when the weight is 0 or the stone fits flat
    /// under the top).
    pub reserve: f64,
    /// Weighted sum.
    pub total: f64,
}

/// Why a candidate was kept or dropped.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub enum CandidateOutcome {
    /// Chosen.
    Chosen,
    /// Survived physics and equilibrium, but another was cheaper.
    Feasible,
    /// Protrudes beyond a goal face, wall end or the top by this much (m).
    OutsideTarget(f64),
    /// Partly outside every goal face's extent (beyond the wall's ends).
    BeyondEnds,
    /// The centre of mass is not over the polygon of the (this many) hull vertices
    /// touching the ground map: the stone would tip.
    NoSupport(usize),
    /// Eq. 7.1 fails: this d/h.
    DepthRatio(f64),
    /// Eq. 7.2 fails: (e_y·n_top, e_z·n_top).
    TopNormal(f64, f64),
    /// Fine geometrically but not among the `max_physics_candidates` cheapest.
    NotSimulated,
    /// Did not come to rest, or moved/rotated too far: (displacement m, rotation rad,
    /// final speed m/s).
    Unsettled(f64, f64, f64),
    /// Pushed a neighbour this far (m).
    NeighbourMoved(f64),
    /// Equilibrium margin below `min_margin`.
    Unstable(f64),
    /// Course rule (session 7): the stone's lowest point lies this far above the course
    /// level, more than `course_band` (m).
    AboveCourse(f64),
    /// The stone's vertical is tilted this far (rad) from its current orientation, more
    /// than `WallConfig::max_tilt` (session 21).
    Tilted(f64),
    /// Feasible with its neighbours, but in the whole-wall check (every placed stone
    /// dynamic; `settle_time` or, in the long check, `final_check_time`) a stone moved
    /// this much more than when the wall settles alone (m), or some stone was still
    /// moving this much faster at the end (m/s).
    WallMoved(f64, f64),
    /// Feasible, but refused by the robustness check (`WallConfig::robust_variants`,
    /// session 22): of its perturbed starts, the largest distance of an end from its
    /// settled pose (m) and the largest final speed (m/s).
    NotRobust(f64, f64),
}

/// Which candidate generator proposed a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[non_exhaustive]
pub enum CandidateRoute {
    /// The dissertation's route: descriptor match of a stone edge to a rim point.
    #[default]
    Descriptor,
    /// A stable hull facet down, a large face outward, anchored at a rim point.
    Resting,
    /// A resting orientation slid along the rim to a local minimum of its CoM height.
    Valley,
    /// A stable facet of the stone set onto an exposed top facet (or a pair of facets)
    /// of the placed stones, yaw sampled (session 6; see `WallConfig::seat_candidates`).
    Seat,
    /// A candidate of another route that slid or rolled in the physics checks, taken at
    /// the pose it came to rest in (session 6; see `WallConfig::roll_candidates`).
    Rolled,
    /// A hearting stone: a resting orientation set into an interior gap between the
    /// placed stones, touching neither goal face (session 8; see
    /// `WallConfig::hearting_candidates`).
    Hearting,
    /// A resting orientation bedded over the gap between two placed stones, its base
    /// spanning both (session 10; see `WallConfig::gap_candidates`).
    Gap,
}

/// One evaluated candidate.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CandidateReport {
    /// Which generator proposed it.
    pub route: CandidateRoute,
    /// An on-edge orientation (`WallConfig::edge_candidates`, session 10) fitted by the
    /// resting, valley or gap route.
    pub on_edge: bool,
    /// It failed the ground-map support check and physics judged its support
    /// (`WallConfig::physics_support`).
    pub physics_support: bool,
    /// Index of the stone in the inventory.
    pub stone: usize,
    /// Goal face index.
    pub face: usize,
    /// Rim point the candidate was matched to.
    pub rim_point: [f64; 3],
    /// Pose of the stone's mesh frame (fitted, or settled after physics).
    #[serde(skip)]
    pub t_world_stone: Isometry3<f64>,
    /// Cost terms.
    pub terms: WallCostTerms,
    /// Equilibrium margin (if computed).
    pub margin: Option<f64>,
    /// Outcome.
    pub outcome: CandidateOutcome,
    /// The ground-map support at the fitted pose, for the simulated candidates (session
    /// 18, reporting only; `None` for candidates that were not simulated).
    pub fit_support: Option<FitSupport>,
}

/// Counts of the pipeline stages.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct WallPlanStats {
    /// Rim points sampled over all faces.
    pub rim_points: usize,
    /// Keypoints found.
    pub keypoints: usize,
    /// Rim points kept for matching.
    pub candidate_rim_points: usize,
    /// Usable stone edges over the inventory.
    pub stone_edges: usize,
    /// (rim point, edge) matches after the k-NN descriptor step (0 in the drop
    /// fallback's pass, which fits no descriptor matches and computes none since
    /// session 26).
    pub matches: usize,
    /// Poses fitted (matches × orientations passing the bottom-face test).
    pub fitted: usize,
    /// Candidates passing all geometric heuristics.
    pub geometric_ok: usize,
    /// Candidates simulated.
    pub simulated: usize,
    /// Candidates surviving physics and equilibrium.
    pub feasible: usize,
    /// Feasible candidates put through the whole-wall check.
    pub wall_checks: usize,
    /// Candidates put through the long whole-wall check (`final_check_time`).
    pub final_checks: usize,
    /// Candidates that passed the long check and went through the placement check
    /// (`WallConfig::placement_check`, session 14).
    pub placement_checks: usize,
    /// Of those, the ones the placement check refused.
    pub placement_refused: usize,
    /// Candidates that failed the absolute long check on a placed stone and were judged
    /// again with the credit for the wall alone (`WallConfig::final_check_credit`,
    /// session 16).
    pub credit_checks: usize,
    /// Of those, the ones that passed with the credit.
    pub credit_passed: usize,
    /// The wall alone in the absolute long check (run once per call when a credit check
    /// is needed): (largest displacement, largest late speed) of any placed stone.
    pub credit_alone_worst: Option<(f64, f64)>,
    /// Unsupported fits (lowest first) sent to physics to judge their support.
    pub physics_support: usize,
    /// Geometric survivors (and physics-support fits) that `support_first_com` moved
    /// behind the well-supported ones.
    pub support_deferred: usize,
    /// Fits that `slide_com` slid inward to a better-supported pose.
    pub slid: usize,
    /// The call ran its whole-wall checks with `rough_check_recycling` (the terrain
    /// under the target was rougher than `rough_terrain_rms`).
    pub rough_recycling: bool,
    /// Rolled candidates: rest poses after a slide or roll that passed the geometric
    /// checks and were simulated again.
    pub rolled: usize,
    /// Seat candidates fitted (before the geometric checks).
    pub seats: usize,
    /// Course level of the last rim band planned (m; course rule, session 7).
    pub course_level_m: Option<f64>,
    /// Course band of the last rim band planned (m; doubled by the widenings).
    pub course_band_m: Option<f64>,
    /// Fitted poses dropped by the course rule (`CandidateOutcome::AboveCourse`).
    pub above_course: usize,
    /// Fitted poses dropped by the tilt cap (`CandidateOutcome::Tilted`,
    /// `WallConfig::max_tilt`; session 21).
    pub tilted: usize,
    /// Hearting points found in the last rim band planned (session 8).
    pub hearting_points: usize,
    /// Hearting candidates fitted in the last rim band planned (session 8).
    pub hearting: usize,
    /// On-edge resting orientations in the last rim band planned (session 10; in the
    /// on-edge drop pass of `WallConfig::edge_drop`: its (stone, rotation, drop point) jobs).
    pub edge_jobs: usize,
    /// Fits of on-edge orientations kept (upper courses) in the last rim band planned (in
    /// the on-edge drop pass: its candidates).
    pub edge: usize,
    /// Fits of on-edge orientations dropped as too low (not in the upper courses) in
    /// the last rim band planned (session 11).
    pub edge_low: usize,
    /// Gaps between two placed stones found in the last rim band planned (session 10).
    pub gaps: usize,
    /// Gap-bedding candidates fitted in the last rim band planned (session 10).
    pub gap: usize,
    /// Rim points in holes too narrow for a stone (`WallConfig::hole_skip_width`,
    /// session 11) in the last rim band planned.
    pub hole_rim_points: usize,
    /// Long check of the chosen candidate (session 11): the largest displacement of any
    /// stone (m) and the largest late speed (m/s), over the wall alone's unless
    /// `WallConfig::final_check_absolute`.
    pub final_check_worst: Option<(f64, f64)>,
    /// The largest motion of any stone in the whole-wall checks (short and long) of
    /// the candidates that failed them, over all rim bands of the call (session 12).
    pub wall_moved_worst: Option<WallMotion>,
    /// The placed stone (index in `AsBuilt::placed`) blamed by the first failed
    /// whole-wall check (short or long) of the call: the stone that moved too far, or
    /// else the one that crept too fast (session 17). See
    /// [`WallPlanStats::blocking_stone`].
    pub wall_blamed_stone: Option<usize>,
    /// Failed whole-wall checks of the call that blamed `wall_blamed_stone`.
    pub wall_blamed_checks: usize,
    /// Failed whole-wall checks of the call that blamed another placed stone or the
    /// candidate itself.
    pub wall_blamed_other: usize,
    /// How far the as-built wall moved when it was settled before the checks
    /// (`WallConfig::settle_as_built`; session 12).
    pub as_built_settle: Option<WallMotion>,
    /// Fits rejected by the ground-map support test and judged by the later stages anyway
    /// (`WallConfig::support_probe`), over all rim bands of the call (session 12).
    pub support_probe: SupportProbe,
    /// Candidate settles started at contact that were raised by more than 1 mm (they
    /// started penetrating a neighbour or the terrain; `WallConfig::contact_start`,
    /// session 13).
    pub start_raised: usize,
    /// Candidate settles started at contact that were lowered by more than 1 mm (they
    /// started above their support).
    pub start_lowered: usize,
    /// Largest raise of a candidate settle's start (m).
    pub start_raised_max: f64,
    /// Largest lowering of a candidate settle's start (m).
    pub start_lowered_max: f64,
    /// Deepest overlap (m) between a candidate and a placed stone at the start of the
    /// whole-wall checks of the call's last pass (session 13; diagnosis).
    pub wall_check_overlap: f64,
    /// Feasible candidates put through the robustness check
    /// (`WallConfig::robust_variants`, session 22).
    pub robust_checks: usize,
    /// Of those, the ones it refused (`CandidateOutcome::NotRobust`).
    pub robust_refused: usize,
    /// Drop fallback (session 25): candidates whose short whole-wall check failed only on
    /// their own displacement and that were checked again from where that check left
    /// them at rest, and how many of those passed the short check then.
    pub drop_rechecked: (usize, usize),
    /// Wall-clock seconds spent before physics (ground, rim, descriptors, fits).
    pub seconds_geometry: f64,
    /// Wall-clock seconds spent in physics and equilibrium.
    pub seconds_physics: f64,
}

impl WallPlanStats {
    /// The placed stone (index in `AsBuilt::placed`) that every failed whole-wall check
    /// of the call blamed, if at least one check failed and all of them blamed that one
    /// stone (session 17). A caller that builds from measured poses may re-measure it:
    /// a stone given off its support moves in every candidate's check.
    #[must_use]
    pub fn blocking_stone(&self) -> Option<usize> {
        self.wall_blamed_stone
            .filter(|_| self.wall_blamed_checks > 0 && self.wall_blamed_other == 0)
    }

    /// Counts one failed whole-wall check that blamed `stone` (`None` = the candidate).
    pub(crate) fn blame(&mut self, stone: Option<usize>) {
        match (stone, self.wall_blamed_stone) {
            (Some(k), None) if self.wall_blamed_checks == 0 => {
                self.wall_blamed_stone = Some(k);
                self.wall_blamed_checks = 1;
            }
            (Some(k), Some(b)) if k == b => self.wall_blamed_checks += 1,
            _ => self.wall_blamed_other += 1,
        }
    }

    /// Adds the blame counts of an earlier pass of the same call.
    pub(crate) fn merge_blame(&mut self, earlier: &WallPlanStats) {
        match (earlier.wall_blamed_stone, self.wall_blamed_stone) {
            (Some(a), Some(b)) if a != b => {
                // keep the stone with more checks; the other's count goes to "other"
                let (keep, n_keep, n_other) =
                    if earlier.wall_blamed_checks > self.wall_blamed_checks {
                        (a, earlier.wall_blamed_checks, self.wall_blamed_checks)
                    } else {
                        (b, self.wall_blamed_checks, earlier.wall_blamed_checks)
                    };
                self.wall_blamed_stone = Some(keep);
                self.wall_blamed_checks = n_keep;
                self.wall_blamed_other += earlier.wall_blamed_other + n_other;
            }
            (a, b) => {
                self.wall_blamed_stone = b.or(a);
                self.wall_blamed_checks += earlier.wall_blamed_checks;
                self.wall_blamed_other += earlier.wall_blamed_other;
            }
        }
    }
}

/// Outcomes of the fits that failed the ground-map support test when they are judged by
/// the later stages anyway (`WallConfig::support_probe`, session 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct SupportProbe {
    /// Fits probed.
    pub sampled: usize,
    /// Failed a later geometric test (top normal, course rule).
    pub later_geometric: usize,
    /// Slid, rotated or still moving in the candidate settle.
    pub unsettled: usize,
    /// Moved a neighbour, or equilibrium margin below the minimum.
    pub neighbour_or_margin: usize,
    /// Moved the wall in the whole-wall or the long check.
    pub wall_moved: usize,
    /// Passed every check: would have been a feasible, placeable candidate.
    pub feasible: usize,
    /// Of the probed fits, those the bottom-surface support test accepts.
    pub bottom_supported: usize,
    /// Of the feasible ones, those the bottom-surface support test accepts.
    pub bottom_supported_feasible: usize,
}

impl SupportProbe {
    /// Field-by-field sum.
    #[must_use]
    pub fn plus(self, o: SupportProbe) -> SupportProbe {
        SupportProbe {
            sampled: self.sampled + o.sampled,
            later_geometric: self.later_geometric + o.later_geometric,
            unsettled: self.unsettled + o.unsettled,
            neighbour_or_margin: self.neighbour_or_margin + o.neighbour_or_margin,
            wall_moved: self.wall_moved + o.wall_moved,
            feasible: self.feasible + o.feasible,
            bottom_supported: self.bottom_supported + o.bottom_supported,
            bottom_supported_feasible: self.bottom_supported_feasible + o.bottom_supported_feasible,
        }
    }
}

/// The largest motion of a whole-wall simulation: the stone that moved farthest and
/// the one that was fastest at the end (session 12).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct WallMotion {
    /// Largest displacement of any stone (m; beyond the wall alone's in the relative
    /// checks).
    pub moved_m: f64,
    /// Index in `AsBuilt::placed` of that stone; `None` = the candidate itself.
    pub moved_stone: Option<usize>,
    /// Largest mean speed of any stone over the last quarter of the run (m/s; beyond
    /// the wall alone's in the relative checks).
    pub speed_m_s: f64,
    /// Index in `AsBuilt::placed` of that stone; `None` = the candidate itself.
    pub speed_stone: Option<usize>,
}

impl WallMotion {
    /// The larger of two motions, field by field (with the stone of the larger one).
    #[must_use]
    pub fn max(self, o: WallMotion) -> WallMotion {
        let (moved_m, moved_stone) = if o.moved_m > self.moved_m {
            (o.moved_m, o.moved_stone)
        } else {
            (self.moved_m, self.moved_stone)
        };
        let (speed_m_s, speed_stone) = if o.speed_m_s > self.speed_m_s {
            (o.speed_m_s, o.speed_stone)
        } else {
            (self.speed_m_s, self.speed_stone)
        };
        WallMotion {
            moved_m,
            moved_stone,
            speed_m_s,
            speed_stone,
        }
    }

    /// "stone #k (id) moved X mm, …" for reasons; `ids` names the placed stones.
    pub fn describe(&self, ids: &[&str]) -> String {
        let name = |s: Option<usize>| match s {
            None => "the candidate".to_string(),
            Some(k) => format!("placed #{k} ({})", ids.get(k).copied().unwrap_or("?")),
        };
        format!(
            "largest move {:.1} mm ({}), largest late speed {:.2} mm/s ({})",
            self.moved_m * 1e3,
            name(self.moved_stone),
            self.speed_m_s * 1e3,
            name(self.speed_stone)
        )
    }
}

/// The planner's answer.
#[derive(Debug, Clone)]
pub struct WallPlan {
    /// Planned or no solution.
    pub status: WallPlanStatus,
    /// Index of the chosen stone in the inventory.
    pub stone: Option<usize>,
    /// Pose of the chosen stone's mesh frame in the world (identity without a solution).
    pub t_world_stone: Isometry3<f64>,
    /// Unit direction in which the stone moves during its final approach into the pose
    /// (the reverse of the least occluded retreat direction; usually mostly −z).
    pub placement_direction: Vector3<f64>,
    /// Cost terms of the chosen candidate.
    pub terms: WallCostTerms,
    /// Equilibrium margin of the chosen candidate with its neighbours (if computed).
    pub stability_margin: Option<f64>,
    /// Every candidate that got a pose, cheapest first among the geometric survivors.
    pub candidates: Vec<CandidateReport>,
    /// Stage counts.
    pub stats: WallPlanStats,
    /// Human-readable summary (the reason when there is no solution).
    pub reason: String,
    /// Wall-clock time of the call (s).
    pub seconds: f64,
    /// For every inventory stone, the furthest pipeline stage its candidates reached
    /// over all rim bands of the call (why the stones that were not chosen failed).
    pub stone_stages: Vec<StoneStage>,
}

/// The rim and ground samples of a state, exposed for diagnostics and figures.
#[derive(Debug, Clone, PartialEq)]
pub struct RimPoint {
    /// Goal face index.
    pub face: usize,
    /// Position along the face axis (m).
    pub u: f64,
    /// The rim point (world).
    pub point: Point3<f64>,
    /// Owner of the ground there: `None` = terrain, `Some(i)` = placed stone i.
    pub owner: Option<usize>,
    /// Whether it is a keypoint.
    pub keypoint: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lite_hull_is_inside_the_hull_and_close_to_it() {
        // a finely tessellated sphere (radius 0.4): the light hull keeps few vertices,
        // all of them hull vertices, and loses little volume
        let mut v = Vec::new();
        let (nu, nv) = (40, 20);
        for i in 1..nv {
            let th = std::f64::consts::PI * i as f64 / nv as f64;
            for j in 0..nu {
                let ph = std::f64::consts::TAU * j as f64 / nu as f64;
                v.push(Point3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * 0.4);
            }
        }
        v.push(Point3::new(0.0, 0.0, 0.4));
        v.push(Point3::new(0.0, 0.0, -0.4));
        let hull = hull_of(&StoneMesh {
            vertices: v,
            triangles: Vec::new(),
        })
        .unwrap();
        let lite = lite_hull(&hull, LITE_DIRECTIONS).unwrap();
        assert!(lite.vertices.len() <= LITE_DIRECTIONS);
        assert!(hull.vertices.len() > lite.vertices.len());
        for p in &lite.vertices {
            assert!(hull.vertices.iter().any(|q| (p - q).norm() < 1e-12));
        }
        let (vh, vl) = (hull.signed_volume(), lite.signed_volume());
        assert!(vl <= vh + 1e-12 && vl > 0.95 * vh, "{vl} vs {vh}");
    }

    #[test]
    fn blocking_stone_is_the_one_stone_every_failed_check_blamed() {
        let mut s = WallPlanStats::default();
        assert_eq!(s.blocking_stone(), None, "no failed check, no blocker");
        s.blame(Some(3));
        s.blame(Some(3));
        assert_eq!(s.blocking_stone(), Some(3));
        assert_eq!(s.wall_blamed_checks, 2);
        // an earlier pass of the call that blamed the same stone keeps it
        let mut later = WallPlanStats::default();
        later.blame(Some(3));
        later.merge_blame(&s);
        assert_eq!(later.blocking_stone(), Some(3));
        assert_eq!(later.wall_blamed_checks, 3);
        // a pass that blamed another stone, or the candidate itself, clears it
        let mut other = WallPlanStats::default();
        other.blame(Some(5));
        other.merge_blame(&later);
        assert_eq!(other.blocking_stone(), None);
        assert_eq!(other.wall_blamed_stone, Some(3));
        assert_eq!((other.wall_blamed_checks, other.wall_blamed_other), (3, 1));
        let mut own = WallPlanStats::default();
        own.blame(Some(1));
        own.blame(None);
        assert_eq!(own.blocking_stone(), None);
        // a pass with no failed check changes nothing
        let mut quiet = WallPlanStats::default();
        quiet.merge_blame(&s);
        assert_eq!(quiet.blocking_stone(), Some(3));
    }
}
