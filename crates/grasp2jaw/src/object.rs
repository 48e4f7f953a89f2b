//! The object to grasp: a closed, outward-oriented triangle mesh in its own
//! frame, with derived quantities (volume centroid, characteristic length) and
//! a uniform surface sampling with normals.

use crate::error::{GraspError, Result, positive};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// Minimum number of surface samples an object must yield.
pub const MIN_OBJECT_POINTS: usize = 20;

/// A validated object model (Model part of the Model/Data split).
#[derive(Debug, Clone)]
pub struct ObjectModel {
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    centroid: Point3<f64>,
    volume: f64,
    char_length: f64,
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    mass: Option<f64>,
}

impl ObjectModel {
    /// Validates a mesh and samples its surface with about one point per
    /// `spacing²` of area (area-weighted, seeded).
    ///
    /// # Errors
    /// [`GraspError::InvalidMesh`] for out-of-range indices, non-finite
    /// vertices, zero-area triangles, an open or non-manifold surface (an edge
    /// not shared by exactly two oppositely oriented triangles), inward
    /// orientation (negative volume), or fewer than [`MIN_OBJECT_POINTS`]
    /// samples; [`GraspError::InvalidParameter`] for a bad `spacing`.
    pub fn new(
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
        spacing: f64,
        seed: u64,
    ) -> Result<Self> {
        positive("spacing", spacing)?;
        if vertices.len() < 4 || triangles.len() < 4 {
            return Err(GraspError::InvalidMesh(format!(
                "need at least 4 vertices and 4 triangles, got {} and {}",
                vertices.len(),
                triangles.len()
            )));
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(GraspError::InvalidMesh(format!("vertex {i} is not finite")));
        }
        let mut edges: HashMap<(u32, u32), (u32, i32)> = HashMap::new();
        let mut areas = Vec::with_capacity(triangles.len());
        let mut vol6 = 0.0;
        let mut cen = Vector3::zeros();
        let scale = vertices
            .iter()
            .map(|v| v.coords.amax())
            .fold(0.0_f64, f64::max)
            .max(1e-12);
        for (t, tri) in triangles.iter().enumerate() {
            if tri.iter().any(|&i| i as usize >= vertices.len()) {
                return Err(GraspError::InvalidMesh(format!(
                    "triangle {t} indexes a vertex out of range ({} vertices)",
                    vertices.len()
                )));
            }
            let [a, b, c] = tri.map(|i| vertices[i as usize]);
            let cr = (b - a).cross(&(c - a));
            let area = 0.5 * cr.norm();
            if area.is_nan() || area <= 1e-14 * scale * scale {
                return Err(GraspError::InvalidMesh(format!(
                    "triangle {t} has zero area"
                )));
            }
            areas.push(area);
            let v6 = a.coords.dot(&b.coords.cross(&c.coords));
            vol6 += v6;
            cen += v6 * (a.coords + b.coords + c.coords) / 4.0;
            for k in 0..3 {
                let (i, j) = (tri[k], tri[(k + 1) % 3]);
                let key = (i.min(j), i.max(j));
                let e = edges.entry(key).or_insert((0, 0));
                e.0 += 1;
                e.1 += if i < j { 1 } else { -1 };
            }
        }
        for (&(i, j), &(n, o)) in &edges {
            if n != 2 {
                return Err(GraspError::InvalidMesh(format!(
                    "edge ({i}, {j}) is used by {n} triangles (mesh has holes or is non-manifold)"
                )));
            } else if o != 0 {
                return Err(GraspError::InvalidMesh(format!(
                    "edge ({i}, {j}) is not traversed in opposite directions (inconsistent orientation)"
                )));
            }
        }
        let volume = vol6 / 6.0;
        if volume.is_nan() || volume <= 0.0 {
            return Err(GraspError::InvalidMesh(format!(
                "enclosed volume {volume} is not positive (faces must point outwards)"
            )));
        }
        let centroid = Point3::from(cen / vol6);
        let char_length = vertices
            .iter()
            .map(|v| (v - centroid).norm())
            .fold(0.0_f64, f64::max);

        // Area-weighted surface sampling.
        let total: f64 = areas.iter().sum();
        let n = (total / (spacing * spacing)).ceil() as usize;
        let mut cdf = Vec::with_capacity(areas.len());
        let mut acc = 0.0;
        for a in &areas {
            acc += a / total;
            cdf.push(acc);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        for _ in 0..n {
            let u: f64 = rng.random();
            let t = cdf.partition_point(|&c| c < u).min(triangles.len() - 1);
            let [a, b, c] = triangles[t].map(|i| vertices[i as usize]);
            let (mut r1, mut r2): (f64, f64) = (rng.random(), rng.random());
            if r1 + r2 > 1.0 {
                r1 = 1.0 - r1;
                r2 = 1.0 - r2;
            }
            points.push(a + (b - a) * r1 + (c - a) * r2);
            normals.push((b - a).cross(&(c - a)).normalize());
        }
        if points.len() < MIN_OBJECT_POINTS {
            return Err(GraspError::InvalidMesh(format!(
                "surface sampling at spacing {spacing} m gives only {} points (< {MIN_OBJECT_POINTS}); object too small for this spacing",
                points.len()
            )));
        }
        Ok(Self {
            vertices,
            triangles,
            centroid,
            volume,
            char_length,
            points,
            normals,
            mass: None,
        })
    }

    /// The same model with a known mass, kg (e.g. from the reconstruction's
    /// volume and the material density). The planner uses it for the
    /// holding check; without it the planner estimates the mass as
    /// `PlannerParams::object_density` × [`Self::volume`]. The centre of
    /// mass is taken to be the volume centroid (uniform density).
    ///
    /// # Errors
    /// [`GraspError::InvalidParameter`] for a non-finite or non-positive mass.
    pub fn with_mass(mut self, mass: f64) -> Result<Self> {
        positive("mass", mass)?;
        self.mass = Some(mass);
        Ok(self)
    }

    /// The mass given with [`Self::with_mass`], kg (`None` if not given).
    pub fn mass(&self) -> Option<f64> {
        self.mass
    }

    /// Mesh vertices (object frame).
    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }
    /// Mesh triangles.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Volume centroid (object frame).
    pub fn centroid(&self) -> Point3<f64> {
        self.centroid
    }
    /// Enclosed volume in m³.
    pub fn volume(&self) -> f64 {
        self.volume
    }
    /// Largest centroid-to-vertex distance: the torque normalization length.
    pub fn char_length(&self) -> f64 {
        self.char_length
    }
    /// Surface samples (object frame).
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }
    /// Outward unit normals of the surface samples.
    pub fn normals(&self) -> &[Vector3<f64>] {
        &self.normals
    }

    /// Whether `p` (object frame) lies inside the closed mesh: its winding number (the sum
    /// of the triangles' signed solid angles seen from `p`, over 4π) exceeds one half.
    /// Points on the surface may go either way.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let mut omega = 0.0;
        for t in &self.triangles {
            let a = self.vertices[t[0] as usize] - p;
            let b = self.vertices[t[1] as usize] - p;
            let c = self.vertices[t[2] as usize] - p;
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            // Van Oosterom and Strackee's formula for the solid angle of a triangle
            let num = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + a.dot(&c) * lb + b.dot(&c) * la;
            omega += 2.0 * num.atan2(den);
        }
        omega > 2.0 * std::f64::consts::PI
    }
}

