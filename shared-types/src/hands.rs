//! Hand poses, the output of pose-node: per physical hand, the 21 MediaPipe keypoints, world
//! landmarks, handedness scores and the wrist pose in the camera frame; and the hand
//! measurements every stage agrees on (the hand's size in the image, the palm's lengths).

use crate::message::Tag;
use crate::message::{MessageError, MessageHeader};
use crate::zero_copy::zero_copy_send;

/// Number of MediaPipe hand keypoints.
pub const KEYPOINTS: usize = 21;

/// MediaPipe's keypoint indices: 0 wrist; 1-4 thumb (CMC, MCP, IP, TIP); 5-8 index (MCP, PIP,
/// DIP, TIP); 9-12 middle; 13-16 ring; 17-20 pinky.
pub mod kp {
    /// Wrist.
    pub const WRIST: usize = 0;
    /// Thumb tip.
    pub const THUMB_TIP: usize = 4;
    /// Index finger MCP (knuckle).
    pub const INDEX_MCP: usize = 5;
    /// Index finger tip.
    pub const INDEX_TIP: usize = 8;
    /// Middle finger MCP.
    pub const MIDDLE_MCP: usize = 9;
    /// Ring finger MCP.
    pub const RING_MCP: usize = 13;
    /// Pinky MCP.
    pub const PINKY_MCP: usize = 17;
    /// Pinky tip.
    pub const PINKY_TIP: usize = 20;
}

fn dist2<T: Copy + Into<f64>>(a: [T; 2], b: [T; 2]) -> f64 {
    (a[0].into() - b[0].into()).hypot(a[1].into() - b[1].into())
}

/// The hand's size in the image, pixels: the wrist to middle-finger MCP distance. Gestures are
/// measured in this unit so they work at any distance from the camera.
pub fn hand_size_px<T: Copy + Into<f64>>(keypoints_px: &[[T; 2]; KEYPOINTS]) -> f64 {
    dist2(keypoints_px[kp::WRIST], keypoints_px[kp::MIDDLE_MCP])
}

/// The image distance between keypoints `a` and `b` in hand sizes ([`hand_size_px`]); `None`
/// for a hand under 1 px or a non-finite keypoint.
pub fn keypoint_distance_in_hand_sizes<T: Copy + Into<f64>>(
    keypoints_px: &[[T; 2]; KEYPOINTS],
    a: usize,
    b: usize,
) -> Option<f64> {
    let size = hand_size_px(keypoints_px);
    let d = dist2(keypoints_px[a], keypoints_px[b]);
    (size > 1.0 && d.is_finite()).then(|| d / size)
}

/// The bones of the fingers, as pairs of MediaPipe keypoints (wrist to each finger's base,
/// then along the finger): what a drawing of the hand joins, the pieces a gesture bends.
pub const FINGER_BONES: [(usize, usize); 20] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (5, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (9, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (13, 17),
    (17, 18),
    (18, 19),
    (19, 20),
];

/// The palm segments whose lengths measure the hand: wrist to each MCP, and index MCP to pinky MCP.
pub const PALM_SEGMENTS: [(usize, usize); 5] = [
    (kp::WRIST, kp::INDEX_MCP),
    (kp::WRIST, kp::MIDDLE_MCP),
    (kp::WRIST, kp::RING_MCP),
    (kp::WRIST, kp::PINKY_MCP),
    (kp::INDEX_MCP, kp::PINKY_MCP),
];

/// The palm's summed segment lengths ([`PALM_SEGMENTS`]) in the image plane: from the world
/// landmarks' x and y (metres, the same foreshortening as the pixels) and from the keypoints
/// (pixels). Their ratio, with the focal length, gives the hand's distance from the camera.
pub fn palm_lengths<P: Copy + Into<f64>, W: Copy + Into<f64>>(
    keypoints_px: &[[P; 2]; KEYPOINTS],
    world_m: &[[W; 3]; KEYPOINTS],
) -> PalmLengths {
    let mut out = PalmLengths {
        metric_m: 0.0,
        pixels: 0.0,
    };
    for (a, b) in PALM_SEGMENTS {
        out.metric_m += dist2([world_m[a][0], world_m[a][1]], [world_m[b][0], world_m[b][1]]);
        out.pixels += dist2(keypoints_px[a], keypoints_px[b]);
    }
    out
}

/// The palm's size, see [`palm_lengths`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmLengths {
    /// In the image plane, metres (world landmarks).
    pub metric_m: f64,
    /// In the image, pixels.
    pub pixels: f64,
}

/// Where the wrist's distance from the camera came from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, bytemuck::CheckedBitPattern,
)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum DepthSource {
    /// No 3D position (no depth reading near the hand, or it failed the consistency checks).
    None = 0,
    /// Deprojected from the depth image.
    Depth = 1,
    /// Monocular: from the hand's apparent size (z = C * f * metric size / pixel size).
    Mono = 2,
}

impl crate::message::Tag for DepthSource {
    const FIELD: &'static str = "depth_source";
}

impl DepthSource {}

