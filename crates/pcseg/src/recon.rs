//! Surface reconstruction of closed objects from oriented points, mesh cleaning,
//! and mass properties of the enclosed solid.
//!
//! Reconstruction: an implicit moving-least-squares signed distance (IMLS, Kolluri
//! 2008): at x, f(x) = Σ w_k n_k·(x − p_k) / Σ w_k over the k nearest oriented
//! points with Gaussian weights — evaluated on a regular grid around the cloud, then
//! polygonised by marching tetrahedra on the Freudenthal (Kuhn) subdivision of each
//! cell, which is consistent across cells so the zero-level surface is a closed
//! 2-manifold by construction. Like screened Poisson it turns oriented points into
//! a watertight surface and fills small holes; unlike Poisson it needs no global
//! solve. Cleaning then keeps the largest connected component and drops degenerate
//! triangles.

use crate::error::{PcError, Result, check_cloud};
use crate::kdtree::KdTree;
use crate::types::{Mesh, bounding_box};
use nalgebra::{Matrix3, Point3, Vector3};
use std::collections::HashMap;

use crate::hash::IntMap;

/// Parameters of [`reconstruct`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReconParams {
    /// Grid cell edge (m).
    pub cell: f64,
    /// Number of nearest oriented points in the IMLS average.
    pub k: usize,
    /// Gaussian weight bandwidth (m).
    pub bandwidth: f64,
}

impl Default for ReconParams {
    fn default() -> Self {
        Self {
            cell: 0.02,
            k: 10,
            bandwidth: 0.02,
        }
    }
}

/// Result of [`reconstruct`].
#[derive(Debug, Clone, PartialEq)]
pub struct Reconstruction {
    /// The cleaned mesh.
    pub mesh: Mesh,
    /// Whether every edge is shared by exactly two oppositely oriented triangles.
    pub watertight: bool,
    /// Triangles removed by cleaning (degenerate or outside the main component).
    pub removed_triangles: usize,
}

/// Reconstructs a closed mesh from points with outward normals.
pub fn reconstruct(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    p: &ReconParams,
) -> Result<Reconstruction> {
    reconstruct_clipped(points, normals, p, &[])
}

