//! Keypoints and local descriptors: ISS keypoints, FPFH and SHOT descriptors,
//! nearest-neighbour matching in descriptor space (k-d tree), and geometric
//! consistency grouping of correspondences (Chen & Bhanu 2007) returning the
//! b best rigid transforms.

use crate::error::{PcError, Result, check_cloud};
use crate::kdtree::KdTree;
use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Translation3, UnitQuaternion, Vector3};

// ---------------------------------------------------------------- ISS

/// Parameters of [`iss_keypoints`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IssParams {
    /// Salient radius r_ISS (m), Table 4.3: 0.06.
    pub salient_radius: f64,
    /// Non-maximum suppression radius (m).
    pub non_max_radius: f64,
    /// Max ratio λ2/λ1.
    pub gamma_21: f64,
    /// Max ratio λ3/λ2.
    pub gamma_32: f64,
    /// Min neighbours within the salient radius.
    pub min_neighbours: usize,
}

impl Default for IssParams {
    fn default() -> Self {
        Self {
            salient_radius: 0.06,
            non_max_radius: 0.04,
            gamma_21: 0.975,
            gamma_32: 0.975,
            min_neighbours: 5,
        }
    }
}

/// Intrinsic Shape Signature keypoints (Zhong 2009): indices of points whose
/// neighbourhood scatter has three distinct eigenvalues and whose smallest
/// eigenvalue is a local maximum within the non-max radius.
pub fn iss_keypoints(points: &[Point3<f64>], tree: &KdTree, p: &IssParams) -> Result<Vec<usize>> {
    check_cloud(points, "ISS input")?;
    if !(p.salient_radius > 0.0 && p.non_max_radius > 0.0) {
        return Err(PcError::InvalidParam(format!(
            "ISS radii must be > 0: {p:?}"
        )));
    }
    use rayon::prelude::*;
    let sal: Vec<f64> = points
        .par_iter()
        .map_init(Vec::new, |nb, q| {
            tree.radius(q, p.salient_radius, nb);
            if nb.len() < p.min_neighbours {
                return -1.0;
            }
            let mut c = Matrix3::zeros();
            for &j in nb.iter() {
                let d = points[j] - q;
                c += d * d.transpose();
            }
            let mut ev: Vec<f64> = SymmetricEigen::new(c).eigenvalues.iter().copied().collect();
            ev.sort_by(|a, b| b.total_cmp(a));
            if ev[0] <= 0.0 || ev[1] <= 0.0 {
                return -1.0;
            }
            if ev[1] / ev[0] < p.gamma_21 && ev[2] / ev[1] < p.gamma_32 {
                ev[2]
            } else {
                -1.0
            }
        })
        .collect();
    let mut nb = Vec::new();
    let mut out = Vec::new();
    for (i, q) in points.iter().enumerate() {
        if sal[i] <= 0.0 {
            continue;
        }
        tree.radius(q, p.non_max_radius, &mut nb);
        if nb
            .iter()
            .all(|&j| j == i || sal[j] < sal[i] || (sal[j] == sal[i] && j > i))
        {
            out.push(i);
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------- FPFH

/// FPFH descriptors (Rusu 2009; 3 × 11 bins) at `keypoints`, from oriented
/// `normals` and neighbours within `radius`.
pub fn fpfh(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    tree: &KdTree,
    keypoints: &[usize],
    radius: f64,
) -> Vec<Vec<f32>> {
    let mut nb = Vec::new();
    // SPFH needed at keypoints and their neighbours
    let mut need = vec![false; points.len()];
    let mut nbs: Vec<Vec<usize>> = Vec::with_capacity(keypoints.len());
    for &k in keypoints {
        tree.radius(&points[k], radius, &mut nb);
        need[k] = true;
        for &j in &nb {
            need[j] = true;
        }
        nbs.push(nb.clone());
    }
    let mut spfh: std::collections::HashMap<usize, [f64; 33]> = std::collections::HashMap::new();
    for i in (0..points.len()).filter(|&i| need[i]) {
        tree.radius(&points[i], radius, &mut nb);
        let mut h = [0f64; 33];
        let mut cnt = 0usize;
        for &j in &nb {
            if j == i {
                continue;
            }
            if let Some((a, ph, th)) =
                pair_features(&points[i], &normals[i], &points[j], &normals[j])
            {
                let bin = |v: f64, lo: f64, hi: f64| {
                    (((v - lo) / (hi - lo) * 11.0).floor() as isize).clamp(0, 10) as usize
                };
                h[bin(a, -1.0, 1.0)] += 1.0;
                h[11 + bin(ph, -1.0, 1.0)] += 1.0;
                h[22 + bin(th, -std::f64::consts::PI, std::f64::consts::PI)] += 1.0;
                cnt += 1;
            }
        }
        if cnt > 0 {
            for v in &mut h {
                *v *= 100.0 / cnt as f64;
            }
        }
        spfh.insert(i, h);
    }
    keypoints
        .iter()
        .zip(&nbs)
        .map(|(&k, nb)| {
            let mut f = spfh[&k];
            let mut wsum = 0.0;
            let mut acc = [0f64; 33];
            for &j in nb {
                if j == k {
                    continue;
                }
                let w = 1.0 / (points[j] - points[k]).norm().max(1e-6);
                wsum += w;
                for (a, s) in acc.iter_mut().zip(spfh[&j].iter()) {
                    *a += w * s;
                }
            }
            if wsum > 0.0 {
                for (fv, a) in f.iter_mut().zip(acc.iter()) {
                    *fv += a / wsum;
                }
            }
            let n: f64 = f.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            f.iter().map(|v| (v / n) as f32).collect()
        })
        .collect()
}

fn pair_features(
    ps: &Point3<f64>,
    ns: &Vector3<f64>,
    pt: &Point3<f64>,
    nt: &Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    let d = pt - ps;
    let dn = d.norm();
    if dn < 1e-12 {
        return None;
    }
    let d = d / dn;
    // choose the source as the point whose normal makes the smaller angle with d
    let (u, nt2, d) = if ns.dot(&d).abs() >= nt.dot(&d).abs() {
        (*ns, *nt, d)
    } else {
        (*nt, *ns, -d)
    };
    let v = u.cross(&d).try_normalize(1e-12)?;
    let w = u.cross(&v);
    Some((v.dot(&nt2), u.dot(&d), w.dot(&nt2).atan2(u.dot(&nt2))))
}

// ---------------------------------------------------------------- SHOT

/// A local reference frame (rows x, y, z) for SHOT, or `None` if degenerate.
fn shot_lrf(points: &[Point3<f64>], nb: &[usize], c: &Point3<f64>, r: f64) -> Option<Matrix3<f64>> {
    let mut m = Matrix3::zeros();
    let mut ws = 0.0;
    for &j in nb {
        let d = points[j] - c;
        let w = r - d.norm();
        if w <= 0.0 {
            continue;
        }
        m += w * d * d.transpose();
        ws += w;
    }
    if ws <= 0.0 || nb.len() < 5 {
        return None;
    }
    m /= ws;
    let e = SymmetricEigen::new(m);
    let mut o = [0usize, 1, 2];
    o.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let mut x: Vector3<f64> = e.eigenvectors.column(o[0]).into_owned();
    let mut z: Vector3<f64> = e.eigenvectors.column(o[2]).into_owned();
    let (mut sx, mut sz) = (0i64, 0i64);
    for &j in nb {
        let d = points[j] - c;
        sx += if d.dot(&x) >= 0.0 { 1 } else { -1 };
        sz += if d.dot(&z) >= 0.0 { 1 } else { -1 };
    }
    if sx < 0 {
        x = -x;
    }
    if sz < 0 {
        z = -z;
    }
    let y = z.cross(&x);
    Some(Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]))
}

/// SHOT descriptors (Tombari 2010): 32 spatial volumes (8 azimuth × 2 elevation
/// × 2 radial) × 11 bins of cos(angle between neighbour normal and the LRF z axis),
/// with linear interpolation over the cosine and azimuth bins, L2-normalised (352
/// values). `None` for keypoints whose reference frame is degenerate.
pub fn shot(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    tree: &KdTree,
    keypoints: &[usize],
    radius: f64,
) -> Vec<Option<Vec<f32>>> {
    use rayon::prelude::*;
    keypoints
        .par_iter()
        .map_init(Vec::new, |nb, &k| {
            let c = points[k];
            tree.radius(&c, radius, nb);
            let lrf = shot_lrf(points, nb, &c, radius)?;
            let zl = Vector3::new(lrf[(2, 0)], lrf[(2, 1)], lrf[(2, 2)]);
            let mut h = vec![0f32; 352];
            for &j in nb.iter() {
                let d = lrf * (points[j] - c);
                let dn = d.norm();
                if dn < 1e-9 {
                    continue;
                }
                let cosv = normals[j].dot(&zl).clamp(-1.0, 1.0);
                let fb = (cosv + 1.0) * 0.5 * 11.0 - 0.5;
                let b0 = fb.floor();
                let wb1 = fb - b0;
                let az = d.y.atan2(d.x);
                let fa = (az + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * 8.0 - 0.5;
                let a0 = fa.floor();
                let wa1 = fa - a0;
                let el = usize::from(d.z > 0.0);
                let rad = usize::from(dn > radius * 0.5);
                for (da, wa) in [(0i64, 1.0 - wa1), (1, wa1)] {
                    let ai = ((a0 as i64 + da).rem_euclid(8)) as usize;
                    let vol = (ai * 2 + el) * 2 + rad;
                    for (db, wb) in [(0i64, 1.0 - wb1), (1, wb1)] {
                        let bi = b0 as i64 + db;
                        if (0..11).contains(&bi) {
                            h[vol * 11 + bi as usize] += (wa * wb) as f32;
                        }
                    }
                }
            }
            let n = h.iter().map(|v| v * v).sum::<f32>().sqrt();
            if n <= 0.0 {
                return None;
            }
            h.iter_mut().for_each(|v| *v /= n);
            Some(h)
        })
        .collect()
}

// ---------------------------------------------------------------- matching

/// Descriptors, `None` where a keypoint could not be described.
pub type Descriptors = Vec<Option<Vec<f32>>>;

/// Exact nearest-neighbour index over descriptors of fixed dimension (k-d tree
/// with median splits on the dimension of largest spread).
pub struct DescriptorTree {
    dim: usize,
    data: Vec<f32>,
    idx: Vec<u32>,
    nodes: Vec<DNode>,
}

enum DNode {
    Leaf(u32, u32),
    Split(u16, f32, u32, u32),
}

impl DescriptorTree {
    /// Builds the tree; all descriptors must have the same length.
    pub fn new(desc: &[Vec<f32>]) -> Result<Self> {
        let dim = desc.first().map_or(0, |d| d.len());
        if desc.iter().any(|d| d.len() != dim) {
            return Err(PcError::InvalidParam(
                "descriptors of different lengths".into(),
            ));
        }
        let data: Vec<f32> = desc.iter().flatten().copied().collect();
        let mut idx: Vec<u32> = (0..desc.len() as u32).collect();
        let mut nodes = Vec::new();
        let mut t = Self {
            dim,
            data,
            idx: Vec::new(),
            nodes: Vec::new(),
        };
        if !desc.is_empty() {
            let n = idx.len();
            t.build(&mut idx, 0, n, &mut nodes);
        }
        t.idx = idx;
        t.nodes = nodes;
        Ok(t)
    }

    fn v(&self, i: u32, d: usize) -> f32 {
        self.data[i as usize * self.dim + d]
    }

    fn build(&self, idx: &mut [u32], s: usize, e: usize, nodes: &mut Vec<DNode>) -> u32 {
        let me = nodes.len() as u32;
        if e - s <= 8 {
            nodes.push(DNode::Leaf(s as u32, e as u32));
            return me;
        }
        let sl = &mut idx[s..e];
        let mut best = (0usize, -1f32);
        for d in 0..self.dim {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for &i in sl.iter() {
                lo = lo.min(self.v(i, d));
                hi = hi.max(self.v(i, d));
            }
            if hi - lo > best.1 {
                best = (d, hi - lo);
            }
        }
        if best.1 <= 0.0 {
            nodes.push(DNode::Leaf(s as u32, e as u32));
            return me;
        }
        let d = best.0;
        let mid = sl.len() / 2;
        sl.select_nth_unstable_by(mid, |&a, &b| self.v(a, d).total_cmp(&self.v(b, d)));
        let val = self.v(sl[mid], d);
        nodes.push(DNode::Leaf(0, 0));
        let l = self.build(idx, s, s + mid, nodes);
        let r = self.build(idx, s + mid, e, nodes);
        nodes[me as usize] = DNode::Split(d as u16, val, l, r);
        me
    }

    /// Nearest descriptor: (index, squared distance).
    pub fn nearest(&self, q: &[f32]) -> Option<(usize, f32)> {
        if self.nodes.is_empty() || q.len() != self.dim {
            return None;
        }
        let mut best = (usize::MAX, f32::INFINITY);
        self.nn(0, q, &mut best);
        Some(best)
    }

    fn nn(&self, ni: u32, q: &[f32], best: &mut (usize, f32)) {
        match self.nodes[ni as usize] {
            DNode::Leaf(s, e) => {
                for &i in &self.idx[s as usize..e as usize] {
                    let row = &self.data[i as usize * self.dim..(i as usize + 1) * self.dim];
                    let mut d = 0f32;
                    for (a, b) in row.iter().zip(q) {
                        d += (a - b) * (a - b);
                        if d >= best.1 {
                            break;
                        }
                    }
                    if d < best.1 {
                        *best = (i as usize, d);
                    }
                }
            }
            DNode::Split(d, v, l, r) => {
                let diff = q[d as usize] - v;
                let (near, far) = if diff <= 0.0 { (l, r) } else { (r, l) };
                self.nn(near, q, best);
                if diff * diff < best.1 {
                    self.nn(far, q, best);
                }
            }
        }
    }
}

/// A keypoint correspondence: source keypoint, target keypoint, descriptor distance².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Index of the source (model) keypoint.
    pub source: usize,
    /// Index of the target (scene) keypoint.
    pub target: usize,
    /// Squared descriptor distance.
    pub distance2: f32,
}

/// For each source descriptor its nearest target descriptor, kept when the squared
/// distance is below `max_distance2` (PCL's SHOT tutorial uses 0.25).
pub fn match_descriptors(
    source: &[Option<Vec<f32>>],
    target: &[Option<Vec<f32>>],
    max_distance2: f32,
) -> Result<Vec<Correspondence>> {
    use rayon::prelude::*;
    let tv: Vec<usize> = (0..target.len()).filter(|&i| target[i].is_some()).collect();
    let td: Vec<Vec<f32>> = tv.iter().filter_map(|&i| target[i].clone()).collect();
    let dim = td.first().map_or(0, |d| d.len());
    if td.iter().any(|d| d.len() != dim) || source.iter().flatten().any(|d| d.len() != dim) {
        return Err(PcError::InvalidParam(
            "descriptors of different lengths".into(),
        ));
    }
    if td.is_empty() {
        return Ok(vec![]);
    }
    // High-dimensional descriptors (SHOT: 352) defeat a k-d tree; an exact
    // brute-force scan with 8 independent accumulators vectorises well.
    type NearestFn = Box<dyn Fn(&[f32]) -> Option<(usize, f32)> + Sync>;
    let nearest: NearestFn = if dim > 64 {
        let flat: Vec<f32> = td.iter().flatten().copied().collect();
        Box::new(move |q: &[f32]| nearest_brute(&flat, dim, q, max_distance2))
    } else {
        let tree = DescriptorTree::new(&td)?;
        Box::new(move |q: &[f32]| tree.nearest(q))
    };
    let out: Vec<Option<Correspondence>> = source
        .par_iter()
        .enumerate()
        .map(|(s, d)| {
            let d = d.as_ref()?;
            let (t, d2) = nearest(d)?;
            (d2 < max_distance2).then(|| Correspondence {
                source: s,
                target: tv[t],
                distance2: d2,
            })
        })
        .collect();
    Ok(out.into_iter().flatten().collect())
}

/// Exact nearest row of `flat` (rows of length `dim`) to `q` among the rows
/// closer than `bound` (squared): (row, squared distance).
///
/// A row is abandoned as soon as its partial sum exceeds the best distance so
/// far (or `bound`): partial sums of non-negative terms never exceed the full
/// sum, so the result is the same as a full scan.
fn nearest_brute(flat: &[f32], dim: usize, q: &[f32], bound: f32) -> Option<(usize, f32)> {
    let mut best = (usize::MAX, f32::INFINITY);
    for (i, row) in flat.chunks_exact(dim).enumerate() {
        let limit = best.1.min(bound);
        let mut acc = [0f32; 8];
        let (rc, qc) = (row.chunks_exact(8), q.chunks_exact(8));
        let (rr, qr) = (rc.remainder(), qc.remainder());
        let mut over = false;
        for (k, (a, b)) in rc.zip(qc).enumerate() {
            for l in 0..8 {
                let d = a[l] - b[l];
                acc[l] += d * d;
            }
            if k % 4 == 3 && acc.iter().sum::<f32>() > limit {
                over = true;
                break;
            }
        }
        if over {
            continue;
        }
        let mut d2: f32 = acc.iter().sum();
        for (a, b) in rr.iter().zip(qr) {
            d2 += (a - b) * (a - b);
        }
        if d2 < best.1 {
            best = (i, d2);
        }
    }
    (best.0 != usize::MAX).then_some(best)
}

// ---------------------------------------------------------------- grouping

/// Parameters of [`geometric_consistency`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GcParams {
    /// Max difference of pairwise distances for consistency (m).
    pub consensus_size: f64,
    /// Minimum correspondences in a group.
    pub min_group: usize,
    /// Number b of best transforms to return, Table 4.3: 10.
    pub max_transforms: usize,
}

