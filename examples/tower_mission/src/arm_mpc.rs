//! `--execution mpc`: the arm carries the stone from the pick to the place on sea-mpc's
//! SEA plant, tracked by its MPC-v_m controller (Build 3 of issue 9).
//!
//! The reference is a TCP path through four waypoints (world frame): the pick, 10 cm
//! straight up, 10 cm above the place (above the higher of the two), the place. Each
//! segment is a quintic time scaling (zero velocity and acceleration at both ends) of a
//! straight line with a slerp of the orientation, [`SEGMENT_S`] long, followed by a hold of
//! [`HOLD_S`] at the place. The plant starts at rest at the IK solution of the pick.
//!
//! **Controller and plant differ** ([`PlantErrors`], sampled per run from a seed): the
//! plant's spring stiffnesses and link masses are off by a few per cent, its joint
//! friction and damping (which MPC-v_m does not model at all) are scaled per joint, and it
//! carries the stone as a mass at its centre of mass on the `ee` frame. The controller's
//! model is the bare nominal arm; its momentum-based disturbance observer (sea-mpc's
//! `with_disturbance_observer`, default gains) estimates the load. The controller sees the
//! plant only through noisy sensors: joint encoders, a joint-velocity estimate and the
//! spring-torque sensor, whose reading it turns into a deflection with its **nominal**
//! stiffness. MPC-v_m runs at [`PlantErrors::control_period_s`] (default 4 ms, 250 Hz) and
//! its motor-velocity command is held over the plant's 1 kHz steps.
//! The TCP pose the plant actually reaches at the end of the hold is the release pose.

use std::time::Instant;

use nalgebra::{DVector, Isometry3, Matrix3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use sea_mpc::controller::{ControlStatus, Controller, MpcVmController};
use sea_mpc::mpc::{MpcConfig, MpcKind};
use sea_mpc::observer::ObserverConfig;
use sea_mpc::sea::{ActuatorCommand, PlantState, SeaParams, SeaPlant};
use sea_mpc::task::{TaskRef, TaskReference};
use sea_mpc::{Data, Model, dynamics};

/// Plant integration period (s): the SEA plant at 1 kHz.
const PLANT_PERIOD_S: f64 = 1e-3;
/// Duration of each of the three path segments (s).
pub const SEGMENT_S: f64 = 1.5;
/// Hold at the place before the release (s).
pub const HOLD_S: f64 = 0.5;
/// Lift above the pick and above the place (m).
const LIFT_M: f64 = 0.10;

/// How the simulated arm differs from the controller's model, and how noisy the controller's
/// sensors are (`--execution mpc`). The defaults are declared in the README; they were set
/// before any measurement and are not tuned.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantErrors {
    /// Spring stiffness: the plant's `k_s` is the nominal one times `1 + U(−e, e)` per joint
    /// (default 0.05).
    pub stiffness: f64,
    /// Link mass, first moment and rotational inertia: the plant's are the URDF's times
    /// `1 + U(−e, e)` per link (default 0.05).
    pub link_mass: f64,
    /// Joint Coulomb friction and viscous damping in the plant: the TOML's values times
    /// `1 + U(−e, e)` per joint (default 0.5; MPC-v_m models neither).
    pub friction: f64,
    /// Joint encoder noise, standard deviation (rad, default 1e-4).
    pub encoder_sigma_rad: f64,
    /// Joint velocity estimate noise, standard deviation (rad/s, default 0.01).
    pub velocity_sigma_rad_s: f64,
    /// Spring-torque sensor noise, standard deviation (Nm, default 0.05).
    pub torque_sigma_nm: f64,
    /// MPC-v_m update period (s, default 4e-3 = 250 Hz); the command is held over the
    /// plant's 1 kHz steps in between. Must be a whole number of plant steps.
    pub control_period_s: f64,
}

impl Default for PlantErrors {
    fn default() -> Self {
        Self {
            stiffness: 0.05,
            link_mass: 0.05,
            friction: 0.5,
            encoder_sigma_rad: 1e-4,
            velocity_sigma_rad_s: 0.01,
            torque_sigma_nm: 0.05,
            control_period_s: 4e-3,
        }
    }
}