/// [`reconstruct`] kept inside a convex region: the solid is the intersection of the
/// implicit surface's inside with the half-spaces `n · x ≤ d` of `halfspaces` (`(n, d)`,
/// `n` a unit outward normal), e.g. the faces of the input points' convex hull. The grid
/// function becomes `max(f, max_i(n_i · x − d_i))`, so where the points leave a gap the
/// surface no longer bulges past the region (the implicit average extrapolates the rims'
/// tangent planes across a gap); the clipped parts come out as the region's planar faces.
/// An empty `halfspaces` is [`reconstruct`].
///
/// # Errors
/// As [`reconstruct`]; a half-space with a non-finite or zero normal or a non-finite
/// offset is an invalid parameter.
pub fn reconstruct_clipped(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    p: &ReconParams,
    halfspaces: &[(Vector3<f64>, f64)],
) -> Result<Reconstruction> {
    check_cloud(points, "reconstruction input")?;
    let mut planes = Vec::with_capacity(halfspaces.len());
    for (n, d) in halfspaces {
        match n.try_normalize(1e-12) {
            Some(u) if d.is_finite() && u.iter().all(|c| c.is_finite()) => {
                planes.push((u, d / n.norm()))
            }
            _ => {
                return Err(PcError::InvalidParam(format!(
                    "clip half-space ({n:?}, {d}) is invalid"
                )));
            }
        }
    }
    if normals.len() != points.len() {
        return Err(PcError::InvalidParam(format!(
            "{} normals for {} points",
            normals.len(),
            points.len()
        )));
    }
    if !(p.cell > 0.0 && p.bandwidth > 0.0 && p.k >= 1) {
        return Err(PcError::InvalidParam(format!(
            "reconstruction parameters invalid: {p:?}"
        )));
    }
    if points.len() < 10 {
        return Err(PcError::Degenerate(format!(
            "only {} points for reconstruction",
            points.len()
        )));
    }
    let (lo, hi) = bounding_box(points);
    let ext = hi - lo;
    if ext.min() < 2.0 * p.cell {
        return Err(PcError::Degenerate(format!(
            "cloud extent {ext:?} is too thin for cell {}",
            p.cell
        )));
    }
    let pad = 3.0 * p.cell;
    let origin = lo - Vector3::repeat(pad);
    let dims = ((ext + Vector3::repeat(2.0 * pad)) / p.cell).map(|v| v.ceil() as usize + 1);
    if dims.x * dims.y * dims.z > 60_000_000 {
        return Err(PcError::InvalidParam(format!(
            "grid {dims:?} too large; increase the cell size"
        )));
    }
    let nrm: Vec<Vector3<f64>> = normals
        .iter()
        .map(|n| n.try_normalize(1e-12).unwrap_or_else(Vector3::z))
        .collect();
    let tree = KdTree::new(points);
    let inv2h = 1.0 / (2.0 * p.bandwidth * p.bandwidth);
    // Narrow band: the full IMLS average only at nodes within 3 cells (per axis) of
    // a sample; farther nodes only need the sign for marching, taken from the
    // nearest sample of a coarse subset (no zero crossing can arise there). Far
    // queries on the full tree are what made the dense evaluation slow.
    let band = 3i64;
    let mut in_band = vec![false; dims.x * dims.y * dims.z];
    for q in points {
        let g = (q - origin) / p.cell;
        let (ci, cj, ck) = (g.x.round() as i64, g.y.round() as i64, g.z.round() as i64);
        for k in (ck - band).max(0)..=(ck + band).min(dims.z as i64 - 1) {
            for j in (cj - band).max(0)..=(cj + band).min(dims.y as i64 - 1) {
                let row = (k as usize * dims.y + j as usize) * dims.x;
                for i in (ci - band).max(0)..=(ci + band).min(dims.x as i64 - 1) {
                    in_band[row + i as usize] = true;
                }
            }
        }
    }
    let (_, coarse_idx) = crate::filters::voxel_grid(points, 2.5 * p.cell, 1)?;
    let coarse_pts: Vec<Point3<f64>> = coarse_idx.iter().map(|&i| points[i]).collect();
    let coarse_tree = KdTree::new(&coarse_pts);
    use rayon::prelude::*;
    let f: Vec<f64> = (0..dims.z)
        .into_par_iter()
        .flat_map_iter(|k| {
            let (tree, coarse_tree, nrm, in_band) = (&tree, &coarse_tree, &nrm, &in_band);
            let (coarse_idx, coarse_pts) = (&coarse_idx, &coarse_pts);
            let mut nn = Vec::new();
            (0..dims.y)
                .flat_map(move |j| (0..dims.x).map(move |i| (i, j)))
                .map(move |(i, j)| {
                    let x = origin + Vector3::new(i as f64, j as f64, k as f64) * p.cell;
                    if !in_band[(k * dims.y + j) * dims.x + i] {
                        return coarse_tree
                            .nearest(&x)
                            .map_or(1.0, |(c, _)| nrm[coarse_idx[c]].dot(&(x - coarse_pts[c])));
                    }
                    tree.knn(&x, p.k, &mut nn);
                    let d0 = nn[0].1;
                    let (mut s, mut ws) = (0.0, 0.0);
                    for &(q, d2) in nn.iter() {
                        let w = (-(d2 - d0) * inv2h).exp();
                        s += w * nrm[q].dot(&(x - points[q]));
                        ws += w;
                    }
                    s / ws
                })
        })
        .collect();
    let f: Vec<f64> = if planes.is_empty() {
        f
    } else {
        f.into_par_iter()
            .enumerate()
            .map(|(g, v)| {
                let (i, j, k) = (g % dims.x, (g / dims.x) % dims.y, g / (dims.x * dims.y));
                let x = origin + Vector3::new(i as f64, j as f64, k as f64) * p.cell;
                planes
                    .iter()
                    .map(|(n, d)| n.dot(&x.coords) - d)
                    .fold(v, f64::max)
            })
            .collect()
    };
    let mesh = marching_tets(&f, dims.x, dims.y, dims.z, &origin, p.cell);
    let before = mesh.triangles.len();
    let mesh = clean_mesh(&mesh);
    let removed = before - mesh.triangles.len();
    let watertight = is_watertight(&mesh);
    Ok(Reconstruction {
        mesh,
        watertight,
        removed_triangles: removed,
    })
}

