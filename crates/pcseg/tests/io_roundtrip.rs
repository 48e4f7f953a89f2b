//! Round-trip properties of the file formats.
use nalgebra::{Point3, Vector3};
use pcseg::PointCloud;
use pcseg::io::*;
use proptest::prelude::*;

fn cloud_strategy() -> impl Strategy<Value = PointCloud> {
    (
        prop::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3, 0u8..=255), 0..60),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(v, with_n, with_c)| PointCloud {
            points: v.iter().map(|e| Point3::new(e.0, e.1, e.2)).collect(),
            normals: with_n.then(|| {
                v.iter()
                    .map(|e| Vector3::new(e.1, e.2, e.0).normalize())
                    .collect()
            }),
            colors: with_c.then(|| v.iter().map(|e| [e.3, e.3 / 2, 255 - e.3]).collect()),
        })
}

proptest! {
    #[test]
    fn ply_roundtrip(c in cloud_strategy(), ascii in any::<bool>()) {
        let mut v = Vec::new();
        write_ply_to(&mut v, &c, if ascii { Encoding::Ascii } else { Encoding::Binary }).unwrap();
        let r = read_ply_from(&v[..]).unwrap();
        // Rust's float Display is shortest-round-trip, so ASCII is exact too
        prop_assert_eq!(r, c.clone());
        // streaming reader yields the same vertices
        let streamed: Vec<Point3<f64>> = PlyReader::new(&v[..]).unwrap().map(|x| x.unwrap().point).collect();
        prop_assert_eq!(streamed, c.points);
    }

    #[test]
    fn pcd_roundtrip(c in cloud_strategy(), ascii in any::<bool>()) {
        let mut v = Vec::new();
        write_pcd_to(&mut v, &c, if ascii { Encoding::Ascii } else { Encoding::Binary }).unwrap();
        let r = read_pcd_from(&v[..]).unwrap();
        prop_assert_eq!(&r.points, &c.points);
        prop_assert_eq!(&r.normals, &c.normals);
        prop_assert_eq!(&r.colors, &c.colors);
    }

    #[test]
    fn xyz_roundtrip(c in cloud_strategy()) {
        let c = PointCloud { colors: None, ..c };
        let mut v = Vec::new();
        write_xyz_to(&mut v, &c).unwrap();
        let r = read_xyz_from(&v[..]).unwrap();
        prop_assert_eq!(r.points, c.points.clone());
        if !c.is_empty() { prop_assert_eq!(r.normals, c.normals); }
    }

    #[test]
    fn garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let mut with_header = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        with_header.extend(&bytes);
        let _ = read_ply_from(&with_header[..]);
        let _ = read_ply_from(&bytes[..]);
        let _ = read_pcd_from(&bytes[..]);
        let _ = read_stl_from(&bytes[..]);
        let _ = read_obj_from(&bytes[..]);
    }
}
