//! LiDAR mapping (§4.3.2): scan-pair-to-submap ICP against the last `m` scan pairs, a
//! new node only after `d_poses` of sensor motion, an SE(3) pose graph with odometry and
//! scan-matching constraints, and a voxel map accumulated from optimised nodes, cropped
//! to a robot-centred cylinder, with a grasped-object sphere removal (§4.3.5).

use std::collections::HashMap;
use std::time::Instant;

use nalgebra::{Isometry3, Matrix6, Point3, Vector3};

use crate::cloud::{voxel_subsample, voxel_subsample_indices};
use crate::error::{Result, check_cloud, check_pose, check_positive};
use crate::icp::{IcpConfig, IcpResult, IcpStatus, Target, register};
use crate::pose_graph::{Edge, GraphConfig, OptimizeReport, PoseGraph};
use crate::se3::renormalize;

/// Mapper parameters; `Default` = §4.3.2 / §4.3.5 values where the dissertation gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct MapperConfig {
    /// Scan pairs in the submap, `m` (10).
    pub submap_size: usize,
    /// Submap selection. `true` (default since session 6; not in the dissertation): the
    /// `m` keyframes nearest to the predicted pose, in the frame of the nearest, so
    /// revisited places are matched against the earlier scans and the submap is rebuilt
    /// only when the keyframe set changes. `false` (§4.3.2): the last `m` scan pairs, in
    /// the frame of the last node, rebuilt at every node. On swing_sequence at 400 scans
    /// (40 s of swinging) the §4.3.2 chain drifts (ATE 2.09 cm, map 1.80 cm, ≈ 1 s per
    /// scan) while keyframes give ATE 0.72 cm, map 1.47 cm at ≈ 45 ms per scan (README).
    pub submap_from_keyframes: bool,
    /// With `submap_from_keyframes`, a node becomes a keyframe when it is at least this
    /// far from every keyframe, m (0.3; not in the dissertation) ...
    pub keyframe_distance: f64,
    /// ... or rotated at least this much from it, rad (0.1; not in the dissertation).
    pub keyframe_angle: f64,
    /// A reused submap (same keyframe set and reference) is re-assembled from its
    /// keyframes' current graph poses when any keyframe's pose relative to the reference
    /// has moved by more than this since the last assembly, m (0.001; not in the
    /// dissertation). Re-assembly only transforms the stored points and normals (no
    /// neighbour search). `f64::INFINITY` never re-assembles (sessions ≤ 5 behaviour).
    pub submap_refresh_translation: f64,
    /// ... or rotated by more than this, rad (0.0005; not in the dissertation).
    pub submap_refresh_rotation: f64,
    /// Factor on the ICP information matrix in the graph (1; not in the dissertation).
    /// ICP's Hessian / residual variance treats every point as independent, which
    /// overstates the certainty; a value < 1 lets odometry count for more.
    pub icp_information_scale: f64,
    /// Minimum sensor translation between nodes, `d_poses`, m (0.01).
    pub d_poses: f64,
    /// Map crop radius around the sensor, `r_map`, m (10).
    pub r_map: f64,
    /// Map voxel size, `r_voxel`, m (0.03).
    pub r_voxel: f64,
    /// Minimum points per map voxel, `n_min` (1).
    pub n_min: usize,
    /// Sphere radius removed around a grasped object, `r_obj`, m (1).
    pub r_obj: f64,
    /// Voxel size of the ICP source (current scan pair), m (0.15; not in the dissertation).
    pub scan_voxel: f64,
    /// Voxel size of each pair kept for the submap, m (0.1; not in the dissertation).
    pub submap_voxel: f64,
    /// Neighbours for submap normals (30; not in the dissertation. On true-pose submaps 30
    /// neighbours cut the ICP bias from ≈ 2.1 to ≈ 0.4 mm per 4 cm step, see
    /// `examples/icp_bias.rs`; on swing_sequence at 150 scans ATE 2.09 → 0.67 cm, map
    /// RMSE 1.57 → 1.36 cm against 10 neighbours: README).
    pub normal_k: usize,
    /// Odometry standard deviation per node, translation m (0.01).
    pub odom_sigma_translation: f64,
    /// Odometry standard deviation per node, rotation rad (0.005).
    pub odom_sigma_rotation: f64,
    /// Scan-matching constraints whose point-to-plane RMSE ([`IcpResult::plane_rmse`])
    /// is above this are not added, m (0.05).
    pub max_icp_rmse: f64,
    /// ... nor those with an inlier ratio below this (0.3).
    pub min_inlier_ratio: f64,
    /// ... nor those that disagree with the state estimate by more than this many
    /// odometry standard deviations (5; not in the dissertation). The disagreement is
    /// measured between the ICP result and the odometry-only relative pose from the
    /// reference node to the scan, and the allowed deviation grows with the square root of
    /// the number of nodes between them (`odom_sigma_* · √(n + 1)`). This gate does not
    /// depend on the graph's own estimates, so an ICP error cannot be fed back into the
    /// next registration's initial guess and grow from node to node.
    pub odometry_gate_sigmas: f64,
    /// Cap on the ICP source size after `scan_voxel` subsampling (4000; not in the
    /// dissertation): larger sources are thinned by a deterministic stride. Registration
    /// time is proportional to it.
    pub max_source_points: usize,
    /// ICP settings.
    pub icp: IcpConfig,
    /// Pose-graph settings.
    pub graph: GraphConfig,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            submap_size: 10,
            submap_from_keyframes: true,
            keyframe_distance: 0.3,
            keyframe_angle: 0.1,
            submap_refresh_translation: 0.001,
            submap_refresh_rotation: 0.0005,
            icp_information_scale: 1.0,
            d_poses: 0.01,
            r_map: 10.0,
            r_voxel: 0.03,
            n_min: 1,
            r_obj: 1.0,
            scan_voxel: 0.15,
            submap_voxel: 0.1,
            normal_k: 30,
            odom_sigma_translation: 0.01,
            odom_sigma_rotation: 0.005,
            max_icp_rmse: 0.05,
            min_inlier_ratio: 0.3,
            odometry_gate_sigmas: 5.0,
            max_source_points: 4000,
            icp: IcpConfig {
                max_correspondence_distance: 0.5,
                // 0.5 mm last step (IcpConfig: 0.1 mm): one Gauss–Newton iteration less
                // on most scans; the remaining error is far below the ICP bias (≈ 0.4 mm
                // per step, see `normal_k`)
                translation_tolerance: 5e-4,
                ..IcpConfig::default()
            },
            graph: GraphConfig {
                max_iterations: 3,
                ..GraphConfig::default()
            },
        }
    }
}

