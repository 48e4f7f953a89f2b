//! LiDAR mounting frames: two orthogonal VLP-16 on the front edge of the cabin roof
//! (vertical and horizontal, §4.2) and one on the stick (§5.2.1).

use nalgebra::Isometry3;

use crate::error::Result;
use crate::kinematics::Data;
use crate::model::Model;

/// Frame (link) indices of the three LiDARs. Each frame's z axis is the VLP-16 spin axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LidarMounts {
    /// Cabin-roof LiDAR with vertical spin axis (scans horizontal rings).
    pub cabin_horizontal: usize,
    /// Cabin-roof LiDAR with horizontal spin axis (its scan plane is vertical).
    pub cabin_vertical: usize,
    /// Stick-mounted LiDAR.
    pub stick: usize,
}

impl LidarMounts {
    /// Frames named `lidar_horizontal`, `lidar_vertical`, `lidar_stick`.
    ///
    /// # Errors
    /// [`crate::HeapError::UnknownFrame`] if one is missing.
    pub fn heap(model: &Model) -> Result<LidarMounts> {
        Ok(LidarMounts {
            cabin_horizontal: model.frame_id("lidar_horizontal")?,
            cabin_vertical: model.frame_id("lidar_vertical")?,
            stick: model.frame_id("lidar_stick")?,
        })
    }

    /// `t_world_sensor` of [horizontal, vertical, stick] after forward kinematics.
    ///
    /// # Errors
    /// [`crate::HeapError::UnknownFrame`] if `data` belongs to a smaller model.
    pub fn poses(&self, data: &Data) -> Result<[Isometry3<f64>; 3]> {
        let get = |i: usize| {
            data.link_poses
                .get(i)
                .copied()
                .ok_or_else(|| crate::HeapError::UnknownFrame(format!("#{i}")))
        };
        Ok([
            get(self.cabin_horizontal)?,
            get(self.cabin_vertical)?,
            get(self.stick)?,
        ])
    }
}
