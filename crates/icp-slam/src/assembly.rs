//! Scan-pair assembly (§4.3.2 step 2): self-filter each scan (a port), move the vertical
//! scan into the horizontal LiDAR frame through the fixed extrinsic `t_h_v`, and correct
//! the cabin motion between the two timestamps from the state estimate.

use nalgebra::{Isometry3, Point3};

use crate::error::{IcpError, Result, check_pose};

/// Which LiDAR of the pair a point came from (passed to the self-filter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lidar {
    /// The vertically mounted LiDAR `V`.
    Vertical,
    /// The horizontally mounted LiDAR `H` (the pair's frame).
    Horizontal,
}

/// The self-filter port: keep (`true`) or drop a point given in its own sensor frame.
/// Implemented for every `Fn(Lidar, &Point3<f64>) -> bool`; mission code supplies one that
/// knows the robot's links and state.
pub trait SelfFilter {
    /// Keep this point?
    fn keep(&self, lidar: Lidar, p: &Point3<f64>) -> bool;
}

impl<F: Fn(Lidar, &Point3<f64>) -> bool> SelfFilter for F {
    fn keep(&self, lidar: Lidar, p: &Point3<f64>) -> bool {
        self(lidar, p)
    }
}

/// A scan in its sensor frame with its (single) timestamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Time, s.
    pub stamp: f64,
    /// Points in the sensor frame.
    pub points: Vec<Point3<f64>>,
}

/// The assembled pair `S_k`, in the horizontal LiDAR frame at the horizontal stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct AssembledScan {
    /// The horizontal scan's stamp.
    pub stamp: f64,
    /// Points in the horizontal LiDAR frame.
    pub points: Vec<Point3<f64>>,
    /// How many of them came from the vertical scan (they follow the horizontal ones).
    pub from_vertical: usize,
}

/// Assemble a pair. `pose_at(t)` returns the horizontal LiDAR's pose in the odometry
/// frame at time `t` (from the state estimate). Non-finite points are dropped; the
/// self-filter runs first.
pub fn assemble_pair(
    vertical: &Scan,
    horizontal: &Scan,
    t_h_v: &Isometry3<f64>,
    pose_at: impl Fn(f64) -> Option<Isometry3<f64>>,
    filter: &impl SelfFilter,
) -> Result<AssembledScan> {
    check_pose("extrinsic t_h_v", t_h_v)?;
    let pose = |t: f64, what: &'static str| -> Result<Isometry3<f64>> {
        let p = pose_at(t).ok_or(IcpError::NonFinitePose { what })?;
        check_pose(what, &p)?;
        Ok(p)
    };
    let t_o_hh = pose(horizontal.stamp, "state estimate at horizontal stamp")?;
    let t_o_hv = pose(vertical.stamp, "state estimate at vertical stamp")?;
    // pose of V (at its stamp) in H (at the horizontal stamp)
    let t_hh_v = t_o_hh.inverse() * t_o_hv * t_h_v;
    let finite = |p: &&Point3<f64>| p.coords.iter().all(|c| c.is_finite());
    let mut points: Vec<Point3<f64>> = horizontal
        .points
        .iter()
        .filter(finite)
        .filter(|p| filter.keep(Lidar::Horizontal, p))
        .copied()
        .collect();
    let nh = points.len();
    points.extend(
        vertical
            .points
            .iter()
            .filter(finite)
            .filter(|p| filter.keep(Lidar::Vertical, p))
            .map(|p| t_hh_v * p),
    );
    if points.is_empty() {
        return Err(IcpError::EmptyCloud {
            what: "assembled scan pair",
        });
    }
    Ok(AssembledScan {
        stamp: horizontal.stamp,
        from_vertical: points.len() - nh,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn motion_corrected_pair() {
        // world point seen by both; cabin yaws between stamps
        let world = Point3::new(4.0, 1.0, 0.5);
        let t_h_v = Isometry3::new(
            Vector3::new(0.2, 0.0, 0.3),
            Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        );
        let pose_at = |t: f64| {
            Some(Isometry3::new(
                Vector3::new(0.0, 0.0, 1.0),
                Vector3::z() * 0.3 * t,
            ))
        };
        let (th, tv) = (1.0, 0.95);
        let h = Scan {
            stamp: th,
            points: vec![
                pose_at(th).unwrap().inverse() * world,
                Point3::new(f64::NAN, 0.0, 0.0),
            ],
        };
        let v_pose = pose_at(tv).unwrap() * t_h_v;
        let v = Scan {
            stamp: tv,
            points: vec![v_pose.inverse() * world, Point3::new(0.1, 0.0, 0.0)],
        };
        // self filter drops points within 0.5 m of the sensor
        let filt = |_: Lidar, p: &Point3<f64>| p.coords.norm() > 0.5;
        let a = assemble_pair(&v, &h, &t_h_v, pose_at, &filt).unwrap();
        assert_eq!(a.points.len(), 2);
        assert_eq!(a.from_vertical, 1);
        assert!((a.points[0] - a.points[1]).norm() < 1e-12);
        assert!(assemble_pair(&v, &h, &t_h_v, |_| None, &filt).is_err());
        let empty = Scan {
            stamp: 1.0,
            points: vec![],
        };
        assert!(assemble_pair(&empty, &empty, &t_h_v, pose_at, &filt).is_err());
    }
}
