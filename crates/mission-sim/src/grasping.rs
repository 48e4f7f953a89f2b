//! Grasping in the simulated site: jaws closing onto the TRUE stone, a force-limited friction
//! check of the real contacts and a seeded slip model, then a kinematic carry.
//!
//! The planner chose the grasp on its reconstruction; here the simulator decides what really
//! happens. HEAP's jaws are mechanically linked and driven by one hydraulic actuator (one DoF,
//! §4.4): [`grasp_coupled`] closes both jaws at one common hinge angle in small steps (rays
//! from the inner faces against the site's solids, [`close_jaws_coupled`]). The jaw that
//! touches the stone first pushes it along the ground until the other jaw touches too — if
//! the actuator's torque limit can overcome the stone's ground friction and the stone does not
//! run into a neighbour; a jaw that meets the terrain or another body first stalls the
//! actuator, and the grasp misses. With both jaws on the stone the actuator stalls at its
//! torque limit and keeps that squeeze: equal jaw forces `τ_max / (r_left + r_right)` from the
//! contacts' lever arms about the hinges. (The older [`grasp`] closes each jaw on its own onto
//! the unmoved stone with a fixed jaw force.) If both jaws touch the same stone,
//! the contacts are judged like a two-finger soft-contact grasp with flat pads: the line
//! between the contacts must lie in the friction cone around each pad's normal, the friction force `2 μ F_jaw` must carry the
//! weight, and the torsional capacity must carry the gravity moment about the jaw axis. The
//! smaller of the two load margins `s` gives the slip probability `1 / (1 + exp(k (s − 1)))`,
//! drawn with a seeded generator: a badly held stone slips and drops by itself. The robot
//! detects a slip the way HEAP does (§4.5.3): the measured load drops while lifting
//! ([`measured_load`]).

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use grasp2jaw::{Gripper, Jaw};

use crate::error::{Result, SimError};
use crate::site::{HitTarget, Site, StoneId};

/// Parameters of the slip model.
#[derive(Debug, Clone, PartialEq)]
pub struct SlipParams {
    /// Clamping force of one jaw, N, for [`load_margin`] (the fixed-force model). The
    /// coupled closing of [`grasp`] derives the squeeze from `max_closing_torque_nm` and the
    /// contacts' lever arms instead.
    pub jaw_force_n: f64,
    /// Limit of HEAP's one closing actuator as the largest sum of both hinges' closing
    /// torques, N m (the jaws are linked, §4.4; 120 kN m as in grasp2jaw's rapier lift
    /// harness: 60 kN per jaw for contacts 1 m from the hinges).
    pub max_closing_torque_nm: f64,
    /// Jaw–rock friction coefficient (steel on rock).
    pub friction: f64,
    /// Torsional friction length of a jaw contact patch, m.
    pub torsional_length: f64,
    /// Steepness `k` of the slip probability around margin 1.
    pub steepness: f64,
    /// Std of the load-cell reading, N.
    pub load_sigma_n: f64,
    /// Jaw sample points along the jaw length (fractions from pivot to tip).
    pub jaw_fractions: Vec<f64>,
    /// Jaw sample offsets across the jaw width, as fractions of the half width.
    pub jaw_width_fractions: Vec<f64>,
    /// In the coupled closing, the pushing jaw's contact normal is its pad normal at the
    /// stage where the closing stopped (the pad turned while pushing); `false` keeps the
    /// normal of its first touch (session 11 and before).
    pub pusher_normal_at_stall: bool,
}

impl Default for SlipParams {
    fn default() -> Self {
        SlipParams {
            jaw_force_n: 40_000.0,
            max_closing_torque_nm: 120_000.0,
            friction: 0.5,
            torsional_length: 0.15,
            steepness: 4.0,
            load_sigma_n: 200.0,
            jaw_fractions: vec![0.35, 0.5, 0.65, 0.8, 0.95],
            jaw_width_fractions: vec![-0.8, 0.0, 0.8],
            pusher_normal_at_stall: true,
        }
    }
}

/// A closing jaw as the slip model sees it: its inner face at a sequence of hinge angles
/// (from the approach opening towards closed), TCP frame.
#[derive(Debug, Clone, PartialEq)]
pub struct JawFace {
    /// Per closing step: points on the inner face and the direction the face pushes (unit).
    pub stages: Vec<(Vec<Point3<f64>>, Vector3<f64>)>,
    /// Largest distance a face point moves between two stages, m (ray length per stage).
    pub step: f64,
    /// The jaw's hinge point, TCP frame (lever arms of the closing torque).
    pub pivot: Point3<f64>,
    /// Hinge rotation between two stages, rad (stage `k` is the opening angle minus
    /// `k · angle_step`; both jaws of a coupled gripper share the stage index).
    pub angle_step: f64,
}

