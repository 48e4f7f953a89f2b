//! `--execution mpc`: the arm carries the stone from the pick to the place on sea-mpc's
//! SEA plant, tracked by its MPC-v_m controller (Build 3 of issue 9).
//!
//! The reference is a TCP path through four waypoints (world frame): the pick, 10 cm
//! straight up, 10 cm above the place (above the higher of the two), the place. Each
//! segment is a quintic time scaling (zero velocity and acceleration at both ends) of a
//! straight line with a slerp of the orientation, [`SEGMENT_S`] long, followed by a hold of
//! [`HOLD_S`] at the place. The plant starts at rest at the IK solution of the pick.
//! The carried stone is a mass at its centre of mass, added to the **plant's** model at the
//! `ee` frame; the controller's model is the bare arm, and its momentum-based disturbance
//! observer (sea-mpc's `with_disturbance_observer`, default gains) estimates the load.
//! The TCP pose the plant actually reaches at the end of the hold is the release pose.

use std::time::Instant;

use nalgebra::{DVector, Isometry3, Matrix3, UnitQuaternion, Vector3, Vector6};
use sea_mpc::controller::{ControlStatus, Controller, MpcVmController};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};

/// Control and plant period (s): MPC-v_m at 1 kHz.
const PERIOD_S: f64 = 1e-3;
/// Duration of each of the three path segments (s).
pub const SEGMENT_S: f64 = 1.5;
/// Hold at the place before the release (s).
pub const HOLD_S: f64 = 0.5;
/// Lift above the pick and above the place (m).
const LIFT_M: f64 = 0.10;

/// A piecewise path of `ee` poses (arm base frame) with quintic timing per segment.
struct Path {
    poses: Vec<Isometry3<f64>>,
    segment: f64,
}

impl TaskReference for Path {
    fn at(&self, t: f64) -> TaskRef {
        let n = self.poses.len() - 1;
        let k = ((t / self.segment).floor().max(0.0) as usize).min(n - 1);
        let tau = ((t - k as f64 * self.segment) / self.segment).clamp(0.0, 1.0);
        let (a, b) = (&self.poses[k], &self.poses[k + 1]);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / self.segment;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (self.segment * self.segment);
        let dp = b.translation.vector - a.translation.vector;
        // world-frame rotation vector from a to b (b = exp(w) a), so ω = w ṡ
        let w_world = a.rotation.rotation_to(&b.rotation).scaled_axis();
        let r = a.rotation.slerp(&b.rotation, s);
        let p = a.translation.vector + dp * s;
        let mut twist = Vector6::zeros();
        let mut accel = Vector6::zeros();
        twist.fixed_rows_mut::<3>(0).copy_from(&(dp * ds));
        twist.fixed_rows_mut::<3>(3).copy_from(&(w_world * ds));
        accel.fixed_rows_mut::<3>(0).copy_from(&(dp * dds));
        accel.fixed_rows_mut::<3>(3).copy_from(&(w_world * dds));
        TaskRef::free_space(p, *r.to_rotation_matrix().matrix(), twist, accel)
    }
}

/// What the tracking did.
pub struct Tracking {
    /// The TCP pose the plant reached at the end of the hold (world).
    pub t_world_tcp_reached: Isometry3<f64>,
    /// TCP position / orientation error at the release (m, rad).
    pub release_error: (f64, f64),
    /// Largest and RMS TCP position error along the path (m).
    pub max_error_m: f64,
    /// RMS position error along the path (m).
    pub rms_error_m: f64,
    /// Simulated seconds of the motion (path + hold).
    pub sim_s: f64,
    /// Wall-clock seconds the controller and plant took.
    pub wall_s: f64,
    /// Median controller update (µs, wall).
    pub median_update_us: f64,
}

/// The SEA arm with MPC-v_m, for carrying one stone.
pub struct MpcArm {
    model: Model,
    sea: SeaParams,
    t_world_base: Isometry3<f64>,
    t_flange_tcp: Isometry3<f64>,
}

impl MpcArm {
    /// Loads the arm (`model` from fixtures/urdf/sea_arm.urdf) and its SEA parameters
    /// (fixtures/urdf/sea_arm.sea.toml).
    pub fn new(
        model: Model,
        sea_toml: &std::path::Path,
        t_world_base: Isometry3<f64>,
        t_flange_tcp: Isometry3<f64>,
    ) -> Result<Self, String> {
        let text = std::fs::read_to_string(sea_toml)
            .map_err(|e| format!("cannot read {}: {e}", sea_toml.display()))?;
        let sea =
            SeaParams::from_toml_str(&text).map_err(|e| format!("{}: {e}", sea_toml.display()))?;
        Ok(Self {
            model,
            sea,
            t_world_base,
            t_flange_tcp,
        })
    }