/// Polygonises the zero level of a grid function (negative inside) by marching
/// tetrahedra; triangles are oriented with normals pointing to positive values.
pub fn marching_tets(
    f: &[f64],
    nx: usize,
    ny: usize,
    nz: usize,
    origin: &Point3<f64>,
    cell: f64,
) -> Mesh {
    let id = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    let pos = |g: usize| {
        let (i, j, k) = (g % nx, (g / nx) % ny, g / (nx * ny));
        origin + Vector3::new(i as f64, j as f64, k as f64) * cell
    };
    // Freudenthal: 6 tets along the 0->7 diagonal, one per axis permutation
    const PERMS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut mesh = Mesh::default();
    let mut edge_v: IntMap<(usize, usize), u32> = IntMap::default();
    let mut vert = |a: usize, b: usize, mesh: &mut Mesh| -> u32 {
        let key = if a < b { (a, b) } else { (b, a) };
        *edge_v.entry(key).or_insert_with(|| {
            let (fa, fb) = (f[a], f[b]);
            let t = (fa / (fa - fb)).clamp(0.0, 1.0);
            let p = pos(a) + (pos(b) - pos(a)) * t;
            mesh.vertices.push(p);
            (mesh.vertices.len() - 1) as u32
        })
    };
    for k in 0..nz.saturating_sub(1) {
        for j in 0..ny.saturating_sub(1) {
            for i in 0..nx.saturating_sub(1) {
                let base = [i, j, k];
                let corners = [id(i, j, k), id(i + 1, j + 1, k + 1)];
                let mut any_in = false;
                let mut any_out = false;
                for dk in 0..2 {
                    for dj in 0..2 {
                        for di in 0..2 {
                            if f[id(i + di, j + dj, k + dk)] < 0.0 {
                                any_in = true
                            } else {
                                any_out = true
                            }
                        }
                    }
                }
                if !(any_in && any_out) {
                    continue;
                }
                for perm in PERMS {
                    let mut c = base;
                    let mut tv = [corners[0], 0, 0, corners[1]];
                    for (s, &ax) in perm.iter().take(2).enumerate() {
                        c[ax] += 1;
                        tv[s + 1] = id(c[0], c[1], c[2]);
                    }
                    let inside: Vec<usize> = tv.iter().copied().filter(|&g| f[g] < 0.0).collect();
                    let outside: Vec<usize> = tv.iter().copied().filter(|&g| f[g] >= 0.0).collect();
                    let mut tris: Vec<[u32; 3]> = Vec::new();
                    match inside.len() {
                        1 | 3 => {
                            let (lone, others) = if inside.len() == 1 {
                                (inside[0], &outside)
                            } else {
                                (outside[0], &inside)
                            };
                            let v: Vec<u32> =
                                others.iter().map(|&o| vert(lone, o, &mut mesh)).collect();
                            tris.push([v[0], v[1], v[2]]);
                        }
                        2 => {
                            let (a, b, c2, d) = (inside[0], inside[1], outside[0], outside[1]);
                            let (ac, ad, bc, bd) = (
                                vert(a, c2, &mut mesh),
                                vert(a, d, &mut mesh),
                                vert(b, c2, &mut mesh),
                                vert(b, d, &mut mesh),
                            );
                            tris.push([ac, ad, bd]);
                            tris.push([ac, bd, bc]);
                        }
                        _ => {}
                    }
                    // orient: normal towards the outside (positive f)
                    let cin = inside.iter().map(|&g| pos(g).coords).sum::<Vector3<f64>>()
                        / inside.len().max(1) as f64;
                    let cout = outside.iter().map(|&g| pos(g).coords).sum::<Vector3<f64>>()
                        / outside.len().max(1) as f64;
                    let dir = cout - cin;
                    for mut t in tris {
                        let [a, b, c3] = t.map(|v| mesh.vertices[v as usize]);
                        if (b - a).cross(&(c3 - a)).dot(&dir) < 0.0 {
                            t.swap(1, 2);
                        }
                        mesh.triangles.push(t);
                    }
                }
            }
        }
    }
    mesh
}

