//! What stands on the track besides the agent: the shared description that the world
//! (obstacles, bots) produces and the sensors (cameras, LiDAR) and collision checks consume.

use crate::geometry::{OrientedRect, Pose};

/// What kind of thing an object is (decides how the camera draws it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    /// A static obstacle box (`box_obstacle`: 0.4 × 0.3 × 0.25 m).
    Box,
    /// A bot car (DeepRacer body: 0.3235 × 0.1961 m, about 0.19 m tall).
    BotCar,
}

/// One object in the world, at its true pose this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneObject {
    pub kind: ObjectKind,
    /// Centre of the footprint on the floor, yaw along the object's length.
    pub pose: Pose,
    /// Drawn size: length along the pose's x axis, width across, height above the floor (m).
    pub length: f64,
    pub width: f64,
    pub height: f64,
}

impl SceneObject {
    /// The drawn footprint (what the camera and LiDAR see).
    pub fn footprint(&self) -> OrientedRect {
        OrientedRect::new(self.pose, self.length, self.width)
    }
}
