//! Ground-robot localization (§2.3.1): an EKF fusing IMU yaw rate and wheel odometry
//! gives the continuous `t_odom_base`; ICP of a down-sampled scan against a prior map
//! gives a (discontinuous) world–odom correction, gated by a dynamic threshold that
//! grows after a rejection and shrinks after an acceptance.
//!
//! The EKF is planar (x, y, yaw, forward speed, yaw rate): the robot is assumed to drive
//! on roughly level ground; ICP corrects the full 6-DoF `t_world_odom`.

use nalgebra::{Isometry3, Matrix2, Matrix5, Point3, Vector2, Vector3, Vector5};

use crate::cloud::{density_cap, random_downsample};
use crate::error::{IcpError, Result, check_positive};
use crate::icp::{IcpConfig, IcpResult, IcpStatus, Target, register};

/// EKF noise parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct EkfConfig {
    /// Process noise of the forward acceleration, m/s² /√Hz (1.0).
    pub accel_noise: f64,
    /// Process noise of the yaw acceleration, rad/s² /√Hz (1.0).
    pub yaw_accel_noise: f64,
    /// Wheel-odometry speed std, m/s (0.05).
    pub wheel_speed_sigma: f64,
    /// Wheel-odometry yaw-rate std, rad/s (0.2: skid steering makes it poor).
    pub wheel_yaw_rate_sigma: f64,
    /// Gyro yaw-rate std, rad/s (0.005).
    pub gyro_sigma: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            accel_noise: 1.0,
            yaw_accel_noise: 1.0,
            wheel_speed_sigma: 0.05,
            wheel_yaw_rate_sigma: 0.2,
            gyro_sigma: 0.005,
        }
    }
}

/// Planar EKF, state `[x, y, yaw, v, ω]` in the odometry frame.
#[derive(Debug, Clone)]
pub struct OdometryEkf {
    cfg: EkfConfig,
    x: Vector5<f64>,
    p: Matrix5<f64>,
}

impl OdometryEkf {
    /// Start at the odometry origin, at rest.
    pub fn new(cfg: EkfConfig) -> Result<Self> {
        for (f, v) in [
            ("accel_noise", cfg.accel_noise),
            ("yaw_accel_noise", cfg.yaw_accel_noise),
            ("wheel_speed_sigma", cfg.wheel_speed_sigma),
            ("wheel_yaw_rate_sigma", cfg.wheel_yaw_rate_sigma),
            ("gyro_sigma", cfg.gyro_sigma),
        ] {
            check_positive(f, v)?;
        }
        Ok(Self {
            cfg,
            x: Vector5::zeros(),
            p: Matrix5::identity() * 1e-6,
        })
    }

    /// Propagate by `dt` seconds (constant speed and yaw rate).
    pub fn predict(&mut self, dt: f64) -> Result<()> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(IcpError::InvalidConfig {
                field: "dt",
                value: dt,
                reason: "must be finite and >= 0",
            });
        }
        let (th, v, w) = (self.x[2], self.x[3], self.x[4]);
        self.x[0] += v * th.cos() * dt;
        self.x[1] += v * th.sin() * dt;
        self.x[2] += w * dt;
        let mut f = Matrix5::identity();
        f[(0, 2)] = -v * th.sin() * dt;
        f[(0, 3)] = th.cos() * dt;
        f[(1, 2)] = v * th.cos() * dt;
        f[(1, 3)] = th.sin() * dt;
        f[(2, 4)] = dt;
        let mut q = Matrix5::zeros();
        q[(3, 3)] = self.cfg.accel_noise.powi(2) * dt;
        q[(4, 4)] = self.cfg.yaw_accel_noise.powi(2) * dt;
        self.p = f * self.p * f.transpose() + q;
        Ok(())
    }

    fn update(
        &mut self,
        h: &nalgebra::SMatrix<f64, 2, 5>,
        z: Vector2<f64>,
        r: Matrix2<f64>,
    ) -> Result<()> {
        if !z.iter().all(|v| v.is_finite()) {
            return Err(IcpError::InvalidConfig {
                field: "measurement",
                value: f64::NAN,
                reason: "must be finite",
            });
        }
        let s = h * self.p * h.transpose() + r;
        let s_inv = s.try_inverse().ok_or(IcpError::Solver(
            "EKF innovation covariance singular".into(),
        ))?;
        let k = self.p * h.transpose() * s_inv;
        self.x += k * (z - h * self.x);
        self.p = (Matrix5::identity() - k * h) * self.p;
        Ok(())
    }

    /// Wheel odometry: forward speed (m/s) and yaw rate (rad/s) from the encoders.
    pub fn update_wheels(&mut self, speed: f64, yaw_rate: f64) -> Result<()> {
        let mut h = nalgebra::SMatrix::<f64, 2, 5>::zeros();
        h[(0, 3)] = 1.0;
        h[(1, 4)] = 1.0;
        let r = Matrix2::new(
            self.cfg.wheel_speed_sigma.powi(2),
            0.0,
            0.0,
            self.cfg.wheel_yaw_rate_sigma.powi(2),
        );
        self.update(&h, Vector2::new(speed, yaw_rate), r)
    }

    /// IMU gyro yaw rate, rad/s.
    pub fn update_gyro(&mut self, yaw_rate: f64) -> Result<()> {
        // scalar update written as a 2-row update with an uninformative second row
        let mut h = nalgebra::SMatrix::<f64, 2, 5>::zeros();
        h[(0, 4)] = 1.0;
        h[(1, 4)] = 1.0;
        let r = Matrix2::new(self.cfg.gyro_sigma.powi(2), 0.0, 0.0, 1e12);
        self.update(&h, Vector2::new(yaw_rate, yaw_rate), r)
    }

    /// Current `t_odom_base` (planar: z = roll = pitch = 0).
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::new(
            Vector3::new(self.x[0], self.x[1], 0.0),
            Vector3::z() * self.x[2],
        )
    }

    /// State `[x, y, yaw, v, ω]`.
    pub fn state(&self) -> Vector5<f64> {
        self.x
    }
}

