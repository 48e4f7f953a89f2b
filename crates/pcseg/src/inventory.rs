//! Object inventory (§4.3.5): every object with id, globally referenced cloud,
//! centroid and optional mesh; grasp/release bookkeeping with
//! T = T_release · T_grasp⁻¹ (eq. 4.3) and realignment through the ICP port.

use crate::error::{PcError, Result, check_cloud};
use crate::registration::Align;
use crate::types::{Mesh, centroid};
use nalgebra::{Isometry3, Point3};

/// Where an object is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectState {
    /// Lying in the map.
    InMap,
    /// Held by the gripper, with the gripper pose in the map at grasp time.
    Grasped {
        /// T_MG at grasp.
        t_map_gripper_grasp: Isometry3<f64>,
    },
}

/// One tracked object.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Unique id.
    pub id: u64,
    /// Points in the map frame.
    pub cloud: Vec<Point3<f64>>,
    /// Mean of the cloud when the object was added, moved rigidly with the object ever
    /// since: the material point the inventory tracks. A cloud replaced by
    /// [`Inventory::replace_cloud`] keeps it (so it can then differ from the new mean).
    pub centroid: Point3<f64>,
    /// Mesh in the map frame, when reconstructed.
    pub mesh: Option<Mesh>,
    /// State.
    pub state: ObjectState,
}

/// The inventory; ids are never reused.
#[derive(Debug, Clone, Default)]
pub struct Inventory {
    objects: Vec<Object>,
    next_id: u64,
}

impl Inventory {
    /// An empty inventory.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a segment as a new object; returns its id.
    pub fn add(&mut self, cloud: Vec<Point3<f64>>, mesh: Option<Mesh>) -> Result<u64> {
        check_cloud(&cloud, "inventory object")?;
        let id = self.next_id;
        self.next_id += 1;
        self.objects.push(Object {
            id,
            centroid: centroid(&cloud),
            cloud,
            mesh,
            state: ObjectState::InMap,
        });
        Ok(id)
    }

    /// All objects (every object is accounted for: in the map or grasped).
    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Object by id.
    pub fn get(&self, id: u64) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    fn get_mut(&mut self, id: u64) -> Result<&mut Object> {
        self.objects
            .iter_mut()
            .find(|o| o.id == id)
            .ok_or_else(|| PcError::InvalidParam(format!("no object with id {id}")))
    }

    /// The object whose centroid is closest to `p`, if any.
    pub fn nearest(&self, p: &Point3<f64>) -> Option<&Object> {
        self.objects
            .iter()
            .min_by(|a, b| (a.centroid - p).norm().total_cmp(&(b.centroid - p).norm()))
    }

    /// Records a grasp with the gripper pose T_MG^grasp.
    pub fn grasp(&mut self, id: u64, t_map_gripper: Isometry3<f64>) -> Result<()> {
        let o = self.get_mut(id)?;
        if let ObjectState::Grasped { .. } = o.state {
            return Err(PcError::InvalidParam(format!(
                "object {id} is already grasped"
            )));
        }
        o.state = ObjectState::Grasped {
            t_map_gripper_grasp: t_map_gripper,
        };
        Ok(())
    }

    /// Records the release at T_MG^release: applies T = T_release · T_grasp⁻¹ (eq. 4.3)
    /// to the cloud, centroid and mesh; returns T.
    pub fn release(&mut self, id: u64, t_map_gripper: Isometry3<f64>) -> Result<Isometry3<f64>> {
        let o = self.get_mut(id)?;
        let ObjectState::Grasped {
            t_map_gripper_grasp,
        } = o.state
        else {
            return Err(PcError::InvalidParam(format!("object {id} is not grasped")));
        };
        let t = t_map_gripper * t_map_gripper_grasp.inverse();
        apply(o, &t);
        o.state = ObjectState::InMap;
        Ok(t)
    }

    /// Realigns an object to the current map through the ICP port (after a rescan);
    /// returns the correction applied.
    pub fn realign(
        &mut self,
        id: u64,
        map: &[Point3<f64>],
        icp: &dyn Align,
    ) -> Result<Isometry3<f64>> {
        check_cloud(map, "realignment map")?;
        let o = self.get_mut(id)?;
        let r = icp.align(&o.cloud, map, &Isometry3::identity());
        apply(o, &r.transform);
        Ok(r.transform)
    }