/// The jaws of `gripper` closing from opening angle `theta` in 1° hinge steps down to the
/// gripper's smallest angle, sampled at `fr.jaw_fractions` × `fr.jaw_width_fractions` on each
/// inner face (TCP frame). Both jaws get the same number of stages (one actuator).
pub fn jaw_faces(gripper: &Gripper, theta: f64, fr: &SlipParams) -> [JawFace; 2] {
    let p = gripper.params();
    let dphi = 1f64.to_radians();
    let mk = |jaw: Jaw| {
        let s = jaw.sign();
        let pivot = gripper.pivot(jaw);
        let mut stages = Vec::new();
        let mut phi = theta;
        while phi > gripper.min_opening_angle() {
            let d = Vector3::new(-phi.cos(), s * phi.sin(), 0.0);
            let mut points = Vec::new();
            for f in &fr.jaw_fractions {
                for w in &fr.jaw_width_fractions {
                    points.push(
                        pivot + d * (p.jaw_length * f) + Vector3::z() * (w * p.jaw_width / 2.0),
                    );
                }
            }
            stages.push((points, gripper.jaw_push_direction(jaw, phi)));
            phi -= dphi;
        }
        JawFace {
            stages,
            step: p.jaw_length * dphi * 1.5,
            pivot,
            angle_step: dphi,
        }
    };
    [mk(Jaw::Left), mk(Jaw::Right)]
}

/// One real jaw contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JawContact {
    /// Contact point, world frame.
    pub point: Point3<f64>,
    /// Outward surface normal of the touched body, world frame.
    pub normal: Vector3<f64>,
    /// What the jaw touched.
    pub target: HitTarget,
}

/// What closing the jaws did.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspOutcome {
    /// The stone is held; `t_tcp_stone` is the true relative pose at closing.
    Held {
        /// The held stone.
        stone: StoneId,
        /// True stone pose in the TCP frame.
        t_tcp_stone: Isometry3<f64>,
        /// Load margin of the real contacts (≥ 1: holds by the static model).
        margin: f64,
    },
    /// The jaws closed on a stone but it slipped out while lifting.
    Slipped {
        /// The stone that slipped.
        stone: StoneId,
        /// Load margin of the real contacts.
        margin: f64,
    },
    /// The jaws did not close on one stone (empty, terrain, or two different bodies).
    Missed {
        /// What the jaws touched, for the log.
        reason: String,
    },
}

/// Closes both jaws from `t_world_tcp` and returns each jaw's first contact with a solid.
///
/// # Errors
/// Non-finite poses (from the site's ray cast).
pub fn close_jaws(
    site: &Site,
    t_world_tcp: &Isometry3<f64>,
    jaws: &[JawFace; 2],
) -> Result<[Option<JawContact>; 2]> {
    let mut out = [None, None];
    for (k, jaw) in jaws.iter().enumerate() {
        // close stage by stage; the first stage whose face meets a solid within one step
        // is the contact (the pad's push direction of that stage is returned as normal)
        for (points, push) in &jaw.stages {
            if let Some(c) = jaw_hit(site, t_world_tcp, points, push, jaw.step, None)? {
                out[k] = Some(c);
                break;
            }
        }
    }
    Ok(out)
}

/// What the coupled (one-DoF) closing of [`close_jaws_coupled`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledClosing {
    /// Each jaw's contact when the closing stopped (world frame; a pushed stone's contacts
    /// are on its pushed pose).
    pub contacts: [Option<JawContact>; 2],
    /// Closing stage (common hinge step) at which the jaws stopped.
    pub stage: usize,
    /// The stone the first-touching jaw pushed, if any.
    pub pushed: Option<StoneId>,
    /// Horizontal displacement of the pushed stone, world frame, m.
    pub push: Vector3<f64>,
    /// Squeeze force per jaw when both jaws touch, N (0 otherwise).
    pub jaw_force_n: f64,
    /// Why the actuator stalled before both jaws touched (None: both touched, or the jaws
    /// closed completely without touching).
    pub stall: Option<String>,
}

fn lever_arm(t_world_tcp: &Isometry3<f64>, pivot: &Point3<f64>, c: &JawContact) -> f64 {
    // the hinge axis is the TCP z axis; the pad pushes along -normal
    let r = t_world_tcp.inverse_transform_point(&c.point) - pivot;
    let f = t_world_tcp.inverse_transform_vector(&-c.normal);
    (r.x * f.y - r.y * f.x).abs()
}

