//! Quasi-static turn indicators of a grasp at the pick (not in the
//! dissertation; a choice of this crate).
//!
//! Everything here uses only what the planner knows: the two planned
//! contacts at the pick, the TCP pose, the modelled closing shift, the
//! model's centroid at the pick and the pick ground plane. No simulation.
//!
//! The indicators ([`TurnIndicators`]):
//! - `segment_angle`: the larger angle between a contact's push direction
//!   and the line to the other contact. The squeeze is a couple that rolls
//!   the object when this is large (the force line must bend inside both
//!   friction cones);
//! - `axis_tilt`: the angle of the contact line from the ground plane;
//! - `lift_arm`: the horizontal lever of the weight about the contact line.
//!   Once lifted, the object turns about that line unless the torsional
//!   friction of the two contacts holds it;
//! - `push_yaw_arm` / `push_roll_arm`: the lever of the first jaw's push
//!   (the jaw that touches first and drags the object by the closing shift)
//!   about the vertical line through the centroid, and about the horizontal
//!   axes through it;
//! - `shift`: how far the object is pushed, m.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud::Plane;
use crate::error::{GraspError, Result};
use crate::force_closure::Contact;

/// Quasi-static turn indicators of one grasp at the pick (see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TurnIndicators {
    /// Larger angle between a contact's push direction and the direction to
    /// the other contact, rad.
    pub segment_angle: f64,
    /// Angle of the contact line from the ground plane, rad.
    pub axis_tilt: f64,
    /// Lever of the weight (acting at the centroid along the ground's
    /// downward normal) about the contact line, m.
    pub lift_arm: f64,
    /// Lever of the first jaw's push about the ground normal through the
    /// centroid, m (0 if there is no push).
    pub push_yaw_arm: f64,
    /// Lever of the first jaw's push about the horizontal axes through the
    /// centroid, m (0 if there is no push).
    pub push_roll_arm: f64,
    /// Distance the object is pushed while the jaws close, m.
    pub shift: f64,
    /// Height of the contacts' midpoint above the centroid along the ground
    /// normal, m.
    pub mid_height: f64,
}

impl Default for TurnIndicators {
    fn default() -> Self {
        Self {
            segment_angle: f64::NAN,
            axis_tilt: f64::NAN,
            lift_arm: f64::NAN,
            push_yaw_arm: f64::NAN,
            push_roll_arm: f64::NAN,
            shift: f64::NAN,
            mid_height: f64::NAN,
        }
    }
}

impl TurnIndicators {
    /// Roll risk, m²: the closing shift times the roll lever of the first
    /// jaw's push (`shift × push_roll_arm`). The farther the first jaw
    /// drags the object with a push whose line passes above or below the
    /// centroid, the more the object rolls before the other jaw holds it.
    /// NaN if unknown.
    pub fn roll_risk(&self) -> f64 {
        self.shift * self.push_roll_arm
    }
}

