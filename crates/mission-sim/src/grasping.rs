//! Grasping in the simulated site: jaws closing onto the TRUE stone, a force-limited friction
//! check of the real contacts and a seeded slip model, then a kinematic carry.
//!
//! The planner chose the grasp on its reconstruction; here the simulator decides what really
//! happens. Each jaw turns about its hinge in small steps until its inner face touches something
//! (rays from the inner face against the site's solids). If both jaws touch the same stone,
//! the contacts are judged like a two-finger soft-contact grasp with flat pads: the line
//! between the contacts must lie in the friction cone around each pad's normal, the friction force `2 μ F_jaw` must carry the
//! weight, and the torsional capacity must carry the gravity moment about the jaw axis. The
//! smaller of the two load margins `s` gives the slip probability `1 / (1 + exp(k (s − 1)))`,
//! drawn with a seeded generator: a badly held stone slips and drops by itself. The robot
//! detects a slip the way HEAP does (§4.5.3): the measured load drops while lifting
//! ([`measured_load`]).

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Result, SimError};
use crate::site::{HitTarget, Site, StoneId};

/// Parameters of the slip model.
#[derive(Debug, Clone, PartialEq)]
pub struct SlipParams {
    /// Clamping force of one jaw, N (HEAP's jaw cylinder: 40 kN effort in the URDF).
    pub jaw_force_n: f64,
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
}

impl Default for SlipParams {
    fn default() -> Self {
        SlipParams {
            jaw_force_n: 40_000.0,
            friction: 0.5,
            torsional_length: 0.15,
            steepness: 4.0,
            load_sigma_n: 200.0,
            jaw_fractions: vec![0.35, 0.5, 0.65, 0.8, 0.95],
            jaw_width_fractions: vec![-0.8, 0.0, 0.8],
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
        'stages: for (points, push) in &jaw.stages {
            let dir = t_world_tcp.rotation * push;
            let mut best: Option<(f64, JawContact)> = None;
            for p in points {
                let o = t_world_tcp * p;
                if let Some(h) = site.raycast_solids(&o, &dir, jaw.step)?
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
            if let Some(b) = best {
                out[k] = Some(b.1);
                break 'stages;
            }
        }
    }
    Ok(out)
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
    let f_cap = 2.0 * p.friction * p.jaw_force_n;
    // gravity moment about the line through both contacts
    let r = com - contacts[0].point;
    let tau = r.cross(&Vector3::new(0.0, 0.0, -w)).dot(&axis).abs();
    let tau_cap = 2.0 * p.friction * p.jaw_force_n * p.torsional_length;
    let m_force = f_cap / w;
    let m_torque = if tau > 1e-9 {
        tau_cap / tau
    } else {
        f64::INFINITY
    };
    m_force.min(m_torque)
}

/// Slip probability for a load margin.
pub fn slip_probability(margin: f64, p: &SlipParams) -> f64 {
    if margin <= 0.0 {
        return 1.0;
    }
    1.0 / (1.0 + (p.steepness * (margin - 1.0)).exp())
}

/// Closes the jaws at `t_world_tcp`, judges the real contacts and draws the slip.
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
    let stone = match (a.target, b.target) {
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
    let margin = load_margin(&[a, b], s.mass.mass, &com, p);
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
