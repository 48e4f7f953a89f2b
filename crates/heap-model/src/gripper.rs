//! The 2-jaw angular gripper as plain data: palm and both jaws as convex polyhedra (vertex
//! lists in the TCP frame) for an opening angle, the aperture and its maximum (1.8 m, §5.2.1).

use nalgebra::{Isometry3, Point3};

use crate::error::{HeapError, Result};
use crate::kinematics::{Data, forward_kinematics};
use crate::model::{Model, Shape};

/// Names of the gripper parts in the URDF; `Default` matches `fixtures/urdf/heap.urdf`.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperNames {
    /// Driving jaw coordinate.
    pub jaw_joint: String,
    /// Palm link.
    pub palm: String,
    /// Jaw links.
    pub jaws: [String; 2],
    /// Inner tip frames of the jaws (aperture = their distance).
    pub tips: [String; 2],
    /// TCP frame.
    pub tcp: String,
}

impl Default for GripperNames {
    fn default() -> Self {
        GripperNames {
            jaw_joint: "jaw_left".into(),
            palm: "gripper".into(),
            jaws: ["jaw_left".into(), "jaw_right".into()],
            tips: ["jaw_left_tip".into(), "jaw_right_tip".into()],
            tcp: "gripper_tcp".into(),
        }
    }
}

/// Convex polyhedra of the gripper in the TCP frame (x back towards the palm, approach = −x,
/// y = closing direction). Each vertex list is the 8 corners of a collision box.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperGeometry {
    /// Opening angle (jaw joint, rad; 0 = closed).
    pub opening_angle: f64,
    /// Distance between the inner jaw tips (m).
    pub aperture: f64,
    /// Palm polyhedron vertices.
    pub palm: Vec<Point3<f64>>,
    /// Left (+y) jaw polyhedron vertices.
    pub jaw_left: Vec<Point3<f64>>,
    /// Right (−y) jaw polyhedron vertices.
    pub jaw_right: Vec<Point3<f64>>,
    /// Inner tip points of the two jaws.
    pub tips: [Point3<f64>; 2],
}

/// Gripper description extracted from a model.
#[derive(Debug, Clone)]
pub struct Gripper {
    coord: usize,
    palm: usize,
    jaws: [usize; 2],
    tips: [usize; 2],
    tcp: usize,
    lower: f64,
    upper: f64,
}

fn box_vertices(
    model: &Model,
    link: usize,
    t_tcp_link: &Isometry3<f64>,
) -> Result<Vec<Point3<f64>>> {
    let l = &model.links[link];
    let mut out = Vec::new();
    for s in &l.shapes {
        let Shape::Box { half_extents: h } = s.shape else {
            return Err(HeapError::UnsupportedGeometry {
                link: l.name.clone(),
                kind: "non-box gripper part".into(),
            });
        };
        for k in 0..8 {
            let c = Point3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            );
            out.push(t_tcp_link * s.origin * c);
        }
    }
    if out.is_empty() {
        return Err(HeapError::InvalidGeometry {
            link: l.name.clone(),
            reason: "gripper part has no collision box".into(),
        });
    }
    Ok(out)
}

impl Gripper {
    /// Find the gripper parts by name.
    ///
    /// # Errors
    /// Unknown frames/joints.
    pub fn new(model: &Model, names: &GripperNames) -> Result<Gripper> {
        let coord = model.coordinate(&names.jaw_joint)?;
        let j = &model.joints[model.coordinate_joints[coord]];
        Ok(Gripper {
            coord,
            palm: model.frame_id(&names.palm)?,
            jaws: [
                model.frame_id(&names.jaws[0])?,
                model.frame_id(&names.jaws[1])?,
            ],
            tips: [
                model.frame_id(&names.tips[0])?,
                model.frame_id(&names.tips[1])?,
            ],
            tcp: model.frame_id(&names.tcp)?,
            lower: j.lower,
            upper: j.upper,
        })
    }

    /// Opening-angle range (rad).
    pub fn opening_range(&self) -> (f64, f64) {
        (self.lower, self.upper)
    }

    /// Geometry at `opening` (rad).
    ///
    /// # Errors
    /// [`HeapError::InvalidParameter`] for an angle outside the jaw limits or non-finite;
    /// non-box gripper collision shapes.
    pub fn geometry(&self, model: &Model, opening: f64) -> Result<GripperGeometry> {
        if !(opening.is_finite() && opening >= self.lower - 1e-12 && opening <= self.upper + 1e-12)
        {
            return Err(HeapError::InvalidParameter {
                name: "opening",
                reason: format!("{opening} outside [{}, {}]", self.lower, self.upper),
            });
        }
        let mut data = Data::new(model);
        let mut q = vec![0.0; model.nq()];
        q[self.coord] = opening;
        forward_kinematics(model, &mut data, &q)?;
        let t_tcp_world = data.link_poses[self.tcp].inverse();
        let rel = |i: usize| t_tcp_world * data.link_poses[i];
        let tips = [
            Point3::from(rel(self.tips[0]).translation.vector),
            Point3::from(rel(self.tips[1]).translation.vector),
        ];
        Ok(GripperGeometry {
            opening_angle: opening,
            aperture: (tips[0] - tips[1]).norm(),
            palm: box_vertices(model, self.palm, &rel(self.palm))?,
            jaw_left: box_vertices(model, self.jaws[0], &rel(self.jaws[0]))?,
            jaw_right: box_vertices(model, self.jaws[1], &rel(self.jaws[1]))?,
            tips,
        })
    }

    /// Aperture (m) at `opening`.
    ///
    /// # Errors
    /// As [`Gripper::geometry`].
    pub fn aperture(&self, model: &Model, opening: f64) -> Result<f64> {
        Ok(self.geometry(model, opening)?.aperture)
    }

    /// Largest aperture (at the upper jaw limit).
    ///
    /// # Errors
    /// As [`Gripper::geometry`].
    pub fn max_aperture(&self, model: &Model) -> Result<f64> {
        self.aperture(model, self.upper)
    }

    /// Opening angle giving `aperture` (bisection; the aperture grows monotonically).
    ///
    /// # Errors
    /// [`HeapError::InvalidParameter`] if the aperture is not reachable.
    pub fn opening_for_aperture(&self, model: &Model, aperture: f64) -> Result<f64> {
        let (a_lo, a_hi) = (
            self.aperture(model, self.lower)?,
            self.aperture(model, self.upper)?,
        );
        if !(aperture.is_finite() && aperture >= a_lo - 1e-12 && aperture <= a_hi + 1e-12) {
            return Err(HeapError::InvalidParameter {
                name: "aperture",
                reason: format!("{aperture} outside [{a_lo}, {a_hi}]"),
            });
        }
        let (mut lo, mut hi) = (self.lower, self.upper);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.aperture(model, mid)? < aperture {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(0.5 * (lo + hi))
    }
}
