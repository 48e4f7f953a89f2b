//! The walk check (docs/s54-preset.md, design item 2; session 27: not used by any mission
//! yet). A walk of HEAP between two stands is checked, not teleported: the chassis footprint,
//! swept along a straight or multi-segment path of base poses, must stay clear of the cells
//! of the robot's map that stand higher than `clearance` above the ground plane (stones, the
//! wall); otherwise the walk is refused with the first blocking cell, as an IK failure names
//! its sample.
//!
//! The footprint is the chassis rectangle of heap-model's URDF (`base_link`'s collision box,
//! 4.4 m × 3.0 m, "legs lumped in") grown by a margin: its underside is 0.1 m above the
//! ground, so anything standing higher than the clearance (0.15 m) under it, not only under
//! the leg contacts, is in the way.
//!
//! [`walk_to`] (session 28) walks the machine: the check, the true base moved with the
//! drift the odometry does not see, and the re-localisation of the robot's belief by a
//! cabin swing scan registered against its map (icp-slam's EKF + ICP [`Localizer`]).

use std::collections::HashMap;

use icp_slam::{Correction, EkfConfig, IcpConfig, Localizer, LocalizerConfig, OdometryEkf};
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::field::{Robot, World};
use crate::heap_motion::wrap_angle;

/// A base pose on the ground: position of the base origin (under the slewing ring) and the
/// chassis heading (its x axis), rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stand {
    /// x of the base origin, m.
    pub x: f64,
    /// y of the base origin, m.
    pub y: f64,
    /// Heading of the chassis x axis from the map's x axis, rad.
    pub yaw: f64,
}

impl Stand {
    /// A stand at (`x`, `y`) heading `yaw`.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Stand { x, y, yaw }
    }
}

/// The chassis footprint: a rectangle about the base origin, in the chassis frame, grown by
/// a margin on every side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Half the chassis length (along its x axis), m.
    pub half_length: f64,
    /// Half the chassis width (along its y axis), m.
    pub half_width: f64,
    /// Margin around the rectangle, m.
    pub margin: f64,
}

impl Footprint {
    /// HEAP's chassis (heap.urdf `base_link` box 4.4 m × 3.0 m) with a 0.3 m margin.
    pub fn heap() -> Self {
        Footprint {
            half_length: 2.2,
            half_width: 1.5,
            margin: 0.3,
        }
    }
}

/// Limits of the walk check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkParams {
    /// Edge of the map's elevation cells, m (default 0.2).
    pub cell: f64,
    /// A cell blocks when its highest point stands more than this above the ground plane, m
    /// (default 0.15).
    pub clearance: f64,
    /// ... and it holds at least this many such points (default 3; a lone noisy return does
    /// not stop the machine).
    pub min_points: usize,
    /// Largest travel of any footprint corner between two checked poses along the path, m
    /// (default 0.1).
    pub step: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        WalkParams {
            cell: 0.2,
            clearance: 0.15,
            min_points: 3,
            step: 0.1,
        }
    }
}

/// Why a walk is refused or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum WalkError {
    /// A parameter or the path is unusable (non-finite, non-positive, fewer than 2 poses).
    Param(String),
    /// The footprint meets a blocking cell (the base has not moved).
    Blocked(Box<WalkBlocked>),
    /// The machine walked, but the swing scan at the new stand could not be registered to
    /// the map ([`walk_to`]): the robot's belief is its odometry's.
    Localisation(String),
    /// A sensor or kinematics call of the simulation failed.
    Sim(String),
}

/// The first place along a refused walk where the footprint meets a blocking cell.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkBlocked {
    /// Index of the checked pose along the sampled path (0 = the start).
    pub sample: usize,
    /// Distance the base origin travelled to that pose, m.
    pub along: f64,
    /// The base pose there.
    pub at: Stand,
    /// Centre of the blocking cell (map x, y).
    pub cell: Point2<f64>,
    /// Height of the cell's highest point above the ground plane, m.
    pub height: f64,
    /// Points of the cell above the clearance.
    pub points: usize,
}

