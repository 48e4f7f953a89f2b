//! The wall target: goal-surface meshes (outer faces and top), resampled into maps that
//! answer "how far is this point from the goal face" in constant time.

use nalgebra::{Isometry3, Point3, Vector3};

use super::maps::ray_triangle;
use crate::error::{PlannerError, Result};

/// An open triangle mesh (a goal surface): vertices and triangles whose winding gives
/// the normal (right-hand rule). Goal faces must be oriented so the normal points
/// out of the wall.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceMesh {
    /// Vertices (world frame, m).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

impl SurfaceMesh {
    /// Builds and validates a surface mesh.
    ///
    /// # Errors
    /// [`PlannerError::InvalidMesh`] when empty, an index is out of range, a coordinate is
    /// not finite or the total area is zero.
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let bad = |reason: String| {
            Err(PlannerError::InvalidMesh {
                what: "goal surface".into(),
                reason,
            })
        };
        if vertices.is_empty() || triangles.is_empty() {
            return bad("no vertices or no triangles".into());
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return bad(format!("vertex {i} is not finite"));
        }
        if let Some((t, _)) = triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&i| i as usize >= vertices.len()))
        {
            return bad(format!(
                "triangle {t} indexes beyond {} vertices",
                vertices.len()
            ));
        }
        let s = Self {
            vertices,
            triangles,
        };
        let area: f64 = (0..s.triangles.len())
            .map(|t| s.area_normal(t).norm())
            .sum();
        if area <= 1e-12 {
            return bad("total area is zero".into());
        }
        Ok(s)
    }

    /// A planar quad `a b c d` (counter-clockwise seen from the side the normal points to).
    ///
    /// # Errors
    /// A degenerate quad.
    pub fn quad(a: Point3<f64>, b: Point3<f64>, c: Point3<f64>, d: Point3<f64>) -> Result<Self> {
        Self::new(vec![a, b, c, d], vec![[0, 1, 2], [0, 2, 3]])
    }

    /// Corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [Point3<f64>; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Twice-area-scaled normal of triangle `t` (area · unit normal).
    pub fn area_normal(&self, t: usize) -> Vector3<f64> {
        let [a, b, c] = self.corners(t);
        (b - a).cross(&(c - a)) * 0.5
    }

    /// First hit of a ray (any side), as distance along the unit direction.
    pub fn ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        (0..self.triangles.len())
            .filter_map(|t| ray_triangle(origin, dir, self.corners(t)))
            .min_by(f64::total_cmp)
    }

    /// The mesh moved by `t`.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(|p| t * p).collect(),
            triangles: self.triangles.clone(),
        }
    }
}

/// One outer goal face, resampled: a horizontal axis `u`, a horizontal outward normal
/// `n` and, on a grid over (u, z), the face's offset along `n` from a reference point.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalFace {
    /// Reference point (z = 0 of the grid is world z = 0).
    pub origin: Point3<f64>,
    /// Horizontal unit axis along the face (`n × e_z`... chosen so (u, n, z) is right-handed).
    pub axis_u: Vector3<f64>,
    /// Horizontal unit outward normal.
    pub normal: Vector3<f64>,
    /// Range of u covered by the face (m).
    pub u_range: (f64, f64),
    /// Range of z covered by the face (m).
    pub z_range: (f64, f64),
    /// Grid spacing in u and z (m).
    pub resolution: f64,
    /// Lower corner of the face mesh's bounding box.
    pub lo: Point3<f64>,
    /// Upper corner of the face mesh's bounding box.
    pub hi: Point3<f64>,
    nu: usize,
    nz: usize,
    /// Offsets along `normal` (NaN where the face has no point).
    offsets: Vec<f64>,
}