    /// Carries a stone of `mass` kg, whose centre of mass is at `com_in_tcp` in the TCP
    /// frame, from the TCP pose `pick` (joint angles `q_pick`) to the TCP pose `place`.
    pub fn carry(
        &self,
        q_pick: &DVector<f64>,
        pick: &Isometry3<f64>,
        place: &Isometry3<f64>,
        mass: f64,
        com_in_tcp: &Vector3<f64>,
    ) -> Result<Tracking, String> {
        let wall = Instant::now();
        let s = |e: sea_mpc::SeaMpcError| e.to_string();
        let offset = self.t_flange_tcp * nalgebra::Point3::from(*com_in_tcp);
        let i_com = Matrix3::identity() * (mass * 1e-3);
        let model = self
            .model
            .with_extra_mass("ee", mass, offset.coords, i_com)
            .map_err(s)?;
        let up = Vector3::z() * LIFT_M;
        let top = pick.translation.z.max(place.translation.z) + LIFT_M;
        let lift = |t: &Isometry3<f64>, z: f64| {
            let mut l = *t;
            l.translation.z = z;
            l
        };
        let tcp_path = [
            *pick,
            lift(pick, (pick.translation.z + up.z).max(top)),
            lift(place, top),
            *place,
        ];
        let to_ee =
            |t: &Isometry3<f64>| self.t_world_base.inverse() * t * self.t_flange_tcp.inverse();
        let path = Path {
            poses: tcp_path.iter().map(to_ee).collect(),
            segment: SEGMENT_S,
        };
        let state = PlantState::at_rest(&model, &self.sea, q_pick).map_err(s)?;
        let mut plant =
            SeaPlant::new(model.clone(), self.sea.clone(), state, PERIOD_S).map_err(s)?;
        let mut ctrl = MpcVmController::new(
            self.model.clone(),
            self.sea.clone(),
            MpcConfig::new(MpcKind::MotorVelocity),
            PERIOD_S,
        )
        .map_err(s)?
        .with_disturbance_observer(
            self.model.clone(),
            ObserverConfig::new(&self.sea.max_torque),
        )
        .map_err(s)?;
        let mut data = Data::new(&model);
        let ee = model.frame_id("ee").map_err(s)?;
        let t_end = 3.0 * SEGMENT_S + HOLD_S;
        let steps = (t_end / PERIOD_S).round() as usize;
        let (mut max_e, mut sum_e2) = (0.0f64, 0.0f64);
        let mut updates = Vec::with_capacity(steps);
        let mut last = (Vector3::zeros(), Matrix3::identity());
        for k in 0..=steps {
            let t = k as f64 * PERIOD_S;
            dynamics::forward_kinematics(&model, &mut data, &plant.state.q).map_err(s)?;
            let pl = dynamics::frame_placement(&model, &data, ee);
            let r = path.at(t);
            let e = (pl.trans - r.position).norm();
            max_e = max_e.max(e);
            sum_e2 += e * e;
            last = (pl.trans, pl.rot);
            if e > 0.5 {
                return Err(format!(
                    "MPC-v_m: TCP {e:.2} m from the reference at t = {t:.3} s"
                ));
            }
            if k == steps {
                break;
            }
            let t0 = Instant::now();
            let out = ctrl.update(t, &plant.state, &path).map_err(s)?;
            updates.push(t0.elapsed().as_secs_f64() * 1e6);
            if out.status == ControlStatus::Diverged {
                return Err(format!("MPC-v_m diverged at t = {t:.3} s"));
            }
            plant.step(&out.command, PERIOD_S).map_err(s)?;
        }
        let rot = UnitQuaternion::from_matrix(&last.1);
        let t_base_ee = Isometry3::from_parts(last.0.into(), rot);
        let reached = self.t_world_base * t_base_ee * self.t_flange_tcp;
        let release_error = (
            (reached.translation.vector - place.translation.vector).norm(),
            reached.rotation.angle_to(&place.rotation),
        );
        updates.sort_by(f64::total_cmp);
        Ok(Tracking {
            t_world_tcp_reached: reached,
            release_error,
            max_error_m: max_e,
            rms_error_m: (sum_e2 / (steps + 1) as f64).sqrt(),
            sim_s: t_end,
            wall_s: wall.elapsed().as_secs_f64(),
            median_update_us: updates.get(updates.len() / 2).copied().unwrap_or(0.0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_twist_is_the_derivative_of_its_pose() {
        let a = Isometry3::new(Vector3::new(0.3, 0.1, 0.2), Vector3::new(0.0, 1.0, 0.0));
        let b = Isometry3::new(Vector3::new(0.1, 0.4, 0.35), Vector3::new(0.4, 1.2, -0.3));
        let c = Isometry3::new(Vector3::new(0.0, 0.4, 0.1), Vector3::new(0.4, 1.5, -0.3));
        let path = Path {
            poses: vec![a, b, c],
            segment: 1.5,
        };
        // rest at both ends of a segment, the waypoints themselves are hit
        for (t, p) in [(0.0, &a), (1.5, &b), (3.0, &c), (4.0, &c)] {
            let r = path.at(t);
            assert!(
                (r.position - p.translation.vector).norm() < 1e-12,
                "t = {t}"
            );
            assert!(r.twist.norm() < 1e-12 && r.accel.norm() < 1e-9, "t = {t}");
        }
        // inside a segment the twist is the finite difference of the pose
        let h = 1e-6;
        for t in [0.4, 0.75, 1.1, 2.2] {
            let (r0, r1) = (path.at(t - h), path.at(t + h));
            let v = (r1.position - r0.position) / (2.0 * h);
            let rot = |m: &Matrix3<f64>| {
                UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
                    *m,
                ))
            };
            let w = rot(&r0.rotation)
                .rotation_to(&rot(&r1.rotation))
                .scaled_axis()
                / (2.0 * h);
            let r = path.at(t);
            let lin = Vector3::new(r.twist[0], r.twist[1], r.twist[2]);
            let ang = Vector3::new(r.twist[3], r.twist[4], r.twist[5]);
            assert!((v - lin).norm() < 1e-6, "t = {t}: {v} vs {lin}");
            assert!((w - ang).norm() < 1e-6, "t = {t}: {w} vs {ang}");
            let dv = (r1.twist - r0.twist) / (2.0 * h);
            assert!((dv - r.accel).norm() < 1e-4, "t = {t}");
        }
    }
}
