//! Minimal spatial algebra (6-D motion and force vectors, rigid transforms, rigid-body
//! inertia) in the Pinocchio convention: linear part first, then angular part.
//!
//! Everything here is stack-allocated so the recursive algorithms do not allocate.

use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Skew-symmetric matrix `[v]x` such that `[v]x w = v x w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A spatial motion vector (twist / spatial acceleration): `lin` then `ang`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Linear part (velocity of the point at the frame origin).
    pub lin: Vector3<f64>,
    /// Angular part.
    pub ang: Vector3<f64>,
}

/// A spatial force vector (wrench): `lin` = force, `ang` = moment about the frame origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Force.
    pub lin: Vector3<f64>,
    /// Moment about the frame origin.
    pub ang: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub fn zero() -> Self {
        Self::default()
    }
    /// Motion cross motion, `self x m`.
    #[inline]
    pub fn cross(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
            ang: self.ang.cross(&m.ang),
        }
    }
    /// Motion cross force, `self x* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            lin: self.ang.cross(&f.lin),
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
        }
    }
    /// Dot product with a force (power).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }
    /// As a 6-vector (lin, ang).
    pub fn to_vec6(&self) -> nalgebra::Vector6<f64> {
        nalgebra::Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}
impl std::ops::Sub for Motion {
    type Output = Motion;
    #[inline]
    fn sub(self, o: Motion) -> Motion {
        Motion {
            lin: self.lin - o.lin,
            ang: self.ang - o.ang,
        }
    }
}
impl std::ops::Mul<f64> for Motion {
    type Output = Motion;
    #[inline]
    fn mul(self, s: f64) -> Motion {
        Motion {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }
}
impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}
impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}
impl std::ops::Sub for Force {
    type Output = Force;
    #[inline]
    fn sub(self, o: Force) -> Force {
        Force {
            lin: self.lin - o.lin,
            ang: self.ang - o.ang,
        }
    }
}

/// Rigid transform `a_M_b` (pose of frame b in frame a): `x_a = rot * x_b + trans`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    /// Rotation matrix (columns are b's axes in a).
    pub rot: Matrix3<f64>,
    /// Origin of b in a.
    pub trans: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Se3 {
    /// Identity transform.
    pub fn identity() -> Self {
        Se3 {
            rot: Matrix3::identity(),
            trans: Vector3::zeros(),
        }
    }
    /// From URDF `xyz` / `rpy` (fixed-axis roll-pitch-yaw, `R = Rz(y) Ry(p) Rx(r)`).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let r = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Se3 {
            rot: *r.matrix(),
            trans: Vector3::new(xyz[0], xyz[1], xyz[2]),
        }
    }
    /// Composition `a_M_c = a_M_b * b_M_c`.
    #[inline]
    pub fn mul(&self, o: &Se3) -> Se3 {
        Se3 {
            rot: self.rot * o.rot,
            trans: self.rot * o.trans + self.trans,
        }
    }
    /// Inverse transform.
    pub fn inverse(&self) -> Se3 {
        let rt = self.rot.transpose();
        Se3 {
            rot: rt,
            trans: -(rt * self.trans),
        }
    }
    /// Transform a point of b into a.
    #[inline]
    pub fn act_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.trans
    }
    /// Motion expressed in b -> expressed in a.
    #[inline]
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot * m.ang;
        Motion {
            lin: self.rot * m.lin + self.trans.cross(&ang),
            ang,
        }
    }
    /// Motion expressed in a -> expressed in b.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.rot.tr_mul(&(m.lin - self.trans.cross(&m.ang))),
            ang: self.rot.tr_mul(&m.ang),
        }
    }
    /// Force expressed in b -> expressed in a.
    #[inline]
    pub fn act_force(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force {
            lin,
            ang: self.rot * f.ang + self.trans.cross(&lin),
        }
    }
    /// Force expressed in a -> expressed in b.
    #[inline]
    pub fn act_inv_force(&self, f: &Force) -> Force {
        Force {
            lin: self.rot.tr_mul(&f.lin),
            ang: self.rot.tr_mul(&(f.ang - self.trans.cross(&f.lin))),
        }
    }
    /// 6x6 matrix `X` mapping motions in a to motions in b (`act_inv_motion`).
    pub fn inv_motion_matrix(&self) -> Matrix6<f64> {
        let rt = self.rot.transpose();
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
        x.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-rt * skew(&self.trans)));
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
        x
    }
    /// As a nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let rot = UnitQuaternion::from_matrix(&self.rot);
        Isometry3::from_parts(Translation3::from(self.trans), rot)
    }
}