/// Removes degenerate triangles (repeated indices or zero area), keeps the largest
/// edge-connected component, and drops unreferenced vertices.
pub fn clean_mesh(m: &Mesh) -> Mesh {
    let tris: Vec<[u32; 3]> = m
        .triangles
        .iter()
        .copied()
        .filter(|t| {
            t[0] != t[1] && t[1] != t[2] && t[0] != t[2] && {
                let [a, b, c] = t.map(|v| m.vertices[v as usize]);
                (b - a).cross(&(c - a)).norm_squared() > 0.0
            }
        })
        .collect();
    if tris.is_empty() {
        return Mesh::default();
    }
    // components via union-find over vertices
    let mut parent: Vec<u32> = (0..m.vertices.len() as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in &tris {
        for e in [(t[0], t[1]), (t[1], t[2])] {
            let (a, b) = (find(&mut parent, e.0), find(&mut parent, e.1));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut count: HashMap<u32, usize> = HashMap::new();
    for t in &tris {
        *count.entry(find(&mut parent, t[0])).or_default() += 1;
    }
    let best = count
        .iter()
        .max_by_key(|e| (*e.1, std::cmp::Reverse(*e.0)))
        .map(|e| *e.0)
        .unwrap_or(0);
    let mut remap = vec![u32::MAX; m.vertices.len()];
    let mut out = Mesh::default();
    for t in &tris {
        if find(&mut parent, t[0]) != best {
            continue;
        }
        let nt = t.map(|v| {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = out.vertices.len() as u32;
                out.vertices.push(m.vertices[v as usize]);
            }
            remap[v as usize]
        });
        out.triangles.push(nt);
    }
    out
}

/// True when every directed edge appears once and its reverse once (closed,
/// consistently oriented 2-manifold edges).
pub fn is_watertight(m: &Mesh) -> bool {
    if m.triangles.is_empty() {
        return false;
    }
    // every directed edge exactly once, and its reverse exactly once
    let mut e: Vec<u64> = m
        .triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| (u64::from(a) << 32) | u64::from(b))
        .collect();
    e.sort_unstable();
    if e.windows(2).any(|w| w[0] == w[1]) {
        return false;
    }
    e.iter()
        .all(|&k| e.binary_search(&k.rotate_right(32)).is_ok())
}

/// Mass properties of a homogeneous solid bounded by a closed mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Volume (m³).
    pub volume: f64,
    /// Mass (kg) for the given density.
    pub mass: f64,
    /// Centre of mass (m).
    pub com: Point3<f64>,
    /// Inertia tensor about the centre of mass (kg m²).
    pub inertia_com: Matrix3<f64>,
}

