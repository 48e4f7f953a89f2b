//! Flipping bed: a trench with sloped flanks (a V-groove when its bottom width is 0) that
//! the excavator digs in the flipping zone, and [`SolidGround`], the solid-ground
//! description used for the gripper-vs-ground checks and for settling.
//!
//! Why a bed: a boulder has only a few stable faces on flat ground, so the settled pose
//! nearest to "desired approach vertical" is often 20–40° off and the jaws of the desired
//! top grasp then reach into the flat ground. In a groove the stone rests on the two
//! flanks (a cradle: many more stable orientations, close to the dropped one) and jaws
//! that close along the groove axis can reach below the stone's contact points.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::error::ReorientError;
use crate::model::Plane;

/// Solid ground as the union of half-spaces (`planes`, the solid is the side opposite
/// each normal) and bounded convex pieces (`blocks`, each given by its hull vertices).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SolidGround {
    /// Half-spaces; the free side is `normal · x ≥ offset`.
    pub planes: Vec<Plane>,
    /// Convex solid pieces, each as the vertices of its convex hull.
    pub blocks: Vec<Vec<Point3<f64>>>,
}

impl SolidGround {
    /// Flat ground `z ≤ height`.
    pub fn flat(height: f64) -> Self {
        Self {
            planes: vec![Plane::horizontal(height)],
            blocks: Vec::new(),
        }
    }

    /// The same ground expressed in frame b (`t_b_a` maps this ground's frame a to b).
    pub fn transformed(&self, t_b_a: &Isometry3<f64>) -> Self {
        Self {
            planes: self.planes.iter().map(|p| p.transformed(t_b_a)).collect(),
            blocks: self
                .blocks
                .iter()
                .map(|b| b.iter().map(|p| t_b_a * p).collect())
                .collect(),
        }
    }

    /// Checks that there is at least one piece, every value is finite and every block has
    /// at least 4 vertices.
    pub fn validate(&self) -> Result<(), ReorientError> {
        if self.planes.is_empty() && self.blocks.is_empty() {
            return Err(ReorientError::BadGround(
                "solid ground has no half-space and no block".into(),
            ));
        }
        for (i, p) in self.planes.iter().enumerate() {
            if !(p.offset.is_finite() && p.normal.iter().all(|c| c.is_finite())) {
                return Err(ReorientError::BadGround(format!(
                    "half-space {i} is not finite"
                )));
            }
        }
        for (i, b) in self.blocks.iter().enumerate() {
            if b.len() < 4 {
                return Err(ReorientError::BadGround(format!(
                    "block {i} has {} vertices, needs >= 4",
                    b.len()
                )));
            }
            if b.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
                return Err(ReorientError::BadGround(format!(
                    "block {i} has a non-finite vertex"
                )));
            }
        }
        Ok(())
    }
}

/// A trench dug in the flipping zone: flat bottom `bottom_width` wide, `depth` below the
/// site ground, flanks sloped at `flank_angle` from the horizontal, `length` long along its
/// axis. Its centre and axis direction are given in the machine's base frame.
///
/// The stone is dropped into it with the desired grasp's closing axis along the trench
/// axis: the jaws then descend at the stone's ends, where the trench is open below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlipBed {
    /// Depth of the bottom below the site ground (m).
    pub depth: f64,
    /// Slope of both flanks from the horizontal (rad), in (0, π/2).
    pub flank_angle: f64,
    /// Width of the flat bottom (m); 0 gives a V-groove.
    pub bottom_width: f64,
    /// Length of the trench along its axis (m).
    pub length: f64,
    /// Centre of the trench (x, y) in the base frame (m).
    pub centre_in_base: [f64; 2],
    /// Direction of the trench axis in the base frame: yaw from base x (rad).
    pub axis_yaw_in_base: f64,
    /// Half-size of the square patch of site ground modelled around the trench (m); the
    /// flat pad where the stone waits before the flip must lie inside it.
    pub extent: f64,
    /// Slope of the end walls from the horizontal (rad); `None` = a straight trench of
    /// `length` with vertical ends. With end walls the middle of the trench is a pit with
    /// four sloped walls (a cradle against tipping along the axis too), and the trench
    /// continues beyond the end walls as a jaw slot `slot_width` wide up to `length`.
    pub end_flank_angle: Option<f64>,
    /// Length of the flat bottom between the end walls (m; only with end walls).
    pub bottom_length: f64,
    /// Width of the jaw slot through each end wall, centred on the axis (m; only with end
    /// walls). It must exceed the jaw width so the jaws can reach below the stone.
    pub slot_width: f64,
    /// (session 9) `Some`: instead of the trench, the bed is a cradle of rounded posts
    /// standing on the flat site ground around the bed centre ([`PostCradle`]); the
    /// trench fields above are then ignored (only `centre_in_base`, `axis_yaw_in_base` and
    /// `extent` are used). `None` (default): the trench.
    pub posts: Option<PostCradle>,
}