impl std::fmt::Display for WalkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WalkError::Param(why) => write!(f, "walk: {why}"),
            WalkError::Blocked(b) => write!(
                f,
                "walk blocked at sample {} ({:.2} m along, base at ({:.2}, {:.2}), yaw {:.2}): \
                 cell ({:.2}, {:.2}) stands {:.2} m above the ground ({} points)",
                b.sample, b.along, b.at.x, b.at.y, b.at.yaw, b.cell.x, b.cell.y, b.height, b.points
            ),
            WalkError::Localisation(why) => write!(f, "walk: localisation failed: {why}"),
            WalkError::Sim(why) => write!(f, "walk: {why}"),
        }
    }
}

impl std::error::Error for WalkError {}

/// An accepted walk.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkCheck {
    /// The checked base poses, start and end included.
    pub poses: Vec<Stand>,
    /// Distance the base origin travels, m.
    pub length: f64,
}

/// The map's cells that stand above the ground: per cell the highest point's height above
/// the ground plane and how many points stand higher than the clearance.
#[derive(Debug, Clone)]
pub struct ObstacleCells {
    cell: f64,
    clearance: f64,
    min_points: usize,
    cells: HashMap<(i64, i64), (f64, usize)>,
}

impl ObstacleCells {
    /// Bins the map points (`points`) standing more than `params.clearance` above the ground
    /// plane `ground` (unit normal `n` and offset `d`, `n·p = d` on the plane, as
    /// [`crate::recover::ParkScene::ground`]) into cells of `params.cell`.
    ///
    /// # Errors
    /// [`WalkError::Param`] for a non-positive or non-finite cell or clearance, or a ground
    /// normal that is not a finite non-zero vector.
    pub fn from_points(
        points: &[Point3<f64>],
        ground: (Vector3<f64>, f64),
        params: &WalkParams,
    ) -> Result<Self, WalkError> {
        check_params(params)?;
        let (n, d) = ground;
        let len = n.norm();
        if !(len.is_finite() && len > 1e-9 && d.is_finite()) {
            return Err(WalkError::Param(format!("ground plane ({n:?}, {d})")));
        }
        let (n, d) = (n / len, d / len);
        let mut cells: HashMap<(i64, i64), (f64, usize)> = HashMap::new();
        for p in points {
            let h = n.dot(&p.coords) - d;
            if !(h.is_finite() && p.x.is_finite() && p.y.is_finite()) || h <= params.clearance {
                continue;
            }
            let key = (
                (p.x / params.cell).floor() as i64,
                (p.y / params.cell).floor() as i64,
            );
            let e = cells.entry(key).or_insert((f64::NEG_INFINITY, 0));
            e.0 = e.0.max(h);
            e.1 += 1;
        }
        Ok(ObstacleCells {
            cell: params.cell,
            clearance: params.clearance,
            min_points: params.min_points.max(1),
            cells,
        })
    }

    /// Number of blocking cells (at least `min_points` points above the clearance).
    pub fn blocking_count(&self) -> usize {
        self.cells
            .values()
            .filter(|c| c.1 >= self.min_points)
            .count()
    }

    /// The first blocking cell the footprint at `at` overlaps (cells whose centre lies
    /// within the grown rectangle plus half a cell diagonal), nearest the base origin first:
    /// (centre, height, points).
    pub fn blocking_under(&self, fp: &Footprint, at: &Stand) -> Option<(Point2<f64>, f64, usize)> {
        let hl = fp.half_length + fp.margin;
        let hw = fp.half_width + fp.margin;
        let slack = self.cell * std::f64::consts::FRAC_1_SQRT_2;
        let reach = (hl * hl + hw * hw).sqrt() + slack;
        let (c, s) = (at.yaw.cos(), at.yaw.sin());
        let lo_x = ((at.x - reach) / self.cell).floor() as i64;
        let hi_x = ((at.x + reach) / self.cell).floor() as i64;
        let lo_y = ((at.y - reach) / self.cell).floor() as i64;
        let hi_y = ((at.y + reach) / self.cell).floor() as i64;
        let mut best: Option<(f64, Point2<f64>, f64, usize)> = None;
        for ix in lo_x..=hi_x {
            for iy in lo_y..=hi_y {
                let Some(&(h, k)) = self.cells.get(&(ix, iy)) else {
                    continue;
                };
                if k < self.min_points || h <= self.clearance {
                    continue;
                }
                let centre =
                    Point2::new((ix as f64 + 0.5) * self.cell, (iy as f64 + 0.5) * self.cell);
                let d = Vector2::new(centre.x - at.x, centre.y - at.y);
                // into the chassis frame
                let (lx, ly) = (c * d.x + s * d.y, -s * d.x + c * d.y);
                if lx.abs() <= hl + slack && ly.abs() <= hw + slack {
                    let r = d.norm();
                    if best.as_ref().is_none_or(|b| r < b.0) {
                        best = Some((r, centre, h, k));
                    }
                }
            }
        }
        best.map(|(_, c, h, k)| (c, h, k))
    }
}

