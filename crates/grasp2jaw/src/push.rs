//! Push prediction for coupled jaws (not in the dissertation; used by the
//! planner when `PlannerParams::push_check` is on, off by default).
//!
//! One actuator drives both jaws, so the jaw that touches the object first
//! pushes it along the closing axis until the other jaw touches. The
//! coupled-closing model of detection assumes that the object *slides* by
//! the shift `δ` ([`crate::Hypothesis::closing_shift`]) without turning.
//! This module checks that assumption with quasi-static rigid-body
//! mechanics of an object resting on the ground plane:
//!
//! * the pushing jaw presses at its contact point `c` along the contact
//!   normal `f` (unit, the force on the object) with a force `F` that grows
//!   until the object moves (the drive is far stronger than the weight);
//! * the object **slides** when the horizontal part of `F f` overcomes the
//!   ground friction `μ_g N`, with `N = W − F f_up`:
//!   `F_slide = μ_g W / (|f_h| + μ_g f_up)` (never if the denominator is
//!   ≤ 0: the jaw presses the object into the ground);
//! * it **tips** about the support point `e` farthest along the horizontal
//!   push direction `ê` when the moment of `F f` about the horizontal axis
//!   `a = up × ê` through `e` exceeds the weight's restoring moment:
//!   `F_tip = W d / m`, `d = ê·(e − com)` (how far the centre of mass lies
//!   behind that edge), `m = ((c − e) × f)·a` (the push's lever; a push
//!   high above the ground has a long lever);
//! * the support points are the model's vertices within
//!   `support_tolerance` of its lowest vertex (heights above the ground
//!   plane).
//!
//! The object slides, as the detection model assumes, iff
//! `F_slide < F_tip`. It tips when the push line is high compared with
//! `d / μ_g`; the classic case is a push above the centre of mass of a
//! narrow-based object.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Predicted behaviour of the object while the first jaw pushes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PushPrediction {
    /// Distance the object is pushed (m, ≥ 0): `|closing_shift|` for the
    /// coupled closing model.
    pub distance: f64,
    /// Force at which it starts to slide, N (∞ if it cannot slide).
    pub slide_force: f64,
    /// Force at which it starts to tip, N (∞ if this push cannot tip it).
    pub tip_force: f64,
    /// Predicted to slide (not tip) while pushed. `true` when there was
    /// no ground plane to check against.
    pub slides: bool,
    /// Accepted by the push check: slides (or moves at most
    /// `PlannerParams::push_tip_free`) and moves at most
    /// `PlannerParams::push_max_distance`. Grasps that fail are ranked
    /// after those that pass.
    pub accepted: bool,
}

impl Default for PushPrediction {
    /// Unchecked: NaN forces, accepted.
    fn default() -> Self {
        Self {
            distance: f64::NAN,
            slide_force: f64::NAN,
            tip_force: f64::NAN,
            slides: true,
            accepted: true,
        }
    }
}

/// The resting object at the pick as the push check sees it.
#[derive(Debug, Clone)]
pub(crate) struct RestingObject {
    /// Unit "up" (the ground normal).
    pub up: Vector3<f64>,
    /// Centre of mass (map frame).
    pub com: Point3<f64>,
    /// Weight, N.
    pub weight: f64,
    /// Support points (map frame).
    pub support: Vec<Point3<f64>>,
    /// Ground friction coefficient.
    pub mu_ground: f64,
}

impl RestingObject {
    /// Support points: the `vertices` (map frame) whose height above the
    /// plane `(up, offset)` is within `tol` of the lowest one.
    pub(crate) fn new(
        up: Vector3<f64>,
        offset: f64,
        vertices: &[Point3<f64>],
        com: Point3<f64>,
        weight: f64,
        mu_ground: f64,
        tol: f64,
    ) -> Self {
        let h = |v: &Point3<f64>| up.dot(&v.coords) - offset;
        let low = vertices.iter().map(h).fold(f64::INFINITY, f64::min);
        let support = vertices
            .iter()
            .filter(|v| h(v) <= low + tol)
            .copied()
            .collect();
        Self {
            up,
            com,
            weight,
            support,
            mu_ground,
        }
    }

