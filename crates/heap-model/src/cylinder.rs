//! Hydraulic cylinder geometry: pin-to-pin length ↔ joint angle by the law of cosines over
//! the two cylinder pivots, and the velocity mapping dL/dθ (HEAP measures piston positions
//! with wire-draw encoders, §4.2).

use nalgebra::{Point3, Unit, Vector3};

use crate::error::{HeapError, Result};
use crate::model::{JointKind, Model};

/// A cylinder acting across one revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Cylinder {
    /// Name, e.g. "boom_cylinder".
    pub name: String,
    /// Coordinate index of the joint in `q`.
    pub coord: usize,
    axis: Unit<Vector3<f64>>,
    a: f64,
    b: f64,
    axial: f64,
    gamma0: f64,
    k: i64,
    lower: f64,
    upper: f64,
}

impl Cylinder {
    /// Cylinder between `anchor_parent` (in the joint's parent link frame) and `anchor_child`
    /// (in the child link frame) of the revolute joint `joint`.
    ///
    /// # Errors
    /// Unknown/non-revolute joint; anchors on the axis; a geometry where the joint range
    /// passes a dead point (γ = 0 or π), so that length → angle is not one-to-one.
    pub fn new(
        model: &Model,
        name: &str,
        joint: &str,
        anchor_parent: Point3<f64>,
        anchor_child: Point3<f64>,
    ) -> Result<Cylinder> {
        let coord = model.coordinate(joint)?;
        let j = &model.joints[model.coordinate_joints[coord]];
        let bad = |reason: String| HeapError::InvalidParameter {
            name: "cylinder",
            reason: format!("{name}: {reason}"),
        };
        if j.kind != JointKind::Revolute {
            return Err(bad(format!("joint `{joint}` is not revolute")));
        }
        if !(anchor_parent.iter().chain(anchor_child.iter())).all(|v| v.is_finite()) {
            return Err(bad("anchors must be finite".into()));
        }
        let u = j.axis;
        let pp = j.origin.inverse_transform_point(&anchor_parent).coords;
        let pc = anchor_child.coords;
        let pp_perp = pp - u.into_inner() * pp.dot(&u);
        let pc_perp = pc - u.into_inner() * pc.dot(&u);
        let (a, b) = (pp_perp.norm(), pc_perp.norm());
        if a < 1e-6 || b < 1e-6 {
            return Err(bad("an anchor lies on the joint axis".into()));
        }
        let gamma0 = u.dot(&pp_perp.cross(&pc_perp)).atan2(pp_perp.dot(&pc_perp));
        let axial = pc.dot(&u) - pp.dot(&u);
        let g_lo = gamma0 + j.lower;
        let g_hi = gamma0 + j.upper;
        let k = (g_lo / std::f64::consts::PI).floor();
        let ok = g_lo > k * std::f64::consts::PI + 1e-6
            && g_hi < (k + 1.0) * std::f64::consts::PI - 1e-6;
        if !ok {
            return Err(bad(format!(
                "joint range [{}, {}] passes a dead point of the linkage",
                j.lower, j.upper
            )));
        }
        Ok(Cylinder {
            name: name.to_string(),
            coord,
            axis: u,
            a,
            b,
            axial,
            gamma0,
            k: k as i64,
            lower: j.lower,
            upper: j.upper,
        })
    }

    /// The joint axis (joint frame).
    pub fn axis(&self) -> Unit<Vector3<f64>> {
        self.axis
    }

    fn len_unchecked(&self, theta: f64) -> f64 {
        let g = self.gamma0 + theta;
        (self.axial * self.axial + self.a * self.a + self.b * self.b
            - 2.0 * self.a * self.b * g.cos())
        .sqrt()
    }

    /// Pin-to-pin length (m) at joint angle `theta`.
    ///
    /// # Errors
    /// [`HeapError::InvalidParameter`] if `theta` is non-finite or outside the joint limits.
    pub fn length(&self, theta: f64) -> Result<f64> {
        self.check_theta(theta)?;
        Ok(self.len_unchecked(theta))
    }

