//! Closed triangle meshes: exact mass properties, topology checks, PLY/OBJ input and output.
//!
//! Mass properties use the divergence theorem: the closed surface is split into the signed
//! tetrahedra (origin, a, b, c) of its triangles, whose volumes, first and second moments
//! have closed forms. The result is exact for the polyhedron (up to round-off), whatever its
//! convexity.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

use crate::error::{Result, SimError};

/// A triangle mesh: vertices and counter-clockwise (seen from outside) index triples.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertex positions in the mesh frame, metres.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices, oriented so that normals point outwards.
    pub triangles: Vec<[u32; 3]>,
}

/// Mass properties of a homogeneous solid bounded by a closed mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Enclosed volume, m³.
    pub volume: f64,
    /// Mass, kg (= density × volume).
    pub mass: f64,
    /// Density used, kg/m³.
    pub density: f64,
    /// Centre of mass in the mesh frame, m.
    pub com: Point3<f64>,
    /// Inertia tensor about the centre of mass, axes of the mesh frame, kg·m².
    pub inertia_com: Matrix3<f64>,
}

impl MassProperties {
    /// Principal moments of inertia (ascending) and the matching principal axes (columns).
    pub fn principal(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let eig = SymmetricEigen::new(self.inertia_com);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let vals = Vector3::new(
            eig.eigenvalues[idx[0]],
            eig.eigenvalues[idx[1]],
            eig.eigenvalues[idx[2]],
        );
        let mut axes = Matrix3::zeros();
        for (k, &i) in idx.iter().enumerate() {
            axes.set_column(k, &eig.eigenvectors.column(i));
        }
        // right-handed frame
        if axes.determinant() < 0.0 {
            let c = -axes.column(2);
            axes.set_column(2, &c);
        }
        (vals, axes)
    }
}

/// Result of [`Mesh::topology`]: the facts needed to call a mesh a closed, oriented 2-manifold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topology {
    /// Number of undirected edges.
    pub edges: usize,
    /// Undirected edges used by exactly one triangle (holes).
    pub boundary_edges: usize,
    /// Undirected edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Directed edges used twice in the same direction (inconsistent orientation).
    pub flipped_edges: usize,
    /// Triangles with a repeated vertex index.
    pub degenerate_triangles: usize,
    /// Euler characteristic V − E + F (2 for a sphere-like surface).
    pub euler: i64,
}

impl Topology {
    /// Closed, edge-manifold, consistently oriented and without degenerate triangles.
    pub fn is_closed_oriented_manifold(&self) -> bool {
        self.boundary_edges == 0
            && self.non_manifold_edges == 0
            && self.flipped_edges == 0
            && self.degenerate_triangles == 0
    }
}

impl Mesh {
    /// Builds a mesh after checking that indices are in range and coordinates finite.
    pub fn new(vertices: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let m = Mesh {
            vertices,
            triangles,
        };
        m.validate_basic("Mesh::new")?;
        Ok(m)
    }