impl PlantErrors {
    /// An ideal plant: the controller's model plus the stone, exact sensors, MPC at 1 kHz
    /// (the session-9 setting).
    pub fn ideal() -> Self {
        Self {
            stiffness: 0.0,
            link_mass: 0.0,
            friction: 0.0,
            encoder_sigma_rad: 0.0,
            velocity_sigma_rad_s: 0.0,
            torque_sigma_nm: 0.0,
            control_period_s: 1e-3,
        }
    }
}

/// One sampled plant: its model (without the stone) and actuator parameters.
#[derive(Clone, Debug)]
pub struct SampledPlant {
    model: Model,
    sea: SeaParams,
    /// Per-joint spring-stiffness factors (plant / nominal).
    pub stiffness_factor: Vec<f64>,
    /// Per-link mass factors (plant / URDF).
    pub mass_factor: Vec<f64>,
    /// Per-joint friction and damping factors (plant / TOML).
    pub friction_factor: Vec<f64>,
}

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

/// [`MpcArm::path_check`]: the sampling period of the reference path (s).
pub const PATH_CHECK_DT_S: f64 = 0.05;
/// [`MpcArm::path_check`]: the smallest singular value of the `ee` Jacobian (m or rad per
/// rad) a carry's path may come to.
pub const PATH_MIN_SIGMA: f64 = 0.02;

/// What [`MpcArm::path_check`] found on an executable path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathCheck {
    /// Smallest singular value of the `ee` Jacobian along the path.
    pub min_sigma: f64,
    /// Largest joint speed of the IK solutions along the path (rad/s).
    pub max_joint_speed: f64,
}

/// What the tracking did.
pub struct Tracking {
    /// The TCP pose the plant reached at the end of the hold (world).
    pub t_world_tcp_reached: Isometry3<f64>,
    /// TCP position / orientation error at the release (m, rad).
    pub release_error: (f64, f64),
    /// Largest TCP position error along the path, sampled at every plant step (m).
    pub max_error_m: f64,
    /// RMS TCP position error along the path (m).
    pub rms_error_m: f64,
    /// Largest TCP orientation error along the path (rad).
    pub max_error_rad: f64,
    /// Simulated seconds of the motion (path + hold).
    pub sim_s: f64,
    /// Wall-clock seconds the controller and plant took.
    pub wall_s: f64,
    /// Wall-clock seconds in the controller's updates (MPC + observer).
    pub controller_s: f64,
    /// Number of controller updates.
    pub updates: usize,
    /// Median controller update (µs, wall).
    pub median_update_us: f64,
}

/// The SEA arm with MPC-v_m, for carrying one stone.
pub struct MpcArm {
    model: Model,
    sea: SeaParams,
    t_world_base: Isometry3<f64>,
    t_flange_tcp: Isometry3<f64>,
    errors: PlantErrors,
}

impl MpcArm {
    /// Loads the arm (`model` from fixtures/urdf/sea_arm.urdf) and its SEA parameters
    /// (fixtures/urdf/sea_arm.sea.toml); `errors` says how the plant differs from them.
    pub fn new(
        model: Model,
        sea_toml: &std::path::Path,
        t_world_base: Isometry3<f64>,
        t_flange_tcp: Isometry3<f64>,
        errors: PlantErrors,
    ) -> Result<Self, String> {
        let text = std::fs::read_to_string(sea_toml)
            .map_err(|e| format!("cannot read {}: {e}", sea_toml.display()))?;
        let sea =
            SeaParams::from_toml_str(&text).map_err(|e| format!("{}: {e}", sea_toml.display()))?;
        let ratio = errors.control_period_s / PLANT_PERIOD_S;
        if !(ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
            return Err(format!(
                "MPC period {} s is not a whole number of 1 ms plant steps",
                errors.control_period_s
            ));
        }
        Ok(Self {
            model,
            sea,
            t_world_base,
            t_flange_tcp,
            errors,
        })
    }

