//! Reachability queries for the planners: can the gripper reach a pose, and which approach
//! tilts are reachable at a given horizontal distance from the chassis (§5.3.3).

use nalgebra::Vector3;

use crate::arm::HeapArm;
use crate::error::{HeapError, Result};
use crate::ik::{IkConfig, pose_from_approach, solve_ik};
use crate::kinematics::Data;
use crate::model::Model;

/// Parameters of [`approach_tilt_range`].
#[derive(Debug, Clone, PartialEq)]
pub struct TiltQuery {
    /// Horizontal distance of the TCP from the cabin yaw axis (m).
    pub horizontal_distance: f64,
    /// Height of the TCP above the chassis origin / ground (m).
    pub height: f64,
    /// `true`: the approach direction's horizontal part points towards the chassis (as for
    /// the reorientation grasp in the flipping zone, §5.3.3); `false`: away from it.
    pub toward_chassis: bool,
    /// Sampling step of the tilt angle (rad).
    pub step: f64,
}

impl Default for TiltQuery {
    fn default() -> Self {
        TiltQuery {
            horizontal_distance: 4.0,
            height: 0.5,
            toward_chassis: true,
            step: 1.0_f64.to_radians(),
        }
    }
}

/// Reachable approach tilts: angle between the approach direction (−x of the TCP) and the
/// ground plane, 0 = horizontal, π/2 = straight down, negative = upwards. Sampled over
/// [−π/2, π/2] with the closing direction kept horizontal; returns the reachable sample
/// intervals `(from, to)` in increasing order (empty if nothing is reachable).
///
/// # Errors
/// [`HeapError::InvalidParameter`] for non-finite or non-positive inputs.
pub fn approach_tilt_range(
    model: &Model,
    arm: &HeapArm,
    data: &mut Data,
    query: &TiltQuery,
) -> Result<Vec<(f64, f64)>> {
    if !(query.horizontal_distance.is_finite() && query.horizontal_distance >= 0.0) {
        return Err(HeapError::InvalidParameter {
            name: "horizontal_distance",
            reason: format!("{} must be finite and >= 0", query.horizontal_distance),
        });
    }
    if !query.height.is_finite() {
        return Err(HeapError::InvalidParameter {
            name: "height",
            reason: "must be finite".into(),
        });
    }
    if !(query.step.is_finite() && query.step > 1e-6) {
        return Err(HeapError::InvalidParameter {
            name: "step",
            reason: format!("{} must be finite and > 1e-6", query.step),
        });
    }
    let o = arm.yaw_origin();
    let p = Vector3::new(o.x + query.horizontal_distance, o.y, query.height);
    let radial = Vector3::x();
    let side = if query.toward_chassis { -1.0 } else { 1.0 };
    let n = (std::f64::consts::PI / query.step).floor() as usize;
    let cfg = IkConfig::default();
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<(f64, f64)> = None;
    for i in 0..=n {
        let tau = -std::f64::consts::FRAC_PI_2 + i as f64 * query.step;
        let a = radial * (side * tau.cos()) - Vector3::z() * tau.sin();
        let pose = pose_from_approach(p, a, Vector3::y())?;
        let ok = solve_ik(model, arm, data, &pose, None, &cfg).is_ok();
        match (ok, open) {
            (true, None) => open = Some((tau, tau)),
            (true, Some((lo, _))) => open = Some((lo, tau)),
            (false, Some(iv)) => {
                out.push(iv);
                open = None;
            }
            (false, None) => {}
        }
    }
    if let Some(iv) = open {
        out.push(iv);
    }
    Ok(out)
}
