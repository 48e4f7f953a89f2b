//! Stone meshes: cleaning, watertightness, mass properties and the principal-axis frame.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{PlannerError, Result};

/// A triangle mesh: vertices and counter-clockwise (outward) triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct StoneMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// Mass properties of a solid of uniform density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Enclosed volume (m³).
    pub volume: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the mesh frame (m).
    pub com: Point3<f64>,
    /// Inertia tensor about the centre of mass, mesh-frame axes (kg m²).
    pub inertia_com: Matrix3<f64>,
}

impl StoneMesh {
    /// Builds a mesh, checking indices and coordinates.
    ///
    /// # Errors
    /// [`PlannerError::InvalidMesh`] for an empty mesh, an out-of-range index or a non-finite
    /// coordinate.
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let bad = |reason: String| PlannerError::InvalidMesh {
            what: "stone mesh".into(),
            reason,
        };
        if vertices.is_empty() || triangles.is_empty() {
            return Err(bad(format!(
                "{} vertices and {} triangles",
                vertices.len(),
                triangles.len()
            )));
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(bad(format!("vertex {i} is not finite")));
        }
        let n = vertices.len() as u32;
        if let Some(t) = triangles.iter().position(|t| t.iter().any(|&i| i >= n)) {
            return Err(bad(format!(
                "triangle {t} has an index >= vertex count {n}"
            )));
        }
        Ok(Self {
            vertices,
            triangles,
        })
    }

    /// An axis-aligned box centred at the origin with the given full extents.
    pub fn cuboid(extents: Vector3<f64>) -> Self {
        let h = extents / 2.0;
        let vertices = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -h.x } else { h.x },
                    if i & 2 == 0 { -h.y } else { h.y },
                    if i & 4 == 0 { -h.z } else { h.z },
                )
            })
            .collect();
        let triangles = vec![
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
        Self {
            vertices,
            triangles,
        }
    }

    /// The three corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [Point3<f64>; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Twice-area normal (not normalised) of triangle `t`.
    pub fn area_normal(&self, t: usize) -> Vector3<f64> {
        let [a, b, c] = self.corners(t);
        (b - a).cross(&(c - a))
    }

    /// Area-weighted vertex normals: the sum of the [`StoneMesh::area_normal`]s of the
    /// triangles at each vertex, normalised; `fallback` where that sum vanishes (a vertex no
    /// triangle uses, or whose triangles cancel).
    pub fn vertex_normals(&self, fallback: Vector3<f64>) -> Vec<Vector3<f64>> {
        let mut normals = vec![Vector3::zeros(); self.vertices.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let n = self.area_normal(t);
            for &i in tri {
                normals[i as usize] += n;
            }
        }
        for n in &mut normals {
            *n = n.try_normalize(1e-15).unwrap_or(fallback);
        }
        normals
    }

    /// Number of undirected edges not shared by exactly two triangles.
    pub fn open_edge_count(&self) -> usize {
        let mut count: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        count.values().filter(|&&c| c != 2).count()
    }

    /// Cleans a reconstructed mesh: merges vertices closer than `merge_tol`, drops
    /// degenerate triangles (repeated index or area below `merge_tol²`), keeps only the
    /// largest edge-connected component, drops unreferenced vertices and orients the
    /// triangles outward (positive enclosed volume).
    ///
    /// # Errors
    /// [`PlannerError::InvalidMesh`] if nothing is left.
    pub fn cleaned(&self, merge_tol: f64) -> Result<Self> {
        let tol = merge_tol.max(1e-12);
        // 1. merge vertices on a grid of cell size tol (neighbouring cells checked).
        let key = |p: &Point3<f64>| {
            (
                (p.x / tol).floor() as i64,
                (p.y / tol).floor() as i64,
                (p.z / tol).floor() as i64,
            )
        };
        let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
        let mut remap = vec![0u32; self.vertices.len()];
        let mut verts: Vec<Point3<f64>> = Vec::new();
        for (i, p) in self.vertices.iter().enumerate() {
            let k = key(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                            for &j in list {
                                if (verts[j as usize] - p).norm() <= tol {
                                    found = Some(j);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            let j = found.unwrap_or_else(|| {
                verts.push(*p);
                let j = (verts.len() - 1) as u32;
                grid.entry(k).or_default().push(j);
                j
            });
            remap[i] = j;
        }
        // 2. drop degenerate triangles and duplicates.
        let mut seen = std::collections::HashSet::new();
        let mut tris: Vec<[u32; 3]> = Vec::new();
        for t in &self.triangles {
            let r = [
                remap[t[0] as usize],
                remap[t[1] as usize],
                remap[t[2] as usize],
            ];
            if r[0] == r[1] || r[1] == r[2] || r[0] == r[2] {
                continue;
            }
            let a = verts[r[0] as usize];
            let n = (verts[r[1] as usize] - a).cross(&(verts[r[2] as usize] - a));
            if n.norm() * 0.5 <= tol * tol {
                continue;
            }
            let mut s = r;
            s.sort_unstable();
            if seen.insert(s) {
                tris.push(r);
            }
        }
        if tris.is_empty() {
            return Err(PlannerError::InvalidMesh {
                what: "stone mesh".into(),
                reason: "no non-degenerate triangle left after cleaning".into(),
            });
        }
        // 3. largest edge-connected component (union-find over triangles).
        let mut parent: Vec<usize> = (0..tris.len()).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let mut edge_owner: HashMap<(u32, u32), usize> = HashMap::new();
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = (a.min(b), a.max(b));
                if let Some(&o) = edge_owner.get(&e) {
                    let (ra, rb) = (find(&mut parent, o), find(&mut parent, ti));
                    parent[ra] = rb;
                } else {
                    edge_owner.insert(e, ti);
                }
            }
        }
        let mut sizes: HashMap<usize, usize> = HashMap::new();
        for i in 0..tris.len() {
            *sizes.entry(find(&mut parent, i)).or_default() += 1;
        }
        let biggest = sizes
            .iter()
            .max_by_key(|(r, s)| (**s, std::cmp::Reverse(**r)))
            .map(|(r, _)| *r)
            .unwrap_or(0);
        let kept: Vec<[u32; 3]> = (0..tris.len())
            .filter(|&i| find(&mut parent, i) == biggest)
            .map(|i| tris[i])
            .collect();
        // 4. compact vertices.
        let mut new_index = vec![u32::MAX; verts.len()];
        let mut out_v = Vec::new();
        let mut out_t = Vec::with_capacity(kept.len());
        for t in kept {
            let mut nt = [0u32; 3];
            for k in 0..3 {
                let v = t[k] as usize;
                if new_index[v] == u32::MAX {
                    new_index[v] = out_v.len() as u32;
                    out_v.push(verts[v]);
                }
                nt[k] = new_index[v];
            }
            out_t.push(nt);
        }
        let mut mesh = Self {
            vertices: out_v,
            triangles: out_t,
        };
        // 5. outward orientation.
        if mesh.signed_volume() < 0.0 {
            for t in &mut mesh.triangles {
                t.swap(1, 2);
            }
        }
        Ok(mesh)
    }

    /// Signed enclosed volume (positive for outward triangles of a closed mesh).
    pub fn signed_volume(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    /// Mass properties of the enclosed solid with uniform `density` (kg/m³), by the
    /// divergence theorem over the triangles (exact for closed polyhedra).
    ///
    /// # Errors
    /// [`PlannerError::NotWatertight`] for an open mesh, [`PlannerError::InvalidMesh`] for
    /// a (near) zero or negative volume, [`PlannerError::InvalidInput`] for a bad density.
    pub fn mass_properties(&self, density: f64) -> Result<MassProperties> {
        if !(density.is_finite() && density > 0.0) {
            return Err(PlannerError::InvalidInput {
                what: "density".into(),
                reason: format!("{density} is not a positive finite number"),
            });
        }
        let open = self.open_edge_count();
        if open > 0 {
            return Err(PlannerError::NotWatertight {
                what: "stone mesh".into(),
                open_edges: open,
            });
        }
        // Integrals of 1, x, y, z, x², y², z², xy, yz, zx over the volume.
        let mut s = [0.0f64; 10];
        let sub = |w0: f64, w1: f64, w2: f64| {
            let t0 = w0 + w1;
            let f1 = t0 + w2;
            let t1 = w0 * w0;
            let t2 = t1 + w1 * t0;
            let f2 = t2 + w2 * f1;
            let f3 = w0 * t1 + w1 * t2 + w2 * f2;
            let g0 = f2 + w0 * (f1 + w0);
            let g1 = f2 + w1 * (f1 + w1);
            let g2 = f2 + w2 * (f1 + w2);
            (f1, f2, f3, g0, g1, g2)
        };
        for t in 0..self.triangles.len() {
            let [p0, p1, p2] = self.corners(t);
            let d = (p1 - p0).cross(&(p2 - p0));
            let (f1x, f2x, f3x, g0x, g1x, g2x) = sub(p0.x, p1.x, p2.x);
            let (_f1y, f2y, f3y, g0y, g1y, g2y) = sub(p0.y, p1.y, p2.y);
            let (_f1z, f2z, f3z, g0z, g1z, g2z) = sub(p0.z, p1.z, p2.z);
            s[0] += d.x * f1x;
            s[1] += d.x * f2x;
            s[2] += d.y * f2y;
            s[3] += d.z * f2z;
            s[4] += d.x * f3x;
            s[5] += d.y * f3y;
            s[6] += d.z * f3z;
            s[7] += d.x * (p0.y * g0x + p1.y * g1x + p2.y * g2x);
            s[8] += d.y * (p0.z * g0y + p1.z * g1y + p2.z * g2y);
            s[9] += d.z * (p0.x * g0z + p1.x * g1z + p2.x * g2z);
        }
        s[0] /= 6.0;
        for v in &mut s[1..4] {
            *v /= 24.0;
        }
        for v in &mut s[4..7] {
            *v /= 60.0;
        }
        for v in &mut s[7..10] {
            *v /= 120.0;
        }
        let volume = s[0];
        let scale = self
            .vertices
            .iter()
            .map(|p| p.coords.norm())
            .fold(0.0, f64::max)
            .max(1e-9);
        if volume <= 1e-12 * scale.powi(3) {
            return Err(PlannerError::InvalidMesh {
                what: "stone mesh".into(),
                reason: format!("enclosed volume {volume:e} m³ is not positive"),
            });
        }
        let com = Point3::new(s[1] / volume, s[2] / volume, s[3] / volume);
        let (cx, cy, cz) = (com.x, com.y, com.z);
        let ixx = s[5] + s[6] - volume * (cy * cy + cz * cz);
        let iyy = s[4] + s[6] - volume * (cz * cz + cx * cx);
        let izz = s[4] + s[5] - volume * (cx * cx + cy * cy);
        let ixy = -(s[7] - volume * cx * cy);
        let iyz = -(s[8] - volume * cy * cz);
        let izx = -(s[9] - volume * cz * cx);
        let inertia = Matrix3::new(ixx, ixy, izx, ixy, iyy, iyz, izx, iyz, izz) * density;
        Ok(MassProperties {
            volume,
            mass: volume * density,
            com,
            inertia_com: inertia,
        })
    }

    /// Applies a rigid transform to every vertex.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(|p| t * p).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Axis-aligned bounding box (min, max).
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }
}