impl GoalFace {
    fn from_mesh(mesh: &SurfaceMesh, resolution: f64, index: usize) -> Result<Self> {
        let n: Vector3<f64> = (0..mesh.triangles.len()).map(|t| mesh.area_normal(t)).sum();
        let nh = Vector3::new(n.x, n.y, 0.0);
        if nh.norm() < 0.3 * n.norm() || nh.norm() < 1e-12 {
            return Err(PlannerError::InvalidMesh {
                what: format!("goal face {index}"),
                reason: "mean normal is not horizontal enough for a wall face (|n_xy| < 0.3)"
                    .into(),
            });
        }
        let normal = nh.normalize();
        let axis_u = normal.cross(&Vector3::z());
        let c: Vector3<f64> = mesh.vertices.iter().map(|p| p.coords).sum::<Vector3<f64>>()
            / mesh.vertices.len() as f64;
        let origin = Point3::new(c.x, c.y, 0.0);
        let (mut u0, mut u1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        let mut reach = 0.0f64;
        for p in &mesh.vertices {
            let d = p - origin;
            let u = d.dot(&axis_u);
            u0 = u0.min(u);
            u1 = u1.max(u);
            z0 = z0.min(p.z);
            z1 = z1.max(p.z);
            reach = reach.max(d.norm());
        }
        let nu = ((u1 - u0) / resolution).ceil() as usize + 1;
        let nz = ((z1 - z0) / resolution).ceil() as usize + 1;
        let far = 2.0 * reach + 1.0;
        let mut offsets = vec![f64::NAN; nu * nz];
        for iz in 0..nz {
            // stay a hair inside the edges so border rays hit
            let z = (z0 + iz as f64 * resolution).clamp(z0 + 1e-9, z1 - 1e-9);
            for iu in 0..nu {
                let u = (u0 + iu as f64 * resolution).clamp(u0 + 1e-9, u1 - 1e-9);
                let o = origin + axis_u * u + Vector3::z() * z + normal * far;
                if let Some(t) = mesh.ray(&o, &-normal) {
                    offsets[iu + nu * iz] = far - t;
                }
            }
        }
        if offsets.iter().all(|v| v.is_nan()) {
            return Err(PlannerError::InvalidMesh {
                what: format!("goal face {index}"),
                reason: "no horizontal ray hits the face".into(),
            });
        }
        let mut lo = mesh.vertices[0];
        let mut hi = mesh.vertices[0];
        for p in &mesh.vertices {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        Ok(Self {
            lo,
            hi,
            origin,
            axis_u,
            normal,
            u_range: (u0, u1),
            z_range: (z0, z1),
            resolution,
            nu,
            nz,
            offsets,
        })
    }

    /// Coordinate of `p` along the face axis.
    pub fn u_of(&self, p: &Point3<f64>) -> f64 {
        (p - self.origin).dot(&self.axis_u)
    }

    /// Offset of the face along its normal at (u, z) (nearest grid node, clamped in z),
    /// `None` where the face has no point or u is outside its range.
    pub fn offset_at(&self, u: f64, z: f64) -> Option<f64> {
        if u < self.u_range.0 - 1e-9 || u > self.u_range.1 + 1e-9 {
            return None;
        }
        let fu = ((u - self.u_range.0) / self.resolution).clamp(0.0, (self.nu - 1) as f64);
        let fz = ((z - self.z_range.0) / self.resolution).clamp(0.0, (self.nz - 1) as f64);
        // fu, fz >= 0 after the clamp: truncation is floor (and avoids a libm call)
        let iu = (fu as usize).min(self.nu.saturating_sub(2));
        let iz = (fz as usize).min(self.nz.saturating_sub(2));
        let tu = (fu - iu as f64).clamp(0.0, 1.0);
        let tz = (fz - iz as f64).clamp(0.0, 1.0);
        let g =
            |a: usize, b: usize| self.offsets[a.min(self.nu - 1) + self.nu * b.min(self.nz - 1)];
        let v = [g(iu, iz), g(iu + 1, iz), g(iu, iz + 1), g(iu + 1, iz + 1)];
        if v.iter().any(|x| x.is_nan()) {
            let (ru, rz) = (fu.round() as usize, fz.round() as usize);
            let x = g(ru, rz);
            return (!x.is_nan()).then_some(x);
        }
        Some((v[0] * (1.0 - tu) + v[1] * tu) * (1.0 - tz) + (v[2] * (1.0 - tu) + v[3] * tu) * tz)
    }

    /// Signed distance of `p` from the face along its outward normal (> 0 outside the
    /// wall), `None` where the face does not cover `p`'s (u, z).
    pub fn signed_distance(&self, p: &Point3<f64>) -> Option<f64> {
        let d = p - self.origin;
        let off = self.offset_at(d.dot(&self.axis_u), p.z)?;
        Some(d.dot(&self.normal) - off)
    }

    /// The face point at (u, z) (`None` where uncovered).
    pub fn point_at(&self, u: f64, z: f64) -> Option<Point3<f64>> {
        let off = self.offset_at(u, z)?;
        let p = self.origin + self.axis_u * u + self.normal * off;
        Some(Point3::new(p.x, p.y, z))
    }
}

/// The target of a double-faced wall: outer goal faces (each with its outward normal)
/// and a top surface, all resampled on construction. The volume between the faces,
/// below the top and above the ground is the search space of §7.2.3.
#[derive(Debug, Clone, PartialEq)]
pub struct WallTarget {
    /// The outer goal faces.
    pub faces: Vec<GoalFace>,
    /// The top goal surface (its xy extent bounds the wall in plan).
    pub top: SurfaceMesh,
    /// Pose of the wall frame in the world (x along the wall, y across, z up) used for
    /// reports; identity for targets built from arbitrary meshes.
    pub t_world_wall: Isometry3<f64>,
}

impl WallTarget {
    /// Builds a target from goal-surface meshes: `faces` are the outer wall faces
    /// (normals pointing out of the wall, mean normal mostly horizontal), `top` the
    /// upper bound. `resolution` is the resampling step (m).
    ///
    /// # Errors
    /// No faces, a non-horizontal face, a face no horizontal ray hits, a bad resolution,
    /// or faces whose normals all point the same way (no enclosed wall section).
    pub fn from_goal_surfaces(
        faces: &[SurfaceMesh],
        top: &SurfaceMesh,
        resolution: f64,
        t_world_wall: Isometry3<f64>,
    ) -> Result<Self> {
        if faces.is_empty() {
            return Err(PlannerError::InvalidInput {
                what: "wall target".into(),
                reason: "no goal faces".into(),
            });
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(PlannerError::InvalidConfig {
                field: "resolution",
                value: resolution.to_string(),
                reason: "must be > 0",
            });
        }
        let faces: Vec<GoalFace> = faces
            .iter()
            .enumerate()
            .map(|(i, m)| GoalFace::from_mesh(m, resolution, i))
            .collect::<Result<_>>()?;
        let opposed = faces
            .iter()
            .any(|a| faces.iter().any(|b| a.normal.dot(&b.normal) < -0.5));
        if !opposed {
            return Err(PlannerError::InvalidInput {
                what: "wall target".into(),
                reason: "no two goal faces face away from each other: the surfaces do not enclose a wall section"
                    .into(),
            });
        }
        Ok(Self {
            faces,
            top: top.clone(),
            t_world_wall,
        })
    }

    /// The straight double-faced wall of §7.3: `length` along the wall frame's x, faces
    /// battered linearly from `base_width` at z = 0 to `top_width` at `height`, centred
    /// on the wall frame's x axis, placed by `t_world_wall`.
    ///
    /// ```
    /// use drystone_planner::wall::WallTarget;
    /// use nalgebra::{Isometry3, Point3};
    /// let t = WallTarget::double_faced(5.0, 3.0, 1.6, 1.0, Isometry3::identity()).unwrap();
    /// assert_eq!(t.faces.len(), 2);
    /// // a point 0.1 m outside the front face at mid height
    /// let d = t.faces[0].signed_distance(&Point3::new(2.5, -0.65 - 0.1, 1.5)).unwrap();
    /// assert!((d - 0.1).abs() < 1e-6, "{d}");
    /// ```
    ///
    /// # Errors
    /// Non-positive or non-finite dimensions, `top_width > base_width`.
    pub fn double_faced(
        length: f64,
        height: f64,
        base_width: f64,
        top_width: f64,
        t_world_wall: Isometry3<f64>,
    ) -> Result<Self> {
        crate::error::check_range(
            &[
                ("length", length),
                ("height", height),
                ("base_width", base_width),
                ("top_width", top_width),
            ],
            |v| v > 0.0,
            "wall dimensions must be finite and > 0",
        )?;
        if top_width > base_width {
            return Err(PlannerError::InvalidConfig {
                field: "top_width",
                value: top_width.to_string(),
                reason: "must not exceed base_width (the faces batter inward)",
            });
        }
        let (b, t) = (base_width / 2.0, top_width / 2.0);
        let p = |x: f64, y: f64, z: f64| t_world_wall * Point3::new(x, y, z);
        // front face y < 0, normal −y; back face y > 0, normal +y (counter-clockwise seen
        // from outside)
        let front = SurfaceMesh::quad(
            p(0.0, -b, 0.0),
            p(length, -b, 0.0),
            p(length, -t, height),
            p(0.0, -t, height),
        )?;
        let back = SurfaceMesh::quad(
            p(length, b, 0.0),
            p(0.0, b, 0.0),
            p(0.0, t, height),
            p(length, t, height),
        )?;
        let top = SurfaceMesh::quad(
            p(0.0, -t, height),
            p(length, -t, height),
            p(length, t, height),
            p(0.0, t, height),
        )?;
        let res = (length.min(height) / 60.0).clamp(0.01, 0.05);
        Self::from_goal_surfaces(&[front, back], &top, res, t_world_wall)
    }

    /// Height of the top goal surface above `(x, y)` (`None` outside its plan extent).
    pub fn top_at(&self, x: f64, y: f64) -> Option<f64> {
        let o = Point3::new(x, y, 1.0e4);
        self.top.ray(&o, &-Vector3::z()).map(|t| o.z - t)
    }

    /// Largest signed distance of `p` outside any goal face (≤ 0: inside all faces that
    /// cover it), and whether some face covers `p`.
    pub fn outside_distance(&self, p: &Point3<f64>) -> (f64, bool) {
        let mut worst = f64::NEG_INFINITY;
        let mut covered = false;
        for f in &self.faces {
            if let Some(d) = f.signed_distance(p) {
                covered = true;
                worst = worst.max(d);
            }
        }
        (worst, covered)
    }
}
