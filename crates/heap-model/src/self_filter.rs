//! Self-filter: remove scan points that lie on the machine (dissertation §4.3.2, step 1).
//!
//! The links are approximated by the boxes, cylinders and spheres of the URDF collision
//! tags. For a joint state the primitives are placed in the world once, together with a
//! coarse voxel grid over the machine's AABB whose cells hold a bit mask of the primitives
//! whose (inflated) AABB overlaps them. Each point is rejected against the machine AABB,
//! then by its cell's mask (usually empty), then against the per-primitive bounding
//! spheres, and only then tested exactly (primitive inflated by the margin).

use nalgebra::{Matrix3, Point3, Vector3};

use crate::error::{HeapError, Result};
use crate::kinematics::Data;
use crate::model::{Model, Shape};

#[derive(Debug, Clone, Copy)]
struct Placed {
    center: Vector3<f64>,
    r2: f64,
    rot_t: Matrix3<f64>,
    half: Vector3<f64>,
    kind: u8, // 0 box, 1 cylinder, 2 sphere
}

/// Primitives of the machine placed for one joint state, with a margin.
#[derive(Debug, Clone)]
pub struct SelfFilter {
    placed: Vec<Placed>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    margin: f64,
    cell_inv: f64,
    dims: [usize; 3],
    masks: Vec<u64>,
}

/// Upper bound on the number of grid cells.
const MAX_CELLS: f64 = 60_000.0;
/// Smallest cell edge (m).
const MIN_CELL: f64 = 0.2;

