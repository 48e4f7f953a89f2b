//! Bad input is a typed error, never a panic.
#![allow(clippy::needless_range_loop)]
use nalgebra::DVector;
use proptest::prelude::*;
use sea_mpc::{Data, Model, SeaMpcError, dynamics};

const PENDULUM: &str = r#"<robot name="p"><link name="base"/>
<joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
<limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
<link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="MASS"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link></robot>"#;

#[test]
fn missing_inertia_is_typed_error() {
    let urdf = r#"<robot name="p"><link name="base"/>
<joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
<limit lower="-3" upper="3" effort="10" velocity="5"/></joint><link name="arm"/></robot>"#;
    match Model::from_urdf_str(urdf) {
        Err(SeaMpcError::MissingInertia { joint, link }) => {
            assert_eq!(joint, "j");
            assert_eq!(link, "arm");
        }
        other => panic!("expected MissingInertia, got {other:?}"),
    }
}

#[test]
fn negative_mass_and_loops_and_garbage() {
    assert!(matches!(
        Model::from_urdf_str(&PENDULUM.replace("MASS", "-1")),
        Err(SeaMpcError::InvalidInertia { .. })
    ));
    let looped = r#"<robot name="l"><link name="a"/><link name="b"/>
<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
<joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
    assert!(matches!(
        Model::from_urdf_str(looped),
        Err(SeaMpcError::UrdfStructure(_))
    ));
    assert!(matches!(
        Model::from_urdf_str("<robot"),
        Err(SeaMpcError::UrdfParse(_))
    ));
}

#[test]
fn nan_state_is_error() {
    let m = Model::from_urdf_str(&PENDULUM.replace("MASS", "2")).unwrap();
    let mut d = Data::new(&m);
    let q = DVector::from_vec(vec![f64::NAN]);
    let z = DVector::zeros(1);
    assert!(matches!(
        dynamics::rnea(&m, &mut d, &q, &z, &z),
        Err(SeaMpcError::NonFinite {
            what: "q",
            index: 0
        })
    ));
    let q2 = DVector::zeros(2);
    assert!(matches!(
        dynamics::crba(&m, &mut d, &q2),
        Err(SeaMpcError::Dimension { .. })
    ));
}

proptest! {
    #[test]
    fn arbitrary_text_never_panics(s in ".{0,200}") {
        let _ = Model::from_urdf_str(&s);
    }
    #[test]
    fn arbitrary_states_never_panic(x in prop::collection::vec(prop::num::f64::ANY, 0..3)) {
        let m = Model::from_urdf_str(&PENDULUM.replace("MASS", "2")).unwrap();
        let mut d = Data::new(&m);
        let v = DVector::from_vec(x);
        let _ = dynamics::rnea(&m, &mut d, &v, &v, &v);
        let _ = dynamics::aba(&m, &mut d, &v, &v, &v);
    }
}