fn check_params(p: &WalkParams) -> Result<(), WalkError> {
    for (name, v) in [
        ("cell", p.cell),
        ("clearance", p.clearance),
        ("step", p.step),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(WalkError::Param(format!("{name} {v} must be > 0")));
        }
    }
    Ok(())
}

/// Checks a walk through `path` (base poses; two for a straight walk, three for a
/// two-segment one): every segment is sampled so that no footprint corner moves more than
/// `params.step` between checked poses (position and heading interpolated linearly, the
/// heading the short way round), and the footprint at every checked pose, start and end
/// included, must overlap no blocking cell of `cells`.
///
/// # Errors
/// [`WalkError::Param`] for fewer than two poses, a non-finite pose, a bad footprint or
/// step; [`WalkError::Blocked`] with the first blocking pose and cell.
pub fn check_walk(
    cells: &ObstacleCells,
    path: &[Stand],
    fp: &Footprint,
    params: &WalkParams,
) -> Result<WalkCheck, WalkError> {
    check_params(params)?;
    if path.len() < 2 {
        return Err(WalkError::Param(format!(
            "a walk needs at least 2 poses, got {}",
            path.len()
        )));
    }
    if path
        .iter()
        .any(|s| !(s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite()))
    {
        return Err(WalkError::Param("a non-finite pose".into()));
    }
    if ![fp.half_length, fp.half_width, fp.margin]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    {
        return Err(WalkError::Param(format!("footprint {fp:?}")));
    }
    let corner = (fp.half_length + fp.margin).hypot(fp.half_width + fp.margin);
    let mut poses = vec![path[0]];
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dyaw = wrap_angle(b.yaw - a.yaw);
        let travel = (b.x - a.x).hypot(b.y - a.y) + dyaw.abs() * corner;
        let n = ((travel / params.step).ceil() as usize).max(1);
        poses.extend((1..=n).map(|k| {
            let f = k as f64 / n as f64;
            Stand::new(
                a.x + f * (b.x - a.x),
                a.y + f * (b.y - a.y),
                a.yaw + f * dyaw,
            )
        }));
    }
    let mut along = 0.0;
    for (k, at) in poses.iter().enumerate() {
        if k > 0 {
            along += (at.x - poses[k - 1].x).hypot(at.y - poses[k - 1].y);
        }
        if let Some((cell, height, points)) = cells.blocking_under(fp, at) {
            return Err(WalkError::Blocked(Box::new(WalkBlocked {
                sample: k,
                along,
                at: *at,
                cell,
                height,
                points,
            })));
        }
    }
    Ok(WalkCheck {
        poses,
        length: along,
    })
}

impl Stand {
    /// The stand of a base pose: its position's x, y and its heading (the yaw of its x axis
    /// projected on the horizontal).
    pub fn of_pose(t: &Isometry3<f64>) -> Self {
        let x = t.rotation * Vector3::x();
        Stand::new(t.translation.x, t.translation.y, x.y.atan2(x.x))
    }
}

