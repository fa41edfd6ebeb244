//! Writing a recording: [`McapWriter`] creates the file (zstd chunks), adds each topic's channel
//! the first time it is written, and turns each stream message into its topic's form, logged at
//! the capture time of the frame it derives from.

use crate::codec::{encode_depth, ColorCodec, ColorEncoder, DepthCodec, ImageSettings};
use crate::stamp;
use crate::topics::{self, *};
use foxglove::messages::{
    CameraCalibration, CompressedImage, CompressedVideo, FrameTransform, Pose, PoseInFrame, Quaternion,
    RawImage, Vector3,
};
use foxglove::Encode;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use shared_types::arm::ArmStates;
use shared_types::calibration::Calibration;
use shared_types::command::ArmCommands;
use shared_types::frame::FrameView;
use shared_types::hands::{HandPose, HandPoses};
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::Path;

/// A recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// File or MCAP writer failure.
    #[error("cannot write the recording {path} (disk full, or the folder is not writable?)")]
    Write {
        /// The file.
        path: String,
        /// The cause.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Writes one recording.
pub struct McapWriter {
    writer: mcap::Writer<BufWriter<std::fs::File>>,
    path: String,
    channels: HashMap<(&'static str, &'static str), u16>,
    schemas: HashMap<String, u16>,
    sequence: u32,
    depth_scale_m: f64,
    /// Messages written so far.
    pub written: u64,
}

fn vec3(v: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    })
}

fn quat(q: [f64; 4]) -> Option<Quaternion> {
    Some(Quaternion {
        w: q[0],
        x: q[1],
        y: q[2],
        z: q[3],
    })
}

/// A hand as the `/hand/*` topics hold it.
pub fn hand_json(h: &HandPose) -> serde_json::Value {
    if !h.is_present() {
        return serde_json::json!({ "present": false });
    }
    serde_json::json!({
        "present": true,
        "mediapipe_label": if h.mediapipe_label == 0 { "Left" } else { "Right" },
        "handedness_score": h.handedness_score,
        "presence": h.presence,
        "keypoints_px": h.keypoints_px,
        "world_m": h.world_m,
        "wrist_cam_m": h.wrist_position(),
        "wrist_rot_cam": h.wrist_rotation(),
        "depth_source": h.depth_source,
        "wrist_confidence": h.wrist_confidence,
    })
}

impl McapWriter {
    /// Creates `path` for a recording whose depth is in units of `depth_scale_m`.
    pub fn create(path: &Path, depth_scale_m: f64) -> Result<Self, WriteError> {
        let name = path.display().to_string();
        let err = |e: Box<dyn std::error::Error + Send + Sync>| WriteError::Write {
            path: name.clone(),
            source: e,
        };
        let file = std::fs::File::create(path).map_err(|e| err(Box::new(e)))?;
        // LZ4: a live recorder must not take the CPU the pipeline needs (zstd took ~40% of a
        // core for 30 Hz RGB-D here); Foxglove and the mcap readers read it alike.
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("")
            .library("rgbd-teleop")
            .create(BufWriter::new(file))
            .map_err(|e| err(Box::new(e)))?;
        Ok(Self {
            writer,
            path: name,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            sequence: 0,
            depth_scale_m,
            written: 0,
        })
    }

    fn error(&self, e: impl std::error::Error + Send + Sync + 'static) -> WriteError {
        WriteError::Write {
            path: self.path.clone(),
            source: Box::new(e),
        }
    }

    /// The channel of `topic` in its table encoding, added on first use.
    fn channel(&mut self, topic: &'static str) -> Result<u16, WriteError> {
        self.channel_of(topic, topic_encoding(topic))
    }