/// First contact of jaw face `points` (TCP frame) moving along `push` (TCP frame) by one
/// step, with stone `shifted.0` translated by `shifted.1` (`None`: the site as it is).
fn jaw_hit(
    site: &Site,
    t_world_tcp: &Isometry3<f64>,
    points: &[Point3<f64>],
    push: &Vector3<f64>,
    step: f64,
    shifted: Option<(StoneId, Vector3<f64>)>,
) -> Result<Option<JawContact>> {
    let dir = t_world_tcp.rotation * push;
    let mut best: Option<(f64, JawContact)> = None;
    for p in points {
        let o = t_world_tcp * p;
        let h = match shifted {
            Some((id, v)) => site.raycast_solids_shifted(&o, &dir, step, id, &v)?,
            None => site.raycast_solids(&o, &dir, step)?,
        };
        if let Some(h) = h
            && best.as_ref().is_none_or(|b| h.distance < b.0)
        {
            best = Some((
                h.distance,
                JawContact {
                    point: h.point,
                    normal: -dir,
                    target: h.target,
                },
            ));
        }
    }
    Ok(best.map(|b| b.1))
}

/// Closes both jaws together (one commanded hinge angle, HEAP's single actuator) from
/// `t_world_tcp`, without changing the site: the first jaw to touch a stone pushes it
/// horizontally, stage by stage, until the other jaw touches (the result says how far).
///
/// The actuator stalls — and the closing stops with fewer than two contacts — when a jaw
/// touches the terrain or a non-stone body first, when pushing the stone needs more hinge
/// torque than `max_closing_torque_nm` (ground friction `μ m g` times the pushing jaw's
/// lever arm; μ is the mean of the site's stone and terrain friction, rapier's combine
/// rule), or when the pushed stone would penetrate a neighbour 2 cm deeper than before the
/// push.
///
/// # Errors
/// Non-finite poses (from the site's ray cast); jaws with different stage counts.
pub fn close_jaws_coupled(
    site: &Site,
    t_world_tcp: &Isometry3<f64>,
    jaws: &[JawFace; 2],
    p: &SlipParams,
) -> Result<CoupledClosing> {
    if jaws[0].stages.len() != jaws[1].stages.len() {
        return Err(SimError::param(
            "jaw faces",
            format!(
                "coupled jaws need the same stages, got {} and {}",
                jaws[0].stages.len(),
                jaws[1].stages.len()
            ),
        ));
    }
    let mu = 0.5 * (site.params().stone_friction + site.params().terrain_friction);
    let mut out = CoupledClosing {
        contacts: [None, None],
        stage: 0,
        pushed: None,
        push: Vector3::zeros(),
        jaw_force_n: 0.0,
        stall: None,
    };
    let mut arms = [0.0; 2];
    // the pushed stone's overlap with neighbours before the push
    let mut base_depth = 0.0;
    // the jaw that pushes and the index of its contact
    let mut pusher: Option<usize> = None;
    for s in 0..jaws[0].stages.len() {
        out.stage = s;
        if let (Some(k), Some(id)) = (pusher, out.pushed) {
            // this stage's hinge step carries the contact (and the stone) along the pad's
            // push direction; the ground takes the vertical part
            let dir = t_world_tcp.rotation * jaws[k].stages[s].1;
            let h = Vector3::new(dir.x, dir.y, 0.0);
            let v = out.push + h * arms[k] * jaws[k].angle_step;
            // only new overlap counts: resting stones may already touch (and the
            // solver leaves them slightly interpenetrating)
            let depth = site.stone_penetration_shifted(id, &v)? - base_depth;
            if depth > 0.02 {
                out.stall = Some(format!(
                    "pushed stone {} ran into a neighbour after {:.2} m",
                    id.0,
                    out.push.norm()
                ));
                break;
            }
            out.push = v;
        }
        let shifted = out.pushed.map(|id| (id, out.push));
        for k in 0..2 {
            if out.contacts[k].is_none() {
                let (points, push) = &jaws[k].stages[s];
                if let Some(c) = jaw_hit(site, t_world_tcp, points, push, jaws[k].step, shifted)? {
                    arms[k] = lever_arm(t_world_tcp, &jaws[k].pivot, &c);
                    out.contacts[k] = Some(c);
                }
            }
        }
        let touching: Vec<usize> = (0..2).filter(|&k| out.contacts[k].is_some()).collect();
        match touching[..] {
            [_, _] => break,
            [k] => {
                let Some(c) = out.contacts[k] else { break };
                match c.target {
                    HitTarget::Stone(id) if out.pushed.is_none() => {
                        let m = site
                            .stones()
                            .get(id.0)
                            .map(|st| st.mass.mass)
                            .unwrap_or(0.0);
                        let need = mu * m * 9.81 * arms[k];
                        if need > p.max_closing_torque_nm {
                            out.stall = Some(format!(
                                "jaw {k} cannot push stone {} ({need:.0} N m needed)",
                                id.0
                            ));
                            break;
                        }
                        out.pushed = Some(id);
                        pusher = Some(k);
                        base_depth = site.stone_penetration_shifted(id, &Vector3::zeros())?;
                    }
                    HitTarget::Stone(_) => {}
                    other => {
                        out.stall = Some(format!("jaw {k} stalled on {other:?}"));
                        break;
                    }
                }
            }
            _ => {}
        }
    }
    // the pusher's contact moved with the stone, and its pad turned on with the hinge: the
    // contact normal of a flat pad is the pad's normal at the stage where the closing
    // stopped, not at first touch (the pad turns by one hinge step per pushed stage)
    if let Some(k) = pusher
        && let Some(c) = out.contacts[k].as_mut()
    {
        c.point += out.push;
        if p.pusher_normal_at_stall
            && let Some((_, push)) = jaws[k].stages.get(out.stage)
        {
            c.normal = -(t_world_tcp.rotation * push);
        }
    }
    if out.contacts.iter().all(Option::is_some) {
        let r = (arms[0] + arms[1]).max(1e-3);
        out.jaw_force_n = p.max_closing_torque_nm / r;
    }
    Ok(out)
}

