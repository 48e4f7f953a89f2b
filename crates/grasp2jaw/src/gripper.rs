//! Gripper description: palm and two angular jaws as convex polyhedra.
//!
//! # Frame
//! Everything is expressed in the **TCP frame** `G`:
//! * `x` points *back* from the object towards the palm, so the approach
//!   direction is `n_app = -x`;
//! * `y` is the closing direction (the jaws lie at `±y`);
//! * `z` is parallel to the jaw hinge axes.
//!
//! The palm's front face is the plane `x = tcp_to_palm`. Each jaw is hinged on
//! that face at `(tcp_to_palm, ±pivot_offset, 0)`. A jaw's inner face leaves its
//! pivot in the direction `(-cos θ, ±sin θ, 0)`, where `θ` is the *opening
//! angle* (0 = parallel jaws, positive = open, negative = tips crossing the
//! mid-plane). All three bodies are prisms: a convex polygon in the `x–y` plane
//! extruded symmetrically along `z`.

use crate::error::{GraspError, Result, non_negative, positive};
use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Plain-data description of a two-jaw angular gripper (all lengths in m,
/// angles in rad). Build a validated [`Gripper`] from it with [`Gripper::new`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GripperParams {
    /// Palm extent along the closing axis `y`.
    pub palm_width: f64,
    /// Palm extent along the hinge axis `z`.
    pub palm_height: f64,
    /// Palm extent along `x` (behind its front face).
    pub palm_depth: f64,
    /// Distance from the TCP to the palm front face along `+x`.
    pub tcp_to_palm: f64,
    /// Length of each jaw's inner face, pivot to tip.
    pub jaw_length: f64,
    /// Jaw plate thickness (measured outwards from the inner face).
    pub jaw_thickness: f64,
    /// Jaw extent along the hinge axis `z`.
    pub jaw_width: f64,
    /// `|y|` of each jaw pivot.
    pub pivot_offset: f64,
    /// Largest opening angle `θ_max` (each jaw, from the parallel position).
    pub max_opening_angle: f64,
    /// Coulomb friction coefficient between jaw and object.
    pub friction: f64,
    /// Torsional friction length `ℓ_t`: a jaw can resist a moment about its
    /// contact normal up to `ℓ_t · f_n` (soft-finger contact, patch effect).
    pub torsional_friction_length: f64,
    /// Torque limit of the closing drive, N·m: the largest sum of the two
    /// hinges' closing torques (one actuator drives both jaws). The planner
    /// uses it to predict whether a grasp can hold the object's weight
    /// ([`crate::PlannerParams::hold_check_top`]); `0` = unknown, which
    /// switches that check off. Missing in serialized data = 0.
    #[serde(default)]
    pub max_closing_torque: f64,
    /// Pose of the TCP in the arm's flange frame (for the consumer's IK).
    pub t_flange_tcp: Isometry3<f64>,
}

/// A validated gripper model. Cheap to clone.
#[derive(Debug, Clone, PartialEq)]
pub struct Gripper {
    p: GripperParams,
    min_opening_angle: f64,
}

/// A convex prism in the TCP frame: a convex polygon in the `x–y` plane
/// (counter-clockwise) extruded over `z ∈ [-half_height, half_height]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prism {
    /// Polygon vertices, counter-clockwise in the `x–y` plane.
    pub polygon: [Vector2<f64>; 4],
    /// Half extent along `z`.
    pub half_height: f64,
    /// Outward edge normals and offsets: inside iff `n·v <= d` for every edge.
    edges: [(Vector2<f64>, f64); 4],
}

impl Prism {
    fn new(polygon: [Vector2<f64>; 4], half_height: f64) -> Self {
        let mut edges = [(Vector2::zeros(), 0.0); 4];
        for (i, e) in edges.iter_mut().enumerate() {
            let a = polygon[i];
            let b = polygon[(i + 1) % 4];
            let t = b - a;
            // CCW polygon: outward normal is the edge direction rotated by -90°.
            let n = Vector2::new(t.y, -t.x).normalize();
            *e = (n, n.dot(&a));
        }
        Self {
            polygon,
            half_height,
            edges,
        }
    }

    /// Outward edge normals `n` and offsets `d` (inside iff `n·v <= d`).
    pub(crate) fn edges(&self) -> [(Vector2<f64>, f64); 4] {
        self.edges
    }

    /// Whether point `q` (TCP frame) lies inside the closed prism.
    pub fn contains(&self, q: &Point3<f64>) -> bool {
        if q.z.abs() > self.half_height {
            return false;
        }
        self.edges.iter().all(|(n, d)| n.x * q.x + n.y * q.y <= *d)
    }