impl SelfFilter {
    /// Place every collision primitive of `model` with the link poses of `data` (run
    /// [`crate::forward_kinematics`] first), inflated by `margin` (m).
    ///
    /// # Errors
    /// [`HeapError::InvalidParameter`] for a negative or non-finite margin;
    /// [`HeapError::DataMismatch`] for a `data` of another model.
    pub fn new(model: &Model, data: &Data, margin: f64) -> Result<SelfFilter> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(HeapError::InvalidParameter {
                name: "margin",
                reason: format!("{margin} must be finite and >= 0"),
            });
        }
        if data.link_poses.len() != model.links.len() {
            return Err(HeapError::DataMismatch {
                model_links: model.links.len(),
                data_links: data.link_poses.len(),
            });
        }
        let mut placed = Vec::new();
        let mut boxes: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for (li, link) in model.links.iter().enumerate() {
            for s in &link.shapes {
                let pose = data.link_poses[li] * s.origin;
                let rot = pose.rotation.to_rotation_matrix().into_inner();
                let m = Vector3::repeat(margin);
                let (half, kind, extent) = match s.shape {
                    Shape::Box { half_extents } => {
                        let h = half_extents + m;
                        // world AABB half-size of a rotated box
                        let e = rot.abs() * h;
                        (h, 0u8, e)
                    }
                    Shape::Cylinder {
                        radius,
                        half_length,
                    } => {
                        let h =
                            Vector3::new(radius + margin, radius + margin, half_length + margin);
                        (h, 1, rot.abs() * h)
                    }
                    Shape::Sphere { radius } => {
                        let r = radius + margin;
                        (Vector3::repeat(r), 2, Vector3::repeat(r))
                    }
                };
                let r = match kind {
                    0 => half.norm(),
                    1 => half.x.hypot(half.z),
                    _ => half.x,
                };
                let c = pose.translation.vector;
                lo = lo.inf(&(c - extent));
                hi = hi.sup(&(c + extent));
                boxes.push((c - extent, c + extent));
                placed.push(Placed {
                    center: c,
                    r2: r * r,
                    rot_t: rot.transpose(),
                    half,
                    kind,
                });
            }
        }
        if placed.is_empty() {
            lo = Vector3::repeat(1.0);
            hi = Vector3::repeat(-1.0);
        }
        let (mut cell_inv, mut dims, mut masks) = (0.0, [0usize; 3], Vec::new());
        if !placed.is_empty() && placed.len() <= 64 {
            let size = hi - lo;
            let vol = size.x.max(MIN_CELL) * size.y.max(MIN_CELL) * size.z.max(MIN_CELL);
            let cell = (vol / MAX_CELLS).cbrt().max(MIN_CELL);
            cell_inv = 1.0 / cell;
            for k in 0..3 {
                dims[k] = ((size[k] * cell_inv).floor() as usize + 1).max(1);
            }
            masks = vec![0u64; dims[0] * dims[1] * dims[2]];
            for (si, (a, b)) in boxes.iter().enumerate() {
                let ia = [0, 1, 2].map(|k| {
                    (((a[k] - lo[k]) * cell_inv).floor().max(0.0) as usize).min(dims[k] - 1)
                });
                let ib = [0, 1, 2].map(|k| {
                    (((b[k] - lo[k]) * cell_inv).floor().max(0.0) as usize).min(dims[k] - 1)
                });
                for x in ia[0]..=ib[0] {
                    for y in ia[1]..=ib[1] {
                        for z in ia[2]..=ib[2] {
                            masks[(x * dims[1] + y) * dims[2] + z] |= 1u64 << si;
                        }
                    }
                }
            }
        }
        Ok(SelfFilter {
            placed,
            lo,
            hi,
            margin,
            cell_inv,
            dims,
            masks,
        })
    }

    /// The margin (m).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Number of placed primitives.
    pub fn num_primitives(&self) -> usize {
        self.placed.len()
    }

    /// True if `p` (root frame) lies inside a primitive inflated by the margin.
    /// Non-finite points are never "on the machine".
    #[inline]
    pub fn is_on_machine(&self, p: &Point3<f64>) -> bool {
        let v = p.coords;
        if !(v.x >= self.lo.x
            && v.x <= self.hi.x
            && v.y >= self.lo.y
            && v.y <= self.hi.y
            && v.z >= self.lo.z
            && v.z <= self.hi.z)
        {
            return false;
        }
        if self.masks.is_empty() {
            return self.placed.iter().any(|s| Self::inside(s, &v));
        }
        let ix = (((v.x - self.lo.x) * self.cell_inv) as usize).min(self.dims[0] - 1);
        let iy = (((v.y - self.lo.y) * self.cell_inv) as usize).min(self.dims[1] - 1);
        let iz = (((v.z - self.lo.z) * self.cell_inv) as usize).min(self.dims[2] - 1);
        let mut mask = self
            .masks
            .get((ix * self.dims[1] + iy) * self.dims[2] + iz)
            .copied()
            .unwrap_or(0);
        while mask != 0 {
            let si = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if Self::inside(&self.placed[si], &v) {
                return true;
            }
        }
        false
    }

    #[inline]
    fn inside(s: &Placed, v: &Vector3<f64>) -> bool {
        let d = v - s.center;
        if d.norm_squared() > s.r2 {
            return false;
        }
        let l = s.rot_t * d;
        match s.kind {
            0 => l.x.abs() <= s.half.x && l.y.abs() <= s.half.y && l.z.abs() <= s.half.z,
            1 => l.z.abs() <= s.half.z && l.x * l.x + l.y * l.y <= s.half.x * s.half.x,
            _ => true, // inside the bounding sphere == inside the sphere
        }
    }

    /// The points that are not on the machine (and finite), in input order.
    pub fn filter(&self, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
        let mut out = Vec::with_capacity(points.len());
        for p in points {
            if p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && !self.is_on_machine(p) {
                out.push(*p);
            }
        }
        out
    }

    /// Per point: `true` if it is kept by [`SelfFilter::filter`].
    pub fn keep_mask(&self, points: &[Point3<f64>]) -> Vec<bool> {
        points
            .iter()
            .map(|p| p.coords.iter().all(|x| x.is_finite()) && !self.is_on_machine(p))
            .collect()
    }
}