/// A cradle of `count` vertical posts with hemispherical tips, standing on the flat site
/// ground at the corners of a regular polygon of circumradius `circle_radius` around the
/// bed centre (the first post on the bed's +y axis). A stone lowered onto the tips touches
/// three of them and is held there by friction in (nearly) the orientation it was lowered
/// in, so the intermediate orientation can be chosen — unlike on a plane or in a groove,
/// where only a few isolated rest orientations exist. The tips lift the stone
/// `height` above the site ground, so jaws reaching below its mid-height stay clear of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PostCradle {
    /// Number of posts (≥ 3).
    pub count: usize,
    /// Distance of each post axis from the bed centre (m).
    pub circle_radius: f64,
    /// Height of the post tips above the site ground (m).
    pub height: f64,
    /// Radius of the posts and of their hemispherical tips (m).
    pub tip_radius: f64,
}

impl Default for PostCradle {
    /// Three posts 0.4 m high, 4 cm tip radius, on a circle of radius 0.25 m (a triangle
    /// with 0.43 m sides): site design values for boulders of 0.5–1.4 m (smallest extent
    /// ≥ 0.33 m in the fixtures), not from the dissertation (which flips on flat ground).
    /// Chosen in session 11 on development seeds 4–6 of `plan_flips` over 0.3 m / 0.15 m
    /// (sessions 9–10), 0.4 m / 0.15 m and 0.4 m / 0.2 m: taller posts keep the gripper
    /// clear of the site ground under tilted cradle poses, a wider triangle gives more
    /// stones a three-tip rest.
    fn default() -> Self {
        Self {
            count: 3,
            circle_radius: 0.25,
            height: 0.4,
            tip_radius: 0.04,
        }
    }
}

impl PostCradle {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        if self.count < 3 || self.count > 12 {
            return Err(ReorientError::BadConfig {
                field: "bed.posts.count",
                value: self.count as f64,
                why: "must be in [3, 12]",
            });
        }
        crate::error::check_positive("bed.posts.circle_radius", self.circle_radius)?;
        crate::error::check_positive("bed.posts.tip_radius", self.tip_radius)?;
        if !(self.height.is_finite() && self.height > 2.0 * self.tip_radius) {
            return Err(ReorientError::BadConfig {
                field: "bed.posts.height",
                value: self.height,
                why: "must exceed the tip diameter",
            });
        }
        if self.circle_radius < 2.0 * self.tip_radius {
            return Err(ReorientError::BadConfig {
                field: "bed.posts.circle_radius",
                value: self.circle_radius,
                why: "posts would overlap (needs >= 2 tip radii)",
            });
        }
        Ok(())
    }

    /// Centres of the tip hemispheres in the bed frame (origin at the bed centre on the
    /// site ground, z up).
    pub fn tip_centres(&self) -> Vec<Point3<f64>> {
        (0..self.count)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_2
                    + std::f64::consts::TAU * i as f64 / self.count as f64;
                Point3::new(
                    self.circle_radius * a.cos(),
                    self.circle_radius * a.sin(),
                    self.height - self.tip_radius,
                )
            })
            .collect()
    }

    /// Each post as the vertices of its convex hull (a 12-sided prism from the ground to
    /// the tip centre, capped by a faceted hemisphere), in the bed frame.
    pub fn blocks(&self) -> Vec<Vec<Point3<f64>>> {
        const SIDES: usize = 12;
        let r = self.tip_radius;
        self.tip_centres()
            .iter()
            .map(|c| {
                let mut v = Vec::with_capacity(4 * SIDES + 1);
                for (z, rr) in [
                    (0.0, r),
                    (c.z, r),
                    (
                        c.z + r * 30f64.to_radians().sin(),
                        r * 30f64.to_radians().cos(),
                    ),
                    (
                        c.z + r * 60f64.to_radians().sin(),
                        r * 60f64.to_radians().cos(),
                    ),
                ] {
                    for k in 0..SIDES {
                        let a = std::f64::consts::TAU * k as f64 / SIDES as f64;
                        v.push(Point3::new(c.x + rr * a.cos(), c.y + rr * a.sin(), z));
                    }
                }
                v.push(Point3::new(c.x, c.y, c.z + r));
                v
            })
            .collect()
    }
}