impl Default for GcParams {
    fn default() -> Self {
        Self {
            consensus_size: 0.03,
            min_group: 4,
            max_transforms: 10,
        }
    }
}

/// A transform hypothesis from one consistent group.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// Maps source points into the target frame.
    pub transform: Isometry3<f64>,
    /// Indices into the correspondence list.
    pub group: Vec<usize>,
}

/// Geometric consistency grouping (Chen & Bhanu): greedily grows groups of
/// correspondences whose pairwise source and target distances agree within
/// `consensus_size`, seeds taken in order of descriptor distance; returns the
/// `max_transforms` largest groups with their least-squares rigid transforms.
pub fn geometric_consistency(
    src_kp: &[Point3<f64>],
    tgt_kp: &[Point3<f64>],
    corr: &[Correspondence],
    p: &GcParams,
) -> Vec<Hypothesis> {
    let mut order: Vec<usize> = (0..corr.len()).collect();
    order.sort_by(|&a, &b| corr[a].distance2.total_cmp(&corr[b].distance2));
    let mut taken = vec![false; corr.len()];
    let mut hyps = Vec::new();
    let ps = |c: usize| src_kp[corr[c].source];
    let pt = |c: usize| tgt_kp[corr[c].target];
    for (oi, &seed) in order.iter().enumerate() {
        if taken[seed] {
            continue;
        }
        let mut g = vec![seed];
        for &c in &order[oi + 1..] {
            if taken[c] {
                continue;
            }
            let ok = g.iter().all(|&k| {
                let ds = (ps(c) - ps(k)).norm();
                let dt = (pt(c) - pt(k)).norm();
                (ds - dt).abs() < p.consensus_size && ds > 1e-9
            });
            if ok {
                g.push(c);
            }
        }
        if g.len() >= p.min_group {
            let a: Vec<Point3<f64>> = g.iter().map(|&c| ps(c)).collect();
            let b: Vec<Point3<f64>> = g.iter().map(|&c| pt(c)).collect();
            if let Some(t) = kabsch(&a, &b) {
                for &c in &g {
                    taken[c] = true;
                }
                hyps.push(Hypothesis {
                    transform: t,
                    group: g,
                });
            }
        }
    }
    hyps.sort_by_key(|h| std::cmp::Reverse(h.group.len()));
    hyps.truncate(p.max_transforms);
    hyps
}

