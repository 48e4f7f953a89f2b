//! Euclidean and conditional Euclidean clustering (PCL-style), on a hash grid with
//! union-find: two points are in one cluster iff they are linked by a chain of
//! pairs closer than the tolerance (and, for the conditional variant, satisfying
//! the condition).

use crate::error::{PcError, Result, check_cloud};
use crate::hash::IntMap;
use nalgebra::{Point3, Vector3};

/// Parameters of the clustering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterParams {
    /// Max distance between linked points (m).
    pub tolerance: f64,
    /// Clusters with fewer points are rejected.
    pub min_points: usize,
    /// Clusters with more points are rejected.
    pub max_points: usize,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            tolerance: 0.10,
            min_points: 50,
            max_points: usize::MAX,
        }
    }
}

/// A partition of the input indices into accepted clusters and rejected points.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Clustering {
    /// Accepted clusters (sorted indices each), largest first.
    pub clusters: Vec<Vec<usize>>,
    /// Points of clusters outside the size bounds.
    pub rejected: Vec<usize>,
}

struct Dsu(Vec<u32>);
impl Dsu {
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let p = self.0[x as usize];
            self.0[x as usize] = self.0[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.0[hi as usize] = lo;
        }
    }
}

/// Euclidean clustering.
pub fn euclidean_clustering(points: &[Point3<f64>], p: &ClusterParams) -> Result<Clustering> {
    conditional_euclidean_clustering(points, p, |_, _| true)
}

/// Conditional Euclidean clustering: `cond(i, j)` must also hold for a link.
pub fn conditional_euclidean_clustering(
    points: &[Point3<f64>],
    p: &ClusterParams,
    mut cond: impl FnMut(usize, usize) -> bool,
) -> Result<Clustering> {
    if points.is_empty() {
        return Ok(Clustering::default());
    }
    check_cloud(points, "clustering input")?;
    if !(p.tolerance > 0.0 && p.tolerance.is_finite()) || p.min_points > p.max_points {
        return Err(PcError::InvalidParam(format!(
            "cluster parameters invalid: {p:?}"
        )));
    }
    let tol = p.tolerance;
    let t2 = tol * tol;
    let key = |q: &Point3<f64>| {
        (
            (q.x / tol).floor() as i64,
            (q.y / tol).floor() as i64,
            (q.z / tol).floor() as i64,
        )
    };
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    let keys: Vec<(i64, i64, i64)> = points.iter().map(key).collect();
    order.sort_unstable_by_key(|&i| keys[i as usize]);
    let mut cells: IntMap<(i64, i64, i64), (u32, u32)> =
        IntMap::with_capacity_and_hasher(points.len() / 4, Default::default());
    let mut s = 0usize;
    while s < order.len() {
        let k = keys[order[s] as usize];
        let mut e = s + 1;
        while e < order.len() && keys[order[e] as usize] == k {
            e += 1;
        }
        cells.insert(k, (s as u32, e as u32));
        s = e;
    }
    let mut dsu = Dsu((0..points.len() as u32).collect());
    // half of the 26-neighbourhood plus own cell => each pair of cells visited once
    let mut offs = Vec::new();
    for dx in -1i64..=1 {
        for dy in -1i64..=1 {
            for dz in -1i64..=1 {
                if (dx, dy, dz) > (0, 0, 0) {
                    offs.push((dx, dy, dz));
                }
            }
        }
    }
    for (&k, &(s0, e0)) in &cells {
        let own = &order[s0 as usize..e0 as usize];
        for (a, &i) in own.iter().enumerate() {
            for &j in &own[a + 1..] {
                link(points, &mut dsu, i, j, t2, &mut cond);
            }
        }
        for &(dx, dy, dz) in &offs {
            if let Some(&(s1, e1)) = cells.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                for &i in own {
                    for &j in &order[s1 as usize..e1 as usize] {
                        link(points, &mut dsu, i, j, t2, &mut cond);
                    }
                }
            }
        }
    }
    let mut groups: IntMap<u32, Vec<usize>> = IntMap::default();
    for i in 0..points.len() as u32 {
        let r = dsu.find(i);
        groups.entry(r).or_default().push(i as usize);
    }
    let mut out = Clustering::default();
    for (_, g) in groups {
        if g.len() >= p.min_points && g.len() <= p.max_points {
            out.clusters.push(g);
        } else {
            out.rejected.extend(g);
        }
    }
    out.clusters
        .sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out.rejected.sort_unstable();
    Ok(out)
}

#[inline]
fn link(
    points: &[Point3<f64>],
    dsu: &mut Dsu,
    i: u32,
    j: u32,
    t2: f64,
    cond: &mut impl FnMut(usize, usize) -> bool,
) {
    if (points[i as usize] - points[j as usize]).norm_squared() <= t2
        && dsu.find(i) != dsu.find(j)
        && cond(i as usize, j as usize)
    {
        dsu.union(i, j);
    }
}

/// The normal-alignment condition of §2.3.4: |n_i · n_j| ≥ cos(max_angle).
pub fn normals_aligned(
    normals: &[Vector3<f64>],
    max_angle: f64,
) -> impl FnMut(usize, usize) -> bool + '_ {
    let c = max_angle.cos();
    move |i, j| normals[i].dot(&normals[j]).abs() >= c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_blobs_two_clusters() {
        let mut pts = Vec::new();
        for i in 0..100 {
            pts.push(Point3::new(
                (i % 10) as f64 * 0.02,
                (i / 10) as f64 * 0.02,
                0.0,
            ));
            pts.push(Point3::new(
                1.0 + (i % 10) as f64 * 0.02,
                (i / 10) as f64 * 0.02,
                0.0,
            ));
        }
        pts.push(Point3::new(5.0, 5.0, 5.0));
        let c = euclidean_clustering(
            &pts,
            &ClusterParams {
                tolerance: 0.05,
                min_points: 10,
                max_points: 1000,
            },
        )
        .unwrap();
        assert_eq!(c.clusters.len(), 2);
        assert_eq!(c.clusters[0].len(), 100);
        assert_eq!(c.rejected, vec![200]);
    }

    #[test]
    fn conditional_splits_by_normals() {
        // two touching perpendicular plates
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push(Point3::new(i as f64 * 0.02, j as f64 * 0.02, 0.0));
                nrm.push(Vector3::z());
                pts.push(Point3::new(-0.02, j as f64 * 0.02, 0.02 + i as f64 * 0.02));
                nrm.push(Vector3::x());
            }
        }
        let p = ClusterParams {
            tolerance: 0.05,
            min_points: 10,
            max_points: 10_000,
        };
        assert_eq!(euclidean_clustering(&pts, &p).unwrap().clusters.len(), 1);
        let c = conditional_euclidean_clustering(&pts, &p, normals_aligned(&nrm, 0.3)).unwrap();
        assert_eq!(c.clusters.len(), 2);
    }
}