/// The drift of a walk that the robot's odometry does not see, and the odometry's own noise.
///
/// The machine's true motion differs from the commanded one by, per metre driven, an
/// along-track error (slip), a lateral error and a yaw error, each drawn once per walk from
/// N(0, σ) with the seeded generator: the errors grow with the distance. The odometry
/// (wheel speed and yaw rate, gyro; icp-slam's [`OdometryEkf`]) measures the commanded
/// motion with white noise of the given standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryNoise {
    /// σ of the along-track error per metre, m/m (default 0.06: the 6 % wheel slip of
    /// icp-slam's `tests/localization.rs` skid-steer model).
    pub along_per_m: f64,
    /// σ of the lateral error per metre, m/m (default 0.02; chosen here, no source).
    pub lateral_per_m: f64,
    /// σ of the yaw error per metre, rad/m (default 0.006: that test's gyro bias of
    /// 0.003 rad/s at the walking speed 0.5 m/s of [`WalkTo::speed`]).
    pub yaw_per_m: f64,
    /// White noise of the wheel speed, m/s (default 0.02, that test's).
    pub wheel_speed: f64,
    /// White noise of the wheel yaw rate, rad/s (default 0.05, that test's).
    pub wheel_yaw_rate: f64,
    /// White noise of the gyro, rad/s (default 0.003, that test's).
    pub gyro: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            along_per_m: 0.06,
            lateral_per_m: 0.02,
            yaw_per_m: 0.006,
            wheel_speed: 0.02,
            wheel_yaw_rate: 0.05,
            gyro: 0.003,
        }
    }
}

/// Parameters of [`walk_to`].
#[derive(Debug, Clone, PartialEq)]
pub struct WalkTo {
    /// The walk check's cells and steps.
    pub check: WalkParams,
    /// The chassis footprint.
    pub footprint: Footprint,
    /// Drift and odometry noise.
    pub noise: OdometryNoise,
    /// Driving speed, m/s (default 0.5).
    pub speed: f64,
    /// Turning rate on the spot, rad/s (default 0.2).
    pub turn_rate: f64,
    /// Odometry and simulation time step, s (default 0.1).
    pub dt: f64,
    /// Cabin yaws of the re-localisation swing, evenly over the full circle (default 12).
    pub swing_yaws: usize,
    /// icp-slam's localizer (default: [`LocalizerConfig::default`] with a map density of
    /// 100 points/m³ instead of 5 and a scan keep probability of 0.3 instead of 0.1, set in
    /// session 28 before any run; and an ICP degeneracy threshold of 0.002 instead of 0.01,
    /// set in session 29 after the first run: the swing scan of the stock field is almost
    /// all flat ground, which constrains height, roll and pitch only, so the yaw's
    /// eigenvalue per correspondence was 0.0093–0.0097 on every correction and each was
    /// refused as degenerate although the boulders fix the yaw).
    pub localizer: LocalizerConfig,
    /// Corrections tried on the swing scan before the localisation fails (default 4). The
    /// last accepted one moves the belief; the loop ends early once a correction moves it
    /// less than 1 cm.
    pub max_corrections: usize,
    /// Seed of the drift and the odometry noise.
    pub seed: u64,
}

impl Default for WalkTo {
    fn default() -> Self {
        WalkTo {
            check: WalkParams::default(),
            footprint: Footprint::heap(),
            noise: OdometryNoise::default(),
            speed: 0.5,
            turn_rate: 0.2,
            dt: 0.1,
            swing_yaws: 12,
            localizer: {
                let d = LocalizerConfig::default();
                LocalizerConfig {
                    map_density: 100.0,
                    keep_probability: 0.3,
                    icp: IcpConfig {
                        degeneracy_threshold: 0.002,
                        ..d.icp
                    },
                    ..d
                }
            },
            max_corrections: 4,
            seed: 0,
        }
    }
}

/// What a walk did: the checked path, the robot's beliefs and (diagnostic only, the
/// simulator's truth) how far they are from the true base pose.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkReport {
    /// The checked path (map frame): turn on the spot, drive straight, turn on the spot.
    pub path: WalkCheck,
    /// The base pose the odometry alone predicts (map frame).
    pub odometry: Isometry3<f64>,
    /// The robot's belief after the re-localisation (map frame; [`Robot::t_map_base`]).
    pub belief: Isometry3<f64>,
    /// The true base pose in the site (diagnostic).
    pub truth: Isometry3<f64>,
    /// Position error of the odometry alone against the truth, m.
    pub odometry_error_m: f64,
    /// Rotation error of the odometry alone, deg.
    pub odometry_error_deg: f64,
    /// Position error of the belief against the truth, m.
    pub localisation_error_m: f64,
    /// Rotation error of the belief, deg.
    pub localisation_error_deg: f64,
    /// Points of the re-localisation swing scan.
    pub scan_points: usize,
    /// Each correction tried: "accepted 0.312 m", "rejected 1.2 m", "no match (…)", with the
    /// ICP result's RMSE.
    pub corrections: Vec<String>,
}