impl Default for FlipBed {
    /// A V-groove 0.4 m deep with 30° flanks and a 0.2 m wide bottom (1.59 m wide at the
    /// top), 4 m long, beside the default flipping-zone pad. Site design values chosen for
    /// boulders of 0.5–2 m, not from the dissertation (which flips on flat ground).
    fn default() -> Self {
        Self {
            depth: 0.4,
            flank_angle: 30f64.to_radians(),
            bottom_width: 0.2,
            length: 4.0,
            centre_in_base: [1.8, 3.2],
            axis_yaw_in_base: 3.2f64.atan2(1.8),
            extent: 10.0,
            end_flank_angle: None,
            bottom_length: 0.3,
            slot_width: 0.7,
            posts: None,
        }
    }
}

impl FlipBed {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ReorientError> {
        if let Some(p) = &self.posts {
            p.validate()?;
            if !(self.centre_in_base.iter().all(|c| c.is_finite())
                && self.axis_yaw_in_base.is_finite())
            {
                return Err(ReorientError::NonFinite("bed centre or axis"));
            }
            let need = p.circle_radius + 1.0;
            if !(self.extent.is_finite() && self.extent >= need) {
                return Err(ReorientError::BadConfig {
                    field: "bed.extent",
                    value: self.extent,
                    why: "must cover the posts plus 1 m of site ground",
                });
            }
            return Ok(());
        }
        let pos = crate::error::check_positive;
        pos("bed.depth", self.depth)?;
        pos("bed.length", self.length)?;
        if !(self.flank_angle.is_finite()
            && self.flank_angle >= 5f64.to_radians()
            && self.flank_angle <= 80f64.to_radians())
        {
            return Err(ReorientError::BadConfig {
                field: "bed.flank_angle",
                value: self.flank_angle,
                why: "must be in [5°, 80°]",
            });
        }
        crate::error::check_non_negative("bed.bottom_width", self.bottom_width)?;
        if !(self.centre_in_base.iter().all(|c| c.is_finite()) && self.axis_yaw_in_base.is_finite())
        {
            return Err(ReorientError::NonFinite("bed centre or axis"));
        }
        if let Some(beta) = self.end_flank_angle {
            if !(beta.is_finite() && beta >= 5f64.to_radians() && beta <= 80f64.to_radians()) {
                return Err(ReorientError::BadConfig {
                    field: "bed.end_flank_angle",
                    value: beta,
                    why: "must be in [5°, 80°]",
                });
            }
            pos("bed.bottom_length", self.bottom_length)?;
            pos("bed.slot_width", self.slot_width)?;
            if self.top_length() + 1.0 > self.length {
                return Err(ReorientError::BadConfig {
                    field: "bed.length",
                    value: self.length,
                    why: "the jaw slots must reach >= 0.5 m beyond the end walls",
                });
            }
        }
        let need = 0.5 * self.length.max(self.top_width()) + 1.0;
        if !(self.extent.is_finite() && self.extent >= need) {
            return Err(ReorientError::BadConfig {
                field: "bed.extent",
                value: self.extent,
                why: "must cover the trench plus 1 m of site ground",
            });
        }
        Ok(())
    }

    /// Width of the trench at the site-ground level (m).
    pub fn top_width(&self) -> f64 {
        self.bottom_width + 2.0 * self.depth / self.flank_angle.tan()
    }

    /// Length of the pit between the end walls at site-ground level (m); `length` without
    /// end walls.
    pub fn top_length(&self) -> f64 {
        match self.end_flank_angle {
            Some(beta) => self.bottom_length + 2.0 * self.depth / beta.tan(),
            None => self.length,
        }
    }

