//! Approximate face partition of a stone by Variational Shape Approximation (Cohen-Steiner,
//! Alliez & Desbrun 2004) with the L²,¹ (normal) metric, iterated by adding regions until
//! every triangle's normal lies within an allowed deviation of its region's proxy normal;
//! then face adjacency, the edges between adjacent faces and their midpoints (§7.2.3).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::{DMatrix, Point3, Vector3};

use crate::error::{PlannerError, Result};
use crate::mesh::StoneMesh;

/// Parameters of the face partition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceConfig {
    /// Allowed angle between a triangle normal and its face normal (rad).
    pub max_normal_deviation: f64,
    /// Lloyd iterations per number of regions.
    pub lloyd_iterations: usize,
    /// Upper bound on the number of faces.
    pub max_faces: usize,
}

impl Default for FaceConfig {
    fn default() -> Self {
        Self {
            max_normal_deviation: 25f64.to_radians(),
            lloyd_iterations: 8,
            max_faces: 40,
        }
    }
}

/// One partitioned face.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// Triangle indices of the region.
    pub triangles: Vec<usize>,
    /// Area-weighted mean normal (unit).
    pub normal: Vector3<f64>,
    /// Area (m²).
    pub area: f64,
    /// Area-weighted centroid.
    pub centroid: Point3<f64>,
}

/// The boundary between two adjacent faces.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// The two faces (lower index first).
    pub faces: (usize, usize),
    /// Mesh segments forming the boundary.
    pub segments: Vec<(Point3<f64>, Point3<f64>)>,
    /// Total length (m).
    pub length: f64,
    /// Point on the boundary closest to its length-weighted mean.
    pub midpoint: Point3<f64>,
    /// Unit main direction of the boundary (PCA of its segment endpoints).
    pub direction: Vector3<f64>,
}

/// Faces, their adjacency and edges.
#[derive(Debug, Clone, PartialEq)]
pub struct FacePartition {
    /// Region label of every mesh triangle.
    pub labels: Vec<usize>,
    /// The faces.
    pub faces: Vec<Face>,
    /// Symmetric face-adjacency matrix (1 = share a mesh edge).
    pub adjacency: DMatrix<u8>,
    /// Edges between adjacent faces.
    pub edges: Vec<Edge>,
    /// Largest angle between a triangle normal and its face normal (rad).
    pub max_deviation: f64,
}

/// A mesh edge as its two end points.
type Segment = (Point3<f64>, Point3<f64>);

fn flood(
    normals: &[Vector3<f64>],
    areas: &[f64],
    nbr: &[Vec<usize>],
    seeds: &[usize],
    proxies: &[Vector3<f64>],
) -> Vec<usize> {
    let n = normals.len();
    let mut label = vec![usize::MAX; n];
    let mut heap = BinaryHeap::new();
    let cost = |t: usize, p: usize| areas[t] * (normals[t] - proxies[p]).norm_squared();
    for (p, &s) in seeds.iter().enumerate() {
        heap.push(Reverse((ordered(0.0), s, p)));
    }
    while let Some(Reverse((_, t, p))) = heap.pop() {
        if label[t] != usize::MAX {
            continue;
        }
        label[t] = p;
        for &u in &nbr[t] {
            if label[u] == usize::MAX {
                heap.push(Reverse((ordered(cost(u, p)), u, p)));
            }
        }
    }
    // Triangles in components without a seed: give them their own label later.
    label
}

/// Total-order wrapper key for the heap (costs are finite and non-negative).
fn ordered(x: f64) -> u64 {
    x.max(0.0).to_bits()
}