    fn validate_basic(&self, context: &str) -> Result<()> {
        if self.vertices.is_empty() || self.triangles.is_empty() {
            return Err(SimError::mesh(
                context,
                "mesh has no vertices or no triangles",
            ));
        }
        if let Some(i) = self
            .vertices
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(SimError::mesh(context, format!("vertex {i} is not finite")));
        }
        let n = self.vertices.len() as u32;
        if let Some(t) = self
            .triangles
            .iter()
            .position(|t| t.iter().any(|&i| i >= n))
        {
            return Err(SimError::mesh(
                context,
                format!("triangle {t} indexes a vertex >= {n}"),
            ));
        }
        Ok(())
    }

    /// Edge/orientation statistics of the surface.
    pub fn topology(&self) -> Topology {
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        let mut degenerate = 0;
        for t in &self.triangles {
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                degenerate += 1;
                continue;
            }
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        let mut undirected: HashMap<(u32, u32), u32> = HashMap::new();
        let mut flipped = 0;
        for (&(a, b), &c) in &directed {
            if c > 1 {
                flipped += 1;
            }
            *undirected.entry((a.min(b), a.max(b))).or_insert(0) += c;
        }
        let boundary = undirected.values().filter(|&&c| c == 1).count();
        let non_manifold = undirected.values().filter(|&&c| c > 2).count();
        let used: std::collections::HashSet<u32> = self
            .triangles
            .iter()
            .flat_map(|t| t.iter().copied())
            .collect();
        Topology {
            edges: undirected.len(),
            boundary_edges: boundary,
            non_manifold_edges: non_manifold,
            flipped_edges: flipped,
            degenerate_triangles: degenerate,
            euler: used.len() as i64 - undirected.len() as i64 + self.triangles.len() as i64,
        }
    }

    /// Signed enclosed volume (positive for an outward-oriented closed mesh).
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.tri(t);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    fn tri(&self, t: &[u32; 3]) -> [Vector3<f64>; 3] {
        [
            self.vertices[t[0] as usize].coords,
            self.vertices[t[1] as usize].coords,
            self.vertices[t[2] as usize].coords,
        ]
    }

    // Not yet replaced by drystone-planner's copy (now a dependency): the committed fixtures
    // were made with this routine and the regeneration test compares against them; switching
    // needs that test re-run with the other implementation first.

    /// Exact mass properties of the homogeneous solid bounded by this mesh.
    ///
    /// Errors if the density is not positive and finite, the mesh is not a closed oriented
    /// manifold, or its volume is not positive (inverted or flat mesh).
    pub fn mass_properties(&self, density: f64) -> Result<MassProperties> {
        let ctx = "Mesh::mass_properties";
        if !(density.is_finite() && density > 0.0) {
            return Err(SimError::param(
                "density",
                format!("must be > 0, got {density}"),
            ));
        }
        self.validate_basic(ctx)?;
        let topo = self.topology();
        if !topo.is_closed_oriented_manifold() {
            return Err(SimError::mesh(
                ctx,
                format!("not a closed oriented manifold: {topo:?}"),
            ));
        }
        // Shift to the vertex mean first for numerical accuracy.
        let shift = self
            .vertices
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords)
            / self.vertices.len() as f64;
        let mut vol = 0.0;
        let mut first = Vector3::zeros();
        let mut second = Matrix3::zeros(); // ∫ x xᵀ dV about `shift`
        for t in &self.triangles {
            let [a, b, c] = self.tri(t).map(|v| v - shift);
            let v = a.dot(&b.cross(&c)) / 6.0;
            let s = a + b + c;
            vol += v;
            first += s * (v / 4.0);
            second +=
                (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
                    * (v / 20.0);
        }
        let scale = self
            .vertices
            .iter()
            .map(|p| (p.coords - shift).norm())
            .fold(0.0, f64::max);
        if vol.is_nan() || vol <= 1e-12 * scale.powi(3) {
            return Err(SimError::mesh(
                ctx,
                format!("enclosed volume {vol:e} is not positive (inverted or flat mesh)"),
            ));
        }
        let c = first / vol;
        let cov = (second - c * c.transpose() * vol) * density;
        let inertia = Matrix3::identity() * cov.trace() - cov;
        Ok(MassProperties {
            volume: vol,
            mass: vol * density,
            density,
            com: Point3::from(c + shift),
            inertia_com: (inertia + inertia.transpose()) * 0.5,
        })
    }

    /// Applies `f` to every vertex.
    pub fn map_vertices(&mut self, f: impl Fn(&Point3<f64>) -> Point3<f64>) {
        for v in &mut self.vertices {
            *v = f(v);
        }
    }

    /// Taubin smoothing (λ|μ, Taubin 1995): `iterations` pairs of umbrella-operator steps
    /// over the mesh's edge graph, the first pulling each vertex `lambda` of the way to
    /// the mean of its neighbours, the second pushing it back by `mu` (< −`lambda`), which
    /// smooths the stair steps of a marching-cubes/tetrahedra surface without the
    /// shrinkage of plain Laplacian smoothing. Topology and orientation are unchanged, so
    /// a closed mesh stays closed. Vertices in no triangle do not move.
    pub fn taubin_smoothed(&self, iterations: usize, lambda: f64, mu: f64) -> Mesh {
        let n = self.vertices.len();
        let mut nb: Vec<Vec<u32>> = vec![Vec::new(); n];
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if (a as usize) < n && (b as usize) < n {
                    nb[a as usize].push(b);
                    nb[b as usize].push(a);
                }
            }
        }
        for l in &mut nb {
            l.sort_unstable();
            l.dedup();
        }
        let mut v = self.vertices.clone();
        let step = |v: &[Point3<f64>], f: f64| -> Vec<Point3<f64>> {
            v.iter()
                .zip(&nb)
                .map(|(p, l)| {
                    if l.is_empty() {
                        return *p;
                    }
                    let m = l
                        .iter()
                        .fold(nalgebra::Vector3::zeros(), |a, &j| a + v[j as usize].coords)
                        / l.len() as f64;
                    p + (m - p.coords) * f
                })
                .collect()
        };
        for _ in 0..iterations {
            v = step(&v, lambda);
            v = step(&v, mu);
        }
        Mesh {
            vertices: v,
            triangles: self.triangles.clone(),
        }
    }

    /// Rounds every coordinate to `f32`, as stored in a PLY file.
    pub fn round_to_f32(&mut self) {
        self.map_vertices(|p| p.map(|c| c as f32 as f64));
    }

    /// Full extents of the vertices along the columns of `axes` (an orthonormal frame).
    pub fn extents_along(&self, axes: &Matrix3<f64>) -> Vector3<f64> {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in &self.vertices {
            let q = axes.transpose() * p.coords;
            lo = lo.inf(&q);
            hi = hi.sup(&q);
        }
        hi - lo
    }

    /// The convex hull of a point set as a closed, outward mesh (parry's quickhull).
    ///
    /// # Errors
    /// Fewer than 4 points, non-finite or coplanar points.
    pub fn convex_hull(points: &[Point3<f64>]) -> Result<Mesh> {
        if points.len() < 4
            || points
                .iter()
                .any(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(SimError::mesh(
                "Mesh::convex_hull",
                format!("{} points, need >= 4 finite", points.len()),
            ));
        }
        let pts: Vec<_> = points.iter().map(crate::convert::p2g).collect();
        let (hv, hi) = parry3d_f64::transformation::try_convex_hull(&pts)
            .map_err(|e| SimError::mesh("Mesh::convex_hull", format!("{e:?}")))?;
        Mesh::new(hv.into_iter().map(crate::convert::g2p).collect(), hi)
    }

    /// Volume of the convex hull of the vertices (parry's quickhull).
    pub fn convex_hull_volume(&self) -> Result<f64> {
        let pts: Vec<_> = self.vertices.iter().map(crate::convert::p2g).collect();
        let (hv, hi) = parry3d_f64::transformation::try_convex_hull(&pts)
            .map_err(|e| SimError::mesh("Mesh::convex_hull_volume", format!("{e:?}")))?;
        let hull = Mesh {
            vertices: hv.into_iter().map(crate::convert::g2p).collect(),
            triangles: hi,
        };
        Ok(hull.signed_volume().abs())
    }

    /// Encodes the mesh as binary little-endian PLY (vertex: float x,y,z; face: list uchar int).
    pub fn to_ply_bytes(&self, comment: &str) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(200 + self.vertices.len() * 12 + self.triangles.len() * 13);
        let comment = comment.replace(['\n', '\r'], " ");
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\n\
             property float x\nproperty float y\nproperty float z\nelement face {}\n\
             property list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.triangles.len()
        );
        out.extend_from_slice(header.as_bytes());
        for p in &self.vertices {
            for c in p.iter() {
                out.extend_from_slice(&(*c as f32).to_le_bytes());
            }
        }
        for t in &self.triangles {
            out.push(3);
            for &i in t {
                out.extend_from_slice(&(i as i32).to_le_bytes());
            }
        }
        out
    }

    /// Writes the mesh as binary little-endian PLY.
    pub fn write_ply(&self, path: &Path, comment: &str) -> Result<()> {
        std::fs::write(path, self.to_ply_bytes(comment)).map_err(|e| SimError::io(path, e))
    }

    /// Reads a binary little-endian PLY with float/double x,y,z vertices and triangle faces
    /// (`list uchar int|uint vertex_indices`). Other vertex properties are skipped.
    pub fn from_ply_bytes(bytes: &[u8], context: &str) -> Result<Self> {
        let bad = |r: String| SimError::MalformedPly {
            context: context.to_string(),
            reason: r,
        };
        let end = b"end_header\n";
        let hend = bytes
            .windows(end.len())
            .position(|w| w == end)
            .ok_or_else(|| bad("no `end_header` line".into()))?
            + end.len();
        let header =
            std::str::from_utf8(&bytes[..hend]).map_err(|_| bad("header not UTF-8".into()))?;
        let mut lines = header.lines();
        if lines.next() != Some("ply") {
            return Err(bad("missing `ply` magic".into()));
        }
        let mut nv = None;
        let mut nf = None;
        let mut vprops: Vec<(String, usize)> = Vec::new(); // (name, byte size)
        let mut cur = "";
        let mut face_ok = false;
        for l in lines {
            let w: Vec<&str> = l.split_whitespace().collect();
            match w.as_slice() {
                ["format", f, _] if *f != "binary_little_endian" => {
                    return Err(bad(format!("unsupported format `{f}`")));
                }
                ["element", "vertex", n] => {
                    cur = "vertex";
                    nv = Some(
                        n.parse::<usize>()
                            .map_err(|_| bad(format!("bad count `{n}`")))?,
                    );
                }
                ["element", "face", n] => {
                    cur = "face";
                    nf = Some(
                        n.parse::<usize>()
                            .map_err(|_| bad(format!("bad count `{n}`")))?,
                    );
                }
                ["element", e, _] => return Err(bad(format!("unsupported element `{e}`"))),
                ["property", "list", cnt, idx, _] if cur == "face" => {
                    if *cnt != "uchar" && *cnt != "uint8" {
                        return Err(bad(format!("face list count type `{cnt}` unsupported")));
                    }
                    if !matches!(*idx, "int" | "uint" | "int32" | "uint32") {
                        return Err(bad(format!("face index type `{idx}` unsupported")));
                    }
                    face_ok = true;
                }
                ["property", ty, name] if cur == "vertex" => {
                    let size = match *ty {
                        "float" | "float32" | "int" | "uint" | "int32" | "uint32" => 4,
                        "double" | "float64" => 8,
                        "uchar" | "char" | "uint8" | "int8" => 1,
                        "short" | "ushort" | "int16" | "uint16" => 2,
                        _ => return Err(bad(format!("vertex property type `{ty}` unsupported"))),
                    };
                    if matches!(*name, "x" | "y" | "z") && !matches!(size, 4 | 8) {
                        return Err(bad(format!("coordinate `{name}` must be float or double")));
                    }
                    if matches!(*name, "x" | "y" | "z")
                        && matches!(*ty, "int" | "uint" | "int32" | "uint32")
                    {
                        return Err(bad(format!("coordinate `{name}` must be float or double")));
                    }
                    vprops.push((name.to_string(), size));
                }
                _ => {}
            }
        }
        let nv = nv.ok_or_else(|| bad("no vertex element".into()))?;
        let nf = nf.ok_or_else(|| bad("no face element".into()))?;
        if !face_ok {
            return Err(bad("no face vertex_indices list".into()));
        }
        let pos = |n: &str| vprops.iter().position(|(p, _)| p == n);
        let (ix, iy, iz) = match (pos("x"), pos("y"), pos("z")) {
            (Some(a), Some(b), Some(c)) => (a, b, c),
            _ => return Err(bad("vertex lacks x, y or z".into())),
        };
        let stride: usize = vprops.iter().map(|p| p.1).sum();
        let offs: Vec<usize> = vprops
            .iter()
            .scan(0, |o, p| {
                let r = *o;
                *o += p.1;
                Some(r)
            })
            .collect();
        let body = &bytes[hend..];
        if body.len() < nv.saturating_mul(stride) {
            return Err(bad(format!("file ends inside the {nv} vertices")));
        }
        let read = |rec: &[u8], k: usize| -> f64 {
            let o = offs[k];
            if vprops[k].1 == 8 {
                let mut b = [0u8; 8];
                b.copy_from_slice(&rec[o..o + 8]);
                f64::from_le_bytes(b)
            } else {
                let mut b = [0u8; 4];
                b.copy_from_slice(&rec[o..o + 4]);
                f32::from_le_bytes(b) as f64
            }
        };
        let mut vertices = Vec::with_capacity(nv);
        for i in 0..nv {
            let rec = &body[i * stride..(i + 1) * stride];
            vertices.push(Point3::new(read(rec, ix), read(rec, iy), read(rec, iz)));
        }
        let mut at = nv * stride;
        let mut triangles = Vec::with_capacity(nf);
        for f in 0..nf {
            let n = *body
                .get(at)
                .ok_or_else(|| bad(format!("file ends at face {f} of {nf}")))?
                as usize;
            if n < 3 {
                return Err(bad(format!("face {f} has {n} < 3 vertices")));
            }
            let need = 1 + 4 * n;
            let rec = body
                .get(at..at + need)
                .ok_or_else(|| bad(format!("file ends inside face {f}")))?;
            let idx: Vec<u32> = (0..n)
                .map(|k| {
                    let mut b = [0u8; 4];
                    b.copy_from_slice(&rec[1 + 4 * k..5 + 4 * k]);
                    u32::from_le_bytes(b)
                })
                .collect();
            for k in 1..n - 1 {
                triangles.push([idx[0], idx[k], idx[k + 1]]);
            }
            at += need;
        }
        let m = Mesh {
            vertices,
            triangles,
        };
        m.validate_basic(context)?;
        Ok(m)
    }

    /// Reads a binary little-endian PLY file (see [`Mesh::from_ply_bytes`]).
    pub fn read_ply(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| SimError::io(path, e))?;
        Self::from_ply_bytes(&bytes, &path.display().to_string())
    }

    /// Writes Wavefront OBJ text of several named meshes (1-based indices, one `o` per mesh).
    pub fn write_obj<W: Write>(out: &mut W, parts: &[(&str, &Mesh)]) -> std::io::Result<()> {
        let mut base = 1usize;
        for (name, m) in parts {
            writeln!(out, "o {name}")?;
            for p in &m.vertices {
                writeln!(out, "v {:.6} {:.6} {:.6}", p.x, p.y, p.z)?;
            }
            for t in &m.triangles {
                writeln!(
                    out,
                    "f {} {} {}",
                    t[0] as usize + base,
                    t[1] as usize + base,
                    t[2] as usize + base
                )?;
            }
            base += m.vertices.len();
        }
        Ok(())
    }

    /// Concatenates meshes into one (indices shifted).
    pub fn merged(parts: &[Mesh]) -> Mesh {
        let mut out = Mesh {
            vertices: Vec::new(),
            triangles: Vec::new(),
        };
        for m in parts {
            let base = out.vertices.len() as u32;
            out.vertices.extend_from_slice(&m.vertices);
            out.triangles.extend(
                m.triangles
                    .iter()
                    .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
            );
        }
        out
    }

    /// An axis-aligned box centred at the origin, outward oriented (12 triangles).
    pub fn cuboid(half: Vector3<f64>) -> Mesh {
        let (x, y, z) = (half.x, half.y, half.z);
        Mesh::hexahedron([
            Point3::new(-x, -y, -z),
            Point3::new(x, -y, -z),
            Point3::new(x, y, -z),
            Point3::new(-x, y, -z),
            Point3::new(-x, -y, z),
            Point3::new(x, -y, z),
            Point3::new(x, y, z),
            Point3::new(-x, y, z),
        ])
    }

    /// A hexahedron (12 triangles) from its corners: the bottom quad counter-clockwise seen
    /// from above (0–3), then the top quad above it in the same order (4–7). Outward oriented
    /// when the corners are given that way (a box, a battered wall prism).
    pub fn hexahedron(corners: [Point3<f64>; 8]) -> Mesh {
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        Mesh {
            vertices: corners.to_vec(),
            triangles,
        }
    }

    /// Geodesic unit sphere: an icosahedron whose faces are split into `freq²` triangles and
    /// projected onto the sphere (`10·freq² + 2` vertices, `20·freq²` triangles).
    #[allow(clippy::needless_range_loop)] // (i, j) are lattice coordinates, not just indices
    pub fn geodesic_sphere(freq: u32) -> Result<Mesh> {
        if freq == 0 || freq > 64 {
            return Err(SimError::param(
                "freq",
                format!("must be in 1..=64, got {freq}"),
            ));
        }
        let t = (1.0 + 5f64.sqrt()) / 2.0;
        let ico: [Vector3<f64>; 12] = [
            Vector3::new(-1.0, t, 0.0),
            Vector3::new(1.0, t, 0.0),
            Vector3::new(-1.0, -t, 0.0),
            Vector3::new(1.0, -t, 0.0),
            Vector3::new(0.0, -1.0, t),
            Vector3::new(0.0, 1.0, t),
            Vector3::new(0.0, -1.0, -t),
            Vector3::new(0.0, 1.0, -t),
            Vector3::new(t, 0.0, -1.0),
            Vector3::new(t, 0.0, 1.0),
            Vector3::new(-t, 0.0, -1.0),
            Vector3::new(-t, 0.0, 1.0),
        ];
        let faces: [[usize; 3]; 20] = [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        let n = freq as usize;
        let mut vertices: Vec<Point3<f64>> = Vec::new();
        let mut index: HashMap<[i64; 3], u32> = HashMap::new();
        let mut triangles = Vec::with_capacity(20 * n * n);
        let q = 1e9;
        for f in faces {
            let (a, b, c) = (ico[f[0]], ico[f[1]], ico[f[2]]);
            // grid point (i along a→b, j along a→c)
            let mut grid = vec![vec![0u32; n + 1]; n + 1];
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let p = (a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64))
                        .normalize();
                    let key = [
                        (p.x * q).round() as i64,
                        (p.y * q).round() as i64,
                        (p.z * q).round() as i64,
                    ];
                    let id = *index.entry(key).or_insert_with(|| {
                        vertices.push(Point3::from(p));
                        (vertices.len() - 1) as u32
                    });
                    grid[i][j] = id;
                }
            }
            for i in 0..n {
                for j in 0..(n - i) {
                    triangles.push([grid[i][j], grid[i + 1][j], grid[i][j + 1]]);
                    if i + j + 1 < n {
                        triangles.push([grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]]);
                    }
                }
            }
        }
        let mut m = Mesh {
            vertices,
            triangles,
        };
        if m.signed_volume() < 0.0 {
            for t in &mut m.triangles {
                t.swap(1, 2);
            }
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn box_mass_properties_match_closed_form() {
        let h = Vector3::new(0.5, 0.3, 0.2);
        let mut m = Mesh::cuboid(h);
        let off = Vector3::new(1.0, -2.0, 0.5);
        m.map_vertices(|p| p + off);
        let rho = 2700.0;
        let mp = m.mass_properties(rho).unwrap();
        let (a, b, c) = (2.0 * h.x, 2.0 * h.y, 2.0 * h.z);
        let mass = rho * a * b * c;
        assert_relative_eq!(mp.volume, a * b * c, max_relative = 1e-12);
        assert_relative_eq!(mp.mass, mass, max_relative = 1e-12);
        assert_relative_eq!((mp.com.coords - off).norm(), 0.0, epsilon = 1e-12);
        let i = Matrix3::from_diagonal(&Vector3::new(
            mass * (b * b + c * c) / 12.0,
            mass * (a * a + c * c) / 12.0,
            mass * (a * a + b * b) / 12.0,
        ));
        assert_relative_eq!(mp.inertia_com, i, epsilon = 1e-9 * mass);
    }

    #[test]
    fn rotated_box_inertia_rotates() {
        let mut m = Mesh::cuboid(Vector3::new(0.4, 0.1, 0.25));
        let r = nalgebra::Rotation3::from_euler_angles(0.4, 0.9, -0.3);
        let base = m.mass_properties(1000.0).unwrap();
        m.map_vertices(|p| r * p);
        let mp = m.mass_properties(1000.0).unwrap();
        let expect = r.matrix() * base.inertia_com * r.matrix().transpose();
        assert_relative_eq!(mp.inertia_com, expect, epsilon = 1e-10);
        let (vals, _) = mp.principal();
        let (bv, _) = base.principal();
        assert_relative_eq!(vals, bv, epsilon = 1e-10);
    }

    #[test]
    fn sphere_mass_properties_converge_to_closed_form() {
        let m = Mesh::geodesic_sphere(24).unwrap();
        assert!(m.topology().is_closed_oriented_manifold());
        assert_eq!(m.topology().euler, 2);
        let mp = m.mass_properties(1.0).unwrap();
        let v = 4.0 / 3.0 * std::f64::consts::PI;
        // inscribed polyhedron: volume slightly below the sphere's
        assert!(mp.volume < v && mp.volume > 0.995 * v, "{}", mp.volume);
        let i_expect = 0.4 * mp.mass; // 2/5 m r² with r = 1
        for k in 0..3 {
            assert_relative_eq!(mp.inertia_com[(k, k)], i_expect, max_relative = 5e-3);
        }
        assert!(mp.com.coords.norm() < 1e-12);
    }

    #[test]
    fn geodesic_counts() {
        for f in [1, 2, 5, 9] {
            let m = Mesh::geodesic_sphere(f).unwrap();
            assert_eq!(m.vertices.len() as u32, 10 * f * f + 2);
            assert_eq!(m.triangles.len() as u32, 20 * f * f);
        }
    }

    #[test]
    fn open_or_inverted_meshes_are_rejected() {
        let mut m = Mesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        m.triangles.pop();
        assert!(m.mass_properties(1.0).is_err());
        let mut inv = Mesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        for t in &mut inv.triangles {
            t.swap(1, 2);
        }
        assert!(inv.mass_properties(1.0).is_err());
        let mut half_flipped = Mesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        half_flipped.triangles[0].swap(1, 2);
        assert!(half_flipped.topology().flipped_edges > 0);
        assert!(half_flipped.mass_properties(1.0).is_err());
        assert!(
            Mesh::cuboid(Vector3::new(1.0, 1.0, 1.0))
                .mass_properties(f64::NAN)
                .is_err()
        );
        let mut nan = Mesh::cuboid(Vector3::new(1.0, 1.0, 1.0));
        nan.vertices[3].x = f64::NAN;
        assert!(nan.mass_properties(1.0).is_err());
    }

    #[test]
    fn ply_round_trip_and_malformed() {
        let m = Mesh::geodesic_sphere(3).unwrap();
        let bytes = m.to_ply_bytes("test");
        let back = Mesh::from_ply_bytes(&bytes, "mem").unwrap();
        assert_eq!(back.triangles, m.triangles);
        for (a, b) in back.vertices.iter().zip(&m.vertices) {
            assert!((a - b).norm() < 1e-6);
        }
        // truncated body, bad magic, out-of-range index
        assert!(Mesh::from_ply_bytes(&bytes[..bytes.len() - 5], "cut").is_err());
        assert!(Mesh::from_ply_bytes(b"plx\nend_header\n", "magic").is_err());
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&100000i32.to_le_bytes());
        assert!(Mesh::from_ply_bytes(&bad, "index").is_err());
    }

    #[test]
    fn convex_hull_of_convex_mesh_equals_its_volume() {
        let m = Mesh::cuboid(Vector3::new(0.3, 0.2, 0.1));
        let hv = m.convex_hull_volume().unwrap();
        assert_relative_eq!(hv, m.signed_volume(), max_relative = 1e-9);
    }

    #[test]
    fn taubin_smoothing_removes_noise_keeps_topology_and_volume() {
        let sphere = Mesh::geodesic_sphere(3).unwrap();
        let r_of = |m: &Mesh| -> Vec<f64> { m.vertices.iter().map(|p| p.coords.norm()).collect() };
        let spread = |r: &[f64]| {
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / r.len() as f64).sqrt()
        };
        // radial noise of ±3 % on a unit sphere, deterministic
        let mut noisy = sphere.clone();
        for (k, v) in noisy.vertices.iter_mut().enumerate() {
            let f = 1.0 + 0.03 * ((k as f64 * 2.399).sin());
            *v = Point3::from(v.coords.normalize() * f);
        }
        let smooth = noisy.taubin_smoothed(10, 0.5, -0.53);
        assert_eq!(smooth.triangles, noisy.triangles);
        assert!(smooth.topology().is_closed_oriented_manifold());
        let (before, after) = (spread(&r_of(&noisy)), spread(&r_of(&smooth)));
        assert!(
            after < 0.5 * before,
            "radial spread {before:.4} -> {after:.4}"
        );
        // Taubin's point: little shrinkage (plain Laplacian at λ 0.5 shrinks far more)
        let v0 = noisy.signed_volume();
        let v1 = smooth.signed_volume();
        assert!((v1 - v0).abs() < 0.03 * v0, "volume {v0:.4} -> {v1:.4}");
        // zero iterations change nothing
        assert_eq!(noisy.taubin_smoothed(0, 0.5, -0.53), noisy);
    }
}