/// One hand, as pose-node saw it in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct HandPose {
    /// 1 when the hand was found in this frame; every other field is meaningless when 0.
    pub present: u8,
    /// MediaPipe's own label: 0 = "Left", 1 = "Right" (it assumes a mirrored, selfie image).
    pub mediapipe_label: u8,
    /// [`DepthSource`] tag of `wrist_cam_m`.
    pub depth_source: u8,
    /// 1 when `wrist_rot_cam` holds a rotation.
    pub rotation_valid: u8,
    /// Reserved, 0.
    pub reserved: u32,
    /// Handedness score of the physical hand this slot holds, 0..1.
    pub handedness_score: f32,
    /// Landmark model's hand-presence score, 0..1.
    pub presence: f32,
    /// Palm detector score of the detection this track started from, 0..1.
    pub detection_score: f32,
    /// Confidence of the wrist's 3D position, 0..1 (0 when there is none).
    pub wrist_confidence: f32,
    /// Keypoints in image pixels: [column u, row v].
    pub keypoints_px: [[f32; 2]; KEYPOINTS],
    /// MediaPipe world landmarks, metres, hand-centred (origin near the middle of the palm).
    pub world_m: [[f32; 3]; KEYPOINTS],
    /// Wrist position in the camera frame (x right, y down, z forward), metres;
    /// valid when `depth_source` is not `None`.
    pub wrist_cam_m: [f64; 3],
    /// Wrist orientation in the camera frame, row-major; columns are the hand frame's axes
    /// (x: wrist to index MCP side, y: palm normal, z: wrist to middle MCP; see pose-node).
    pub wrist_rot_cam: [[f64; 3]; 3],
}

zero_copy_send!(HandPose {
    present,
    mediapipe_label,
    depth_source,
    rotation_valid,
    reserved,
    handedness_score,
    presence,
    detection_score,
    wrist_confidence,
    keypoints_px,
    world_m,
    wrist_cam_m,
    wrist_rot_cam
});

impl HandPose {
    /// An absent hand.
    pub const ABSENT: HandPose = HandPose {
        present: 0,
        mediapipe_label: 0,
        depth_source: 0,
        rotation_valid: 0,
        reserved: 0,
        handedness_score: 0.0,
        presence: 0.0,
        detection_score: 0.0,
        wrist_confidence: 0.0,
        keypoints_px: [[0.0; 2]; KEYPOINTS],
        world_m: [[0.0; 3]; KEYPOINTS],
        wrist_cam_m: [0.0; 3],
        wrist_rot_cam: [[0.0; 3]; 3],
    };

    /// Whether the hand was seen.
    pub fn is_present(&self) -> bool {
        self.present != 0
    }

    /// The wrist position in the camera frame, when one was measured.
    pub fn wrist_position(&self) -> Option<[f64; 3]> {
        match DepthSource::from_u8(self.depth_source) {
            Ok(DepthSource::Depth | DepthSource::Mono) if self.is_present() => Some(self.wrist_cam_m),
            _ => None,
        }
    }

    /// The wrist rotation in the camera frame (row-major), when one was measured.
    pub fn wrist_rotation(&self) -> Option<[[f64; 3]; 3]> {
        (self.is_present() && self.rotation_valid != 0).then_some(self.wrist_rot_cam)
    }
}

impl Default for HandPose {
    fn default() -> Self {
        Self::ABSENT
    }
}

/// Both hands seen in one frame, by physical hand (after un-mirroring).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct HandPoses {
    /// Frame sequence, capture time and stage stamps (camera and pose set).
    pub header: MessageHeader,
    /// Image width of the frame the keypoints refer to.
    pub image_width: u32,
    /// Image height of that frame.
    pub image_height: u32,
    /// The operator's left hand.
    pub left: HandPose,
    /// The operator's right hand.
    pub right: HandPose,
}

zero_copy_send!(HandPoses { header, image_width, image_height, left, right } as "rgbd_teleop::HandPoses::v2");

impl HandPose {
    /// A pinch: the image distance between keypoints `a` and `b` in hand sizes, when present.
    pub fn pinch(&self, a: usize, b: usize) -> Option<f64> {
        self.is_present()
            .then(|| keypoint_distance_in_hand_sizes(&self.keypoints_px, a, b))
            .flatten()
    }
}

impl HandPoses {
    /// Checks the version and the enum tags.
    pub fn validate(&self) -> Result<(), MessageError> {
        self.header.validate()?;
        for hand in [&self.left, &self.right] {
            DepthSource::from_u8(hand.depth_source)?;
            if hand.mediapipe_label > 1 {
                return Err(MessageError::InvalidField {
                    field: "mediapipe_label",
                    value: u64::from(hand.mediapipe_label),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_size_and_palm_lengths_are_measured_on_the_palm() {
        let mut px = [[0.0f32; 2]; KEYPOINTS];
        let mut world = [[0.0f32; 3]; KEYPOINTS];
        px[kp::MIDDLE_MCP] = [0.0, -100.0];
        px[kp::THUMB_TIP] = [30.0, -40.0];
        px[kp::INDEX_TIP] = [30.0, -50.0];
        assert_eq!(hand_size_px(&px), 100.0);
        let d = keypoint_distance_in_hand_sizes(&px, kp::THUMB_TIP, kp::INDEX_TIP).unwrap();
        assert!((d - 0.1).abs() < 1e-6);
        world[kp::MIDDLE_MCP] = [0.0, -0.08, 0.5];
        let l = palm_lengths(&px, &world);
        // only the wrist -> middle MCP segment is non-zero: the other MCPs sit on the wrist
        assert!((l.metric_m - 0.08).abs() < 1e-6, "{l:?}");
        assert!((l.pixels - 100.0).abs() < 1e-6, "{l:?}");
        assert_eq!(
            keypoint_distance_in_hand_sizes(&[[0.0f32; 2]; KEYPOINTS], 4, 8),
            None
        );
    }
}
