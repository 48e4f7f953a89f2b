//! A static 3-D k-d tree over a point slice (k-nearest and radius queries).
//!
//! Built once by median splits on the axis of largest extent; leaves hold up to
//! 16 indices. Duplicated points are fine (no split-plane degeneracy issues).

use nalgebra::Point3;

const LEAF: usize = 16;

#[derive(Debug, Clone)]
enum Node {
    Leaf {
        start: u32,
        end: u32,
    },
    Split {
        axis: u8,
        value: f64,
        left: u32,
        right: u32,
    },
}

/// A k-d tree referencing points by index.
#[derive(Debug, Clone)]
pub struct KdTree {
    pts: Vec<[f64; 3]>,
    idx: Vec<u32>,
    nodes: Vec<Node>,
}

impl KdTree {
    /// Builds the tree. Non-finite points are not checked here (callers validate).
    pub fn new(points: &[Point3<f64>]) -> Self {
        let pts: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let mut idx: Vec<u32> = (0..pts.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * pts.len() / LEAF + 2);
        if !pts.is_empty() {
            let n = idx.len();
            build(&pts, &mut idx, 0, n, &mut nodes);
        }
        Self { pts, idx, nodes }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// Indices of all points within `radius` of `q` (unsorted), appended to `out`
    /// (which is cleared first).
    pub fn radius(&self, q: &Point3<f64>, radius: f64, out: &mut Vec<usize>) {
        out.clear();
        if self.nodes.is_empty() {
            return;
        }
        let q = [q.x, q.y, q.z];
        let r2 = radius * radius;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(ni) = stack.pop() {
            match self.nodes[ni as usize] {
                Node::Leaf { start, end } => {
                    for &i in &self.idx[start as usize..end as usize] {
                        if d2(&self.pts[i as usize], &q) <= r2 {
                            out.push(i as usize);
                        }
                    }
                }
                Node::Split {
                    axis,
                    value,
                    left,
                    right,
                } => {
                    let d = q[axis as usize] - value;
                    if d <= radius {
                        stack.push(left);
                    }
                    if d >= -radius {
                        stack.push(right);
                    }
                }
            }
        }
    }

    /// The `k` nearest neighbours of `q` as (index, squared distance), sorted by distance.
    pub fn knn(&self, q: &Point3<f64>, k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        if self.nodes.is_empty() || k == 0 {
            return;
        }
        let q = [q.x, q.y, q.z];
        self.knn_rec(0, &q, k, out);
    }

    fn knn_rec(&self, ni: u32, q: &[f64; 3], k: usize, out: &mut Vec<(usize, f64)>) {
        match self.nodes[ni as usize] {
            Node::Leaf { start, end } => {
                for &i in &self.idx[start as usize..end as usize] {
                    let d = d2(&self.pts[i as usize], q);
                    if out.len() < k {
                        let pos = out.partition_point(|e| e.1 <= d);
                        out.insert(pos, (i as usize, d));
                    } else if d < out[k - 1].1 {
                        out.pop();
                        let pos = out.partition_point(|e| e.1 <= d);
                        out.insert(pos, (i as usize, d));
                    }
                }
            }
            Node::Split {
                axis,
                value,
                left,
                right,
            } => {
                let d = q[axis as usize] - value;
                let (near, far) = if d <= 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                self.knn_rec(near, q, k, out);
                if out.len() < k || d * d < out[out.len() - 1].1 {
                    self.knn_rec(far, q, k, out);
                }
            }
        }
    }

    /// Nearest neighbour of `q` as (index, squared distance), `None` when empty.
    pub fn nearest(&self, q: &Point3<f64>) -> Option<(usize, f64)> {
        let mut out = Vec::with_capacity(1);
        self.knn(q, 1, &mut out);
        out.first().copied()
    }
}

fn d2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

fn build(
    pts: &[[f64; 3]],
    idx: &mut [u32],
    start: usize,
    end: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let me = nodes.len() as u32;
    let slice = &mut idx[start..end];
    if slice.len() <= LEAF {
        nodes.push(Node::Leaf {
            start: start as u32,
            end: end as u32,
        });
        return me;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in slice.iter() {
        for a in 0..3 {
            lo[a] = lo[a].min(pts[i as usize][a]);
            hi[a] = hi[a].max(pts[i as usize][a]);
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    if hi[axis] - lo[axis] <= 0.0 {
        // all points identical: one (possibly big) leaf
        nodes.push(Node::Leaf {
            start: start as u32,
            end: end as u32,
        });
        return me;
    }
    let mid = slice.len() / 2;
    slice.select_nth_unstable_by(mid, |&a, &b| {
        pts[a as usize][axis].total_cmp(&pts[b as usize][axis])
    });
    let value = pts[slice[mid] as usize][axis];
    nodes.push(Node::Leaf { start: 0, end: 0 });
    let left = build(pts, idx, start, start + mid, nodes);
    let right = build(pts, idx, start + mid, end, nodes);
    nodes[me as usize] = Node::Split {
        axis: axis as u8,
        value,
        left,
        right,
    };
    me
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn knn_and_radius_match_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<Point3<f64>> = (0..2000)
            .map(|_| Point3::new(rng.random(), rng.random(), rng.random::<f64>() * 0.1))
            .collect();
        let t = KdTree::new(&pts);
        let mut out = Vec::new();
        let mut rout = Vec::new();
        for _ in 0..50 {
            let q = Point3::new(rng.random(), rng.random(), rng.random::<f64>() * 0.1);
            t.knn(&q, 7, &mut out);
            let mut bf: Vec<(usize, f64)> = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - q).norm_squared()))
                .collect();
            bf.sort_by(|a, b| a.1.total_cmp(&b.1));
            for j in 0..7 {
                assert!((out[j].1 - bf[j].1).abs() < 1e-15);
            }
            t.radius(&q, 0.1, &mut rout);
            let mut bfr: Vec<usize> = bf.iter().filter(|e| e.1 <= 0.01).map(|e| e.0).collect();
            rout.sort();
            bfr.sort();
            assert_eq!(rout, bfr);
        }
    }

    #[test]
    fn duplicates_do_not_break_tree() {
        let pts = vec![Point3::new(1.0, 2.0, 3.0); 500];
        let t = KdTree::new(&pts);
        let mut out = Vec::new();
        t.radius(&Point3::new(1.0, 2.0, 3.0), 1e-9, &mut out);
        assert_eq!(out.len(), 500);
        assert_eq!(t.nearest(&Point3::origin()).map(|e| e.0 < 500), Some(true));
    }
}
