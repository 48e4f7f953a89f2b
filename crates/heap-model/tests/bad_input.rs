//! Bad input never panics: malformed URDF, loops, missing inertia, bad mimic, NaN joints.

use heap_model::{Data, HEAP_URDF, HeapError, Model, forward_kinematics, frame_jacobian};
use proptest::prelude::*;

fn err(urdf: &str) -> HeapError {
    Model::from_urdf_str(urdf).expect_err("must be rejected")
}

const LINK: &str = r#"<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>"#;

fn two_links(joint_extra: &str, jtype: &str, child_inertial: &str) -> String {
    format!(
        r#"<robot name="r"><link name="a">{LINK}</link><link name="b">{child_inertial}</link>
        <joint name="j" type="{jtype}"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/>{joint_extra}</joint></robot>"#
    )
}

#[test]
fn specific_defects_have_specific_errors() {
    assert!(matches!(
        err("<robot name=\"r\"><link name="),
        HeapError::UrdfParse(_)
    ));
    assert!(matches!(err("not xml at all"), HeapError::UrdfParse(_)));
    assert!(
        matches!(err(&two_links("", "revolute", "")), HeapError::InvalidInertia { link, .. } if link == "b")
    );
    let zero = r#"<inertial><mass value="0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>"#;
    assert!(matches!(
        err(&two_links("", "prismatic", zero)),
        HeapError::InvalidInertia { .. }
    ));
    let not_pd = r#"<inertial><mass value="2"/><inertia ixx="1" ixy="0" ixz="0" iyy="-1" iyz="0" izz="1"/></inertial>"#;
    assert!(matches!(
        err(&two_links("", "revolute", not_pd)),
        HeapError::InvalidInertia { .. }
    ));
    assert!(
        matches!(err(&two_links("", "floating", LINK)), HeapError::UnsupportedJoint { kind, .. } if kind == "floating")
    );
    assert!(matches!(
        err(&two_links("", "planar", LINK)),
        HeapError::UnsupportedJoint { .. }
    ));
    assert!(matches!(
        err(&two_links(r#"<mimic joint="nope"/>"#, "revolute", LINK)),
        HeapError::BadMimic { .. }
    ));
    assert!(matches!(
        err(&two_links(r#"<mimic joint="j"/>"#, "revolute", LINK)),
        HeapError::BadMimic { .. }
    ));
    // fixed child may be massless (a frame)
    assert!(Model::from_urdf_str(&two_links("", "fixed", "")).is_ok());
    // loop: a -> b -> a
    let looped = format!(
        r#"<robot name="r"><link name="a">{LINK}</link><link name="b">{LINK}</link>
        <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#
    );
    assert!(matches!(err(&looped), HeapError::NotATree(_)));
    let two_parents = format!(
        r#"<robot name="r"><link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>
        <joint name="j1" type="fixed"><parent link="a"/><child link="c"/></joint>
        <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint></robot>"#
    );
    assert!(matches!(err(&two_parents), HeapError::NotATree(_)));
    let unknown = format!(
        r#"<robot name="r"><link name="a">{LINK}</link>
        <joint name="j1" type="fixed"><parent link="a"/><child link="zz"/></joint></robot>"#
    );
    assert!(matches!(err(&unknown), HeapError::UnknownLink { .. }));
    assert!(matches!(
        err(r#"<robot name="r"></robot>"#),
        HeapError::EmptyModel
    ));
    let empty_limits = two_links("", "revolute", LINK)
        .replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="1""#);
    assert!(matches!(err(&empty_limits), HeapError::InvalidJoint { .. }));
    let zero_axis = two_links("", "revolute", LINK).replace(r#"xyz="0 0 1""#, r#"xyz="0 0 0""#);
    assert!(matches!(err(&zero_axis), HeapError::InvalidJoint { .. }));
    let mesh = two_links(
        "",
        "fixed",
        r#"<collision><geometry><mesh filename="x.stl"/></geometry></collision>"#,
    );
    assert!(matches!(err(&mesh), HeapError::UnsupportedGeometry { .. }));
    // messages name what and where
    let msg = err(&two_links("", "revolute", "")).to_string();
    assert!(msg.contains('b') && msg.contains("inertia"), "{msg}");
}

#[test]
fn nan_and_wrong_length_joint_vectors() {
    let model = Model::heap().unwrap();
    let mut data = Data::new(&model);
    let mut q = model.neutral();
    q[2] = f64::NAN;
    assert!(matches!(
        forward_kinematics(&model, &mut data, &q),
        Err(HeapError::NonFiniteJoint { index: 2, .. })
    ));
    assert!(matches!(
        forward_kinematics(&model, &mut data, &q[..3]),
        Err(HeapError::DimensionMismatch { .. })
    ));
    let other = Model::from_urdf_str(&two_links("", "revolute", LINK)).unwrap();
    let mut small = Data::new(&other);
    assert!(forward_kinematics(&model, &mut small, &model.neutral()).is_err());
    assert!(frame_jacobian(&model, &mut data, 10_000).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]

    /// Truncating or corrupting the HEAP URDF at random places never panics.
    #[test]
    fn corrupted_urdf_never_panics(cut in 0usize..HEAP_URDF.len(), junk in "[<>/\"= a-z0-9.-]{0,12}") {
        let mut s = HEAP_URDF[..cut].to_string();
        s.push_str(&junk);
        s.push_str(&HEAP_URDF[cut..(cut + 40).min(HEAP_URDF.len())]);
        let _ = Model::from_urdf_str(&s);
    }

    /// Arbitrary strings never panic.
    #[test]
    fn arbitrary_text_never_panics(s in "\\PC{0,200}") {
        let _ = Model::from_urdf_str(&s);
    }

    /// Non-finite joint states are errors naming the coordinate.
    #[test]
    fn non_finite_q_is_error(i in 0usize..8, v in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]) {
        let model = Model::heap().unwrap();
        let mut data = Data::new(&model);
        let mut q = model.neutral();
        q[i] = v;
        let is_expected = matches!(forward_kinematics(&model, &mut data, &q), Err(HeapError::NonFiniteJoint { index, .. }) if index == i);
        prop_assert!(is_expected);
    }
}