/// Localizer parameters (`Default` = §2.3.1 where given).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalizerConfig {
    /// Probability of keeping a scan point (0.1).
    pub keep_probability: f64,
    /// Maximum scan density, points/m³ (30).
    pub scan_density: f64,
    /// Maximum map density, points/m³ (5) — applied in [`Localizer::new`].
    pub map_density: f64,
    /// Initial dynamic threshold on the correction's translation, m (0.5).
    pub initial_threshold: f64,
    /// Factor applied to the threshold after a rejection (2.0).
    pub grow: f64,
    /// Factor applied after an acceptance (0.7).
    pub shrink: f64,
    /// Lower bound of the threshold, m (0.1).
    pub min_threshold: f64,
    /// Upper bound of the threshold, m (5.0).
    pub max_threshold: f64,
    /// ICP results with an RMSE above this are ignored outright, m (0.3).
    pub max_rmse: f64,
    /// Neighbours for the map normals (8).
    pub normal_k: usize,
    /// ICP settings.
    pub icp: IcpConfig,
    /// Seed of the random down-sampling.
    pub seed: u64,
}

impl Default for LocalizerConfig {
    fn default() -> Self {
        Self {
            keep_probability: 0.1,
            scan_density: 30.0,
            map_density: 5.0,
            initial_threshold: 0.5,
            grow: 2.0,
            shrink: 0.7,
            min_threshold: 0.1,
            max_threshold: 5.0,
            max_rmse: 0.3,
            normal_k: 8,
            icp: IcpConfig {
                max_correspondence_distance: 2.0,
                min_correspondence_distance: 0.3,
                ..IcpConfig::default()
            },
            seed: 0,
        }
    }
}

/// Outcome of one correction attempt.
#[derive(Debug, Clone, PartialEq)]
pub enum Correction {
    /// Applied; carries the correction's translation magnitude, m.
    Accepted(f64),
    /// Larger than the threshold; the threshold grew.
    Rejected(f64),
    /// ICP did not produce a usable result (status / RMSE).
    NoMatch(IcpStatus),
}

/// EKF odometry + ICP against a prior map. Holds `t_world_odom` and the threshold.
#[derive(Debug)]
pub struct Localizer {
    cfg: LocalizerConfig,
    map: Target,
    t_world_odom: Isometry3<f64>,
    threshold: f64,
    updates: u64,
}

impl Localizer {
    /// Down-sample the prior map (world frame) to `map_density` and build its target.
    pub fn new(
        prior_map: &[Point3<f64>],
        t_world_odom: Isometry3<f64>,
        cfg: LocalizerConfig,
    ) -> Result<Self> {
        for (f, v) in [
            ("scan_density", cfg.scan_density),
            ("map_density", cfg.map_density),
            ("initial_threshold", cfg.initial_threshold),
            ("grow", cfg.grow),
            ("shrink", cfg.shrink),
            ("min_threshold", cfg.min_threshold),
            ("max_threshold", cfg.max_threshold),
        ] {
            check_positive(f, v)?;
        }
        cfg.icp.validate()?;
        let map = density_cap(prior_map, cfg.map_density, cfg.seed)?;
        let map = Target::new(map, cfg.normal_k)?;
        Ok(Self {
            threshold: cfg.initial_threshold,
            cfg,
            map,
            t_world_odom,
            updates: 0,
        })
    }