    /// The channel of `topic` with `encoding` (images: the schema their codec makes), added on
    /// first use.
    fn channel_of(&mut self, topic: &'static str, encoding: Encoding) -> Result<u16, WriteError> {
        let key = match encoding {
            Encoding::Foxglove(name) => (topic, name),
            Encoding::Json => (topic, "json"),
        };
        if let Some(id) = self.channels.get(&key) {
            return Ok(*id);
        }
        let (schema_name, schema_encoding, data, message_encoding): (String, String, Vec<u8>, String) =
            match encoding {
                Encoding::Json => (
                    topic.to_owned(),
                    "jsonschema".into(),
                    br#"{"type":"object"}"#.to_vec(),
                    "json".into(),
                ),
                Encoding::Foxglove(name) => {
                    let s = foxglove_schema(name);
                    (s.name, s.encoding, s.data.into_owned(), "protobuf".into())
                }
            };
        let sid = match self.schemas.get(&schema_name) {
            Some(sid) => *sid,
            None => {
                let sid = self
                    .writer
                    .add_schema(&schema_name, &schema_encoding, &data)
                    .map_err(|e| self.error(e))?;
                self.schemas.insert(schema_name, sid);
                sid
            }
        };
        let metadata = if topic == CAMERA_DEPTH {
            BTreeMap::from([("depth_scale_m".to_owned(), format!("{}", self.depth_scale_m))])
        } else {
            BTreeMap::new()
        };
        let id = self
            .writer
            .add_channel(sid, topic, &message_encoding, &metadata)
            .map_err(|e| self.error(e))?;
        self.channels.insert(key, id);
        Ok(id)
    }

    fn write(&mut self, topic: &'static str, time_ns: u64, data: &[u8]) -> Result<(), WriteError> {
        let channel_id = self.channel(topic)?;
        self.write_on(channel_id, time_ns, data)
    }