    /// Applies a rigid correction `t` (map frame) to an object lying in the map: its
    /// cloud, centroid and mesh move by `t` (e.g. the result of an external realignment).
    ///
    /// # Errors
    /// [`PcError::InvalidParam`] if there is no such object, it is grasped, or `t` is
    /// not finite.
    pub fn transform(&mut self, id: u64, t: &Isometry3<f64>) -> Result<()> {
        let finite = t.translation.vector.iter().all(|v| v.is_finite())
            && t.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(PcError::InvalidParam(format!(
                "correction of object {id} is not finite"
            )));
        }
        let o = self.get_mut(id)?;
        if let ObjectState::Grasped { .. } = o.state {
            return Err(PcError::InvalidParam(format!(
                "object {id} is grasped; correct it after the release"
            )));
        }
        apply(o, t);
        Ok(())
    }

    /// Replaces the cloud of an object lying in the map (e.g. cleaned of stray points and
    /// merged with a rescan at its realigned pose). The centroid stays where it is — it is
    /// the material point the object tracks, not the mean of whatever cloud it holds — and
    /// the mesh, no longer matching the cloud, is dropped.
    ///
    /// # Errors
    /// [`PcError::InvalidParam`] if there is no such object or it is grasped; the cloud
    /// errors of [`Inventory::add`] (empty, non-finite). The object is unchanged then.
    pub fn replace_cloud(&mut self, id: u64, cloud: Vec<Point3<f64>>) -> Result<()> {
        check_cloud(&cloud, "replacement cloud")?;
        let o = self.get_mut(id)?;
        if let ObjectState::Grasped { .. } = o.state {
            return Err(PcError::InvalidParam(format!(
                "object {id} is grasped; replace its cloud after the release"
            )));
        }
        o.cloud = cloud;
        o.mesh = None;
        Ok(())
    }

    /// Map points to remove when `id` is grasped: indices within `r_obj` (1 m) of its centroid.
    pub fn removal_indices(&self, id: u64, map: &[Point3<f64>], r_obj: f64) -> Result<Vec<usize>> {
        let o = self
            .get(id)
            .ok_or_else(|| PcError::InvalidParam(format!("no object with id {id}")))?;
        Ok(crate::filters::crop_sphere(map, &o.centroid, r_obj))
    }
}

fn apply(o: &mut Object, t: &Isometry3<f64>) {
    for p in &mut o.cloud {
        *p = t * *p;
    }
    o.centroid = t * o.centroid;
    if let Some(m) = &mut o.mesh {
        for v in &mut m.vertices {
            *v = t * *v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn grasp_release_moves_object_rigidly() {
        let mut inv = Inventory::new();
        let cloud = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.2, 0.1, 0.3),
            Point3::new(0.9, -0.1, 0.2),
        ];
        let id = inv.add(cloud.clone(), None).unwrap();
        let g = Isometry3::new(Vector3::new(1.0, 0.0, 1.0), Vector3::new(0.0, 0.0, 0.3));
        let r = Isometry3::new(Vector3::new(4.0, 2.0, 1.2), Vector3::new(0.0, 0.0, -1.0));
        inv.grasp(id, g).unwrap();
        assert!(inv.grasp(id, g).is_err());
        let t = inv.release(id, r).unwrap();
        let o = inv.get(id).unwrap();
        // the object keeps its pose relative to the gripper
        for (a, b) in cloud.iter().zip(&o.cloud) {
            assert!(((g.inverse() * a) - (r.inverse() * b)).norm() < 1e-12);
        }
        assert!((o.centroid - t * centroid(&cloud)).norm() < 1e-12);
        assert!(inv.release(id, r).is_err());
        assert_eq!(inv.objects().len(), 1);
    }

    #[test]
    fn transform_and_replace_cloud_edit_one_object_in_the_map() {
        let mut inv = Inventory::new();
        let a = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let b = vec![Point3::new(5.0, 5.0, 0.0), Point3::new(5.0, 6.0, 0.0)];
        let ia = inv.add(a.clone(), None).unwrap();
        let ib = inv.add(b.clone(), None).unwrap();
        let t = Isometry3::new(Vector3::new(0.5, -1.0, 0.2), Vector3::new(0.0, 0.0, 0.7));
        inv.transform(ia, &t).unwrap();
        let oa = inv.get(ia).unwrap();
        for (p, q) in a.iter().zip(&oa.cloud) {
            assert!((t * p - q).norm() < 1e-12);
        }
        assert!((oa.centroid - t * Point3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        // the other object is untouched
        assert_eq!(inv.get(ib).unwrap().cloud, b);
        // a new cloud: the tracked point stays, the mean moves
        let c_before = inv.get(ia).unwrap().centroid;
        let fresh = vec![Point3::new(3.0, 0.0, 0.0), Point3::new(3.0, 1.0, 1.0)];
        inv.replace_cloud(ia, fresh.clone()).unwrap();
        let oa = inv.get(ia).unwrap();
        assert_eq!(oa.cloud, fresh);
        assert_eq!(oa.centroid, c_before);
        // bad edits leave the object as it was
        assert!(inv.replace_cloud(ia, Vec::new()).is_err());
        assert!(
            inv.replace_cloud(ia, vec![Point3::new(f64::NAN, 0.0, 0.0)])
                .is_err()
        );
        assert!(inv.replace_cloud(99, fresh.clone()).is_err());
        let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
        assert!(inv.transform(ia, &nan).is_err());
        assert_eq!(inv.get(ia).unwrap().cloud, fresh);
        // a held object is edited only after its release
        inv.grasp(ib, Isometry3::identity()).unwrap();
        assert!(inv.transform(ib, &t).is_err());
        assert!(inv.replace_cloud(ib, fresh).is_err());
        inv.release(ib, Isometry3::identity()).unwrap();
        assert_eq!(inv.get(ib).unwrap().cloud, b);
    }
}
