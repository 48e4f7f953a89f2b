//! Holding test of a planned grasp: can the closing drive hold the object's
//! weight with the two jaw contacts?
//!
//! [`drive_hold_capacity`] is the planner's holding check
//! (`PlannerParams::hold_check_top`): the largest weight, in newtons, that
//! the two soft-finger contacts hold when the drive's torque limit bounds
//! the squeeze (a normal force `f_n` at lever `r` about its hinge costs the
//! torque `r f_n`; [`crate::force_closure::weighted_load_capacity`]).
//!
//! [`jaw_face_contacts`] gives the contacts of the *jaw-face model*
//! (`PlannerParams::hold_jaw_faces`): each contact keeps its point, but its
//! normal is the jaw's own inner-face normal at the contact angle plus a
//! margin (`PlannerParams::hold_angle_margin`, see [`stall_angles`]). Two things make this the
//! safer normal for holding:
//! * a contact planned on a jaw's tip or side edge takes the object's model
//!   normal, and the model (a hull of scan points) is least reliable exactly
//!   there; where the real surface lies a little further out, the jaw stops
//!   earlier and meets it with its face;
//! * the real object is at least as large as the hull of its scan points, so
//!   the jaws stall at a wider angle than planned, and an angular jaw
//!   opened by `φ` pushes the object towards its tips with `sin φ` of its
//!   normal force. Two jaws at `φ` squeezing with `N` each hold at most
//!   `2 N (μ cos φ − sin φ)` along the approach axis, nothing beyond the
//!   friction angle.

use crate::error::{GraspError, Result};
use crate::force_closure::{
    Contact, FrictionModel, primitive_wrenches, weight_wrench, weighted_load_capacity,
};
use crate::gripper::{Gripper, Jaw};
use nalgebra::{Isometry3, Point3, Vector3};

/// The jaw angles at which the jaw-face model assumes the jaws stall: each
/// planned contact angle plus `margin`, but never wider than the planned
/// `opening` angle (nor narrower than the contact angle itself); with
/// `at_opening`, the opening angle for both jaws (the worst case).
pub fn stall_angles(
    contact_angles: [f64; 2],
    opening: f64,
    margin: f64,
    at_opening: bool,
) -> [f64; 2] {
    if at_opening {
        [opening; 2]
    } else {
        contact_angles.map(|phi| (phi + margin).min(opening.max(phi)))
    }
}

/// The contacts of the jaw-face holding model: the planned points
/// `contacts` (map frame, left jaw first) with the normal of each jaw's
/// inner face at the jaw angle `angles[k]` (e.g. from [`stall_angles`]),
/// for the TCP pose `t_map_tcp`.
///
/// # Errors
/// A non-finite angle or a non-finite contact point.
pub fn jaw_face_contacts(
    gripper: &Gripper,
    t_map_tcp: &Isometry3<f64>,
    contacts: &[Contact; 2],
    angles: [f64; 2],
) -> Result<[Contact; 2]> {
    let mut out = *contacts;
    for (k, jaw) in [Jaw::Left, Jaw::Right].into_iter().enumerate() {
        let phi = angles[k];
        if !phi.is_finite() || !contacts[k].point.iter().all(|v| v.is_finite()) {
            return Err(GraspError::InvalidParameter {
                name: "contact_angles",
                value: phi,
                reason: "contact angles and points must be finite",
            });
        }
        out[k].normal = t_map_tcp.rotation * gripper.jaw_push_direction(jaw, phi);
    }
    Ok(out)
}