/// A closed, outward-oriented box mesh centred at the origin (test helper and
/// handy primitive).
pub fn box_mesh(half: Vector3<f64>) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for i in 0..8u32 {
        v.push(Point3::new(
            if i & 1 == 0 { -half.x } else { half.x },
            if i & 2 == 0 { -half.y } else { half.y },
            if i & 4 == 0 { -half.z } else { half.z },
        ));
    }
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (v, f)
}

/// A closed, outward-oriented UV sphere of radius `r` (`n ≥ 3` rings).
pub fn sphere_mesh(r: f64, n: usize) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let n = n.max(3);
    let m = 2 * n;
    let mut v = vec![Point3::new(0.0, 0.0, r)];
    for i in 1..n {
        let th = std::f64::consts::PI * i as f64 / n as f64;
        for j in 0..m {
            let ph = std::f64::consts::TAU * j as f64 / m as f64;
            v.push(Point3::new(
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                r * th.cos(),
            ));
        }
    }
    v.push(Point3::new(0.0, 0.0, -r));
    let bottom = (v.len() - 1) as u32;
    let idx = |i: usize, j: usize| (1 + (i - 1) * m + (j % m)) as u32;
    let mut f = Vec::new();
    for j in 0..m {
        f.push([0, idx(1, j), idx(1, j + 1)]);
    }
    for i in 1..n - 1 {
        for j in 0..m {
            f.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            f.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    for j in 0..m {
        f.push([bottom, idx(n - 1, j + 1), idx(n - 1, j)]);
    }
    (v, f)
}

#[cfg(test)]
mod tests {

    #[test]
    fn contains_tells_inside_from_outside() {
        let (v, f) = box_mesh(Vector3::new(0.5, 0.3, 0.2));
        let o = ObjectModel::new(v, f, 0.05, 1).unwrap();
        assert!(o.contains(&Point3::origin()));
        assert!(o.contains(&Point3::new(0.49, -0.29, 0.19)));
        assert!(!o.contains(&Point3::new(0.51, 0.0, 0.0)));
        assert!(!o.contains(&Point3::new(0.0, 0.0, -0.21)));
        assert!(!o.contains(&Point3::new(3.0, 2.0, 1.0)));
    }
    use super::*;

    #[test]
    fn box_and_sphere_validate() {
        let (v, f) = box_mesh(Vector3::new(0.5, 0.3, 0.2));
        let o = ObjectModel::new(v, f, 0.05, 1).unwrap();
        assert!((o.volume() - 0.24).abs() < 1e-12);
        assert!(o.centroid().coords.norm() < 1e-12);
        let (v, f) = sphere_mesh(0.5, 12);
        let o = ObjectModel::new(v, f, 0.05, 1).unwrap();
        assert!((o.volume() - 4.0 / 3.0 * std::f64::consts::PI * 0.125).abs() < 0.02);
        // Normals point outwards.
        for (p, n) in o.points().iter().zip(o.normals()) {
            assert!(p.coords.dot(n) > 0.0);
        }
    }

    #[test]
    fn holes_flips_and_tiny_objects_are_errors() {
        let (v, mut f) = box_mesh(Vector3::new(0.5, 0.3, 0.2));
        f.pop();
        let e = ObjectModel::new(v.clone(), f, 0.05, 1).unwrap_err();
        assert!(e.to_string().contains("holes"), "{e}");
        let (_, f) = box_mesh(Vector3::new(0.5, 0.3, 0.2));
        let flipped: Vec<_> = f.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(ObjectModel::new(v.clone(), flipped, 0.05, 1).is_err());
        assert!(ObjectModel::new(v.clone(), f.clone(), 10.0, 1).is_err());
        let mut bad = v;
        bad[3].x = f64::NAN;
        assert!(ObjectModel::new(bad, f, 0.05, 1).is_err());
    }
}
