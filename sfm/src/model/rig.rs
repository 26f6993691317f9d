//! Rigs and frames of COLMAP 4.x models (`rigs.txt`, `frames.txt`).
//!
//! A rig groups sensors with fixed `sensor_from_rig` poses; a frame is one capture of a rig with
//! a `rig_from_world` pose, listing the data (images) it holds. COLMAP 3.x models have neither.

use sherd_geometry::Rigid3;

id_type!(
    /// A rig id (COLMAP 4.x `rig_t`).
    RigId(u32)
);
id_type!(
    /// A frame id (COLMAP 4.x `frame_t`).
    FrameId(u32)
);

/// A sensor: its type as COLMAP writes it (`CAMERA`, `IMU`) and its id (a camera id for cameras).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SensorRef {
    /// Sensor type (`CAMERA`, `IMU`).
    pub kind: String,
    /// Sensor id (a camera id for cameras).
    pub id: u32,
}

impl SensorRef {
    /// The camera sensor with camera id `id`.
    pub fn camera(id: u32) -> Self {
        Self {
            kind: "CAMERA".to_string(),
            id,
        }
    }

    /// True for a camera sensor.
    pub fn is_camera(&self) -> bool {
        self.kind == "CAMERA"
    }
}

/// A non-reference sensor of a rig, with its `sensor_from_rig` pose when known.
#[derive(Debug, Clone, PartialEq)]
pub struct RigSensor {
    /// The sensor.
    pub sensor: SensorRef,
    /// Its pose relative to the rig, when known.
    pub sensor_from_rig: Option<Rigid3>,
}

/// A rig: the reference sensor (whose frame is the rig frame) and the other sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Rig id.
    pub id: RigId,
    /// The reference sensor (its frame is the rig frame).
    pub ref_sensor: SensorRef,
    /// The other sensors.
    pub sensors: Vec<RigSensor>,
}

impl Rig {
    /// `sensor_from_rig` of a sensor: identity for the reference sensor.
    pub fn sensor_from_rig(&self, sensor: &SensorRef) -> Option<Rigid3> {
        if *sensor == self.ref_sensor {
            return Some(Rigid3::identity());
        }
        self.sensors
            .iter()
            .find(|s| s.sensor == *sensor)
            .and_then(|s| s.sensor_from_rig)
    }
}

/// A frame: one capture of a rig, with the data ids (image ids for cameras) of its sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Frame id.
    pub id: FrameId,
    /// The rig captured.
    pub rig_id: RigId,
    /// The rig's pose: world to rig.
    pub rig_from_world: Rigid3,
    /// Per sensor, its data id (an image id for cameras).
    pub data_ids: Vec<(SensorRef, u64)>,
}

/// Gives each unregistered image that a posed frame holds the pose `sensor_from_rig *
/// rig_from_world` (COLMAP 4.x stores poses on frames; 3.x models have no frames).
pub(crate) fn poses_from_frames(rec: &mut super::Reconstruction) {
    for frame in rec.frames.values() {
        let Some(rig) = rec.rigs.get(&frame.rig_id) else {
            continue;
        };
        for (sensor, data_id) in &frame.data_ids {
            if !sensor.is_camera() {
                continue;
            }
            let Ok(image_id) = u32::try_from(*data_id) else {
                continue;
            };
            let Some(image) = rec.images.get_mut(&super::ImageId(image_id)) else {
                continue;
            };
            if image.registered {
                continue;
            }
            if let Some(sensor_from_rig) = rig.sensor_from_rig(sensor) {
                image.cam_from_world = sensor_from_rig * frame.rig_from_world;
                image.registered = true;
            }
        }
    }
}