    /// Pose of the bed frame in the world: origin on the trench centre line at site-ground
    /// height, y along the trench axis, z up (the base is assumed level).
    pub fn t_world_bed(&self, t_world_base: &Isometry3<f64>, ground_height: f64) -> Isometry3<f64> {
        let c = t_world_base * Point3::new(self.centre_in_base[0], self.centre_in_base[1], 0.0);
        let axis = self.axis_world(t_world_base);
        // bed y = axis, so the bed frame's yaw is the axis heading − 90°
        let yaw = axis.y.atan2(axis.x) - std::f64::consts::FRAC_PI_2;
        Isometry3::from_parts(
            Translation3::new(c.x, c.y, ground_height),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    /// Horizontal unit direction of the trench axis in the world.
    pub fn axis_world(&self, t_world_base: &Isometry3<f64>) -> Vector3<f64> {
        let a = t_world_base.rotation
            * Vector3::new(
                self.axis_yaw_in_base.cos(),
                self.axis_yaw_in_base.sin(),
                0.0,
            );
        let h = Vector3::new(a.x, a.y, 0.0);
        h.try_normalize(1e-9).unwrap_or(Vector3::x())
    }

    /// The bed and the surrounding site ground as a solid in the bed frame: the half-space
    /// below the trench bottom, the two banks (trapezoidal prisms with the sloped flanks)
    /// and the two end blocks beyond the trench ends, all up to site-ground level 0.
    ///
    /// With [`Self::posts`] set: the site ground `z ≤ 0` and one block per post.
    pub fn solid_in_bed(&self) -> SolidGround {
        if let Some(p) = &self.posts {
            return SolidGround {
                planes: vec![Plane::horizontal(0.0)],
                blocks: p.blocks(),
            };
        }
        let (d, w, l2) = (self.depth, self.extent, 0.5 * self.length);
        let b = 0.5 * self.bottom_width;
        let a = 0.5 * self.top_width();
        let prism = |s: f64| -> Vec<Point3<f64>> {
            // s = +1 right bank (x > 0), -1 left bank
            let mut v = Vec::with_capacity(8);
            for &y in &[-l2, l2] {
                v.push(Point3::new(s * b, y, -d));
                v.push(Point3::new(s * w, y, -d));
                v.push(Point3::new(s * a, y, 0.0));
                v.push(Point3::new(s * w, y, 0.0));
            }
            v
        };
        let end = |s: f64| -> Vec<Point3<f64>> {
            let mut v = Vec::with_capacity(8);
            for &y in &[s * l2, s * w] {
                for &x in &[-w, w] {
                    for &z in &[-d, 0.0] {
                        v.push(Point3::new(x, y, z));
                    }
                }
            }
            v
        };
        let mut blocks = vec![prism(-1.0), prism(1.0), end(-1.0), end(1.0)];
        if let Some(beta) = self.end_flank_angle {
            // end walls beside the jaw slot: x in ±[slot/2, W], from the sloped wall to W
            let c = 0.5 * self.bottom_length;
            let c2 = c + d / beta.tan();
            let s2 = 0.5 * self.slot_width;
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    let mut v = Vec::with_capacity(8);
                    for &x in &[sx * s2, sx * w] {
                        v.push(Point3::new(x, sy * c, -d));
                        v.push(Point3::new(x, sy * w, -d));
                        v.push(Point3::new(x, sy * c2, 0.0));
                        v.push(Point3::new(x, sy * w, 0.0));
                    }
                    blocks.push(v);
                }
            }
        }
        SolidGround {
            planes: vec![Plane::horizontal(-d)],
            blocks,
        }
    }