/// Closes HEAP's coupled jaws at `t_world_tcp` ([`close_jaws_coupled`]), commits the push to
/// the site (the stone really moved), judges the real contacts with the stalled actuator's
/// squeeze and draws the slip. Returns the outcome and the closing record.
///
/// # Errors
/// Bad poses; an unknown stone id from the site.
pub fn grasp_coupled(
    site: &mut Site,
    t_world_tcp: &Isometry3<f64>,
    jaws: &[JawFace; 2],
    p: &SlipParams,
    rng: &mut ChaCha8Rng,
) -> Result<(GraspOutcome, CoupledClosing)> {
    let c = close_jaws_coupled(site, t_world_tcp, jaws, p)?;
    if let Some(id) = c.pushed
        && c.push.norm() > 0.0
    {
        let t = site.stone_pose(id)?;
        site.set_stone_pose(id, &(Translation3::from(c.push) * t))?;
    }
    let (Some(a), Some(b)) = (c.contacts[0], c.contacts[1]) else {
        let reason = format!(
            "jaw contacts: left {:?}, right {:?}{}",
            c.contacts[0].map(|x| x.target),
            c.contacts[1].map(|x| x.target),
            c.stall
                .as_ref()
                .map(|s| format!(" ({s})"))
                .unwrap_or_default()
        );
        return Ok((GraspOutcome::Missed { reason }, c));
    };
    let out = judge_contacts(site, t_world_tcp, [a, b], p, c.jaw_force_n, rng)?;
    Ok((out, c))
}

/// Judges two real jaw contacts: a miss unless both touch the same stone, otherwise the load
/// margin at squeeze force `jaw_force` (N per jaw) and one slip draw from `rng`.
fn judge_contacts(
    site: &Site,
    t_world_tcp: &Isometry3<f64>,
    contacts: [JawContact; 2],
    p: &SlipParams,
    jaw_force: f64,
    rng: &mut ChaCha8Rng,
) -> Result<GraspOutcome> {
    let stone = match (contacts[0].target, contacts[1].target) {
        (HitTarget::Stone(x), HitTarget::Stone(y)) if x == y => x,
        (ta, tb) => {
            return Ok(GraspOutcome::Missed {
                reason: format!("jaws touched {ta:?} and {tb:?}"),
            });
        }
    };
    let s = site
        .stones()
        .get(stone.0)
        .ok_or_else(|| SimError::UnknownId {
            kind: "stone",
            id: stone.0.to_string(),
        })?;
    let t_world_stone = site.stone_pose(stone)?;
    let com = t_world_stone * s.mass.com;
    let margin = margin_with_force(&contacts, s.mass.mass, &com, p, jaw_force);
    if crate::field::trace_enabled() {
        let axis = (contacts[1].point - contacts[0].point)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::zeros);
        let off = |k: usize, dir: Vector3<f64>| {
            dir.dot(&-contacts[k].normal)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        };
        let tcp = |k: usize| t_world_tcp.inverse_transform_point(&contacts[k].point);
        eprintln!(
            "[trace] grasp contacts: squeeze line {:.1} / {:.1} deg off the pads (cone {:.1}), contacts in TCP {:?} {:?}, margin {margin:.2}",
            off(0, axis),
            off(1, -axis),
            p.friction.atan().to_degrees(),
            tcp(0).coords.as_slice(),
            tcp(1).coords.as_slice()
        );
    }
    if rng.random::<f64>() < slip_probability(margin, p) {
        Ok(GraspOutcome::Slipped { stone, margin })
    } else {
        Ok(GraspOutcome::Held {
            stone,
            t_tcp_stone: t_world_tcp.inverse() * t_world_stone,
            margin,
        })
    }
}

/// Load margin of a two-jaw grasp on a body of `mass` with its CoM at `com` (world), the
/// contact normals being the pads' normals: 0 if the squeeze line leaves a friction cone, otherwise
/// min(friction capacity / weight, torsional capacity / gravity moment about the jaw axis).
pub fn load_margin(
    contacts: &[JawContact; 2],
    mass: f64,
    com: &Point3<f64>,
    p: &SlipParams,
) -> f64 {
    // A flat jaw pad touching the stone: the contact normal is the pad's normal (its push
    // direction). Two contacts can only squeeze along the line joining them, so that line
    // must lie in both friction cones around the pads' normals.
    margin_with_force(contacts, mass, com, p, p.jaw_force_n)
}