/// Least-squares rigid transform mapping `a[i]` onto `b[i]` (Kabsch / Umeyama
/// without scale); `None` for fewer than 3 pairs or a degenerate configuration.
pub fn kabsch(a: &[Point3<f64>], b: &[Point3<f64>]) -> Option<Isometry3<f64>> {
    if a.len() < 3 || a.len() != b.len() {
        return None;
    }
    let ca = crate::types::centroid(a);
    let cb = crate::types::centroid(b);
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (p - ca) * (q - cb).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    if svd.singular_values[1] < 1e-12 * svd.singular_values[0].max(1e-300) {
        return None;
    }
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let rot = UnitQuaternion::from_matrix(&r);
    let t = cb.coords - rot * ca.coords;
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn kabsch_recovers_transform() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let a: Vec<Point3<f64>> = (0..20)
            .map(|_| Point3::new(rng.random(), rng.random(), rng.random()))
            .collect();
        let t = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, -0.2, 2.0));
        let b: Vec<Point3<f64>> = a.iter().map(|p| t * p).collect();
        let e = kabsch(&a, &b).unwrap();
        assert!((e.to_homogeneous() - t.to_homogeneous()).norm() < 1e-9);
        assert!(kabsch(&a[..2], &b[..2]).is_none());
    }

    #[test]
    fn descriptor_tree_is_exact() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let d: Vec<Vec<f32>> = (0..300)
            .map(|_| (0..33).map(|_| rng.random()).collect())
            .collect();
        let t = DescriptorTree::new(&d).unwrap();
        for _ in 0..20 {
            let q: Vec<f32> = (0..33).map(|_| rng.random()).collect();
            let bf = d
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    (
                        i,
                        v.iter()
                            .zip(&q)
                            .map(|(a, b)| (a - b) * (a - b))
                            .sum::<f32>(),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert_eq!(t.nearest(&q).unwrap().0, bf.0);
        }
    }

    #[test]
    fn brute_force_matching_is_exact_for_shot_sized_descriptors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let mk = |rng: &mut rand_chacha::ChaCha8Rng, n: usize| -> Descriptors {
            (0..n)
                .map(|_| Some((0..352).map(|_| rng.random::<f32>()).collect()))
                .collect()
        };
        let (a, b) = (mk(&mut rng, 40), mk(&mut rng, 70));
        let m = match_descriptors(&a, &b, f32::INFINITY).unwrap();
        assert_eq!(m.len(), 40);
        for c in &m {
            let q = a[c.source].as_ref().unwrap();
            let d2 = |v: &Vec<f32>| v.iter().zip(q).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
            let best = b
                .iter()
                .enumerate()
                .min_by(|x, y| d2(x.1.as_ref().unwrap()).total_cmp(&d2(y.1.as_ref().unwrap())))
                .unwrap()
                .0;
            assert_eq!(c.target, best);
        }
        // with a distance bound: the same nearest rows, those beyond the bound dropped
        let full: Vec<Correspondence> = m.clone();
        let mut d: Vec<f32> = full.iter().map(|c| c.distance2).collect();
        d.sort_by(f32::total_cmp);
        let bound = d[d.len() / 2];
        let mb = match_descriptors(&a, &b, bound).unwrap();
        let expect: Vec<Correspondence> =
            full.into_iter().filter(|c| c.distance2 < bound).collect();
        assert!(!expect.is_empty());
        assert_eq!(mb, expect);
        let short: Descriptors = vec![Some(vec![0.0; 10])];
        assert!(match_descriptors(&short, &b, 1.0).is_err());
    }

    #[test]
    fn gc_groups_consistent_matches() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let src: Vec<Point3<f64>> = (0..30)
            .map(|_| Point3::new(rng.random(), rng.random(), rng.random()))
            .collect();
        let t = Isometry3::new(Vector3::new(3.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 1.0));
        let tgt: Vec<Point3<f64>> = src.iter().map(|p| t * p).collect();
        let mut corr: Vec<Correspondence> = (0..20)
            .map(|i| Correspondence {
                source: i,
                target: i,
                distance2: 0.1,
            })
            .collect();
        for i in 20..30 {
            corr.push(Correspondence {
                source: i,
                target: (i * 7 + 3) % 30,
                distance2: 0.2,
            });
        }
        let h = geometric_consistency(&src, &tgt, &corr, &GcParams::default());
        assert!(h[0].group.len() >= 20);
        assert!((h[0].transform.translation.vector - t.translation.vector).norm() < 1e-6);
    }
}