    /// The plant of one run: the nominal arm with the errors of [`PlantErrors`] drawn from
    /// `seed`.
    pub fn sample_plant(&self, seed: u64) -> SampledPlant {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let e = &self.errors;
        let mut u = |b: f64| {
            if b > 0.0 {
                1.0 + rng.random_range(-b..=b)
            } else {
                1.0
            }
        };
        let n = self.sea.n();
        let stiffness_factor: Vec<f64> = (0..n).map(|_| u(e.stiffness)).collect();
        let friction_factor: Vec<f64> = (0..n).map(|_| u(e.friction)).collect();
        let mass_factor: Vec<f64> = (0..self.model.bodies.len())
            .map(|_| u(e.link_mass))
            .collect();
        let mut model = self.model.clone();
        for (b, f) in model.bodies.iter_mut().zip(&mass_factor) {
            b.inertia.mass *= f;
            b.inertia.h *= *f;
            b.inertia.i_o *= *f;
        }
        let mut sea = self.sea.clone();
        for i in 0..n {
            sea.spring_stiffness[i] *= stiffness_factor[i];
            sea.joint_friction[i] *= friction_factor[i];
            sea.joint_damping[i] *= friction_factor[i];
        }
        SampledPlant {
            model,
            sea,
            stiffness_factor,
            mass_factor,
            friction_factor,
        }
    }

    /// The reference of a carry from the TCP pose `pick` to `place` (world): `ee`
    /// poses in the arm's base frame through the pick, the lift above it, the point
    /// above the place and the place.
    fn path(&self, pick: &Isometry3<f64>, place: &Isometry3<f64>) -> Path {
        let top = pick.translation.z.max(place.translation.z) + LIFT_M;
        let lift = |t: &Isometry3<f64>, z: f64| {
            let mut l = *t;
            l.translation.z = z;
            l
        };
        let tcp_path = [
            *pick,
            lift(pick, (pick.translation.z + LIFT_M).max(top)),
            lift(place, top),
            *place,
        ];
        let to_ee =
            |t: &Isometry3<f64>| self.t_world_base.inverse() * t * self.t_flange_tcp.inverse();
        Path {
            poses: tcp_path.iter().map(to_ee).collect(),
            segment: SEGMENT_S,
        }
    }

    /// Checks, before a carry, that the nominal arm can follow its whole reference
    /// path from the joint angles `q_pick` (not only its two ends, which the grasp's
    /// IK checks): the path is sampled every [`PATH_CHECK_DT_S`], each sample solved
    /// by IK warm-started from the previous one, and every sample must be reached
    /// within the joint limits with the smallest singular value of the `ee` Jacobian
    /// at least [`PATH_MIN_SIGMA`] (away from the stretched-elbow and wrist
    /// singularities, near which MPC-v_m's prediction runs away). Returns the
    /// smallest singular value met, or why the path is not executable.
    pub fn path_check(
        &self,
        q_pick: &DVector<f64>,
        pick: &Isometry3<f64>,
        place: &Isometry3<f64>,
    ) -> Result<PathCheck, String> {
        let s = |e: sea_mpc::SeaMpcError| e.to_string();
        let path = self.path(pick, place);
        let mut ik =
            sea_mpc::ik::Ik::new(self.model.clone(), Default::default(), q_pick).map_err(s)?;
        let mut data = Data::new(&self.model);
        let ee = self.model.frame_id("ee").map_err(s)?;
        let mut jac = nalgebra::DMatrix::zeros(6, self.model.nv());
        let t_end = 3.0 * SEGMENT_S;
        let steps = (t_end / PATH_CHECK_DT_S).round() as usize;
        let mut q_prev = q_pick.clone();
        let (mut min_sigma, mut max_speed) = (f64::INFINITY, 0.0f64);
        for k in 0..=steps {
            let t = k as f64 * PATH_CHECK_DT_S;
            let r = path.at(t);
            let q = ik
                .solve(&r, 1e-4, 400)
                .map_err(|e| format!("path not reachable at t = {t:.2} s: {e}"))?;
            for (b, v) in self.model.bodies.iter().zip(q.iter()) {
                if *v < b.lower || *v > b.upper {
                    return Err(format!(
                        "path leaves the limits of joint {} at t = {t:.2} s ({v:.2} rad)",
                        b.joint_name
                    ));
                }
            }
            dynamics::forward_kinematics(&self.model, &mut data, &q).map_err(s)?;
            dynamics::frame_jacobian(&self.model, &data, ee, &mut jac).map_err(s)?;
            let sigma = jac.clone().svd(false, false).singular_values.min();
            min_sigma = min_sigma.min(sigma);
            if k > 0 {
                max_speed = max_speed.max((&q - &q_prev).amax() / PATH_CHECK_DT_S);
            }
            if sigma < PATH_MIN_SIGMA {
                return Err(format!(
                    "path passes a singularity at t = {t:.2} s (smallest Jacobian singular value {sigma:.4} < {PATH_MIN_SIGMA})"
                ));
            }
            q_prev = q;
        }
        Ok(PathCheck {
            min_sigma,
            max_joint_speed: max_speed,
        })
    }