/// [`load_margin`] with a given squeeze force per jaw, N.
pub fn margin_with_force(
    contacts: &[JawContact; 2],
    mass: f64,
    com: &Point3<f64>,
    p: &SlipParams,
    jaw_force: f64,
) -> f64 {
    let cone = p.friction.atan();
    let axis = contacts[1].point - contacts[0].point;
    let Some(axis) = axis.try_normalize(1e-6) else {
        return 0.0;
    };
    for (k, dir) in [(0, axis), (1, -axis)] {
        let cos = dir.dot(&-contacts[k].normal).clamp(-1.0, 1.0);
        if cos.acos() > cone {
            return 0.0;
        }
    }
    let w = mass * 9.81;
    let f_cap = 2.0 * p.friction * jaw_force;
    // gravity moment about the line through both contacts
    let r = com - contacts[0].point;
    let tau = r.cross(&Vector3::new(0.0, 0.0, -w)).dot(&axis).abs();
    let tau_cap = 2.0 * p.friction * jaw_force * p.torsional_length;
    let m_force = f_cap / w;
    let m_torque = if tau > 1e-9 {
        tau_cap / tau
    } else {
        f64::INFINITY
    };
    m_force.min(m_torque)
}

/// Squeeze geometry of two jaw contacts with flat pads: how far the line joining the contacts
/// leans out of each pad's push direction, and how far apart the contacts lie across the pad
/// width. A flat pad can only push along its normal (plus friction), so the squeeze holds by
/// friction only while both angles stay inside the friction cone `atan μ`
/// ([`margin_with_force`] returns 0 otherwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Squeeze {
    /// Angle between the contact line and the left and right pad's push direction, rad.
    pub off: [f64; 2],
    /// Separation of the two contacts along the TCP z axis (across the pad width), m.
    pub across: f64,
    /// Separation of the two contacts along the TCP x axis (the approach axis), m.
    pub along: f64,
}

impl std::fmt::Display for Squeeze {
    /// "L/R deg off the pads, A m across" (one decimal place of a degree, cm).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1}/{:.1} deg off the pads, {:.2} m across",
            self.off[0].to_degrees(),
            self.off[1].to_degrees(),
            self.across
        )
    }
}

impl Squeeze {
    /// The larger of the two pads' angles, rad.
    pub fn worst(&self) -> f64 {
        self.off[0].max(self.off[1])
    }
}

/// [`Squeeze`] of contacts `points` (TCP frame, left jaw first) pushed by pads whose push
/// directions are `push` (TCP frame, unit, towards the object). `None` if the points coincide.
pub fn squeeze_geometry(points: [Point3<f64>; 2], push: [Vector3<f64>; 2]) -> Option<Squeeze> {
    let d = points[1] - points[0];
    let axis = d.try_normalize(1e-9)?;
    // reorient's squeeze angles take the object's outward normals (= −push); a zero push
    // direction counts as along the squeeze line (0 off)
    let normal = |p: &Vector3<f64>, dir: Vector3<f64>| -p.try_normalize(1e-12).unwrap_or(dir);
    let off = reorient::squeeze_angles(points, [normal(&push[0], axis), normal(&push[1], -axis)])?;
    Some(Squeeze {
        off,
        across: d.z.abs(),
        along: d.x.abs(),
    })
}

/// The [`Squeeze`] of a planned grasp as the robot predicts it: the planner's contacts on its
/// model (TCP frame) with the flat pads' push directions at the planned contact angles.
pub fn predicted_squeeze(gripper: &Gripper, g: &grasp2jaw::RankedGrasp) -> Option<Squeeze> {
    let inv = g.t_map_tcp_place.inverse();
    let pts = [
        inv * g.contacts_place[0].point,
        inv * g.contacts_place[1].point,
    ];
    let push = [
        gripper.jaw_push_direction(Jaw::Left, g.contact_angles[0]),
        gripper.jaw_push_direction(Jaw::Right, g.contact_angles[1]),
    ];
    squeeze_geometry(pts, push)
}

/// The [`Squeeze`] of the real contacts of a closing (`None` unless both jaws touch), with the
/// pads' push directions taken from the contact normals (the pad normals, see [`JawContact`]).
pub fn closing_squeeze(t_world_tcp: &Isometry3<f64>, c: &CoupledClosing) -> Option<Squeeze> {
    let (Some(a), Some(b)) = (c.contacts[0], c.contacts[1]) else {
        return None;
    };
    let inv = t_world_tcp.inverse();
    squeeze_geometry(
        [inv * a.point, inv * b.point],
        [inv * -a.normal, inv * -b.normal],
    )
}