/// One leg of a walk: drive `distance` (m, negative: backwards) or turn `angle` (rad).
#[derive(Debug, Clone, Copy)]
enum Leg {
    Turn(f64),
    Drive(f64),
}

/// The turn-drive-turn path from `a` to `b`: the chassis turns on the spot to the travel
/// direction (or its reverse, whichever is nearer its heading: it may drive backwards),
/// drives straight and turns to `b`'s heading. Turns under 1 mrad and drives under 1 mm are
/// left out. Returns the path's poses (start and end included) and its legs.
fn turn_drive_turn(a: &Stand, b: &Stand) -> (Vec<Stand>, Vec<Leg>) {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let dist = dx.hypot(dy);
    let mut poses = vec![*a];
    let mut legs = Vec::new();
    let mut yaw = a.yaw;
    if dist > 1e-3 {
        let ahead = dy.atan2(dx);
        let (heading, sign) = if wrap_angle(ahead - a.yaw).abs() <= std::f64::consts::FRAC_PI_2 {
            (ahead, 1.0)
        } else {
            (ahead + std::f64::consts::PI, -1.0)
        };
        let turn = wrap_angle(heading - yaw);
        if turn.abs() > 1e-3 {
            legs.push(Leg::Turn(turn));
            yaw += turn;
            poses.push(Stand::new(a.x, a.y, yaw));
        }
        legs.push(Leg::Drive(sign * dist));
        poses.push(Stand::new(b.x, b.y, yaw));
    }
    let turn = wrap_angle(b.yaw - yaw);
    if turn.abs() > 1e-3 {
        legs.push(Leg::Turn(turn));
        poses.push(Stand::new(b.x, b.y, yaw + turn));
    }
    if poses.len() == 1 {
        poses.push(*a);
    }
    (poses, legs)
}