/// Computes the [`TurnIndicators`] of a grasp with `contacts` (map frame, at
/// the pick, normals = the directions the jaws push), TCP pose `t_map_tcp`,
/// signed closing shift along the TCP `y` axis, the object's centroid at the
/// pick and the pick ground plane (`None`: up = map `z`).
///
/// # Errors
/// Non-finite input, or two coincident contacts.
pub fn turn_indicators(
    contacts: &[Contact; 2],
    t_map_tcp: &Isometry3<f64>,
    closing_shift: f64,
    centroid: &Point3<f64>,
    ground: Option<&Plane>,
) -> Result<TurnIndicators> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let ok = contacts
        .iter()
        .all(|c| finite(c.point.coords.as_slice()) && finite(c.normal.as_slice()))
        && finite(centroid.coords.as_slice())
        && closing_shift.is_finite()
        && finite(t_map_tcp.translation.vector.as_slice())
        && finite(t_map_tcp.rotation.coords.as_slice());
    if !ok {
        return Err(GraspError::InvalidPose {
            name: "turn_indicators input",
            reason: "non-finite contact, centroid, TCP pose or closing shift".into(),
        });
    }
    let d = contacts[1].point - contacts[0].point;
    let Some(u) = d.try_normalize(1e-9) else {
        return Err(GraspError::InvalidPose {
            name: "turn_indicators contacts",
            reason: "the two contacts coincide".into(),
        });
    };
    let up = ground.map_or(Vector3::z(), |g| g.normal);
    let ang = |n: &Vector3<f64>, dir: &Vector3<f64>| {
        n.try_normalize(1e-12)
            .map_or(std::f64::consts::PI, |n| n.dot(dir).clamp(-1.0, 1.0).acos())
    };
    let segment_angle = ang(&contacts[0].normal, &u).max(ang(&contacts[1].normal, &-u));
    let axis_tilt = u.dot(&up).abs().clamp(0.0, 1.0).asin();
    let r = centroid - contacts[0].point;
    let lift_arm = r.cross(&up).dot(&u).abs();
    let mid = Point3::from((contacts[0].point.coords + contacts[1].point.coords) * 0.5);
    let mid_height = (mid - centroid).dot(&up);
    // The jaw that touches first pushes the object along +shift·y_tcp.
    let y = t_map_tcp.rotation * Vector3::y();
    let (push_yaw_arm, push_roll_arm) = if closing_shift == 0.0 {
        (0.0, 0.0)
    } else {
        let s = closing_shift.signum();
        let first = if contacts[0].normal.dot(&y) * s >= contacts[1].normal.dot(&y) * s {
            &contacts[0]
        } else {
            &contacts[1]
        };
        let n = first.normal.try_normalize(1e-12).unwrap_or(y * s);
        let m = (first.point - centroid).cross(&n);
        let yaw = m.dot(&up);
        (yaw.abs(), (m - up * yaw).norm())
    };
    Ok(TurnIndicators {
        segment_angle,
        axis_tilt,
        lift_arm,
        push_yaw_arm,
        push_roll_arm,
        shift: closing_shift.abs(),
        mid_height,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(p: [f64; 3], n: [f64; 3]) -> Contact {
        Contact {
            point: Point3::from(p),
            normal: Vector3::from(n),
        }
    }

    #[test]
    fn square_grasp_through_the_centroid_has_no_levers() {
        let cs = [
            c([0.0, 0.5, 0.3], [0.0, -1.0, 0.0]),
            c([0.0, -0.5, 0.3], [0.0, 1.0, 0.0]),
        ];
        let t = Isometry3::identity();
        let r = turn_indicators(&cs, &t, 0.0, &Point3::new(0.0, 0.0, 0.3), None).unwrap();
        assert!(r.segment_angle.abs() < 1e-12);
        assert!(r.axis_tilt.abs() < 1e-12);
        assert!(r.lift_arm.abs() < 1e-12);
        assert_eq!((r.push_yaw_arm, r.push_roll_arm, r.shift), (0.0, 0.0, 0.0));
    }

    #[test]
    fn offset_and_tilted_grasp_levers_are_hand_computed() {
        // Contacts 1 m apart along y at x = 0.2, one 0.1 m higher: tilt
        // atan(0.1/1); the centroid 0.2 m behind the line horizontally.
        let cs = [
            c([0.2, 0.5, 0.4], [0.0, -1.0, 0.0]),
            c([0.2, -0.5, 0.3], [0.0, 1.0, 0.0]),
        ];
        let t = Isometry3::identity();
        let g = Plane::new(Vector3::z(), Point3::origin()).unwrap();
        // Shift +y: the jaw pushing towards +y (contact 1) touches first.
        let r = turn_indicators(&cs, &t, 0.05, &Point3::new(0.0, 0.0, 0.35), Some(&g)).unwrap();
        let seg = (0.1f64 / 1.0).atan();
        assert!((r.axis_tilt - seg).abs() < 1e-12);
        assert!((r.segment_angle - seg).abs() < 1e-12);
        // Weight lever about the line: the moment of a unit downward force
        // 0.2 m horizontally off the line, about the line's unit axis
        // tilted by `seg`: 0.2 cos(seg).
        assert!(
            (r.lift_arm - 0.2 * seg.cos()).abs() < 1e-12,
            "{}",
            r.lift_arm
        );
        // Push at (0.2, -0.5, 0.3) along +y about (0, 0, 0.35):
        // m = (0.2, -0.5, -0.05) × (0, 1, 0) = (0.05, 0, 0.2).
        assert!((r.push_yaw_arm - 0.2).abs() < 1e-12);
        assert!((r.push_roll_arm - 0.05).abs() < 1e-12);
        assert!((r.shift - 0.05).abs() < 1e-12);
        assert!((r.mid_height - 0.0).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error() {
        let t = Isometry3::identity();
        let same = [c([0.0; 3], [0.0, 1.0, 0.0]), c([0.0; 3], [0.0, -1.0, 0.0])];
        assert!(turn_indicators(&same, &t, 0.0, &Point3::origin(), None).is_err());
        let cs = [
            c([0.0, 0.5, 0.0], [0.0, -1.0, 0.0]),
            c([0.0, -0.5, 0.0], [0.0, 1.0, 0.0]),
        ];
        assert!(turn_indicators(&cs, &t, f64::NAN, &Point3::origin(), None).is_err());
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(turn_indicators(&cs, &t, 0.0, &nan, None).is_err());
    }
}