    /// First `t >= 0` at which the point `q + t·e_x` enters the prism (the
    /// gripper moving by `t` along its approach direction `-x` meets `q`), or
    /// `None` if it never does.
    #[inline]
    pub fn entry_along_x(&self, q: &Point3<f64>) -> Option<f64> {
        if q.z.abs() > self.half_height {
            return None;
        }
        let mut lo = 0.0_f64;
        let mut hi = f64::INFINITY;
        for (n, d) in &self.edges {
            let rhs = d - (n.x * q.x + n.y * q.y);
            if n.x.abs() < 1e-15 {
                if rhs < 0.0 {
                    return None;
                }
            } else if n.x > 0.0 {
                hi = hi.min(rhs / n.x);
            } else {
                lo = lo.max(rhs / n.x);
            }
            if lo > hi {
                return None;
            }
        }
        Some(lo)
    }

    /// The eight vertices of the prism (TCP frame).
    pub fn vertices(&self) -> [Point3<f64>; 8] {
        let mut v = [Point3::origin(); 8];
        for (i, p) in self.polygon.iter().enumerate() {
            v[i] = Point3::new(p.x, p.y, -self.half_height);
            v[i + 4] = Point3::new(p.x, p.y, self.half_height);
        }
        v
    }

    /// Axis-aligned bounds `(min, max)` in the TCP frame.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, -self.half_height);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, self.half_height);
        for p in &self.polygon {
            lo.x = lo.x.min(p.x);
            lo.y = lo.y.min(p.y);
            hi.x = hi.x.max(p.x);
            hi.y = hi.y.max(p.y);
        }
        (lo, hi)
    }
}

/// Which jaw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Jaw {
    /// The jaw on the `+y` side.
    Left,
    /// The jaw on the `-y` side.
    Right,
}

impl Jaw {
    /// `+1` for the left jaw, `-1` for the right.
    pub fn sign(self) -> f64 {
        match self {
            Jaw::Left => 1.0,
            Jaw::Right => -1.0,
        }
    }
}

impl Gripper {
    /// Validates the parameters and builds the model.
    ///
    /// # Errors
    /// [`GraspError::InvalidParameter`] for non-finite or non-positive sizes,
    /// a palm narrower than the jaw pivots, or an opening angle outside
    /// `(asin(-pivot_offset/jaw_length), π/2)`.
    pub fn new(p: GripperParams) -> Result<Self> {
        positive("palm_width", p.palm_width)?;
        positive("palm_height", p.palm_height)?;
        positive("palm_depth", p.palm_depth)?;
        non_negative("tcp_to_palm", p.tcp_to_palm)?;
        positive("jaw_length", p.jaw_length)?;
        positive("jaw_thickness", p.jaw_thickness)?;
        positive("jaw_width", p.jaw_width)?;
        positive("pivot_offset", p.pivot_offset)?;
        positive("friction", p.friction)?;
        non_negative("torsional_friction_length", p.torsional_friction_length)?;
        non_negative("max_closing_torque", p.max_closing_torque)?;
        if p.pivot_offset >= p.jaw_length {
            return Err(GraspError::InvalidParameter {
                name: "pivot_offset",
                value: p.pivot_offset,
                reason: "must be smaller than jaw_length so the jaws can close",
            });
        }
        if p.palm_width < 2.0 * p.pivot_offset {
            return Err(GraspError::InvalidParameter {
                name: "palm_width",
                value: p.palm_width,
                reason: "must be at least 2 * pivot_offset",
            });
        }
        let min_opening_angle = (-p.pivot_offset / p.jaw_length).asin();
        if !(p.max_opening_angle.is_finite()
            && p.max_opening_angle > min_opening_angle
            && p.max_opening_angle < std::f64::consts::FRAC_PI_2)
        {
            return Err(GraspError::InvalidParameter {
                name: "max_opening_angle",
                value: p.max_opening_angle,
                reason: "must lie in (asin(-pivot_offset/jaw_length), pi/2)",
            });
        }
        let t = p.t_flange_tcp;
        if !(t.translation.vector.iter().all(|v| v.is_finite())
            && (t.rotation.norm() - 1.0).abs() < 1e-9)
        {
            return Err(GraspError::InvalidPose {
                name: "t_flange_tcp",
                reason: "translation must be finite and rotation a unit quaternion".into(),
            });
        }
        Ok(Self {
            p,
            min_opening_angle,
        })
    }

    /// The HEAP excavator's angular gripper, 1.8 m maximum aperture.
    ///
    /// Only the aperture is from the dissertation; the other dimensions are
    /// plausible values invented for this crate (1.0 m jaws hinged 0.35 m off
    /// the axis, 0.4 m wide plates, 0.9 m × 0.5 m × 0.4 m palm, μ = 0.5 for
    /// steel on rock, 120 kN·m closing torque for both jaws together).
    pub fn heap() -> Self {
        let pivot = 0.35;
        let len = 1.0;
        let p = GripperParams {
            palm_width: 0.9,
            palm_height: 0.5,
            palm_depth: 0.4,
            tcp_to_palm: 0.5,
            jaw_length: len,
            jaw_thickness: 0.08,
            jaw_width: 0.4,
            pivot_offset: pivot,
            max_opening_angle: ((0.9 - pivot) / len).asin(),
            friction: 0.5,
            torsional_friction_length: 0.02,
            max_closing_torque: 120_000.0,
            t_flange_tcp: Isometry3::translation(0.0, 0.0, 0.9),
        };
        // The preset is valid by construction; fall back to the raw struct
        // rather than panic if a future edit breaks that.
        let min_opening_angle = (-pivot / len).asin();
        Self::new(p.clone()).unwrap_or(Self {
            p,
            min_opening_angle,
        })
    }