/// Largest weight (N) the closing drive holds with the contacts
/// `contacts` (map frame, left jaw first) at the TCP pose `t_map_tcp`, the
/// smallest over the gravity directions `gravity` (map frame), with the
/// weight acting at `centroid` and torques normalized by `char_length`.
///
/// The budget is the gripper's `max_closing_torque`: a normal force on jaw
/// `k` costs its lever about the jaw hinge (the contact's distance from the
/// pivot in the closing plane, at least 1 mm; exact for face contacts, an
/// upper bound for edge contacts). Returns `0` when the contacts cannot
/// hold any weight.
///
/// # Errors
/// A non-positive torque limit, no gravity direction, or the errors of
/// [`primitive_wrenches`], [`weight_wrench`] and
/// [`weighted_load_capacity`].
pub fn drive_hold_capacity(
    gripper: &Gripper,
    t_map_tcp: &Isometry3<f64>,
    contacts: &[Contact; 2],
    centroid: &Point3<f64>,
    char_length: f64,
    model: &FrictionModel,
    gravity: &[Vector3<f64>],
) -> Result<f64> {
    let t_max = gripper.params().max_closing_torque;
    if !(t_max.is_finite() && t_max > 0.0) {
        return Err(GraspError::InvalidParameter {
            name: "max_closing_torque",
            value: t_max,
            reason: "the holding capacity needs a positive torque limit",
        });
    }
    if gravity.is_empty() {
        return Err(GraspError::InvalidParameter {
            name: "gravity",
            value: 0.0,
            reason: "need at least one gravity direction",
        });
    }
    let w = primitive_wrenches(contacts, centroid, char_length, model)?;
    let per = w.len() / 2;
    let inv = t_map_tcp.inverse();
    let mut costs = Vec::with_capacity(w.len());
    for (k, jaw) in [Jaw::Left, Jaw::Right].into_iter().enumerate() {
        // Lever of a normal force on the jaw face about its hinge (an upper
        // bound for edge contacts), at least 1 mm.
        let r = (inv * contacts[k].point - gripper.pivot(jaw))
            .xy()
            .norm()
            .max(1e-3);
        costs.extend(std::iter::repeat_n(r / t_max, per));
    }
    let mut cap = f64::INFINITY;
    for gd in gravity {
        let we = weight_wrench(gd, centroid, centroid, char_length)?;
        cap = cap.min(weighted_load_capacity(&w, &costs, &we)?);
    }
    Ok(cap)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Contacts of a box of half-width `a` (along the closing axis) held by
    /// jaws at angle `phi`, touching at distance `d` from the hinges, in the
    /// TCP frame (= map frame here); returns the contacts with the *box*
    /// normals (±y) and the centroid on the contact line.
    fn box_contacts(g: &Gripper, phi: f64, d: f64) -> ([Contact; 2], Point3<f64>) {
        let gp = g.params();
        let mut c = [Contact {
            point: Point3::origin(),
            normal: Vector3::y(),
        }; 2];
        for (k, jaw) in [Jaw::Left, Jaw::Right].into_iter().enumerate() {
            let s = jaw.sign();
            c[k] = Contact {
                point: Point3::new(
                    gp.tcp_to_palm - d * phi.cos(),
                    s * (gp.pivot_offset + d * phi.sin()),
                    0.0,
                ),
                normal: Vector3::new(0.0, -s, 0.0),
            };
        }
        let mid = Point3::from((c[0].point.coords + c[1].point.coords) / 2.0);
        (c, mid)
    }

    fn model(g: &Gripper) -> FrictionModel {
        FrictionModel {
            mu: g.params().friction,
            torsional_length: g.params().torsional_friction_length,
            cone_edges: 4,
        }
    }

    /// Gravity pulls the object out of the jaws (along the approach, `-x`).
    const OUT: [Vector3<f64>; 1] = [Vector3::new(-1.0, 0.0, 0.0)];

    /// [`drive_hold_capacity`] at the identity TCP pose, weight at `mid`
    /// pulling along [`OUT`], torques normalized by 0.5 m.
    fn capacity(g: &Gripper, c: &[Contact; 2], mid: &Point3<f64>) -> f64 {
        drive_hold_capacity(g, &Isometry3::identity(), c, mid, 0.5, &model(g), &OUT).unwrap()
    }

    #[test]
    fn box_between_parallel_jaws_holds_mu_t_over_d() {
        let g = Gripper::heap();
        let d = 0.7;
        let (c, mid) = box_contacts(&g, 0.0, d);
        let faces = jaw_face_contacts(&g, &Isometry3::identity(), &c, [0.0, 0.0]).unwrap();
        // Parallel jaws: the face normals are the box normals.
        for k in 0..2 {
            assert!((faces[k].normal - c[k].normal).norm() < 1e-12);
        }
        let cap = capacity(&g, &faces, &mid);
        // Squeeze T/d in total, all of it along the approach by friction.
        let want = g.params().friction * g.params().max_closing_torque / d;
        assert!((cap - want).abs() < 1e-3 * want, "{cap} vs {want}");
    }

    #[test]
    fn tilted_jaws_hold_two_n_times_mu_cos_minus_sin() {
        let g = Gripper::heap();
        let (d, phi) = (0.8, 12f64.to_radians());
        let (c, mid) = box_contacts(&g, phi, d);
        let faces = jaw_face_contacts(&g, &Isometry3::identity(), &c, [phi, phi]).unwrap();
        let cap = capacity(&g, &faces, &mid);
        let mu = g.params().friction;
        let n = g.params().max_closing_torque / (2.0 * d);
        let want = 2.0 * n * (mu * phi.cos() - phi.sin());
        assert!((cap - want).abs() < 1e-3 * want, "{cap} vs {want}");
        // The margin tilts the faces further: strictly less.
        let wider = jaw_face_contacts(&g, &Isometry3::identity(), &c, [phi + 0.1; 2]).unwrap();
        let cap2 = capacity(&g, &wider, &mid);
        assert!(cap2 < 0.8 * cap, "{cap2} vs {cap}");
    }

    #[test]
    fn box_pinched_at_the_tips_of_wide_jaws_does_not_hold() {
        let g = Gripper::heap();
        let gp = g.params();
        // Jaws opened 30° (beyond the friction angle atan 0.5 = 26.6°),
        // touching the box's vertical faces with their tips.
        let phi = 30f64.to_radians();
        let (c, mid) = box_contacts(&g, phi, gp.jaw_length);
        let id = Isometry3::identity();
        // With the box's own normals the tip edges would hold it ...
        let planned = capacity(&g, &c, &mid);
        assert!(planned > 1e4, "{planned}");
        // ... the jaw faces at that angle push it out: no weight held.
        let faces = jaw_face_contacts(&g, &id, &c, [phi, phi]).unwrap();
        let cap = capacity(&g, &faces, &mid);
        assert!(cap < 1e-6 * planned, "{cap}");
    }

    #[test]
    fn the_map_pose_rotates_the_face_normals() {
        let g = Gripper::heap();
        let phi = 0.2;
        let (c, _) = box_contacts(&g, phi, 0.6);
        let t = Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.3, -0.2, 0.9));
        let moved = [
            Contact {
                point: t * c[0].point,
                normal: t.rotation * c[0].normal,
            },
            Contact {
                point: t * c[1].point,
                normal: t.rotation * c[1].normal,
            },
        ];
        let f = jaw_face_contacts(&g, &t, &moved, [phi, phi]).unwrap();
        for (k, jaw) in [Jaw::Left, Jaw::Right].into_iter().enumerate() {
            let want = t.rotation * g.jaw_push_direction(jaw, phi);
            assert!((f[k].normal - want).norm() < 1e-12);
            assert!((f[k].normal.norm() - 1.0).abs() < 1e-12);
            assert_eq!(f[k].point, moved[k].point);
        }
    }

    #[test]
    fn stall_angles_add_the_margin_up_to_the_opening() {
        // 0.1 + 0.05 stays below the 0.3 opening; 0.28 + 0.05 is clamped to it.
        let a = stall_angles([0.1, 0.28], 0.3, 0.05, false);
        assert!(
            (a[0] - 0.15).abs() < 1e-15 && (a[1] - 0.3).abs() < 1e-15,
            "{a:?}"
        );
        // A contact already wider than the opening keeps its own angle.
        assert_eq!(stall_angles([0.35, 0.1], 0.3, 0.05, false)[0], 0.35);
        assert_eq!(stall_angles([0.1, 0.2], 0.3, 0.05, true), [0.3, 0.3]);
    }

    #[test]
    fn bad_input_is_an_error() {
        let g = Gripper::heap();
        let (c, mid) = box_contacts(&g, 0.0, 0.5);
        let id = Isometry3::identity();
        assert!(jaw_face_contacts(&g, &id, &c, [f64::NAN, 0.0]).is_err());
        assert!(jaw_face_contacts(&g, &id, &c, [0.0, f64::INFINITY]).is_err());
        assert!(drive_hold_capacity(&g, &id, &c, &mid, 0.5, &model(&g), &[]).is_err());
        let mut p = g.params().clone();
        p.max_closing_torque = 0.0;
        let g0 = Gripper::new(p).unwrap();
        assert!(drive_hold_capacity(&g0, &id, &c, &mid, 0.5, &model(&g0), &OUT).is_err());
    }
}