    /// Shortest and longest pin-to-pin length over the joint range.
    pub fn length_range(&self) -> (f64, f64) {
        let (l0, l1) = (
            self.len_unchecked(self.lower),
            self.len_unchecked(self.upper),
        );
        (l0.min(l1), l0.max(l1))
    }

    /// Joint angle for the pin-to-pin length `length`.
    ///
    /// # Errors
    /// [`HeapError::CylinderRange`] outside [`Cylinder::length_range`] (or non-finite).
    pub fn angle(&self, length: f64) -> Result<f64> {
        let (min, max) = self.length_range();
        if !(length.is_finite() && length >= min - 1e-12 && length <= max + 1e-12) {
            return Err(HeapError::CylinderRange {
                cylinder: self.name.clone(),
                length,
                min,
                max,
            });
        }
        let c = ((self.axial * self.axial + self.a * self.a + self.b * self.b - length * length)
            / (2.0 * self.a * self.b))
            .clamp(-1.0, 1.0);
        let base = c.acos();
        let pi = std::f64::consts::PI;
        let gamma = if self.k.rem_euclid(2) == 0 {
            base + self.k as f64 * pi
        } else {
            -base + (self.k + 1) as f64 * pi
        };
        Ok((gamma - self.gamma0).clamp(self.lower, self.upper))
    }

    /// dL/dθ (m/rad) at `theta`: piston speed = dL/dθ · θ̇.
    ///
    /// # Errors
    /// As [`Cylinder::length`].
    pub fn length_rate(&self, theta: f64) -> Result<f64> {
        self.check_theta(theta)?;
        let g = self.gamma0 + theta;
        Ok(self.a * self.b * g.sin() / self.len_unchecked(theta))
    }

    /// Piston speed (m/s) for joint angle and joint speed.
    ///
    /// # Errors
    /// As [`Cylinder::length`], or a non-finite speed.
    pub fn piston_velocity(&self, theta: f64, theta_dot: f64) -> Result<f64> {
        if !theta_dot.is_finite() {
            return Err(HeapError::InvalidParameter {
                name: "theta_dot",
                reason: "not finite".into(),
            });
        }
        Ok(self.length_rate(theta)? * theta_dot)
    }

    /// Joint speed (rad/s) for piston length and piston speed.
    ///
    /// # Errors
    /// As [`Cylinder::angle`], or a non-finite speed.
    pub fn joint_velocity(&self, length: f64, length_dot: f64) -> Result<f64> {
        if !length_dot.is_finite() {
            return Err(HeapError::InvalidParameter {
                name: "length_dot",
                reason: "not finite".into(),
            });
        }
        let th = self.angle(length)?;
        Ok(length_dot / self.length_rate(th)?)
    }

    fn check_theta(&self, theta: f64) -> Result<()> {
        if !(theta.is_finite() && theta >= self.lower - 1e-12 && theta <= self.upper + 1e-12) {
            return Err(HeapError::InvalidParameter {
                name: "theta",
                reason: format!(
                    "{}: angle {theta} outside the joint range [{}, {}]",
                    self.name, self.lower, self.upper
                ),
            });
        }
        Ok(())
    }
}

/// Boom and stick cylinder pivots of the HEAP model (plausible M545-like numbers, see
/// fixtures/README.md): `[boom_cylinder, stick_cylinder]`.
///
/// # Errors
/// If `model` lacks the `boom`/`stick` joints.
pub fn heap_cylinders(model: &Model) -> Result<[Cylinder; 2]> {
    // boom cylinder: turret front below the boom foot -> underside of the boom
    let boom = Cylinder::new(
        model,
        "boom_cylinder",
        "boom",
        Point3::new(0.78, 0.0, -0.29),
        Point3::new(1.7516, 0.0, -0.7363),
    )?;
    // stick cylinder: top of the boom -> stick tail behind the stick pivot
    let stick = Cylinder::new(
        model,
        "stick_cylinder",
        "stick",
        Point3::new(1.8, 0.0, 1.05),
        Point3::new(-0.507, 0.0, 0.185),
    )?;
    Ok([boom, stick])
}