/// Volume, centre of mass and inertia of the solid enclosed by `m`, by summing
/// signed tetrahedra (origin, a, b, c). Errors when the mesh is not watertight or
/// encloses no (positive) volume — e.g. open or inward-oriented meshes.
pub fn mass_properties(m: &Mesh, density: f64) -> Result<MassProperties> {
    if m.triangles.is_empty() {
        return Err(PcError::Empty("mesh has no triangles".into()));
    }
    if !(density > 0.0 && density.is_finite()) {
        return Err(PcError::InvalidParam(format!(
            "density must be > 0, got {density}"
        )));
    }
    if let Some(i) = m
        .vertices
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(PcError::NonFinite(format!(
            "mesh vertex {i} is {:?}",
            m.vertices[i]
        )));
    }
    if !is_watertight(m) {
        return Err(PcError::NotWatertight(
            "some edge is not shared by exactly two opposite triangles".into(),
        ));
    }
    // shift to a reference point near the mesh for numerical accuracy
    let r = crate::types::centroid(&m.vertices);
    let canon = Matrix3::new(2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0) / 120.0;
    let mut vol = 0.0;
    let mut first = Vector3::zeros();
    let mut cov = Matrix3::zeros();
    for t in &m.triangles {
        let [a, b, c] = t.map(|v| m.vertices[v as usize] - r);
        let am = Matrix3::from_columns(&[a, b, c]);
        let det = am.determinant();
        vol += det / 6.0;
        first += det / 24.0 * (a + b + c);
        cov += det * am * canon * am.transpose();
    }
    if vol <= 0.0 {
        return Err(PcError::Degenerate(format!(
            "mesh encloses volume {vol} <= 0 (inward-oriented?)"
        )));
    }
    let c = first / vol;
    let cov_c = cov - vol * c * c.transpose();
    let inertia = density * (Matrix3::identity() * cov_c.trace() - cov_c);
    Ok(MassProperties {
        volume: vol,
        mass: density * vol,
        com: Point3::from(r.coords + c),
        inertia_com: inertia,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> Mesh {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                Point3::new(
                    (i & 1) as f64,
                    ((i >> 1) & 1) as f64,
                    ((i >> 2) & 1) as f64 * 2.0,
                )
            })
            .collect();
        let t = vec![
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
        Mesh {
            vertices: v,
            triangles: t,
        }
    }

    #[test]
    fn box_mass_properties() {
        let m = cube();
        let mp = mass_properties(&m, 1000.0).unwrap();
        assert!((mp.volume - 2.0).abs() < 1e-12);
        assert!((mp.com - Point3::new(0.5, 0.5, 1.0)).norm() < 1e-12);
        // box 1 x 1 x 2, mass 2000: Ixx = m/12 (1 + 4)
        assert!((mp.inertia_com[(0, 0)] - 2000.0 / 12.0 * 5.0).abs() < 1e-9);
        assert!((mp.inertia_com[(2, 2)] - 2000.0 / 12.0 * 2.0).abs() < 1e-9);
        assert!(mp.inertia_com[(0, 1)].abs() < 1e-9);
    }

    #[test]
    fn open_mesh_is_rejected() {
        let mut m = cube();
        m.triangles.pop();
        assert!(matches!(
            mass_properties(&m, 1000.0),
            Err(PcError::NotWatertight(_))
        ));
        let mut inv = cube();
        inv.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!(matches!(
            mass_properties(&inv, 1000.0),
            Err(PcError::Degenerate(_))
        ));
    }

    #[test]
    fn sphere_from_oriented_points() {
        let (pts, nrm) = sphere_samples(4000, f64::NEG_INFINITY);
        let rec = reconstruct(
            &pts,
            &nrm,
            &ReconParams {
                cell: 0.02,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rec.watertight);
        let mp = mass_properties(&rec.mesh, 1.0).unwrap();
        let v = 4.0 / 3.0 * std::f64::consts::PI * 0.027;
        assert!((mp.volume - v).abs() / v < 0.02, "{} vs {v}", mp.volume);
        assert!(
            rec.mesh
                .vertices
                .iter()
                .all(|p| (p.coords.norm() - 0.3).abs() < 0.01)
        );
    }

    /// Oriented samples of a 0.3 m sphere without its cap below `z_cut` (an unseen bottom).
    fn capless_sphere(z_cut: f64) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        sphere_samples(6000, z_cut)
    }

    /// `n` oriented samples on a Fibonacci spiral over a 0.3 m sphere at the origin, keeping
    /// those at or above height `z_cut`.
    fn sphere_samples(n: usize, z_cut: f64) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let (mut pts, mut nrm) = (Vec::new(), Vec::new());
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let u = Vector3::new(
                r * (golden * i as f64).cos(),
                r * (golden * i as f64).sin(),
                z,
            );
            if 0.3 * z >= z_cut {
                pts.push(Point3::from(u * 0.3));
                nrm.push(u);
            }
        }
        (pts, nrm)
    }

    #[test]
    fn a_clipped_reconstruction_stays_inside_the_half_spaces() {
        // the sphere's cap below z = -0.2 is not sampled; the samples' convex hull is the
        // sphere cut by z = -0.2 (its bottom face: -z · x <= 0.2), approximated here by
        // that plane and the sphere's tangent planes, which do not cut it
        let (pts, nrm) = capless_sphere(-0.2);
        let p = ReconParams {
            cell: 0.02,
            ..Default::default()
        };
        let free = reconstruct(&pts, &nrm, &p).unwrap();
        let clip = reconstruct_clipped(&pts, &nrm, &p, &[(-Vector3::z(), 0.2)]).unwrap();
        let lowest = |m: &Mesh| m.vertices.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
        // unclipped, the gap is closed by continuing the rim's tangents: the surface bulges
        // down past the cut (and the true sphere's -0.3 m is no bound for it)
        assert!(
            lowest(&free.mesh) < -0.21,
            "unclipped lowest {}",
            lowest(&free.mesh)
        );
        // clipped: closed, nothing below the cut (up to the grid's interpolation), the cut
        // is a flat face, and the rest is the sphere
        assert!(clip.watertight);
        assert!(
            lowest(&clip.mesh) >= -0.2 - 1e-9,
            "clipped lowest {}",
            lowest(&clip.mesh)
        );
        let on_cut = clip.mesh.vertices.iter().filter(|v| v.z < -0.199).count();
        assert!(on_cut > 50, "{on_cut} vertices on the cut");
        assert!(
            clip.mesh
                .vertices
                .iter()
                .filter(|v| v.z > -0.19)
                .all(|v| (v.coords.norm() - 0.3).abs() < 0.01)
        );
        // volume: the sphere minus its cap of height h = 0.1 (π h² (3r − h) / 3)
        let (r, h) = (0.3f64, 0.1f64);
        let v = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
            - std::f64::consts::PI * h * h * (3.0 * r - h) / 3.0;
        let mp = mass_properties(&clip.mesh, 1.0).unwrap();
        assert!((mp.volume - v).abs() / v < 0.03, "{} vs {v}", mp.volume);
        // without half-spaces it is `reconstruct`
        let same = reconstruct_clipped(&pts, &nrm, &p, &[]).unwrap();
        assert_eq!(same.mesh.vertices.len(), free.mesh.vertices.len());
        // a zero normal is a parameter error
        assert!(matches!(
            reconstruct_clipped(&pts, &nrm, &p, &[(Vector3::zeros(), 0.0)]),
            Err(PcError::InvalidParam(_))
        ));
    }
}