impl MapperConfig {
    /// Validate all fields.
    pub fn validate(&self) -> Result<()> {
        for (f, v) in [
            ("d_poses", self.d_poses),
            ("r_map", self.r_map),
            ("r_voxel", self.r_voxel),
            ("r_obj", self.r_obj),
            ("scan_voxel", self.scan_voxel),
            ("submap_voxel", self.submap_voxel),
            ("odom_sigma_translation", self.odom_sigma_translation),
            ("odom_sigma_rotation", self.odom_sigma_rotation),
            ("max_icp_rmse", self.max_icp_rmse),
            ("submap_size", self.submap_size as f64),
            ("icp_information_scale", self.icp_information_scale),
            ("odometry_gate_sigmas", self.odometry_gate_sigmas),
            ("max_source_points", self.max_source_points as f64),
        ] {
            check_positive(f, v)?;
        }
        for (field, value) in [
            ("keyframe_distance", self.keyframe_distance),
            ("keyframe_angle", self.keyframe_angle),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(crate::error::IcpError::InvalidConfig {
                    field,
                    value,
                    reason: "must be finite and >= 0",
                });
            }
        }
        for (field, value) in [
            (
                "submap_refresh_translation",
                self.submap_refresh_translation,
            ),
            ("submap_refresh_rotation", self.submap_refresh_rotation),
        ] {
            if value.is_nan() || value < 0.0 {
                return Err(crate::error::IcpError::InvalidConfig {
                    field,
                    value,
                    reason: "must be >= 0 (infinity disables re-assembly)",
                });
            }
        }
        if !(0.0..=1.0).contains(&self.min_inlier_ratio) {
            return Err(crate::error::IcpError::InvalidConfig {
                field: "min_inlier_ratio",
                value: self.min_inlier_ratio,
                reason: "must be in [0, 1]",
            });
        }
        self.icp.validate()
    }
}