    /// Carries a stone of `mass` kg, whose centre of mass is at `com_in_tcp` in the TCP
    /// frame, from the TCP pose `pick` (joint angles `q_pick`) to the TCP pose `place`, on
    /// `plant`; the sensor noise is drawn from `noise_seed`.
    #[allow(clippy::too_many_arguments)]
    pub fn carry(
        &self,
        plant_of_run: &SampledPlant,
        noise_seed: u64,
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
        let model = plant_of_run
            .model
            .with_extra_mass("ee", mass, offset.coords, i_com)
            .map_err(s)?;
        let path = self.path(pick, place);
        let sea_plant = &plant_of_run.sea;
        let state = PlantState::at_rest(&model, sea_plant, q_pick).map_err(s)?;
        let mut plant =
            SeaPlant::new(model.clone(), sea_plant.clone(), state, PLANT_PERIOD_S).map_err(s)?;
        let e = &self.errors;
        let mut ctrl = MpcVmController::new(
            self.model.clone(),
            self.sea.clone(),
            MpcConfig::new(MpcKind::MotorVelocity),
            e.control_period_s,
        )
        .map_err(s)?
        .with_disturbance_observer(
            self.model.clone(),
            ObserverConfig::new(&self.sea.max_torque),
        )
        .map_err(s)?;
        let normal = |sigma: f64| Normal::new(0.0, sigma.max(0.0)).map_err(|e| e.to_string());
        let (n_q, n_v, n_t) = (
            normal(e.encoder_sigma_rad)?,
            normal(e.velocity_sigma_rad_s)?,
            normal(e.torque_sigma_nm)?,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
        let n = self.sea.n();
        let mut data = Data::new(&model);
        let ee = model.frame_id("ee").map_err(s)?;
        let t_end = 3.0 * SEGMENT_S + HOLD_S;
        let per_update = (e.control_period_s / PLANT_PERIOD_S).round().max(1.0) as usize;
        let steps = (t_end / PLANT_PERIOD_S).round() as usize;
        let (mut max_e, mut max_r, mut sum_e2) = (0.0f64, 0.0f64, 0.0f64);
        let mut updates = Vec::with_capacity(steps / per_update + 1);
        let mut last = (Vector3::zeros(), Matrix3::identity());
        let mut command = ActuatorCommand::MotorVelocity(DVector::zeros(n));
        for k in 0..=steps {
            let t = k as f64 * PLANT_PERIOD_S;
            dynamics::forward_kinematics(&model, &mut data, &plant.state.q).map_err(s)?;
            let pl = dynamics::frame_placement(&model, &data, ee);
            let r = path.at(t);
            let err = (pl.trans - r.position).norm();
            let rot_err = (r.rotation.transpose() * pl.rot).trace();
            max_r = max_r.max(((rot_err - 1.0) / 2.0).clamp(-1.0, 1.0).acos());
            max_e = max_e.max(err);
            sum_e2 += err * err;
            last = (pl.trans, pl.rot);
            if err > 0.5 {
                return Err(format!(
                    "MPC-v_m: TCP {err:.2} m from the reference at t = {t:.3} s"
                ));
            }
            if k == steps {
                break;
            }
            if k % per_update == 0 {
                // what the controller measures: encoders, a velocity estimate, and the
                // torque sensor read back into a deflection with the nominal stiffness
                let tau = plant.state.spring_torque(sea_plant);
                let q_m = DVector::from_fn(n, |i, _| plant.state.q[i] + n_q.sample(&mut rng));
                let v_m = DVector::from_fn(n, |i, _| plant.state.v[i] + n_v.sample(&mut rng));
                let qg_m = DVector::from_fn(n, |i, _| {
                    q_m[i] + (tau[i] + n_t.sample(&mut rng)) / self.sea.spring_stiffness[i]
                });
                let measured = PlantState {
                    q: q_m,
                    v: v_m,
                    q_g: qg_m,
                    v_m: plant.state.v_m.clone(),
                };
                let t0 = Instant::now();
                let out = ctrl.update(t, &measured, &path).map_err(s)?;
                updates.push(t0.elapsed().as_secs_f64());
                if out.status == ControlStatus::Diverged {
                    return Err(format!(
                        "MPC-v_m diverged at t = {t:.3} s: {}",
                        ctrl.mpc.last_divergence().unwrap_or("no reason")
                    ));
                }
                command = out.command;
            }
            plant.step(&command, PLANT_PERIOD_S).map_err(s)?;
        }
        let rot = UnitQuaternion::from_matrix(&last.1);
        let t_base_ee = Isometry3::from_parts(last.0.into(), rot);
        let reached = self.t_world_base * t_base_ee * self.t_flange_tcp;
        let release_error = (
            (reached.translation.vector - place.translation.vector).norm(),
            reached.rotation.angle_to(&place.rotation),
        );
        let controller_s = updates.iter().sum();
        let n_updates = updates.len();
        updates.sort_by(f64::total_cmp);
        Ok(Tracking {
            t_world_tcp_reached: reached,
            release_error,
            max_error_m: max_e,
            rms_error_m: (sum_e2 / (steps + 1) as f64).sqrt(),
            max_error_rad: max_r,
            sim_s: t_end,
            wall_s: wall.elapsed().as_secs_f64(),
            controller_s,
            updates: n_updates,
            median_update_us: updates.get(n_updates / 2).copied().unwrap_or(0.0) * 1e6,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm(errors: PlantErrors) -> MpcArm {
        let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf");
        let model = Model::from_urdf_file(urdf.join("sea_arm.urdf")).expect("urdf");
        MpcArm::new(
            model,
            &urdf.join("sea_arm.sea.toml"),
            Isometry3::identity(),
            Isometry3::identity(),
            errors,
        )
        .expect("arm")
    }

    #[test]
    fn the_ideal_plant_is_the_nominal_arm() {
        let a = arm(PlantErrors::ideal());
        let p = a.sample_plant(7);
        assert_eq!(p.sea, a.sea);
        for (b, n) in p.model.bodies.iter().zip(&a.model.bodies) {
            assert_eq!(b.inertia, n.inertia);
        }
        assert!(p.stiffness_factor.iter().all(|&f| f == 1.0));
    }

    #[test]
    fn plant_errors_stay_in_their_bounds_and_follow_the_seed() {
        let e = PlantErrors::default();
        let a = arm(e.clone());
        let p = a.sample_plant(3);
        let within = |v: &[f64], b: f64| v.iter().all(|f| (f - 1.0).abs() <= b + 1e-12);
        assert!(within(&p.stiffness_factor, e.stiffness));
        assert!(within(&p.mass_factor, e.link_mass));
        assert!(within(&p.friction_factor, e.friction));
        // the errors are drawn: not all factors are 1, and the plant's parameters carry them
        assert!(p.stiffness_factor.iter().any(|&f| (f - 1.0).abs() > 1e-3));
        for i in 0..6 {
            let k = a.sea.spring_stiffness[i] * p.stiffness_factor[i];
            assert!((p.sea.spring_stiffness[i] - k).abs() < 1e-9);
            let mu = a.sea.joint_friction[i] * p.friction_factor[i];
            assert!((p.sea.joint_friction[i] - mu).abs() < 1e-12);
        }
        for ((b, n), f) in p
            .model
            .bodies
            .iter()
            .zip(&a.model.bodies)
            .zip(&p.mass_factor)
        {
            assert!((b.inertia.mass - n.inertia.mass * f).abs() < 1e-12);
            // the centre of mass stays where it was
            assert!((b.inertia.com() - n.inertia.com()).norm() < 1e-12);
        }
        // the same seed gives the same plant, another seed another one
        assert_eq!(a.sample_plant(3).stiffness_factor, p.stiffness_factor);
        assert_ne!(a.sample_plant(4).stiffness_factor, p.stiffness_factor);
    }

    #[test]
    fn a_control_period_off_the_plant_grid_is_refused() {
        let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf");
        let model = Model::from_urdf_file(urdf.join("sea_arm.urdf")).expect("urdf");
        let e = PlantErrors {
            control_period_s: 2.5e-3,
            ..PlantErrors::default()
        };
        let r = MpcArm::new(
            model,
            &urdf.join("sea_arm.sea.toml"),
            Isometry3::identity(),
            Isometry3::identity(),
            e,
        );
        assert!(r.is_err());
    }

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

    /// The carry of seed 3, run 7 (level 2) on which MPC-v_m diverged at t = 1.204 s in
    /// session 10: joint angles at the pick, pick and place TCP poses (world, column-major
    /// homogeneous matrices), as the mission computed them.
    fn diverged_carry() -> (DVector<f64>, Isometry3<f64>, Isometry3<f64>) {
        let q = DVector::from_row_slice(&[
            1.7755950557439748,
            0.9687432638346791,
            0.3709273457167965,
            1.7915721588043765,
            0.023598765789332763,
            -2.2522202906834323,
        ]);
        let iso = |m: [f64; 16]| {
            let m = nalgebra::Matrix4::from_column_slice(&m);
            let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
            Isometry3::from_parts(
                nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
                UnitQuaternion::from_rotation_matrix(&r),
            )
        };
        let pick = iso([
            -0.02100421906189598,
            -0.014935732283330727,
            0.9996678181689962,
            0.0,
            0.5533468252544029,
            -0.8329505514941824,
            -0.0008183803586075955,
            0.0,
            0.8326860835647933,
            0.5531458240524814,
            0.025760115893141644,
            0.0,
            -0.11150262319396895,
            0.15394845634507087,
            0.04705202647707528,
            1.0,
        ]);
        let place = iso([
            0.027132428740967322,
            -0.07433411816350363,
            0.9968642185310248,
            0.0,
            0.5109775893777778,
            0.8581338682650962,
            0.050081606304685056,
            0.0,
            -0.8591657200239611,
            0.5080164397076503,
            0.06126632453862336,
            0.0,
            -0.009435733257880866,
            -0.10943315153208193,
            0.10677838877394051,
            1.0,
        ]);
        (q, pick, place)
    }

    /// The mission's arm: base at (0, −0.42, 0), the palm-back flange.
    fn mission_arm(errors: PlantErrors) -> MpcArm {
        let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/urdf");
        let model = Model::from_urdf_file(urdf.join("sea_arm.urdf")).expect("urdf");
        let flange = Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 0.08),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        );
        MpcArm::new(
            model,
            &urdf.join("sea_arm.sea.toml"),
            Isometry3::translation(0.0, -0.42, 0.0),
            flange,
            errors,
        )
        .expect("arm")
    }

    #[test]
    fn a_carry_path_out_of_reach_is_refused_before_the_mpc_runs() {
        let a = mission_arm(PlantErrors::default());
        // session 10's seed 3, run 7, level 2: the pick at the edge of the reach; its 10 cm
        // lift is out of reach (the elbow stretches, the Jacobian's smallest singular value
        // falls from 0.046 at the pick to 0.023 at t = 0.4 s), where MPC-v_m diverged
        let (q, pick, place) = diverged_carry();
        let e = a.path_check(&q, &pick, &place).unwrap_err();
        assert!(e.contains("t = 0.4"), "{e}");
        // the same place reached from above it is executable
        let mut above = place;
        above.translation.z += 0.05;
        let q_above = {
            let t = a.t_world_base.inverse() * above * a.t_flange_tcp.inverse();
            let r = TaskRef::free_space(
                t.translation.vector,
                *t.rotation.to_rotation_matrix().matrix(),
                Default::default(),
                Default::default(),
            );
            let q0 = DVector::from_row_slice(&[1.573, -0.05, 1.7, 1.4, -0.03, 1.81]);
            let mut ik = sea_mpc::ik::Ik::new(a.model.clone(), Default::default(), &q0).unwrap();
            ik.solve(&r, 1e-4, 400).unwrap()
        };
        let ok = a.path_check(&q_above, &above, &place).unwrap();
        assert!(ok.min_sigma >= PATH_MIN_SIGMA, "{ok:?}");
    }
}
