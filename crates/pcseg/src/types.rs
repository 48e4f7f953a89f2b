//! Core data types: point clouds with optional attributes and triangle meshes.

use nalgebra::{Isometry3, Point3, Vector3};

/// A point cloud with optional per-point normals and colours.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions (m).
    pub points: Vec<Point3<f64>>,
    /// Optional unit normals, one per point.
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Optional RGB colours, one per point.
    pub colors: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    /// A cloud of bare points.
    pub fn from_points(points: Vec<Point3<f64>>) -> Self {
        Self {
            points,
            normals: None,
            colors: None,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The sub-cloud of the given indices (attributes follow).
    pub fn select(&self, idx: &[usize]) -> Self {
        Self {
            points: idx.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| idx.iter().map(|&i| n[i]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|c| idx.iter().map(|&i| c[i]).collect()),
        }
    }

    /// Applies a rigid transform to points and normals in place.
    pub fn transform(&mut self, t: &Isometry3<f64>) {
        for p in &mut self.points {
            *p = t * *p;
        }
        if let Some(n) = &mut self.normals {
            for v in n {
                *v = t.rotation * *v;
            }
        }
    }
}

/// A triangle mesh: vertices and counter-clockwise (outward) triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (m).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Centroid of a non-empty point slice (origin for an empty one).
pub fn centroid(points: &[Point3<f64>]) -> Point3<f64> {
    if points.is_empty() {
        return Point3::origin();
    }
    let s: Vector3<f64> = points.iter().map(|p| p.coords).sum();
    Point3::from(s / points.len() as f64)
}

/// Axis-aligned bounding box (min, max) of a non-empty slice.
pub fn bounding_box(points: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}