/// Pose of the principal-axis frame in the mesh frame: origin at the centre of mass, axes
/// the eigenvectors of the inertia tensor ordered from smallest to largest moment (so x is
/// the longest direction of the stone), right-handed.
pub fn principal_frame(props: &MassProperties) -> Isometry3<f64> {
    let eig = props.inertia_com.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let x = eig.eigenvectors.column(idx[0]).into_owned();
    let y = eig.eigenvectors.column(idx[1]).into_owned();
    let z = x.cross(&y);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(props.com.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Full extents of the mesh along the axes of `t_mesh_frame` (e.g. the principal frame).
pub fn extents_in_frame(mesh: &StoneMesh, t_mesh_frame: &Isometry3<f64>) -> Vector3<f64> {
    let inv = t_mesh_frame.inverse();
    let m = mesh.transformed(&inv);
    let (lo, hi) = m.aabb();
    hi - lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn box_mass_properties_match_analytic() {
        let e = Vector3::new(0.4, 0.3, 0.2);
        let t = Isometry3::new(Vector3::new(1.0, 2.0, -0.5), Vector3::zeros());
        let m = StoneMesh::cuboid(e).transformed(&t);
        let p = m.mass_properties(2700.0).unwrap();
        let vol = e.x * e.y * e.z;
        assert_relative_eq!(p.volume, vol, epsilon = 1e-12);
        assert_relative_eq!(p.mass, vol * 2700.0, epsilon = 1e-9);
        assert_relative_eq!(p.com, Point3::new(1.0, 2.0, -0.5), epsilon = 1e-12);
        let m_ = p.mass;
        let ixx = m_ * (e.y * e.y + e.z * e.z) / 12.0;
        let iyy = m_ * (e.x * e.x + e.z * e.z) / 12.0;
        let izz = m_ * (e.x * e.x + e.y * e.y) / 12.0;
        assert_relative_eq!(
            p.inertia_com,
            Matrix3::from_diagonal(&Vector3::new(ixx, iyy, izz)),
            epsilon = 1e-9
        );
    }

    #[test]
    fn rotated_box_principal_frame_recovers_axes() {
        let e = Vector3::new(0.5, 0.3, 0.1);
        let t = Isometry3::new(Vector3::new(0.2, 0.0, 0.1), Vector3::new(0.4, -0.3, 0.7));
        let m = StoneMesh::cuboid(e).transformed(&t);
        let p = m.mass_properties(1000.0).unwrap();
        let f = principal_frame(&p);
        let ext = extents_in_frame(&m, &f);
        assert_relative_eq!(ext, e, epsilon = 1e-9);
    }

    #[test]
    fn cleaning_merges_drops_and_orients() {
        let c = StoneMesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        // flip orientation, duplicate every vertex per triangle, add a stray triangle
        let mut v = Vec::new();
        let mut t = Vec::new();
        for tri in &c.triangles {
            let base = v.len() as u32;
            for &i in tri {
                v.push(c.vertices[i as usize] + Vector3::new(1e-9, 0.0, 0.0));
            }
            t.push([base, base + 2, base + 1]);
        }
        let base = v.len() as u32;
        v.extend([
            Point3::new(5.0, 5.0, 5.0),
            Point3::new(6.0, 5.0, 5.0),
            Point3::new(5.0, 6.0, 5.0),
        ]);
        t.push([base, base + 1, base + 2]);
        t.push([0, 0, 1]);
        let dirty = StoneMesh::new(v, t).unwrap();
        assert!(dirty.open_edge_count() > 0);
        let clean = dirty.cleaned(1e-6).unwrap();
        assert_eq!(clean.vertices.len(), 8);
        assert_eq!(clean.triangles.len(), 12);
        assert_eq!(clean.open_edge_count(), 0);
        assert!(clean.signed_volume() > 0.99);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(StoneMesh::new(vec![], vec![]).is_err());
        assert!(StoneMesh::new(vec![Point3::origin(); 3], vec![[0, 1, 5]]).is_err());
        assert!(StoneMesh::new(vec![Point3::new(f64::NAN, 0.0, 0.0); 3], vec![[0, 1, 2]]).is_err());
        let mut open = StoneMesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        open.triangles.pop();
        assert!(matches!(
            open.mass_properties(1.0),
            Err(PlannerError::NotWatertight { .. })
        ));
        assert!(
            StoneMesh::cuboid(Vector3::new(1.0, 1.0, 1.0))
                .mass_properties(f64::NAN)
                .is_err()
        );
    }
}

/// Test helpers shared by the crate's unit tests.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;

    /// Subdivided octahedron projected on the unit sphere.
    pub(crate) fn sphere(levels: usize) -> StoneMesh {
        let mut v = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
        ];
        let mut t: Vec<[u32; 3]> = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        for _ in 0..levels {
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut nt = Vec::new();
            let mut m = |a: u32, b: u32, v: &mut Vec<Point3<f64>>| {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let p = Point3::from((v[a as usize].coords + v[b as usize].coords) / 2.0);
                    v.push(p);
                    (v.len() - 1) as u32
                })
            };
            for [a, b, c] in t {
                let ab = m(a, b, &mut v);
                let bc = m(b, c, &mut v);
                let ca = m(c, a, &mut v);
                nt.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            t = nt;
        }
        for p in &mut v {
            *p = Point3::from(p.coords.normalize());
        }
        StoneMesh {
            vertices: v,
            triangles: t,
        }
    }
}