    /// Forces at which a push at `c` along the unit force direction `f`
    /// makes the object slide and tip: `(F_slide, F_tip)`.
    pub(crate) fn push_forces(&self, c: &Point3<f64>, f: &Vector3<f64>) -> (f64, f64) {
        let f_up = self.up.dot(f);
        let f_h = f - self.up * f_up;
        let fh = f_h.norm();
        let den = fh + self.mu_ground * f_up;
        let slide = if den > 1e-12 {
            self.mu_ground * self.weight / den
        } else {
            f64::INFINITY
        };
        if fh <= 1e-9 || self.support.is_empty() {
            return (slide, f64::INFINITY);
        }
        let e_dir = f_h / fh;
        let Some(edge) = self
            .support
            .iter()
            .max_by(|a, b| e_dir.dot(&a.coords).total_cmp(&e_dir.dot(&b.coords)))
        else {
            return (slide, f64::INFINITY);
        };
        let axis = self.up.cross(&e_dir);
        let d = e_dir.dot(&(edge - self.com)).max(0.0);
        let m = (c - edge).cross(f).dot(&axis);
        let tip = if m > 1e-12 {
            self.weight * d / m
        } else {
            f64::INFINITY
        };
        (slide, tip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 m cube (corners on the ground), centre of mass 0.5 m up.
    fn cube(mu: f64) -> RestingObject {
        let mut v = Vec::new();
        for x in [-0.5, 0.5] {
            for y in [-0.5, 0.5] {
                for z in [0.0, 1.0] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        RestingObject::new(
            Vector3::z(),
            0.0,
            &v,
            Point3::new(0.0, 0.0, 0.5),
            1000.0,
            mu,
            0.01,
        )
    }

    #[test]
    fn support_is_the_bottom_face() {
        let c = cube(0.6);
        assert_eq!(c.support.len(), 4);
        assert!(c.support.iter().all(|p| p.z == 0.0));
    }

    #[test]
    fn low_push_slides_high_push_tips() {
        let c = cube(0.6);
        // Horizontal push at height h on the -x face: F_slide = μ W = 600 N,
        // F_tip = W (0.5) / h.
        let f = Vector3::x();
        let (s, t) = c.push_forces(&Point3::new(-0.5, 0.0, 0.2), &f);
        assert!((s - 600.0).abs() < 1e-9);
        assert!((t - 1000.0 * 0.5 / 0.2).abs() < 1e-9);
        assert!(s < t, "a low push slides");
        let (s, t) = c.push_forces(&Point3::new(-0.5, 0.0, 0.9), &f);
        assert!((t - 1000.0 * 0.5 / 0.9).abs() < 1e-9);
        assert!(t < s, "a push near the top tips the cube");
        // The boundary is h = d / μ = 0.833 m.
        let (s, t) = c.push_forces(&Point3::new(-0.5, 0.0, 0.5 / 0.6), &f);
        assert!((s - t).abs() < 1e-6);
    }

    #[test]
    fn downward_push_raises_the_slide_force_and_can_jam() {
        let c = cube(0.6);
        // 45° down: F_slide = μ W / (cos 45° − μ sin 45°).
        let f = Vector3::new(1.0, 0.0, -1.0).normalize();
        let (s, _) = c.push_forces(&Point3::new(-0.5, 0.0, 0.5), &f);
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!((s - 600.0 / (r - 0.6 * r)).abs() < 1e-6);
        // Steeper than the friction angle of the ground: it cannot slide.
        let f = Vector3::new(0.3, 0.0, -1.0).normalize();
        let (s, _) = c.push_forces(&Point3::new(-0.5, 0.0, 0.5), &f);
        assert!(s.is_infinite());
        // An upward push lowers it.
        let f = Vector3::new(1.0, 0.0, 0.5).normalize();
        let (s, _) = c.push_forces(&Point3::new(-0.5, 0.0, 0.5), &f);
        assert!(s < 600.0);
    }
}