/// What one [`Mapper::process`] call did.
#[derive(Debug, Clone, PartialEq)]
pub struct MapperUpdate {
    /// Id of the node added, if the sensor moved at least `d_poses`.
    pub node: Option<usize>,
    /// The scan-to-submap ICP result (when a node was added after the first).
    pub icp: Option<IcpResult>,
    /// Whether the ICP constraint went into the graph.
    pub icp_accepted: bool,
    /// Graph optimisation report.
    pub optimize: Option<OptimizeReport>,
    /// Node the scan was registered against (the submap's reference keyframe).
    pub submap_reference: Option<usize>,
    /// Wall time of choosing the submap and, when its keyframe set changed, rebuilding
    /// the target (merge, subsample, normals, k-d tree), s.
    pub submap_seconds: f64,
    /// Wall time of source down-sampling + ICP, s.
    pub register_seconds: f64,
    /// Wall time of the graph optimisation, s.
    pub optimize_seconds: f64,
    /// Points of the (down-sampled) ICP source.
    pub source_points: usize,
    /// The submap was rebuilt for this scan (its keyframe set or reference changed:
    /// merge, subsample, k-NN normals).
    pub submap_rebuilt: bool,
    /// The reused submap was re-assembled for this scan because the graph moved one of
    /// its keyframes (transform only, see [`MapperConfig::submap_refresh_translation`]).
    pub submap_reassembled: bool,
}

/// Integer voxel coordinates of the map.
type VoxelKey = (i64, i64, i64);

/// One keyframe: node id and its down-sampled pair in its own sensor frame.
type Keyframe = (usize, Vec<Point3<f64>>);

/// The current registration target: merged keyframes in the frame of `reference`.
///
/// Every target point remembers where it came from (keyframe and point index) and its
/// normal in that keyframe's sensor frame, so the submap can be re-assembled with the
/// keyframes' current (re-optimised) poses by transforming alone.
#[derive(Debug)]
struct Submap {
    reference: usize,
    /// Slots in `Mapper::keyframes`, sorted (identifies the set).
    keyframes: Vec<usize>,
    /// Members: keyframe slot and `t_reference_keyframe` used at the last assembly.
    members: Vec<(usize, Isometry3<f64>)>,
    /// Per target point: (member, index into that keyframe's points).
    origin: Vec<(u32, u32)>,
    /// Per target point: its normal in its keyframe's sensor frame (unit or zero).
    local_normals: Vec<Vector3<f64>>,
    target: Target,
}

/// The mapper: pose graph + submap + voxel map (Data; its [`MapperConfig`] is the Model).
#[derive(Debug)]
pub struct Mapper {
    cfg: MapperConfig,
    graph: PoseGraph,
    stamps: Vec<f64>,
    odom_at_node: Vec<Isometry3<f64>>,
    keyframes: Vec<Keyframe>,
    target: Option<Submap>,
    voxels: HashMap<(i64, i64, i64), (Vector3<f64>, u32)>,
    last_sensor: Point3<f64>,
}