/// Rigid-body inertia about a frame origin, stored additively:
/// mass `m`, first moment `h = m c`, rotational inertia `i_o` about the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// Mass (kg).
    pub mass: f64,
    /// First mass moment `m * com` (kg m).
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin (kg m^2).
    pub i_o: Matrix3<f64>,
}

impl Default for Inertia {
    fn default() -> Self {
        Inertia {
            mass: 0.0,
            h: Vector3::zeros(),
            i_o: Matrix3::zeros(),
        }
    }
}

impl Inertia {
    /// From mass, centre of mass and rotational inertia about the centre of mass.
    pub fn from_com(mass: f64, com: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let i_o = i_com + (Matrix3::identity() * com.norm_squared() - com * com.transpose()) * mass;
        Inertia {
            mass,
            h: com * mass,
            i_o,
        }
    }
    /// Centre of mass (zero if massless).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }
    /// Rotational inertia about the centre of mass.
    pub fn i_com(&self) -> Matrix3<f64> {
        let c = self.com();
        self.i_o - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * self.mass
    }
    /// Momentum `I * v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            lin: v.lin * self.mass - self.h.cross(&v.ang),
            ang: self.i_o * v.ang + self.h.cross(&v.lin),
        }
    }
    /// Inertia expressed in b (self) -> expressed in a, with `m = a_M_b`.
    pub fn transformed(&self, m: &Se3) -> Inertia {
        let g = m.rot * self.h;
        let p = m.trans;
        let eye = Matrix3::identity();
        let i_o = m.rot * self.i_o * m.rot.transpose()
            + (eye * p.norm_squared() - p * p.transpose()) * self.mass
            + eye * (2.0 * p.dot(&g))
            - g * p.transpose()
            - p * g.transpose();
        Inertia {
            mass: self.mass,
            h: g + p * self.mass,
            i_o,
        }
    }
    /// 6x6 matrix form (lin, ang ordering).
    pub fn matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let hx = skew(&self.h);
        x.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.mass));
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx));
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.i_o);
        x
    }
}

impl std::ops::Add for Inertia {
    type Output = Inertia;
    fn add(self, o: Inertia) -> Inertia {
        Inertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transform_roundtrip_and_inertia_transport() {
        let m = Se3::from_xyz_rpy([0.1, -0.2, 0.3], [0.3, -0.5, 1.1]);
        let v = Motion {
            lin: Vector3::new(1.0, 2.0, 3.0),
            ang: Vector3::new(-0.5, 0.2, 0.9),
        };
        let back = m.act_inv_motion(&m.act_motion(&v));
        assert!((back.lin - v.lin).norm() < 1e-14 && (back.ang - v.ang).norm() < 1e-14);
        // power is frame invariant
        let f = Force {
            lin: Vector3::new(0.3, -1.0, 2.0),
            ang: Vector3::new(1.0, 0.5, -0.1),
        };
        let p1 = v.dot(&f);
        let p2 = m.act_motion(&v).dot(&m.act_force(&f));
        assert!((p1 - p2).abs() < 1e-13);
        // inertia transport agrees with momentum transport
        let i = Inertia::from_com(
            2.0,
            Vector3::new(0.1, 0.0, -0.05),
            Matrix3::new(0.02, 0.001, 0.0, 0.001, 0.03, 0.002, 0.0, 0.002, 0.01),
        );
        let h_a = i.transformed(&m).mul_motion(&m.act_motion(&v));
        let h_b = m.act_force(&i.mul_motion(&v));
        assert!((h_a.lin - h_b.lin).norm() < 1e-13 && (h_a.ang - h_b.ang).norm() < 1e-13);
        // matrix forms
        let xm = m.inv_motion_matrix();
        let w = xm * v.to_vec6();
        assert!((w - m.act_inv_motion(&v).to_vec6()).norm() < 1e-13);
        let im = i.matrix() * v.to_vec6();
        let f2 = i.mul_motion(&v);
        assert!((im.fixed_rows::<3>(0) - f2.lin).norm() < 1e-14);
        assert!((im.fixed_rows::<3>(3) - f2.ang).norm() < 1e-14);
    }
}