    /// A small arm gripper for the tower mission, 10 cm maximum aperture
    /// (invented dimensions: 8 cm jaws, rubber pads with μ = 0.6, 20 N·m
    /// closing torque for both jaws together).
    pub fn small_arm() -> Self {
        let pivot = 0.02;
        let len = 0.08;
        let p = GripperParams {
            palm_width: 0.07,
            palm_height: 0.03,
            palm_depth: 0.03,
            tcp_to_palm: 0.05,
            jaw_length: len,
            jaw_thickness: 0.008,
            jaw_width: 0.025,
            pivot_offset: pivot,
            max_opening_angle: ((0.05 - pivot) / len).asin(),
            friction: 0.6,
            torsional_friction_length: 0.002,
            max_closing_torque: 20.0,
            t_flange_tcp: Isometry3::translation(0.0, 0.0, 0.08),
        };
        let min_opening_angle = (-pivot / len).asin();
        Self::new(p.clone()).unwrap_or(Self {
            p,
            min_opening_angle,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &GripperParams {
        &self.p
    }

    /// Opening angle at which the jaw tips meet (aperture 0).
    pub fn min_opening_angle(&self) -> f64 {
        self.min_opening_angle
    }

    /// Distance between the tips of the two inner faces at opening angle `theta`.
    pub fn aperture(&self, theta: f64) -> f64 {
        2.0 * (self.p.pivot_offset + self.p.jaw_length * theta.sin())
    }

    /// Maximum aperture (at [`GripperParams::max_opening_angle`]).
    pub fn max_aperture(&self) -> f64 {
        self.aperture(self.p.max_opening_angle)
    }

    /// Opening angle giving the tip distance `aperture` (clamped to the range).
    pub fn opening_angle_for_aperture(&self, aperture: f64) -> f64 {
        let s = ((aperture / 2.0 - self.p.pivot_offset) / self.p.jaw_length).clamp(-1.0, 1.0);
        s.asin()
            .clamp(self.min_opening_angle, self.p.max_opening_angle)
    }

    /// Pivot of a jaw in the TCP frame.
    pub fn pivot(&self, jaw: Jaw) -> Point3<f64> {
        Point3::new(self.p.tcp_to_palm, jaw.sign() * self.p.pivot_offset, 0.0)
    }

    /// Centre of the palm front face in the TCP frame.
    pub fn palm_center(&self) -> Point3<f64> {
        Point3::new(self.p.tcp_to_palm, 0.0, 0.0)
    }

    /// `x` coordinate of the jaw tips at opening angle `theta`.
    pub fn tip_x(&self, theta: f64) -> f64 {
        self.p.tcp_to_palm - self.p.jaw_length * theta.cos()
    }

    /// Unit normal of a jaw's inner face at angle `phi`, pointing towards the
    /// grasp centre: the direction in which that jaw pushes the object.
    pub fn jaw_push_direction(&self, jaw: Jaw, phi: f64) -> Vector3<f64> {
        Vector3::new(-phi.sin(), -jaw.sign() * phi.cos(), 0.0)
    }

    /// The palm as a prism.
    pub fn palm(&self) -> Prism {
        let x0 = self.p.tcp_to_palm;
        let x1 = x0 + self.p.palm_depth;
        let w = self.p.palm_width / 2.0;
        Prism::new(
            [
                Vector2::new(x0, -w),
                Vector2::new(x1, -w),
                Vector2::new(x1, w),
                Vector2::new(x0, w),
            ],
            self.p.palm_height / 2.0,
        )
    }

    /// A jaw at opening angle `theta` as a prism.
    pub fn jaw(&self, jaw: Jaw, theta: f64) -> Prism {
        let s = jaw.sign();
        let pv = Vector2::new(self.p.tcp_to_palm, s * self.p.pivot_offset);
        let d = Vector2::new(-theta.cos(), s * theta.sin());
        let m = Vector2::new(theta.sin(), s * theta.cos()); // outward
        let a = pv;
        let b = pv + d * self.p.jaw_length;
        let c = b + m * self.p.jaw_thickness;
        let e = pv + m * self.p.jaw_thickness;
        // Counter-clockwise order depends on the side.
        let poly = if s > 0.0 { [a, e, c, b] } else { [a, b, c, e] };
        Prism::new(poly, self.p.jaw_width / 2.0)
    }

    /// The three convex bodies (palm, left jaw, right jaw) at `theta`.
    pub fn bodies(&self, theta: f64) -> [Prism; 3] {
        [
            self.palm(),
            self.jaw(Jaw::Left, theta),
            self.jaw(Jaw::Right, theta),
        ]
    }
}