/// Slip probability for a load margin.
pub fn slip_probability(margin: f64, p: &SlipParams) -> f64 {
    if margin <= 0.0 {
        return 1.0;
    }
    1.0 / (1.0 + (p.steepness * (margin - 1.0)).exp())
}

/// Closes each jaw on its own onto the unmoved stone at `t_world_tcp` (the independent-jaw
/// model, fixed force `jaw_force_n`), judges the real contacts and draws the slip. The
/// missions use [`grasp_coupled`].
///
/// # Errors
/// Bad poses; an unknown stone id from the site.
pub fn grasp(
    site: &Site,
    t_world_tcp: &Isometry3<f64>,
    jaws: &[JawFace; 2],
    p: &SlipParams,
    rng: &mut ChaCha8Rng,
) -> Result<GraspOutcome> {
    let c = close_jaws(site, t_world_tcp, jaws)?;
    let (Some(a), Some(b)) = (c[0], c[1]) else {
        return Ok(GraspOutcome::Missed {
            reason: format!(
                "jaw contacts: left {:?}, right {:?}",
                c[0].map(|x| x.target),
                c[1].map(|x| x.target)
            ),
        });
    };
    // load_margin's squeeze force is p.jaw_force_n
    judge_contacts(site, t_world_tcp, [a, b], p, p.jaw_force_n, rng)
}

/// The gripper load cell: weight of the held stone (0 if nothing is held) plus noise, N.
pub fn measured_load(
    site: &Site,
    held: Option<StoneId>,
    p: &SlipParams,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let m = held
        .and_then(|id| site.stones().get(id.0))
        .map(|s| s.mass.mass)
        .unwrap_or(0.0);
    let n: f64 = StandardNormal.sample(rng);
    m * 9.81 + n * p.load_sigma_n
}

/// Points hashed on a cubic grid for radius queries (the neighbour checks of the pick loop).
#[derive(Debug, Clone, Default)]
pub struct PointHash {
    cell: f64,
    cells: std::collections::HashMap<(i64, i64, i64), Vec<Point3<f64>>>,
}

impl PointHash {
    /// Hashes `points` on cells of edge `cell` (m; clamped to at least 1 mm).
    pub fn new(points: &[Point3<f64>], cell: f64) -> Self {
        let cell = cell.max(1e-3);
        let mut h = PointHash {
            cell,
            cells: std::collections::HashMap::new(),
        };
        for p in points {
            h.cells.entry(h.key(p)).or_default().push(*p);
        }
        h
    }

    fn key(&self, p: &Point3<f64>) -> (i64, i64, i64) {
        (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
            (p.z / self.cell).floor() as i64,
        )
    }

