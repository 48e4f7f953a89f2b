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

/// Triangle adjacency in one block: the neighbours of `t` are `next[start[t]..start[t + 1]]`.
struct Adjacency {
    start: Vec<u32>,
    next: Vec<u32>,
}

impl Adjacency {
    fn of(nbr: &[Vec<usize>]) -> Self {
        let mut start = Vec::with_capacity(nbr.len() + 1);
        let mut next = Vec::with_capacity(nbr.iter().map(Vec::len).sum());
        start.push(0);
        for l in nbr {
            next.extend(l.iter().map(|&u| u as u32));
            start.push(next.len() as u32);
        }
        Self { start, next }
    }

    fn of_triangle(&self, t: usize) -> &[u32] {
        &self.next[self.start[t] as usize..self.start[t + 1] as usize]
    }
}

/// Grows the regions from `seeds` over the triangle adjacency `nbr`, cheapest
/// (area-weighted normal deviation from the region's proxy) first; returns each
/// triangle's region (`usize::MAX` where no seed reaches).
///
/// A triangle is queued for a region only when that beats every entry already queued
/// for it: the heap pops a triangle at its smallest entry, so a larger one could only
/// pop after the triangle is labelled and be skipped. The labels are those of the plain
/// flood that queues every entry (session 33; the test `pruned_flood_labels_as_the_plain_one`).
fn flood(
    normals: &[Vector3<f64>],
    areas: &[f64],
    nbr: &Adjacency,
    seeds: &[usize],
    proxies: &[Vector3<f64>],
) -> Vec<usize> {
    let n = normals.len();
    let mut label = vec![usize::MAX; n];
    // smallest (cost, region) queued per triangle; the heap orders (cost, triangle,
    // region), which for one triangle is the order of (cost, region)
    let mut queued = vec![(u64::MAX, usize::MAX); n];
    let mut heap = BinaryHeap::new();
    let cost = |t: usize, p: usize| areas[t] * (normals[t] - proxies[p]).norm_squared();
    for (p, &s) in seeds.iter().enumerate() {
        let k = (ordered(0.0), p);
        if k < queued[s] {
            queued[s] = k;
            heap.push(Reverse((k.0, s, p)));
        }
    }
    while let Some(Reverse((_, t, p))) = heap.pop() {
        if label[t] != usize::MAX {
            continue;
        }
        label[t] = p;
        for &u in nbr.of_triangle(t) {
            let u = u as usize;
            if label[u] == usize::MAX {
                let k = (ordered(cost(u, p)), p);
                if k < queued[u] {
                    queued[u] = k;
                    heap.push(Reverse((k.0, u, p)));
                }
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
    let nbr = Adjacency::of(&nbr);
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
            let next = flood(&normals, &areas, &nbr, &seeds, &proxies);
            // a fixed point (session 33): the same labels give the same proxies and seeds
            // again, so every further iteration would repeat this one
            let fixed = next == labels;
            labels = next;
            if fixed {
                break;
            }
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

    /// The flood as it was until session 33: every neighbour queued at every label.
    fn plain_flood(
        normals: &[Vector3<f64>],
        areas: &[f64],
        nbr: &[Vec<usize>],
        seeds: &[usize],
        proxies: &[Vector3<f64>],
    ) -> Vec<usize> {
        let mut label = vec![usize::MAX; normals.len()];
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
        label
    }

    #[test]
    fn pruned_flood_labels_as_the_plain_one() {
        // a bumpy sphere as a latitude-longitude grid: irregular normals, many ties of
        // equal cost among the pole triangles, several seeds (one repeated)
        let (nu, nv) = (24usize, 12usize);
        let mut normals = Vec::new();
        let mut areas = Vec::new();
        let id = |i: usize, j: usize| (j * nu + i % nu) * 2;
        let mut nbr = vec![Vec::new(); nu * nv * 2];
        for j in 0..nv {
            for i in 0..nu {
                for h in 0..2 {
                    let th = std::f64::consts::PI * (j as f64 + 0.3 + 0.4 * h as f64) / nv as f64;
                    let ph = 2.0 * std::f64::consts::PI * (i as f64 + 0.5) / nu as f64;
                    let bump = 1.0 + 0.2 * ((3 * i + 5 * j + h) % 7) as f64 / 7.0;
                    normals.push(
                        Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos() * bump)
                            .normalize(),
                    );
                    areas.push(if j == 0 { 0.01 } else { th.sin() * bump });
                    let t = id(i, j) + h;
                    nbr[t].push(id(i, j) + 1 - h);
                    let across = if h == 0 {
                        id(i + nu - 1, j) + 1
                    } else {
                        id(i + 1, j)
                    };
                    nbr[t].push(across);
                    if h == 0 && j > 0 {
                        nbr[t].push(id(i, j - 1) + 1);
                    }
                    if h == 1 && j + 1 < nv {
                        nbr[t].push(id(i, j + 1));
                    }
                }
            }
        }
        for t in 0..nbr.len() {
            for k in 0..nbr[t].len() {
                let u = nbr[t][k];
                if !nbr[u].contains(&t) {
                    nbr[u].push(t);
                }
            }
        }
        for seeds in [
            vec![0],
            vec![5, 300, 41, 5],
            vec![100, 101, 560, 7, 250, 399],
        ] {
            let proxies: Vec<Vector3<f64>> = seeds.iter().map(|&s| normals[s]).collect();
            let a = flood(&normals, &areas, &Adjacency::of(&nbr), &seeds, &proxies);
            let b = plain_flood(&normals, &areas, &nbr, &seeds, &proxies);
            assert!(a.iter().all(|&l| l != usize::MAX));
            assert_eq!(a, b, "seeds {seeds:?}");
        }
    }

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