impl Mapper {
    /// New empty mapper (validates the config).
    pub fn new(cfg: MapperConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            graph: PoseGraph::new(),
            stamps: Vec::new(),
            odom_at_node: Vec::new(),
            keyframes: Vec::new(),
            target: None,
            voxels: HashMap::new(),
            last_sensor: Point3::origin(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MapperConfig {
        &self.cfg
    }

    /// The pose graph (node poses = sensor poses in the map frame).
    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// Node timestamps.
    pub fn stamps(&self) -> &[f64] {
        &self.stamps
    }

    /// Latest sensor pose in the map frame: last node composed with odometry since.
    pub fn pose(&self, t_odom_sensor: &Isometry3<f64>) -> Option<Isometry3<f64>> {
        let k = self.graph.nodes().len().checked_sub(1)?;
        Some(self.graph.nodes()[k] * self.odom_at_node[k].inverse() * t_odom_sensor)
    }

    /// Process one assembled scan pair (points in the sensor frame) with the state
    /// estimate's sensor pose `t_odom_sensor` at its stamp.
    pub fn process(
        &mut self,
        stamp: f64,
        points: &[Point3<f64>],
        t_odom_sensor: &Isometry3<f64>,
    ) -> Result<MapperUpdate> {
        check_pose("t_odom_sensor", t_odom_sensor)?;
        check_cloud("scan pair", points)?;
        // every composed pose below is renormalised (see se3::renormalize): a norm error
        // would triple per node through reference⁻¹ · prediction and reference · ICP
        let t_odom_sensor = &renormalize(t_odom_sensor);
        let mut up = MapperUpdate {
            node: None,
            icp: None,
            icp_accepted: false,
            optimize: None,
            submap_reference: None,
            submap_seconds: 0.0,
            register_seconds: 0.0,
            optimize_seconds: 0.0,
            source_points: 0,
            submap_rebuilt: false,
            submap_reassembled: false,
        };
        let n = self.graph.nodes().len();
        if n == 0 {
            let id = self.graph.add_node(*t_odom_sensor)?;
            self.finish_node(id, stamp, points, *t_odom_sensor)?;
            up.node = Some(id);
            return Ok(up);
        }
        let last = n - 1;
        let d_odom = renormalize(&(self.odom_at_node[last].inverse() * t_odom_sensor));
        if d_odom.translation.vector.norm() < self.cfg.d_poses {
            return Ok(up);
        }
        let t_map_pred = renormalize(&(self.graph.nodes()[last] * d_odom));
        let t_sub = Instant::now();
        (up.submap_rebuilt, up.submap_reassembled) = self.select_submap(&t_map_pred)?;
        up.submap_seconds = t_sub.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let source = cap_points(
            voxel_subsample(points, self.cfg.scan_voxel)?,
            self.cfg.max_source_points,
        );
        up.source_points = source.len();
        let icp = match &self.target {
            Some(sub) if source.len() >= self.cfg.icp.min_points => {
                let init = renormalize(&(self.graph.nodes()[sub.reference].inverse() * t_map_pred));
                Some((
                    sub.reference,
                    register(&source, &sub.target, &init, &self.cfg.icp)?,
                ))
            }
            _ => None,
        };
        up.register_seconds = t0.elapsed().as_secs_f64();
        let accepted = icp.as_ref().is_some_and(|(reference, r)| {
            matches!(
                r.status,
                IcpStatus::Converged | IcpStatus::Degenerate { .. } | IcpStatus::MaxIterations
            ) && r.plane_rmse <= self.cfg.max_icp_rmse
                && r.inlier_ratio >= self.cfg.min_inlier_ratio
                && self.agrees_with_odometry(*reference, n, t_odom_sensor, &r.transform)
        });
        let guess = match (&icp, accepted) {
            (Some((reference, r)), true) => {
                renormalize(&(self.graph.nodes()[*reference] * r.transform))
            }
            _ => t_map_pred,
        };
        let id = self.graph.add_node(guess)?;
        let (st, sr) = (
            self.cfg.odom_sigma_translation,
            self.cfg.odom_sigma_rotation,
        );
        let mut om = Matrix6::zeros();
        for k in 0..3 {
            om[(k, k)] = 1.0 / (st * st);
            om[(k + 3, k + 3)] = 1.0 / (sr * sr);
        }
        self.graph.add_edge(Edge {
            from: last,
            to: id,
            measurement: d_odom,
            information: om,
        })?;
        if let (Some((reference, r)), true) = (&icp, accepted) {
            let info = 0.5 * (r.information + r.information.transpose());
            self.graph.add_edge(Edge {
                from: *reference,
                to: id,
                measurement: r.transform,
                information: info * self.cfg.icp_information_scale,
            })?;
        }
        let t1 = Instant::now();
        up.optimize = Some(self.graph.optimize(&self.cfg.graph)?);
        up.optimize_seconds = t1.elapsed().as_secs_f64();
        self.finish_node(id, stamp, points, *t_odom_sensor)?;
        up.node = Some(id);
        up.submap_reference = icp.as_ref().map(|(r, _)| *r);
        up.icp = icp.map(|(_, r)| r);
        up.icp_accepted = accepted;
        Ok(up)
    }

    /// The odometry gate (see [`MapperConfig::odometry_gate_sigmas`]): does `t_ref_scan`
    /// (ICP) agree with the odometry-only relative pose from node `reference` to the scan
    /// that would become node `id`?
    fn agrees_with_odometry(
        &self,
        reference: usize,
        id: usize,
        t_odom_sensor: &Isometry3<f64>,
        t_ref_scan: &Isometry3<f64>,
    ) -> bool {
        let odom_rel = self.odom_at_node[reference].inverse() * t_odom_sensor;
        let d = odom_rel.inverse() * t_ref_scan;
        let steps = ((id - reference) as f64).sqrt();
        let k = self.cfg.odometry_gate_sigmas * steps;
        d.translation.vector.norm() <= k * self.cfg.odom_sigma_translation
            && d.rotation.angle() <= k * self.cfg.odom_sigma_rotation
    }

    fn finish_node(
        &mut self,
        id: usize,
        stamp: f64,
        points: &[Point3<f64>],
        odom: Isometry3<f64>,
    ) -> Result<()> {
        self.stamps.push(stamp);
        self.odom_at_node.push(odom);
        let pose = self.graph.nodes()[id];
        self.last_sensor = Point3::from(pose.translation.vector);
        // a keyframe when far enough (optimised pose) from every existing keyframe:
        // its down-sampled pair is kept, in its own sensor frame, for later submaps
        let far = !self.cfg.submap_from_keyframes
            || self.keyframes.iter().all(|(k, _)| {
                let d = self.graph.nodes()[*k].inverse() * pose;
                d.translation.vector.norm() >= self.cfg.keyframe_distance
                    || d.rotation.angle() >= self.cfg.keyframe_angle
            });
        if far {
            let sub = voxel_subsample(points, self.cfg.submap_voxel)?;
            if !sub.is_empty() {
                self.keyframes.push((id, sub));
            }
            if !self.cfg.submap_from_keyframes && self.keyframes.len() > self.cfg.submap_size {
                let excess = self.keyframes.len() - self.cfg.submap_size;
                self.keyframes.drain(..excess);
            }
        }
        // accumulate into the voxel map with the optimised pose, prune outside r_map
        let inv = 1.0 / self.cfg.r_voxel;
        // consecutive scan points often share a voxel: sum runs of equal keys first
        let r2 = self.cfg.r_map * self.cfg.r_map;
        let mut run: Option<(VoxelKey, Vector3<f64>, u32)> = None;
        for p in points {
            let q = pose * p;
            if (q.x - self.last_sensor.x).powi(2) + (q.y - self.last_sensor.y).powi(2) > r2 {
                continue;
            }
            let key = (
                (q.x * inv).floor() as i64,
                (q.y * inv).floor() as i64,
                (q.z * inv).floor() as i64,
            );
            match &mut run {
                Some((k, sum, n)) if *k == key => {
                    *sum += q.coords;
                    *n += 1;
                }
                _ => {
                    if let Some((k, sum, n)) = run.replace((key, q.coords, 1)) {
                        let e = self.voxels.entry(k).or_insert((Vector3::zeros(), 0));
                        e.0 += sum;
                        e.1 += n;
                    }
                }
            }
        }
        if let Some((k, sum, n)) = run {
            let e = self.voxels.entry(k).or_insert((Vector3::zeros(), 0));
            e.0 += sum;
            e.1 += n;
        }
        if id.is_multiple_of(50) {
            let (c, r) = (self.last_sensor, self.cfg.r_map + 1.0);
            self.voxels.retain(|_, (s, k)| {
                let p = *s / *k as f64;
                (p.x - c.x).hypot(p.y - c.y) <= r
            });
        }
        Ok(())
    }

    /// The map: voxel centroids with at least `n_min` points, cropped to `r_map` around
    /// the latest node's sensor position, in the map frame. Order is deterministic.
    pub fn map(&self) -> Vec<Point3<f64>> {
        let c = self.last_sensor;
        let mut v: Vec<_> = self
            .voxels
            .iter()
            .filter(|(_, (_, k))| *k as usize >= self.cfg.n_min)
            .map(|(key, (s, k))| (*key, Point3::from(*s / *k as f64)))
            .filter(|(_, p)| (p.x - c.x).hypot(p.y - c.y) <= self.cfg.r_map)
            .collect();
        v.sort_by_key(|(key, _)| *key);
        v.into_iter().map(|(_, p)| p).collect()
    }

    /// Pick the `submap_size` keyframes nearest to the predicted pose (distance
    /// `|Δt| + 1 m · |Δθ|`) and, if that set changed, merge their pairs into the frame of
    /// the nearest one (with their current graph poses) — rebuilt when the set or the
    /// nearest keyframe changes, so the registration is always relative to a keyframe
    /// close to the scan — subsample the union and estimate
    /// normals on it — normals from the dense merged cloud, not from one pair's rings.
    /// Returns (rebuilt, re-assembled).
    fn select_submap(&mut self, t_map_pred: &Isometry3<f64>) -> Result<(bool, bool)> {
        let nodes = self.graph.nodes();
        let mut near: Vec<(f64, usize)> = self
            .keyframes
            .iter()
            .enumerate()
            .map(|(slot, (k, _))| {
                let d = nodes[*k].inverse() * t_map_pred;
                (d.translation.vector.norm() + d.rotation.angle(), slot)
            })
            .collect();
        if self.cfg.submap_from_keyframes {
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            near.truncate(self.cfg.submap_size);
        } else {
            // §4.3.2: the last m pairs, expressed in the frame of the last one
            near.reverse();
        }
        let Some(&(_, nearest)) = near.first() else {
            self.target = None;
            return Ok((false, false));
        };
        let mut set: Vec<usize> = near.iter().map(|(_, slot)| *slot).collect();
        set.sort_unstable();
        let reference = self.keyframes[nearest].0;
        // the fixed-radius grid serves every iteration at the threshold floor
        let cell = 2.0 * self.cfg.icp.min_correspondence_distance;
        let inv = nodes[reference].inverse();
        if let Some(sub) = self
            .target
            .as_mut()
            .filter(|t| t.keyframes == set && t.reference == reference)
        {
            // same keyframes: re-assemble only if the graph moved one of them
            let current: Vec<Isometry3<f64>> = sub
                .members
                .iter()
                .map(|(slot, _)| renormalize(&(inv * nodes[self.keyframes[*slot].0])))
                .collect();
            let moved = sub.members.iter().zip(&current).any(|((_, then), now)| {
                let d = then.inverse() * now;
                d.translation.vector.norm() > self.cfg.submap_refresh_translation
                    || d.rotation.angle() > self.cfg.submap_refresh_rotation
            });
            if moved {
                let (points, normals): (Vec<_>, Vec<_>) = sub
                    .origin
                    .iter()
                    .zip(&sub.local_normals)
                    .map(|(&(m, i), n)| {
                        let t = &current[m as usize];
                        let slot = sub.members[m as usize].0;
                        (t * self.keyframes[slot].1[i as usize], t.rotation * n)
                    })
                    .unzip();
                sub.target = Target::with_normals_and_grid_cell(points, normals, cell)?;
                for ((_, then), now) in sub.members.iter_mut().zip(current) {
                    *then = now;
                }
            }
            return Ok((false, moved));
        }
        let members: Vec<(usize, Isometry3<f64>)> = near
            .iter()
            .map(|(_, slot)| {
                let t = renormalize(&(inv * nodes[self.keyframes[*slot].0]));
                (*slot, t)
            })
            .collect();
        let (mut merged, mut origin) = (Vec::new(), Vec::new());
        // nearest first, so the subsample keeps its points where pairs overlap
        for (m, (slot, t)) in members.iter().enumerate() {
            let p = &self.keyframes[*slot].1;
            merged.extend(p.iter().map(|q| t * q));
            origin.extend((0..p.len()).map(|i| (m as u32, i as u32)));
        }
        let keep = voxel_subsample_indices(&merged, self.cfg.submap_voxel)?;
        let origin: Vec<(u32, u32)> = keep.iter().map(|&i| origin[i]).collect();
        let merged: Vec<Point3<f64>> = keep.iter().map(|&i| merged[i]).collect();
        self.target = if merged.len() >= self.cfg.icp.min_points.max(3) {
            let target = Target::with_grid_cell(merged, self.cfg.normal_k, cell)?;
            let local_normals = origin
                .iter()
                .zip(target.normals())
                .map(|(&(m, _), n)| members[m as usize].1.rotation.inverse() * n)
                .collect();
            Some(Submap {
                reference,
                keyframes: set,
                members,
                origin,
                local_normals,
                target,
            })
        } else {
            None
        };
        Ok((true, false))
    }

    /// Remove map points within `r_obj` of a grasped object's centroid (map frame),
    /// returning how many voxels were removed (§4.3.5).
    pub fn remove_object(&mut self, centroid: &Point3<f64>) -> usize {
        let before = self.voxels.len();
        let r2 = self.cfg.r_obj * self.cfg.r_obj;
        self.voxels
            .retain(|_, (s, k)| (Point3::from(*s / *k as f64) - centroid).norm_squared() > r2);
        before - self.voxels.len()
    }
}

/// Keep at most `max` points by a deterministic stride (all of them if `max` or fewer).
fn cap_points(points: Vec<Point3<f64>>, max: usize) -> Vec<Point3<f64>> {
    if points.len() <= max || max == 0 {
        return points;
    }
    let n = points.len();
    (0..max).map(|i| points[i * n / max]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{sample, structured_scene};

    /// Target points of submap member `m` (those that are its keyframe's points under
    /// `t_ref_k`), with their target normals.
    fn member_points(
        mapper: &Mapper,
        slot: usize,
        t_ref_k: &Isometry3<f64>,
    ) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let sub = mapper.target.as_ref().unwrap();
        let tree = crate::cloud::PointTree::new(sub.target.points()).unwrap();
        mapper.keyframes[slot]
            .1
            .iter()
            .filter_map(|q| {
                let p = t_ref_k * q;
                let (j, d2) = tree.nearest(&p);
                (d2 < 1e-18).then(|| (p, sub.target.normals()[j]))
            })
            .collect()
    }

    /// The reused keyframe submap follows the graph: after an optimisation moves a
    /// keyframe, the submap (same keyframe set, same reference) holds that keyframe's
    /// points at its new pose, with its normals rotated along (sessions ≤ 5 kept them
    /// where they were when the submap was built).
    #[test]
    fn reused_submap_follows_reoptimised_keyframes() {
        let scene = structured_scene();
        let cfg = MapperConfig {
            submap_from_keyframes: true,
            keyframe_distance: 0.05,
            ..MapperConfig::default()
        };
        let mut mapper = Mapper::new(cfg).unwrap();
        for k in 0..5 {
            let pose = Isometry3::translation(0.1 * k as f64, 0.0, 1.0);
            let scan: Vec<_> = sample(&scene, 150.0, 0.01, 40 + k)
                .iter()
                .map(|p| pose.inverse() * p)
                .collect();
            mapper.process(0.1 * k as f64, &scan, &pose).unwrap();
        }
        assert_eq!(mapper.keyframes.len(), 5);
        let last = mapper.graph.nodes().len() - 1;
        // build the submap of all 5 keyframes, referenced to the last node
        let pred = mapper.graph.nodes()[last];
        mapper.select_submap(&pred).unwrap();
        let (set, reference) = {
            let sub = mapper.target.as_ref().unwrap();
            (sub.keyframes.clone(), sub.reference)
        };
        assert_eq!((set.len(), reference), (5, last));
        let slot = 1; // keyframe node 1, not the reference
        let node = mapper.keyframes[slot].0;
        let rel = |m: &Mapper| m.graph.nodes()[reference].inverse() * m.graph.nodes()[node];
        let before_rel = rel(&mapper);
        let before = member_points(&mapper, slot, &before_rel);
        assert!(
            before.len() > 50,
            "{} points of keyframe {node}",
            before.len()
        );
        // a strong constraint (a loop closure) moves keyframe `node` relative to the
        // reference by 5 cm and 20 mrad
        let pull = Isometry3::new(Vector3::new(0.0, 0.05, 0.0), Vector3::z() * 0.02);
        mapper
            .graph
            .add_edge(Edge {
                from: reference,
                to: node,
                measurement: before_rel * pull,
                information: Matrix6::identity() * 1e10,
            })
            .unwrap();
        mapper.graph.optimize(&mapper.cfg.graph).unwrap();
        let after_rel = rel(&mapper);
        let moved = before_rel.inverse() * after_rel;
        assert!(moved.translation.vector.norm() > 0.01, "{moved}");
        // the same prediction: same keyframe set and reference, so the submap is reused
        let pred = mapper.graph.nodes()[last];
        mapper.select_submap(&pred).unwrap();
        let sub = mapper.target.as_ref().unwrap();
        assert_eq!((&sub.keyframes, sub.reference), (&set, reference));
        let after = member_points(&mapper, slot, &after_rel);
        assert_eq!(
            after.len(),
            before.len(),
            "keyframe {node} not at its new pose"
        );
        let stale = member_points(&mapper, slot, &before_rel);
        assert!(
            stale.is_empty(),
            "{} points still at the old pose",
            stale.len()
        );
        for ((_, n0), (_, n1)) in before.iter().zip(&after) {
            let n = after_rel.rotation * (before_rel.rotation.inverse() * n0);
            assert!((n - n1).norm() < 1e-9, "{n0} -> {n1}");
        }
    }

    #[test]
    fn refresh_tolerances_are_validated() {
        for (t, r) in [(-1.0, 0.0), (0.0, f64::NAN)] {
            let cfg = MapperConfig {
                submap_refresh_translation: t,
                submap_refresh_rotation: r,
                ..MapperConfig::default()
            };
            assert!(Mapper::new(cfg).is_err());
        }
        let cfg = MapperConfig {
            submap_refresh_translation: f64::INFINITY,
            submap_refresh_rotation: f64::INFINITY,
            ..MapperConfig::default()
        };
        assert!(Mapper::new(cfg).is_ok());
    }
}