/// Partitions `mesh` into approximately planar faces.
///
/// # Errors
/// [`PlannerError::InvalidMesh`] when the mesh has no triangle of positive area;
/// [`PlannerError::InvalidConfig`] for a non-positive deviation or zero `max_faces`.
pub fn partition_faces(mesh: &StoneMesh, cfg: &FaceConfig) -> Result<FacePartition> {
    if !(cfg.max_normal_deviation.is_finite() && cfg.max_normal_deviation > 0.0) {
        return Err(PlannerError::InvalidConfig {
            field: "max_normal_deviation",
            value: cfg.max_normal_deviation.to_string(),
            reason: "must be > 0",
        });
    }
    if cfg.max_faces == 0 {
        return Err(PlannerError::InvalidConfig {
            field: "max_faces",
            value: "0".into(),
            reason: "must be >= 1",
        });
    }
    let nt = mesh.triangles.len();
    let mut normals = Vec::with_capacity(nt);
    let mut areas = Vec::with_capacity(nt);
    for t in 0..nt {
        let an = mesh.area_normal(t);
        let a = an.norm() / 2.0;
        areas.push(a);
        normals.push(if a > 0.0 {
            an / (2.0 * a)
        } else {
            Vector3::z()
        });
    }
    if areas.iter().all(|&a| a <= 0.0) {
        return Err(PlannerError::InvalidMesh {
            what: "stone mesh".into(),
            reason: "no triangle with positive area".into(),
        });
    }
    // triangle adjacency through shared edges
    let mut edge_tris: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edge_tris.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let mut nbr = vec![Vec::new(); nt];
    for ts in edge_tris.values() {
        for &a in ts {
            for &b in ts {
                if a != b {
                    nbr[a].push(b);
                }
            }
        }
    }
    for l in &mut nbr {
        l.sort_unstable();
        l.dedup();
    }
    let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos();
    // start with the largest triangle
    let first = (0..nt)
        .max_by(|&a, &b| areas[a].total_cmp(&areas[b]))
        .unwrap_or(0);
    let mut seeds = vec![first];
    let mut proxies = vec![normals[first]];
    let mut labels;
    loop {
        labels = flood(&normals, &areas, &nbr, &seeds, &proxies);
        for _ in 0..cfg.lloyd_iterations {
            // unreached triangles (other components) become new regions
            if let Some(t) = labels.iter().position(|&l| l == usize::MAX) {
                seeds.push(t);
                proxies.push(normals[t]);
                labels = flood(&normals, &areas, &nbr, &seeds, &proxies);
                continue;
            }
            // refit proxies
            let mut sum = vec![Vector3::zeros(); proxies.len()];
            for t in 0..nt {
                sum[labels[t]] += normals[t] * areas[t];
            }
            for (p, s) in proxies.iter_mut().zip(&sum) {
                if let Some(u) = s.try_normalize(1e-15) {
                    *p = u;
                }
            }
            // new seeds: the best-fitting triangle of every region
            let mut best = vec![(f64::INFINITY, usize::MAX); proxies.len()];
            for t in 0..nt {
                let e = areas[t] * (normals[t] - proxies[labels[t]]).norm_squared()
                    / areas[t].max(1e-300);
                if e < best[labels[t]].0 {
                    best[labels[t]] = (e, t);
                }
            }
            for (p, b) in best.iter().enumerate() {
                if b.1 != usize::MAX {
                    seeds[p] = b.1;
                }
            }
            labels = flood(&normals, &areas, &nbr, &seeds, &proxies);
        }
        if labels.contains(&usize::MAX) {
            continue;
        }
        let worst = (0..nt)
            .filter(|&t| areas[t] > 0.0)
            .map(|t| (angle(&normals[t], &proxies[labels[t]]), t))
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match worst {
            Some((dev, t)) if dev > cfg.max_normal_deviation && seeds.len() < cfg.max_faces => {
                seeds.push(t);
                proxies.push(normals[t]);
            }
            _ => break,
        }
    }
    // compact labels (drop empty regions)
    let mut remap = vec![usize::MAX; seeds.len()];
    let mut nf = 0;
    for l in labels.iter_mut() {
        if remap[*l] == usize::MAX {
            remap[*l] = nf;
            nf += 1;
        }
        *l = remap[*l];
    }
    let mut faces: Vec<Face> = (0..nf)
        .map(|_| Face {
            triangles: Vec::new(),
            normal: Vector3::zeros(),
            area: 0.0,
            centroid: Point3::origin(),
        })
        .collect();
    let mut csum = vec![Vector3::zeros(); nf];
    for t in 0..nt {
        let f = &mut faces[labels[t]];
        f.triangles.push(t);
        f.normal += normals[t] * areas[t];
        f.area += areas[t];
        let [a, b, c] = mesh.corners(t);
        csum[labels[t]] += (a.coords + b.coords + c.coords) / 3.0 * areas[t];
    }
    for (f, c) in faces.iter_mut().zip(&csum) {
        f.normal = f.normal.try_normalize(1e-15).unwrap_or(Vector3::z());
        f.centroid = Point3::from(c / f.area.max(1e-300));
    }
    let max_deviation = (0..nt)
        .filter(|&t| areas[t] > 0.0)
        .map(|t| angle(&normals[t], &faces[labels[t]].normal))
        .fold(0.0, f64::max);
    // adjacency and edges
    let mut adjacency = DMatrix::<u8>::zeros(nf, nf);
    let mut segs: HashMap<(usize, usize), Vec<Segment>> = HashMap::new();
    let mut keys: Vec<_> = edge_tris.iter().collect();
    keys.sort_by_key(|(k, _)| **k);
    for ((a, b), ts) in keys {
        if ts.len() != 2 {
            continue;
        }
        let (fa, fb) = (labels[ts[0]], labels[ts[1]]);
        if fa == fb {
            continue;
        }
        adjacency[(fa, fb)] = 1;
        adjacency[(fb, fa)] = 1;
        segs.entry((fa.min(fb), fa.max(fb)))
            .or_default()
            .push((mesh.vertices[*a as usize], mesh.vertices[*b as usize]));
    }
    let mut edges: Vec<Edge> = segs
        .into_iter()
        .map(|(faces, segments)| edge_from_segments(faces, segments))
        .collect();
    edges.sort_by_key(|e| e.faces);
    Ok(FacePartition {
        labels,
        faces,
        adjacency,
        edges,
        max_deviation,
    })
}