    fn write_on(&mut self, channel_id: u16, time_ns: u64, data: &[u8]) -> Result<(), WriteError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.error(e))?;
        self.written += 1;
        Ok(())
    }

    /// Writes a JSON message on `topic` (a JSON topic of [`topics::TOPICS`]) at `time_ns`.
    pub fn write_json(
        &mut self,
        topic: &'static str,
        time_ns: u64,
        value: &serde_json::Value,
    ) -> Result<(), WriteError> {
        let bytes = serde_json::to_vec(value).map_err(|e| self.error(e))?;
        self.write(topic, time_ns, &bytes)
    }

    /// Writes a Foxglove protobuf message on `topic` at `time_ns`.
    pub fn write_protobuf<T: prost::Message>(
        &mut self,
        topic: &'static str,
        time_ns: u64,
        msg: &T,
    ) -> Result<(), WriteError> {
        self.write(topic, time_ns, &msg.encode_to_vec())
    }

    /// Copies a message of another recording: `topic` with schema `schema` (a Foxglove
    /// schema's name, or the topic's own for JSON).
    pub fn copy_message(
        &mut self,
        topic: &'static str,
        schema: &str,
        data: &[u8],
        time_ns: u64,
    ) -> Result<(), WriteError> {
        let encoding = match schema {
            "foxglove.RawImage" => Encoding::Foxglove("foxglove.RawImage"),
            "foxglove.CompressedImage" => Encoding::Foxglove("foxglove.CompressedImage"),
            "foxglove.CompressedVideo" => Encoding::Foxglove("foxglove.CompressedVideo"),
            _ => topic_encoding(topic),
        };
        let channel_id = self.channel_of(topic, encoding)?;
        self.write_on(channel_id, time_ns, data)
    }

    /// Adds `topic`'s channel with Foxglove schema `schema` now, ahead of its first message.
    pub fn declare(&mut self, topic: &'static str, schema: &'static str) -> Result<(), WriteError> {
        self.channel_of(topic, Encoding::Foxglove(schema)).map(drop)
    }

    /// Writes an encoded image ([`crate::codec`]) on `topic` at `time_ns`.
    pub fn write_image(
        &mut self,
        topic: &'static str,
        time_ns: u64,
        image: &crate::codec::ImageMessage,
    ) -> Result<(), WriteError> {
        let channel_id = self.channel_of(topic, Encoding::Foxglove(image.schema))?;
        self.write_on(channel_id, time_ns, &image.data)
    }

    /// Records the operator camera's intrinsics for a frame of `header` at `time_ns`.
    pub fn write_calibration(
        &mut self,
        h: &shared_types::frame::FrameHeader,
        time_ns: u64,
    ) -> Result<(), WriteError> {
        let k = h.intrinsics;
        let cal = CameraCalibration {
            timestamp: Some(stamp(time_ns)),
            frame_id: CAMERA_FRAME.into(),
            width: h.width,
            height: h.height,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: vec![k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        };
        self.write_protobuf(CAMERA_CALIBRATION, time_ns, &cal)
    }

    /// Records one operator-camera frame uncompressed at its capture time `time_ns`: colour,
    /// depth (if any) and the intrinsics, all at the same log time. (A live recorder encodes
    /// off its path instead: [`crate::encoders`].)
    pub fn write_frame(&mut self, frame: &FrameView, time_ns: u64) -> Result<(), WriteError> {
        self.write_color(CAMERA_COLOR, frame, time_ns)?;
        let h = frame.header;
        if let Some(depth) = frame.depth {
            let image = encode_depth(
                DepthCodec::Raw,
                depth,
                h.width,
                h.height,
                stamp(time_ns),
                CAMERA_FRAME,
            )
            .map_err(|e| self.error(e))?;
            self.write_image(CAMERA_DEPTH, time_ns, &image)?;
        }
        self.write_calibration(h, time_ns)
    }

    /// Records a frame's colour image uncompressed on `topic` (the operator or a robot-space
    /// camera).
    pub fn write_color(
        &mut self,
        topic: &'static str,
        frame: &FrameView,
        time_ns: u64,
    ) -> Result<(), WriteError> {
        let h = frame.header;
        let raw = ImageSettings {
            color: ColorCodec::Raw,
            ..ImageSettings::default()
        };
        let image = ColorEncoder::new(raw, 30.0)
            .encode(
                frame.color,
                h.width,
                h.height,
                stamp(time_ns),
                color_frame_id(topic),
                false,
            )
            .map_err(|e| self.error(e))?;
        self.write_image(topic, time_ns, &image)
    }

    /// Records an episode event on [`EPISODE`] and flushes the file, so that a recorder killed
    /// later still holds it.
    pub fn write_episode(&mut self, time_ns: u64, event: &serde_json::Value) -> Result<(), WriteError> {
        self.write_json(EPISODE, time_ns, event)?;
        self.writer.flush().map_err(|e| self.error(e))
    }

    /// Records both hands of a hand-pose message at its capture time.
    pub fn write_hands(&mut self, h: &HandPoses) -> Result<(), WriteError> {
        let t = h.header.capture_time_ns;
        self.write_json(HAND_LEFT, t, &hand_json(&h.left))?;
        self.write_json(HAND_RIGHT, t, &hand_json(&h.right))
    }

    /// Records a command message: the teleoperation state of every arm, and arm 0's target.
    /// Commands that derive from no frame (holds on a timeout) are logged at `now_ns`.
    pub fn write_commands(&mut self, c: &ArmCommands, now_ns: u64) -> Result<(), WriteError> {
        let t = if c.header.capture_time_ns > 0 {
            c.header.capture_time_ns
        } else {
            now_ns
        };
        let arms: Vec<serde_json::Value> = c
            .active()
            .iter()
            .map(|a| {
                serde_json::json!({
                    "mode": if a.mode == 1 { "track" } else { "hold" }, "alpha": a.alpha, "clutch": a.clutch != 0,
                    "gripper": a.gripper, "tracking": a.tracking != 0, "origin_resets": a.origin_resets,
                    "calibration_id": format!("{:016x}", a.calibration_id),
                    "frame": if a.frame == 1 { "oblique" } else { "cartesian" },
                    "target_pos_m": a.target_pos_m, "target_quat_wxyz": a.target_quat_wxyz,
                })
            })
            .collect();
        self.write_json(
            TELEOP_STATE,
            t,
            &serde_json::json!({
                "camera_epoch": format!("{:016x}", c.header.camera_epoch),
                "frame_sequence": c.header.frame_sequence,
                "arms": arms,
            }),
        )?;
        let a = c.arms[0];
        let pose = PoseInFrame {
            timestamp: Some(stamp(t)),
            frame_id: ARM0_BASE.into(),
            pose: Some(Pose {
                position: vec3(a.target_pos_m),
                orientation: quat(a.target_quat_wxyz),
            }),
        };
        self.write_protobuf(ROBOT_COMMAND, t, &pose)
    }

    /// Records an arm-state message at `time_ns`: every arm's state, and arm 0's end effector.
    pub fn write_arm_states(&mut self, s: &ArmStates, time_ns: u64) -> Result<(), WriteError> {
        let arms: Vec<serde_json::Value> = s
            .active()
            .iter()
            .map(|a| {
                serde_json::json!({
                    "status": a.status().map(|st| st.name()).unwrap_or("invalid"),
                    "joints_rad": &a.joint_pos_rad[..(a.joint_count as usize).min(a.joint_pos_rad.len())],
                    "ee_pos_m": a.ee_pos_m, "ee_quat_wxyz": a.ee_quat_wxyz, "gripper": a.gripper,
                    "tracking_error_m": a.tracking_error_m, "clamped_m": a.clamped_m,
                    "applied_frame_sequence": a.applied_frame_sequence,
                    "error_code": a.error_code, "warning_code": a.warning_code,
                })
            })
            .collect();
        let objects: Vec<serde_json::Value> = s
            .objects()
            .iter()
            .map(|o| serde_json::json!({ "pos_m": o.pos_m, "quat_wxyz": o.quat_wxyz }))
            .collect();
        self.write_json(
            ROBOT_STATE,
            time_ns,
            &serde_json::json!({
                "controller_time_ns": s.controller_time_ns,
                "camera_epoch": format!("{:016x}", s.header.camera_epoch),
                "applied_frame_sequence": s.header.frame_sequence,
                "arms": arms,
                "objects": objects,
                "counts": s.counts,
                "last_rejection": s.last_rejection.as_str(),
                "backend": s.backend.as_str(),
                "fault": s.fault.as_str(),
            }),
        )?;
        let a = s.arms[0];
        let tf = FrameTransform {
            timestamp: Some(stamp(time_ns)),
            parent_frame_id: ARM0_BASE.into(),
            child_frame_id: ARM0_EE.into(),
            translation: vec3(a.ee_pos_m),
            rotation: quat(a.ee_quat_wxyz),
        };
        self.write_protobuf(ROBOT_EE, time_ns, &tf)
    }

    /// Records the Cartesian operator frame of a calibration as a transform from the camera's
    /// optical frame (origin p, rotation R), at `time_ns`.
    pub fn write_operator_frame(&mut self, cal: &Calibration, time_ns: u64) -> Result<(), WriteError> {
        let q = rotation_quat(&cal.rotation());
        let tf = FrameTransform {
            timestamp: Some(stamp(time_ns)),
            parent_frame_id: CAMERA_FRAME.into(),
            child_frame_id: OPERATOR_FRAME_ID.into(),
            translation: vec3(cal.origin_cam),
            rotation: quat(q),
        };
        self.write_protobuf(OPERATOR_FRAME, time_ns, &tf)
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), WriteError> {
        self.writer.finish().map_err(|e| self.error(e))?;
        Ok(())
    }
}

/// A rotation matrix as a unit quaternion [w, x, y, z].
pub fn rotation_quat(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(r));
    [q.w, q.i, q.j, q.k]
}

/// The frame id of a colour topic's images: the operator camera's optical frame, else the topic.
pub fn color_frame_id(topic: &'static str) -> &'static str {
    if topic == CAMERA_COLOR {
        CAMERA_FRAME
    } else {
        topic
    }
}

fn topic_encoding(topic: &str) -> Encoding {
    topics::TOPICS
        .iter()
        .find(|t| t.name == topic)
        .map(|t| t.encoding)
        .unwrap_or(Encoding::Json)
}

fn foxglove_schema(name: &str) -> foxglove::Schema {
    let schema = match name {
        "foxglove.RawImage" => RawImage::get_schema(),
        "foxglove.CompressedImage" => CompressedImage::get_schema(),
        "foxglove.CompressedVideo" => CompressedVideo::get_schema(),
        "foxglove.CameraCalibration" => CameraCalibration::get_schema(),
        "foxglove.PoseInFrame" => PoseInFrame::get_schema(),
        _ => FrameTransform::get_schema(),
    };
    schema.expect("Foxglove messages have schemas")
}