    /// [`Self::solid_in_bed`] in the world frame.
    pub fn solid_world(&self, t_world_base: &Isometry3<f64>, ground_height: f64) -> SolidGround {
        self.solid_in_bed()
            .transformed(&self.t_world_bed(t_world_base, ground_height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_bed_is_valid_and_v_shaped() {
        let b = FlipBed::default();
        b.validate().unwrap();
        // 0.2 + 2 * 0.4 / tan 30°
        assert!((b.top_width() - (0.2 + 0.8 / 30f64.to_radians().tan())).abs() < 1e-12);
        let s = b.solid_in_bed();
        s.validate().unwrap();
        assert_eq!(s.blocks.len(), 4);
        let bad = FlipBed {
            flank_angle: 1.5,
            ..b
        };
        assert!(bad.validate().is_err());
        assert!(SolidGround::default().validate().is_err());
    }

    #[test]
    fn bed_frame_axis_is_the_trench_axis() {
        let b = FlipBed::default();
        let base = Isometry3::new(Vector3::new(1.0, 2.0, 0.0), Vector3::z() * 0.3);
        let t = b.t_world_bed(&base, 0.5);
        let y = t.rotation * Vector3::y();
        assert!((y - b.axis_world(&base)).norm() < 1e-12);
        let c = base * Point3::new(1.8, 3.2, 0.0);
        assert!((t.translation.vector.xy() - c.coords.xy()).norm() < 1e-12);
        assert!((t.translation.z - 0.5).abs() < 1e-12);
    }
}

#[cfg(test)]
mod geometry_tests {
    use super::*;
    use crate::Ground;
    use crate::geometry::gripper_ground_clearance;
    use crate::model::{CollisionApprox, GripperGeometry, ObjectModel, Plane};
    use crate::settle::{SettleConfig, is_resting_on_ground, settle, support_on_ground};
    use crate::synthetic;

    /// A 1.0 × 0.6 × 0.6 m box settles in the default V-groove (axis = world y here) on
    /// both flanks, below the site-ground level, and is supported there.
    #[test]
    fn box_settles_on_both_flanks() {
        let bed = FlipBed {
            centre_in_base: [0.0, 0.0],
            axis_yaw_in_base: std::f64::consts::FRAC_PI_2,
            ..FlipBed::default()
        };
        let solid = bed.solid_world(&Isometry3::identity(), 0.0);
        let (v, t) = synthetic::cuboid(Vector3::new(0.3, 0.5, 0.3));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        // long side along the trench, tilted 0.2 rad about the axis
        let start = Isometry3::new(Vector3::new(0.0, 0.0, 0.3), Vector3::y() * 0.2);
        let g = Ground::Solid(solid.clone());
        let s = settle(&m, &g, &start, &SettleConfig::default()).unwrap();
        assert!(s.settled, "{s:?}");
        let sup = support_on_ground(&m, &s.t_world_object, &solid, 0.01).unwrap();
        assert!(sup.is_supported(0.01), "{sup:?}");
        assert!(sup.gap.abs() < 0.01, "{sup:?}");
        // the contacts lie on both flanks: on both sides of the axis
        let pts: Vec<_> = m.vertices().iter().map(|p| s.t_world_object * p).collect();
        let low = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert!(
            low > -bed.depth + 0.01,
            "rests on the flanks, not the bottom: {low}"
        );
        assert!(low < 0.0, "sits inside the trench: {low}");
    }

    /// Jaws closing along the trench axis reach below the flank contact height; the same
    /// grasp turned to close across the axis hits the flanks.
    #[test]
    fn jaws_along_the_axis_reach_into_the_trench() {
        let bed = FlipBed {
            centre_in_base: [0.0, 0.0],
            axis_yaw_in_base: 0.0,
            ..FlipBed::default()
        };
        let solid = bed.solid_world(&Isometry3::identity(), 0.0);
        let (v, t) = synthetic::cuboid(Vector3::new(0.6, 0.3, 0.3));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        // the box (1.2 m along the axis = world x) hangs with its bottom 0.1 m below the
        // site ground
        let t_wo = Isometry3::translation(0.0, 0.0, 0.2);
        let g = GripperGeometry::heap_like();
        let solid_o = solid.transformed(&t_wo.inverse());
        // top grasp with the TCP 0.85 m above the box centre: the jaw tips (≈ 1.33 m
        // below the TCP at these openings) end ≈ 0.28 m below the site ground, just
        // outside the box ends (opening 0.47 rad along, 0.245 rad across)
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let along = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.85), down);
        let (c_along, _) = gripper_ground_clearance(&g, 0.47, &along, &m, &solid_o);
        let across_rot =
            down * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let across = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.85), across_rot);
        let (c_across, _) = gripper_ground_clearance(&g, 0.245, &across, &m, &solid_o);
        assert!(c_along > 0.0, "along the axis: {c_along}");
        assert!(c_across < -0.02, "across the axis: {c_across}");
        // on flat ground the same grasp along the axis would hit it
        let flat = SolidGround::flat(0.0).transformed(&t_wo.inverse());
        let (c_flat, _) = gripper_ground_clearance(&g, 0.47, &along, &m, &flat);
        assert!(c_flat < 0.0, "flat: {c_flat}");
    }

    /// A 0.24 × 0.8 × 1.3 m column (wider than the jaw slots) dropped upright falls over
    /// along a straight trench, but
    /// stands in a pit with steep (70°) end walls, leaning at most 25°, touching and resting
    /// there (wedged between a wall and the flanks: it stays put when nudged).
    #[test]
    fn steep_end_walls_hold_an_upright_column() {
        let (v, t) = synthetic::cuboid(Vector3::new(0.12, 0.4, 0.65));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let tilt = |bed: &FlipBed| {
            let solid = bed.solid_world(&Isometry3::identity(), 0.0);
            // upright, slightly tipped along the axis (world x), bottom 5 cm above the floor
            let start = Isometry3::new(
                Vector3::new(0.0, 0.0, 0.65 - bed.depth + 0.05),
                Vector3::y() * 0.25,
            );
            let s = settle(
                &m,
                &Ground::Solid(solid.clone()),
                &start,
                &SettleConfig::default(),
            )
            .unwrap();
            assert!(s.settled, "{s:?}");
            let sup = support_on_ground(&m, &s.t_world_object, &solid, 0.01).unwrap();
            let rest =
                is_resting_on_ground(&m, &s.t_world_object, &solid, &SettleConfig::default())
                    .unwrap();
            let up = s.t_world_object.rotation * Vector3::z();
            (up.z.clamp(-1.0, 1.0).acos().to_degrees(), sup, rest)
        };
        let straight = FlipBed {
            centre_in_base: [0.0, 0.0],
            axis_yaw_in_base: 0.0,
            ..FlipBed::default()
        };
        let (a_straight, _, _) = tilt(&straight);
        assert!(a_straight > 60.0, "straight trench: {a_straight} deg");
        let pit = FlipBed {
            end_flank_angle: Some(70f64.to_radians()),
            ..straight
        };
        let (a_pit, sup, rest) = tilt(&pit);
        assert!(a_pit < 25.0, "pit: {a_pit} deg");
        assert!(sup.gap < 0.01 && rest, "{sup:?}");
    }

    /// A box lying edge-down across a ridge block touches it between vertices: the
    /// support sees the contact (gap ≈ 0) although no vertex is near the block.
    #[test]
    fn edge_contact_counts_as_touching() {
        // ridge: a triangular prism along world y with its top edge at z = 0
        let mut ridge = Vec::new();
        for y in [-1.0, 1.0] {
            ridge.push(Point3::new(-0.5, y, -0.5));
            ridge.push(Point3::new(0.5, y, -0.5));
            ridge.push(Point3::new(0.0, y, 0.0));
        }
        ridge.push(Point3::new(0.0, 0.0, -0.5));
        let solid = SolidGround {
            planes: vec![Plane::horizontal(-2.0)],
            blocks: vec![ridge],
        };
        let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.2, 0.2));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        // lowest edge along world x (box turned 45° about x), resting on the ridge's edge
        let h = 0.2 * std::f64::consts::SQRT_2;
        let t_wo = Isometry3::new(
            Vector3::new(0.0, 0.0, h + 0.002),
            Vector3::x() * std::f64::consts::FRAC_PI_4,
        );
        let obs = crate::geometry::Obstacles::new(&solid).unwrap();
        let nearest_vertex = m
            .vertices()
            .iter()
            .map(|p| obs.point_distance(&(t_wo * p)))
            .fold(f64::INFINITY, f64::min);
        assert!(nearest_vertex > 0.1, "{nearest_vertex}");
        let sup = support_on_ground(&m, &t_wo, &solid, 0.01).unwrap();
        assert!((sup.gap - 0.002).abs() < 1e-6, "{sup:?}");
        assert!(sup.contact_vertices >= 1);
        // a single contact point cannot support it
        assert!(!sup.is_supported(0.01));
    }

    #[test]
    fn end_walls_validate_and_add_blocks() {
        let b = FlipBed {
            end_flank_angle: Some(30f64.to_radians()),
            ..FlipBed::default()
        };
        b.validate().unwrap();
        assert_eq!(b.solid_in_bed().blocks.len(), 8);
        let short = FlipBed { length: 1.5, ..b };
        assert!(short.validate().is_err());
    }
}