    /// Whether a point lies within `r` (≤ the cell edge) of `p`.
    pub fn any_within(&self, p: &Point3<f64>, r: f64) -> bool {
        let (i, j, k) = self.key(p);
        let r2 = r * r;
        for di in -1..=1 {
            for dj in -1..=1 {
                for dk in -1..=1 {
                    if let Some(v) = self.cells.get(&(i + di, j + dj, k + dk))
                        && v.iter().any(|q| (q - p).norm_squared() <= r2)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Every hashed point.
    pub fn points(&self) -> impl Iterator<Item = &Point3<f64>> {
        self.cells.values().flatten()
    }
}

/// Map points around a stone that belong neither to the stone nor to the terrain: the
/// neighbours the jaws and the pushed stone can meet ([`neighbour_risk`]).
///
/// A map point is the stone's own if it lies within `own_radius` of one of `own` (points on
/// the robot's model of the stone, world frame, at its believed pose and at earlier believed
/// poses whose map points are still in the map). It is terrain if it lies less than
/// `ground_clearance` above the lowest map point of the 0.3 m columns around it (3 × 3).
///
/// With `extrude`, each neighbour point (one per 5 cm cell) is also copied downwards every
/// 5 cm to that terrain height plus `ground_clearance`: a LiDAR on the cabin sees the tops of
/// the stones, not the gaps between them, and what lies under a seen stone surface is taken
/// to be stone.
pub fn neighbour_points_extruded(
    map: &[Point3<f64>],
    own: &[Point3<f64>],
    own_radius: f64,
    ground_clearance: f64,
    extrude: bool,
) -> Vec<Point3<f64>> {
    let (pts, ground) = neighbours_and_ground(map, own, own_radius, ground_clearance);
    if !extrude {
        return pts;
    }
    let step = 0.05;
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::with_capacity(pts.len() * 4);
    for (p, z0) in pts.iter().zip(ground) {
        let (i, j, k0) = (
            (p.x / step).floor() as i64,
            (p.y / step).floor() as i64,
            (p.z / step).floor() as i64,
        );
        for n in 0.. {
            let z = p.z - step * n as f64;
            if n > 0 && z < z0 + ground_clearance - 1e-9 {
                break;
            }
            if seen.insert((i, j, k0 - n)) {
                out.push(Point3::new(p.x, p.y, z));
            } else if n > 0 {
                // the column below was filled from an earlier point of this cell
                break;
            }
        }
    }
    out
}

/// [`neighbour_points_extruded`] without the extrusion.
pub fn neighbour_points(
    map: &[Point3<f64>],
    own: &[Point3<f64>],
    own_radius: f64,
    ground_clearance: f64,
) -> Vec<Point3<f64>> {
    neighbours_and_ground(map, own, own_radius, ground_clearance).0
}

/// The neighbour points of [`neighbour_points`] and the terrain height under each.
fn neighbours_and_ground(
    map: &[Point3<f64>],
    own: &[Point3<f64>],
    own_radius: f64,
    ground_clearance: f64,
) -> (Vec<Point3<f64>>, Vec<f64>) {
    let own = PointHash::new(own, own_radius);
    let col = 0.3;
    let key = |p: &Point3<f64>| ((p.x / col).floor() as i64, (p.y / col).floor() as i64);
    let mut low: std::collections::HashMap<(i64, i64), f64> = std::collections::HashMap::new();
    for p in map {
        let e = low.entry(key(p)).or_insert(f64::INFINITY);
        *e = e.min(p.z);
    }
    let mut pts = Vec::new();
    let mut ground = Vec::new();
    for p in map {
        let (i, j) = key(p);
        let mut z0 = f64::INFINITY;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(z) = low.get(&(i + di, j + dj)) {
                    z0 = z0.min(*z);
                }
            }
        }
        if p.z - z0 >= ground_clearance && !own.any_within(p, own_radius) {
            pts.push(*p);
            ground.push(z0);
        }
    }
    (pts, ground)
}

/// What the closing of a planned grasp may meet besides its stone ([`neighbour_risk`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NeighbourRisk {
    /// Neighbour points in the open jaws' mouth: inside both open inner faces (grown by the
    /// margin), within the jaw width (grown by the margin) and the jaw length.
    pub in_mouth: usize,
    /// Neighbour points the stone, pushed by the planned closing shift plus the margin along
    /// the closing axis, would run into (within 5 cm of its shifted surface).
    pub push_hits: usize,
}

impl NeighbourRisk {
    /// Whether both counts are at most `tolerance` points (stray map noise).
    pub fn clear(&self, tolerance: usize) -> bool {
        self.in_mouth <= tolerance && self.push_hits <= tolerance
    }
}

/// The neighbour points a grasp's closing may meet: `t_tcp` the pick TCP pose (world),
/// `theta` the opening angle, `closing_shift` the planner's signed shift of the stone along
/// TCP y while the coupled jaws close ([`grasp2jaw::RankedGrasp::closing_shift`]), `surface`
/// points on the model at its pick pose (world), `neighbours` hashed [`neighbour_points`]
/// (cell ≥ 5 cm), `margin` m. A shift below 1 cm is checked in both directions.
pub fn neighbour_risk(
    gripper: &Gripper,
    t_tcp: &Isometry3<f64>,
    theta: f64,
    closing_shift: f64,
    surface: &[Point3<f64>],
    neighbours: &PointHash,
    margin: f64,
) -> NeighbourRisk {
    let gp = gripper.params();
    let inv = t_tcp.inverse();
    let (tan_open, hw) = (theta.tan(), gp.jaw_width / 2.0 + margin);
    // the mouth's depth below the hinges: to the open jaws' tips
    let depth = gp.jaw_length * theta.cos() + margin;
    let mut risk = NeighbourRisk::default();
    for p in neighbours.points() {
        let q = inv * p;
        if q.z.abs() > hw {
            continue;
        }
        let inside = [Jaw::Left, Jaw::Right].iter().all(|&jaw| {
            let pv = gripper.pivot(jaw);
            let a = pv.x - q.x;
            // outward distance of q from the open jaw's inner face line (TCP x–y plane)
            let b = jaw.sign() * (q.y - pv.y);
            let out = (b - a * tan_open) * theta.cos();
            a > 0.0 && a <= depth && out <= margin
        });
        if inside {
            risk.in_mouth += 1;
        }
    }
    let dirs: Vec<f64> = if closing_shift.abs() < 0.01 {
        vec![1.0, -1.0]
    } else {
        vec![closing_shift.signum()]
    };
    let far = closing_shift.abs() + margin;
    let step = 0.03;
    let hit_r = 0.05;
    let mut hits: std::collections::HashSet<(i64, i64, i64)> = std::collections::HashSet::new();
    for sgn in dirs {
        let u = t_tcp.rotation * Vector3::new(0.0, sgn, 0.0);
        let Some(u) = Vector3::new(u.x, u.y, 0.0).try_normalize(1e-6) else {
            continue;
        };
        let n = (far / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            let s = far * k as f64 / n as f64;
            for q in surface {
                let p = q + u * s;
                if neighbours.any_within(&p, hit_r) {
                    // count distinct 5 cm cells of the shifted surface that meet a neighbour
                    hits.insert((
                        (q.x / hit_r).floor() as i64,
                        (q.y / hit_r).floor() as i64,
                        (q.z / hit_r).floor() as i64,
                    ));
                }
            }
        }
    }
    risk.push_hits = hits.len();
    risk
}

/// Where the flat pads of a grasp would first meet the stone's sensed points
/// ([`sensed_contacts`]): per jaw (left, right) the contact in the TCP frame and the jaw
/// angle at first touch, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensedContacts {
    /// First-touch points, TCP frame.
    pub points: [Point3<f64>; 2],
    /// Jaw angles at first touch, rad.
    pub angles: [f64; 2],
}