fn edge_from_segments(faces: (usize, usize), segments: Vec<(Point3<f64>, Point3<f64>)>) -> Edge {
    let mut length = 0.0;
    let mut wsum = Vector3::zeros();
    let mut pts = Vec::with_capacity(2 * segments.len());
    for (a, b) in &segments {
        let l = (b - a).norm();
        length += l;
        wsum += (a.coords + b.coords) / 2.0 * l;
        pts.push(a.coords);
        pts.push(b.coords);
    }
    let mean_pt = if length > 0.0 {
        wsum / length
    } else {
        pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64
    };
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len().max(1) as f64;
    let mut cov = nalgebra::Matrix3::zeros();
    for p in &pts {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let imax = eig.eigenvalues.imax();
    let direction = eig.eigenvectors.column(imax).into_owned();
    // closest point on the segments to the weighted mean
    let mut best = (f64::INFINITY, Point3::from(mean_pt));
    for (a, b) in &segments {
        let ab = b - a;
        let t = if ab.norm_squared() > 0.0 {
            ((Point3::from(mean_pt) - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = a + ab * t;
        let d = (q.coords - mean_pt).norm();
        if d < best.0 {
            best = (d, q);
        }
    }
    Edge {
        faces,
        segments,
        length,
        midpoint: best.1,
        direction,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_has_six_faces_and_twelve_edges() {
        let m = StoneMesh::cuboid(Vector3::new(0.4, 0.3, 0.2));
        let p = partition_faces(&m, &FaceConfig::default()).unwrap();
        assert_eq!(p.faces.len(), 6);
        assert_eq!(p.edges.len(), 12);
        assert!(p.max_deviation < 1e-9);
        for f in &p.faces {
            let axis = f.normal.iter().filter(|c| c.abs() > 0.999).count();
            assert_eq!(axis, 1, "face normal {:?} not axis aligned", f.normal);
        }
        // every face of a box touches exactly four others
        for i in 0..6 {
            assert_eq!(
                p.adjacency
                    .row(i)
                    .iter()
                    .map(|&x| x as usize)
                    .sum::<usize>(),
                4
            );
        }
        let total: f64 = p.edges.iter().map(|e| e.length).sum();
        assert!((total - 4.0 * (0.4 + 0.3 + 0.2)).abs() < 1e-9);
        for e in &p.edges {
            // the midpoint of a box edge is the middle of that edge
            let d = e.direction;
            let along = d.iter().map(|c| c.abs()).fold(0.0, f64::max);
            assert!(along > 0.999);
            let k = d.iamax();
            assert!(e.midpoint[k].abs() < 1e-9);
        }
    }

    #[test]
    fn deviation_bound_is_met() {
        // a finely tessellated sphere-like shape: octahedron subdivided twice and normalised
        let m = crate::mesh::tests_support::sphere(2);
        let cfg = FaceConfig {
            max_normal_deviation: 0.5,
            ..FaceConfig::default()
        };
        let p = partition_faces(&m, &cfg).unwrap();
        assert!(p.max_deviation <= 0.5 + 1e-9 || p.faces.len() == cfg.max_faces);
        assert!(p.faces.len() > 6);
        let area: f64 = p.faces.iter().map(|f| f.area).sum();
        assert!(area > 0.0);
    }
}