/// Walks HEAP to `goal` (a stand in the robot's map) and re-localises it there.
///
/// 1. The turn-drive-turn path from the stand the robot believes it is at
///    ([`Robot::t_map_base`]) to `goal` is checked with [`check_walk`] against the robot's
///    map (cells above its ground plane [`Robot::ground`]); a blocked path is refused before
///    the base moves.
/// 2. The simulator moves the machine's true base ([`World::set_t_world_base`]) along the
///    commanded legs with the drift of `p.noise` (the chassis stays level; its height
///    follows the terrain under the base origin). The robot's odometry, icp-slam's
///    [`OdometryEkf`] fed the noisy wheel and gyro readings of the commanded motion, predicts
///    the new base pose; the robot's belief moves there (dead reckoning).
/// 3. A cabin swing scan at the new stand (`p.swing_yaws` yaws), in the base frame, is
///    registered against the robot's map by icp-slam's [`Localizer`] (ICP from the
///    odometry's prediction, gated by its dynamic threshold); the accepted correction sets
///    the belief. The arm keeps its joints throughout; the gripper body follows the base.
///
/// # Errors
/// [`WalkError::Param`] for bad parameters or a carried stone (a walk with a load is not
/// simulated); [`WalkError::Blocked`] (nothing moved); [`WalkError::Localisation`] when no
/// correction was accepted (the machine walked; the belief is the odometry's);
/// [`WalkError::Sim`] for a failed scan or forward kinematics.
pub fn walk_to(
    world: &mut World,
    robot: &mut Robot,
    goal: &Stand,
    p: &WalkTo,
) -> Result<WalkReport, WalkError> {
    for (name, v) in [("speed", p.speed), ("turn_rate", p.turn_rate), ("dt", p.dt)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(WalkError::Param(format!("{name} {v} must be > 0")));
        }
    }
    if p.swing_yaws == 0 || p.max_corrections == 0 {
        return Err(WalkError::Param(
            "swing_yaws and max_corrections must be > 0".into(),
        ));
    }
    if world.carried.is_some() {
        return Err(WalkError::Param(
            "a walk with a carried stone is not simulated".into(),
        ));
    }
    let sim = |e: crate::SimError| WalkError::Sim(e.to_string());
    // 1. the check, in the map, from where the robot believes it stands
    let t_start = robot.t_map_base();
    let start = Stand::of_pose(&t_start);
    let (path, legs) = turn_drive_turn(&start, goal);
    let ground = (robot.ground.normal, robot.ground.offset);
    let cells = ObstacleCells::from_points(&robot.map, ground, &p.check)?;
    let checked = check_walk(&cells, &path, &p.footprint, &p.check)?;

    // 2. the walk: truth with drift, odometry from the commanded motion
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ 0x3a1c_0d0e);
    let mut normal = |s: f64| -> f64 { s * rng.sample::<f64, _>(StandardNormal) };
    let (along, lateral, yaw_drift) = (
        normal(p.noise.along_per_m),
        normal(p.noise.lateral_per_m),
        normal(p.noise.yaw_per_m),
    );
    let mut ekf = OdometryEkf::new(EkfConfig::default())
        .map_err(|e| WalkError::Param(format!("odometry: {e}")))?;
    let (mut x, mut y, mut psi) = (0.0f64, 0.0f64, 0.0f64);
    for leg in &legs {
        let (v, w, duration) = match *leg {
            Leg::Turn(a) => (0.0, p.turn_rate.copysign(a), a.abs() / p.turn_rate),
            Leg::Drive(d) => (p.speed.copysign(d), 0.0, d.abs() / p.speed),
        };
        let mut t = 0.0;
        while t < duration - 1e-12 {
            let dt = p.dt.min(duration - t);
            t += dt;
            let (va, vl, wt) = (
                v * (1.0 + along),
                v.abs() * lateral,
                w + v.abs() * yaw_drift,
            );
            x += (va * psi.cos() - vl * psi.sin()) * dt;
            y += (va * psi.sin() + vl * psi.cos()) * dt;
            psi += wt * dt;
            let odo = |e: icp_slam::IcpError| WalkError::Sim(format!("odometry: {e}"));
            let (ws, wy, g) = (
                v + normal(p.noise.wheel_speed),
                w + normal(p.noise.wheel_yaw_rate),
                w + normal(p.noise.gyro),
            );
            ekf.predict(dt).map_err(odo)?;
            ekf.update_wheels(ws, wy).map_err(odo)?;
            ekf.update_gyro(g).map_err(odo)?;
        }
    }
    let t_true0 = world.t_world_base();
    let planar = Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi),
    );
    let mut truth = t_true0 * planar;
    let terrain = world.site.terrain();
    if let (Some(h0), Some(h1)) = (
        terrain.height_at(t_true0.translation.x, t_true0.translation.y),
        terrain.height_at(truth.translation.x, truth.translation.y),
    ) {
        truth.translation.z += h1 - h0;
    }
    world.set_t_world_base(truth);
    let t_odom_base = ekf.pose();
    let odometry = t_start * t_odom_base;
    robot.set_t_map_base(odometry);
    robot.pose_gripper_body(world).map_err(sim)?;

    // 3. the swing scan at the new stand, registered against the map
    let n = p.swing_yaws;
    let yaws: Vec<f64> = (0..n)
        .map(|k| -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / n as f64)
        .collect();
    let scan_map = robot.swing(world, &yaws, None).map_err(sim)?;
    let scan_base: Vec<Point3<f64>> = scan_map
        .iter()
        .map(|q| robot.rig.point_to_base(q))
        .collect();
    let cfg = LocalizerConfig {
        seed: p.seed,
        ..p.localizer.clone()
    };
    let mut loc = Localizer::new(&robot.map, t_start, cfg)
        .map_err(|e| WalkError::Localisation(format!("map: {e}")))?;
    let mut corrections = Vec::new();
    let mut accepted = false;
    for _ in 0..p.max_corrections {
        let (c, r) = loc
            .correct(&scan_base, &t_odom_base)
            .map_err(|e| WalkError::Localisation(format!("ICP: {e}")))?;
        let (text, done) = match c {
            Correction::Accepted(m) => {
                accepted = true;
                (format!("accepted {m:.3} m"), m < 0.01)
            }
            Correction::Rejected(m) => (format!("rejected {m:.3} m"), false),
            Correction::NoMatch(s) => (format!("no match ({s:?})"), false),
        };
        corrections.push(format!("{text}, rmse {:.3} m", r.rmse));
        if done {
            break;
        }
    }
    let belief = loc.t_world_base(&t_odom_base);
    let err = |t: &Isometry3<f64>| {
        (
            (t.translation.vector - truth.translation.vector).norm(),
            t.rotation.angle_to(&truth.rotation).to_degrees(),
        )
    };
    if !accepted {
        return Err(WalkError::Localisation(format!(
            "no correction accepted of {}: {}",
            corrections.len(),
            corrections.join("; ")
        )));
    }
    robot.set_t_map_base(belief);
    robot.pose_gripper_body(world).map_err(sim)?;
    let (odometry_error_m, odometry_error_deg) = err(&odometry);
    let (localisation_error_m, localisation_error_deg) = err(&belief);
    Ok(WalkReport {
        path: checked,
        odometry,
        belief,
        truth,
        odometry_error_m,
        odometry_error_deg,
        localisation_error_m,
        localisation_error_deg,
        scan_points: scan_base.len(),
        corrections,
    })
}