impl SensedContacts {
    /// The squeeze line of the sensed contacts with the pads' push directions at their
    /// first-touch angles.
    pub fn squeeze(&self, gripper: &Gripper) -> Option<Squeeze> {
        squeeze_geometry(
            self.points,
            [
                gripper.jaw_push_direction(Jaw::Left, self.angles[0]),
                gripper.jaw_push_direction(Jaw::Right, self.angles[1]),
            ],
        )
    }
}

/// The points of `stone` (the stone's own sensed points, world frame) that each flat pad of
/// the gripper at `t_tcp`, open at `theta`, meets first while it closes: among the points
/// within the pad's width and length and inside the open pad, the one at the largest polar
/// angle about the jaw's hinge. A flat pad touches an irregular stone at its most
/// protruding point, wherever that lies across the pad; the hull of the segment extruded to
/// the ground puts the contacts where the hull's faces are instead. `None` if a pad sees no
/// point (the stone's flank under it was not sensed).
pub fn sensed_contacts(
    gripper: &Gripper,
    t_tcp: &Isometry3<f64>,
    theta: f64,
    stone: &[Point3<f64>],
) -> Option<SensedContacts> {
    let gp = gripper.params();
    let hw = gp.jaw_width / 2.0;
    let l2 = gp.jaw_length * gp.jaw_length;
    let tan_open = theta.tan();
    let inv = t_tcp.inverse();
    let mut best: [Option<(f64, Point3<f64>)>; 2] = [None, None];
    for p in stone {
        let q = inv * p;
        if q.z.abs() > hw {
            continue;
        }
        for (k, jaw) in [Jaw::Left, Jaw::Right].into_iter().enumerate() {
            let pv = gripper.pivot(jaw);
            let a = pv.x - q.x;
            let b = jaw.sign() * (q.y - pv.y);
            // a pad meets the stone on its own side of the mid-plane
            if a <= 1e-9 || a * a + b * b > l2 || jaw.sign() * q.y <= 0.0 {
                continue;
            }
            let t = b / a;
            if t <= tan_open && best[k].is_none_or(|(bt, _)| t > bt) {
                best[k] = Some((t, q));
            }
        }
    }
    let (Some(l), Some(r)) = (best[0], best[1]) else {
        return None;
    };
    Some(SensedContacts {
        points: [l.1, r.1],
        angles: [l.0.atan(), r.0.atan()],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(x: f64, nx: f64) -> JawContact {
        JawContact {
            point: Point3::new(x, 0.0, 1.0),
            normal: Vector3::new(nx, 0.0, 0.0),
            target: HitTarget::Stone(StoneId(0)),
        }
    }

    #[test]
    fn antipodal_light_grasp_holds_and_heavy_one_slips() {
        let p = SlipParams::default();
        let c = [contact(-0.5, -1.0), contact(0.5, 1.0)];
        let com = Point3::new(0.0, 0.0, 1.0);
        let light = load_margin(&c, 500.0, &com, &p);
        assert!(light > 5.0, "{light}");
        assert!(slip_probability(light, &p) < 1e-6);
        let heavy = load_margin(&c, 8000.0, &com, &p);
        assert!(heavy < 1.0 && slip_probability(heavy, &p) > 0.5);
        // CoM far below the jaw axis is fine, far beside it (moment about the axis) is not
        let off = Point3::new(0.0, 1.0, 1.0);
        let m_off = load_margin(&c, 1500.0, &off, &p);
        assert!(m_off < light / 2.0, "{m_off} vs {light}");
    }

    #[test]
    fn contacts_outside_the_friction_cone_always_slip() {
        let p = SlipParams::default();
        let mut c = [contact(-0.5, -1.0), contact(0.5, 1.0)];
        // right contact 0.6 m higher: the squeeze line is 31° off the pads (μ = 0.5 → 26.6°)
        c[1].point.z += 0.6;
        let m = load_margin(&c, 100.0, &Point3::new(0.0, 0.0, 1.0), &p);
        assert_eq!(m, 0.0);
        assert_eq!(slip_probability(m, &p), 1.0);
    }
}