    /// Current world–odom transform.
    pub fn t_world_odom(&self) -> Isometry3<f64> {
        self.t_world_odom
    }

    /// Current dynamic threshold, m.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The down-sampled prior map.
    pub fn map(&self) -> &Target {
        &self.map
    }

    /// Pose of the base in the world.
    pub fn t_world_base(&self, t_odom_base: &Isometry3<f64>) -> Isometry3<f64> {
        self.t_world_odom * t_odom_base
    }

    /// Register a scan (base frame) taken at `t_odom_base` against the map and gate the
    /// correction. Returns the decision and the ICP result.
    pub fn correct(
        &mut self,
        scan_base: &[Point3<f64>],
        t_odom_base: &Isometry3<f64>,
    ) -> Result<(Correction, IcpResult)> {
        self.updates += 1;
        let seed = self.cfg.seed.wrapping_add(self.updates);
        let s = random_downsample(scan_base, self.cfg.keep_probability, seed)?;
        let s = density_cap(&s, self.cfg.scan_density, seed)?;
        let init = self.t_world_base(t_odom_base);
        let r = register(&s, &self.map, &init, &self.cfg.icp)?;
        let usable = matches!(r.status, IcpStatus::Converged | IcpStatus::MaxIterations)
            && r.rmse <= self.cfg.max_rmse;
        if !usable {
            return Ok((Correction::NoMatch(r.status.clone()), r));
        }
        let c = self.propose(&r.transform, t_odom_base);
        Ok((c, r))
    }

    /// Gate a proposed base pose in the world (from ICP or elsewhere) with the dynamic
    /// threshold; on acceptance `t_world_odom` is updated.
    pub fn propose(
        &mut self,
        t_world_base: &Isometry3<f64>,
        t_odom_base: &Isometry3<f64>,
    ) -> Correction {
        let pred = self.t_world_base(t_odom_base);
        let mag = (t_world_base.translation.vector - pred.translation.vector).norm();
        if !mag.is_finite() || mag > self.threshold {
            self.threshold = (self.threshold * self.cfg.grow).min(self.cfg.max_threshold);
            Correction::Rejected(mag)
        } else {
            self.t_world_odom = crate::se3::renormalize(&(t_world_base * t_odom_base.inverse()));
            self.threshold = (self.threshold * self.cfg.shrink).max(self.cfg.min_threshold);
            Correction::Accepted(mag)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ekf_tracks_a_circle_with_gyro() {
        let mut ekf = OdometryEkf::new(EkfConfig::default()).unwrap();
        let (v, w, dt) = (1.0, 0.2, 0.01);
        for _ in 0..(std::f64::consts::TAU / w / dt).round() as usize {
            ekf.predict(dt).unwrap();
            ekf.update_wheels(v, w * 1.5).unwrap(); // skid: wheel yaw rate is 50 % off
            ekf.update_gyro(w).unwrap();
        }
        let p = ekf.pose().translation.vector;
        assert!(p.xy().norm() < 0.3, "{p:?}");
        assert!(ekf.predict(f64::NAN).is_err());
    }

    #[test]
    fn dynamic_threshold_grows_and_shrinks() {
        let map: Vec<_> = (0..400)
            .map(|k| Point3::new((k % 20) as f64, (k / 20) as f64, 0.0))
            .collect();
        let mut loc =
            Localizer::new(&map, Isometry3::identity(), LocalizerConfig::default()).unwrap();
        let base = Isometry3::identity();
        assert_eq!(
            loc.propose(&Isometry3::translation(3.0, 0.0, 0.0), &base),
            Correction::Rejected(3.0)
        );
        assert!((loc.threshold() - 1.0).abs() < 1e-12);
        assert!(matches!(
            loc.propose(&Isometry3::translation(0.2, 0.0, 0.0), &base),
            Correction::Accepted(_)
        ));
        assert!((loc.threshold() - 0.7).abs() < 1e-12);
        assert!((loc.t_world_odom().translation.x - 0.2).abs() < 1e-12);
    }
}