/// The stock field of the walk's tests and example: gentle terrain (26 m × 18 m, the wall
/// mission's 3 cm amplitude, `seed`), fixture boulders 0–9 in two rows beside the x axis
/// (y = 5.0 m at x = −5 … 10 m, y = −5.5 m at x = −4 … 8 m), settled; HEAP at the origin
/// with its arm parked at (4.5, 0, 3.0) m and its map from a 6° mapping swing. Returns the
/// world, the robot and the boulders' ids (in that order).
///
/// # Errors
/// The fixtures cannot be read, the site or HEAP cannot be set up, or the swing failed.
pub fn stock_field(
    seed: u64,
) -> Result<(World, Robot, Vec<crate::site::StoneId>), crate::SimError> {
    use crate::site::{Site, SiteParams, StillParams, TerrainParams};
    let mut site = Site::new(SiteParams {
        terrain: TerrainParams {
            size_x: 26.0,
            size_y: 18.0,
            amplitude: 0.03,
            seed,
            ..Default::default()
        },
        ..Default::default()
    })?;
    let set = crate::stones::load_set(&crate::stones::fixtures_dir().join("boulders"))?;
    let spots = [
        (-5.0, 5.0),
        (-2.0, 5.0),
        (1.0, 5.0),
        (4.0, 5.0),
        (7.0, 5.0),
        (10.0, 5.0),
        (-4.0, -5.5),
        (0.0, -5.5),
        (4.0, -5.5),
        (8.0, -5.5),
    ];
    let mut ids = Vec::new();
    for (k, ((x, y), (_, stone))) in spots.iter().zip(&set).enumerate() {
        ids.push(site.lay_stone(&format!("b{k}"), stone, *x, *y, 0.7 * k as f64)?);
    }
    site.settle_still(&StillParams::default());
    let (mut world, mut robot) =
        crate::field::setup_heap(site, &Point3::new(4.5, 0.0, 3.0), 100, 2, seed)?;
    let (map, _, _) = robot.swing_map(&mut world, 6f64.to_radians())?;
    robot.map = map;
    Ok((world, robot, ids))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Flat ground (z within ±2 cm) over 20 m × 12 m every 5 cm, plus a boulder of radius
    /// `r` (a hemisphere of points) at each of `stones`.
    fn map(stones: &[(f64, f64, f64)]) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts = Vec::new();
        for i in 0..400 {
            for j in 0..240 {
                let (x, y) = (-6.0 + 0.05 * i as f64, -6.0 + 0.05 * j as f64);
                pts.push(Point3::new(x, y, rng.random_range(-0.02..0.02)));
            }
        }
        for &(cx, cy, r) in stones {
            for i in 0..40 {
                for j in 0..20 {
                    let a = i as f64 / 40.0 * std::f64::consts::TAU;
                    let e = j as f64 / 20.0 * std::f64::consts::FRAC_PI_2;
                    pts.push(Point3::new(
                        cx + r * e.cos() * a.cos(),
                        cy + r * e.cos() * a.sin(),
                        r * e.sin(),
                    ));
                }
            }
        }
        pts
    }

    fn cells(pts: &[Point3<f64>]) -> ObstacleCells {
        ObstacleCells::from_points(pts, (Vector3::z(), 0.0), &WalkParams::default()).unwrap()
    }

    #[test]
    fn a_walk_on_free_ground_is_accepted() {
        // a boulder 3 m beside the path (the grown footprint reaches 1.8 m to the side)
        let c = cells(&map(&[(3.0, 3.5, 0.4)]));
        assert!(c.blocking_count() > 0);
        let fp = Footprint::heap();
        let path = [Stand::new(0.0, 0.0, 0.0), Stand::new(6.0, 0.0, 0.0)];
        let ok = check_walk(&c, &path, &fp, &WalkParams::default()).expect("free walk");
        assert!((ok.length - 6.0).abs() < 1e-9);
        assert!(ok.poses.len() >= 61, "{} poses", ok.poses.len());
        assert_eq!(*ok.poses.last().unwrap(), path[1]);
        // pebbles (0.1 m high) do not block
        let c = cells(&map(&[(3.0, 0.0, 0.1)]));
        check_walk(&c, &path, &fp, &WalkParams::default()).expect("pebble only");
    }

    #[test]
    fn a_walk_through_a_stone_is_refused_where_the_chassis_meets_it() {
        let c = cells(&map(&[(5.0, 0.3, 0.4)]));
        let fp = Footprint::heap();
        let path = [Stand::new(0.0, 0.0, 0.0), Stand::new(8.0, 0.0, 0.0)];
        let err = check_walk(&c, &path, &fp, &WalkParams::default()).unwrap_err();
        let WalkError::Blocked(b) = &err else {
            panic!("{err}");
        };
        // the grown front edge (2.5 m ahead) meets the boulder's near side (4.6 m) at
        // about 2.1 m along (within a cell and a step)
        assert!((b.along - 2.1).abs() < 0.3, "{err}");
        assert!(
            (b.cell.x - 4.6).abs() < 0.3 && (b.cell.y - 0.3).abs() < 0.5,
            "{err}"
        );
        assert!(b.height > 0.15 && b.height <= 0.4 + 1e-9, "{err}");
        assert!(err.to_string().contains("walk blocked"), "{err}");
        // a two-segment detour around it (the boulder 3.3 m beside the second leg)
        let detour = [
            Stand::new(0.0, 0.0, 0.0),
            Stand::new(0.0, -3.0, 0.0),
            Stand::new(8.0, -3.0, 0.0),
        ];
        check_walk(&c, &detour, &fp, &WalkParams::default()).expect("detour");
        // turning on the spot sweeps the corners: a stone 2.4 m ahead of a corner's turn
        let c = cells(&map(&[(0.3, 2.4, 0.3)]));
        let here = Stand::new(0.0, 0.0, 0.0);
        check_walk(&c, &[here, here], &fp, &WalkParams::default()).expect("clear standing");
        let turn = [here, Stand::new(0.0, 0.0, 1.2)];
        assert!(matches!(
            check_walk(&c, &turn, &fp, &WalkParams::default()),
            Err(WalkError::Blocked(_))
        ));
    }

    #[test]
    fn bad_walks_are_parameter_errors() {
        let c = cells(&map(&[]));
        assert_eq!(c.blocking_count(), 0);
        let fp = Footprint::heap();
        let p = WalkParams::default();
        let one = [Stand::new(0.0, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &one, &fp, &p),
            Err(WalkError::Param(_))
        ));
        let nan = [Stand::new(0.0, 0.0, 0.0), Stand::new(f64::NAN, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &nan, &fp, &p),
            Err(WalkError::Param(_))
        ));
        let bad = WalkParams { step: 0.0, ..p };
        let two = [Stand::new(0.0, 0.0, 0.0), Stand::new(1.0, 0.0, 0.0)];
        assert!(matches!(
            check_walk(&c, &two, &fp, &bad),
            Err(WalkError::Param(_))
        ));
        assert!(ObstacleCells::from_points(&[], (Vector3::zeros(), 0.0), &p).is_err());
    }
}
