//! Recordings to a dataset: each recording one episode (the span while the operator drove the
//! arm), resampled to the dataset's rate on the capture clock, its cameras as H.264 videos.
//! Two passes over each recording: the first reads everything but the pictures (and when each
//! picture was taken), the second streams the pictures into the encoders, so memory stays at
//! one picture per camera whatever the recording's length.

use crate::episodes::{self, FrameMeta};
use crate::stats::{vector_stats, ImageStats};
use crate::tables::{
    write_episodes, write_frames, write_tasks, EpisodeRow, FrameRow, TableError, GRIPPER_COMMAND,
};
use crate::timeline::{action_names, state_names, ActionSample, StateSample, Timeline, TimelineError};
use crate::video::{VideoError, VideoWriter};
use prost::Message;
use recording::codec::{schemas, ColorDecoder};
use recording::topics::{
    CAMERA_COLOR, EPISODE, HAND_RIGHT, ROBOT_STATE, ROBOT_TRIPOD_COLOR, ROBOT_WRIST_COLOR, TELEOP_STATE,
};
use recording::{ReadError, RecordingReader};
use serde_json::{json, Value};
use shared_types::hands::{keypoint_distance_in_hand_sizes, kp, KEYPOINTS};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The cameras a recording may hold: (the dataset's name, the recording's topic).
pub const CAMERAS: [(&str, &str); 3] = [
    ("operator", CAMERA_COLOR),
    ("wrist", ROBOT_WRIST_COLOR),
    ("tripod", ROBOT_TRIPOD_COLOR),
];

/// The export's settings.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Frames per second of the dataset.
    pub fps: u32,
    /// The task every episode performs (LeRobot's language instruction).
    pub task: String,
    /// The robot's name in `info.json`.
    pub robot_type: String,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            fps: 30,
            task: "teleoperated manipulation".into(),
            robot_type: "xarm7".into(),
        }
    }
}

/// Why the export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Bad options.
    #[error("{0}")]
    Options(String),
    /// The output folder is not empty.
    #[error("{0} exists and is not empty: give a new folder (the export never overwrites a dataset)")]
    OutputExists(PathBuf),
    /// A recording could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The recording.
        path: PathBuf,
        /// Why.
        source: ReadError,
    },
    /// A message of a recording is not what its topic holds.
    #[error("{path}: a {topic} message at {t_ns} ns is invalid: {why}")]
    Message {
        /// The recording.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its log time.
        t_ns: u64,
        /// What is wrong.
        why: String,
    },
    /// A recording makes no episode.
    #[error("{path}: {source}")]
    Episode {
        /// The recording.
        path: PathBuf,
        /// Why.
        source: TimelineError,
    },
    /// The recordings do not fit in one dataset.
    #[error("{0}")]
    Mismatch(String),
    /// A video failed.
    #[error(transparent)]
    Video(#[from] VideoError),
    /// A table failed.
    #[error(transparent)]
    Table(#[from] TableError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// What was exported.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportSummary {
    /// The dataset folder.
    pub out: PathBuf,
    /// Episodes.
    pub episodes: usize,
    /// Frames, all episodes.
    pub frames: usize,
    /// Frames per episode.
    pub episode_lengths: Vec<usize>,
    /// The video keys.
    pub videos: Vec<String>,
    /// Frames per second.
    pub fps: u32,
}

/// One recording's first pass.
struct Scan {
    timeline: Timeline,
    /// Per camera name: image size.
    sizes: BTreeMap<String, (u32, u32)>,
    joints: usize,
    /// Episode marks, (log time, mark).
    marks: Vec<(u64, Value)>,
    /// Per camera name: its frames, when the camera is H.264 (else absent).
    h264: BTreeMap<String, Vec<FrameMeta>>,
}

/// One dataset episode of a recording: the sample times and the task.
struct Take {
    times: Vec<u64>,
    task: String,
}

fn bad(path: &Path, topic: &str, t_ns: u64, why: impl Into<String>) -> ExportError {
    ExportError::Message {
        path: path.to_owned(),
        topic: topic.to_owned(),
        t_ns,
        why: why.into(),
    }
}

fn floats<const N: usize>(v: &Value) -> Option<[f64; N]> {
    let a = v.as_array()?;
    if a.len() != N {
        return None;
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64().filter(|f| f.is_finite())?;
    }
    Some(out)
}

fn parse_action(v: &Value, t_ns: u64) -> Result<ActionSample, String> {
    let a = v["arms"].get(0).ok_or("no arm")?;
    let [x, y, z] = floats::<3>(&a["target_pos_m"]).ok_or("target_pos_m is not 3 finite numbers")?;
    let [w, qx, qy, qz] =
        floats::<4>(&a["target_quat_wxyz"]).ok_or("target_quat_wxyz is not 4 finite numbers")?;
    Ok(ActionSample {
        t_ns,
        track: a["mode"] == "track",
        target: [x, y, z, w, qx, qy, qz],
        gripper: a["gripper"].as_f64().ok_or("no gripper")? as f32,
    })
}

/// The grip aperture of a hand's keypoints (thumb tip to index tip, in hand sizes).
fn aperture(keypoints: &Value) -> Option<f32> {
    let a = keypoints.as_array().filter(|a| a.len() == KEYPOINTS)?;
    let mut kps = [[0.0f64; 2]; KEYPOINTS];
    for (k, p) in kps.iter_mut().zip(a) {
        *k = floats::<2>(p)?;
    }
    keypoint_distance_in_hand_sizes(&kps, kp::THUMB_TIP, kp::INDEX_TIP).map(|d| d as f32)
}

fn parse_state(v: &Value, t_ns: u64) -> Result<StateSample, String> {
    let a = v["arms"].get(0).ok_or("no arm")?;
    let joints: Vec<f32> = a["joints_rad"]
        .as_array()
        .ok_or("no joints_rad")?
        .iter()
        .map(|j| j.as_f64().filter(|f| f.is_finite()).map(|f| f as f32))
        .collect::<Option<_>>()
        .ok_or("joints_rad holds a non-number")?;
    let [x, y, z] = floats::<3>(&a["ee_pos_m"]).ok_or("ee_pos_m is not 3 finite numbers")?;
    let [w, qx, qy, qz] = floats::<4>(&a["ee_quat_wxyz"]).ok_or("ee_quat_wxyz is not 4 finite numbers")?;
    Ok(StateSample {
        t_ns,
        joints,
        ee: [x, y, z, w, qx, qy, qz],
        gripper: a["gripper"].as_f64().ok_or("no gripper")? as f32,
    })
}

fn open(path: &Path) -> Result<RecordingReader, ExportError> {
    RecordingReader::open(path).map_err(|source| ExportError::Read {
        path: path.to_owned(),
        source,
    })
}

fn next(
    reader: &mut RecordingReader,
    path: &Path,
) -> Result<Option<recording::RecordedMessage>, ExportError> {
    reader.next_message().map_err(|source| ExportError::Read {
        path: path.to_owned(),
        source,
    })
}

fn camera_of(topic: &str) -> Option<&'static str> {
    CAMERAS.iter().find(|(_, t)| *t == topic).map(|(n, _)| *n)
}

fn codec(path: &Path, m: &recording::RecordedMessage, e: recording::codec::CodecError) -> ExportError {
    bad(path, &m.topic, m.log_time_ns, e.to_string())
}

fn scan(path: &Path) -> Result<Scan, ExportError> {
    let mut reader = open(path)?;
    let mut s = Scan {
        timeline: Timeline::default(),
        sizes: BTreeMap::new(),
        joints: 0,
        marks: Vec::new(),
        h264: BTreeMap::new(),
    };
    let mut decoders: BTreeMap<&str, ColorDecoder> = BTreeMap::new();
    while let Some(m) = next(&mut reader, path)? {
        let t = m.log_time_ns;
        match &*m.topic {
            HAND_RIGHT => {
                let v: Value =
                    serde_json::from_slice(&m.data).map_err(|e| bad(path, &m.topic, t, e.to_string()))?;
                if v["present"] == true {
                    if let Some(a) = aperture(&v["keypoints_px"]) {
                        s.timeline.apertures.push((t, a));
                    }
                }
            }
            TELEOP_STATE | ROBOT_STATE => {
                let v: Value =
                    serde_json::from_slice(&m.data).map_err(|e| bad(path, &m.topic, t, e.to_string()))?;
                if &*m.topic == TELEOP_STATE {
                    s.timeline
                        .actions
                        .push(parse_action(&v, t).map_err(|e| bad(path, &m.topic, t, e))?);
                } else {
                    let st = parse_state(&v, t).map_err(|e| bad(path, &m.topic, t, e))?;
                    if s.joints != 0 && st.joints.len() != s.joints {
                        return Err(bad(path, &m.topic, t, "the number of joints changed"));
                    }
                    s.joints = st.joints.len();
                    s.timeline.states.push(st);
                }
            }
            EPISODE => {
                let v: Value =
                    serde_json::from_slice(&m.data).map_err(|e| bad(path, &m.topic, t, e.to_string()))?;
                s.marks.push((t, v));
            }
            topic => {
                if let Some(cam) = camera_of(topic) {
                    let schema = m.channel.schema.as_str();
                    if schema == schemas::COMPRESSED_VIDEO {
                        let v = foxglove::messages::CompressedVideo::decode(m.data.as_slice())
                            .map_err(|e| bad(path, topic, t, e.to_string()))?;
                        s.h264.entry(cam.to_owned()).or_default().push(FrameMeta {
                            t_ns: t,
                            keyframe: recording::codec::h264::is_keyframe(&v.data),
                        });
                    }
                    // the size from the camera's first picture (the rest are checked as they
                    // are encoded)
                    if !s.sizes.contains_key(cam) {
                        let decoder = decoders.entry(cam).or_default();
                        if let Some(p) = decoder.decode(schema, &m.data).map_err(|e| codec(path, &m, e))? {
                            s.sizes.insert(cam.to_owned(), (p.width, p.height));
                        }
                    }
                    if s.sizes.contains_key(cam) {
                        s.timeline.images.entry(cam.to_owned()).or_default().push(t);
                    }
                }
            }
        }
    }
    if let Some(t) = reader.truncation() {
        tracing::warn!(path = %path.display(), "{t}: exporting what it holds");
    }
    s.timeline.sort();
    Ok(s)
}

/// One camera of the dataset being written.
struct CameraOut {
    name: String,
    topic: &'static str,
    video: VideoWriter,
    stats: ImageStats,
}

/// Streams one recording's pictures into the cameras' videos: for each sample time the latest
/// picture at or before it, decoded (and encoded again by the video); or, for a camera whose
/// recorded H.264 frames stand for the samples as they are (`copies[i]`: the frames' indices,
/// in order), those frames untouched.
fn stream_pictures(
    path: &Path,
    times: &[u64],
    cameras: &mut [CameraOut],
    copies: &[Option<Vec<usize>>],
) -> Result<(), ExportError> {
    let mut reader = open(path)?;
    let mut k = vec![0usize; cameras.len()];
    let mut prev: Vec<Option<Vec<u8>>> = vec![None; cameras.len()];
    let mut decoders: Vec<ColorDecoder> = cameras.iter().map(|_| ColorDecoder::new()).collect();
    let mut seen = vec![0usize; cameras.len()];
    let emit = |c: &mut CameraOut, k: &mut usize, img: &[u8]| -> Result<(), ExportError> {
        c.video.push(img)?;
        if (*k).is_multiple_of(5) {
            c.stats.add(img);
        }
        *k += 1;
        Ok(())
    };
    while let Some(m) = next(&mut reader, path)? {
        let Some(i) = cameras.iter().position(|c| c.topic == &*m.topic) else {
            continue;
        };
        let t = m.log_time_ns;
        if let Some(wanted) = &copies[i] {
            let j = seen[i];
            seen[i] += 1;
            // decoded all the same (P-frames need their references), for the statistics
            let picture = decoders[i]
                .decode(&m.channel.schema, &m.data)
                .map_err(|e| codec(path, &m, e))?;
            if k[i] < wanted.len() && wanted[k[i]] == j {
                let v = foxglove::messages::CompressedVideo::decode(m.data.as_slice())
                    .map_err(|e| bad(path, &m.topic, t, e.to_string()))?;
                cameras[i].video.push_h264(&v.data)?;
                if let (Some(p), true) = (picture, k[i].is_multiple_of(5)) {
                    cameras[i].stats.add(&p.rgb);
                }
                k[i] += 1;
            }
            continue;
        }
        while k[i] < times.len() && times[k[i]] < t {
            match prev[i].take() {
                Some(p) => {
                    emit(&mut cameras[i], &mut k[i], &p)?;
                    prev[i] = Some(p);
                }
                None => break, // before the span (the span starts once every camera has a picture)
            }
        }
        if k[i] < times.len() {
            if let Some(p) = decoders[i]
                .decode(&m.channel.schema, &m.data)
                .map_err(|e| codec(path, &m, e))?
            {
                prev[i] = Some(p.rgb);
            }
        }
    }
    for (i, c) in cameras.iter_mut().enumerate() {
        let want = copies[i].as_ref().map_or(times.len(), Vec::len);
        if copies[i].is_none() {
            let p = prev[i].take();
            while k[i] < times.len() {
                let Some(p) = &p else { break };
                emit(c, &mut k[i], p)?;
            }
        }
        if k[i] != want {
            return Err(ExportError::Mismatch(format!(
                "{}: the {} camera gave {} of {} frames",
                path.display(),
                c.name,
                k[i],
                want
            )));
        }
    }
    Ok(())
}

/// The dataset episodes of one recording: one per kept episode (from its first keyframe on
/// the first H.264 camera, once every camera has a picture and the arm a state, to its end),
/// or, without episode marks, the span from the first to the last Track command.
fn takes(
    path: &Path,
    s: &Scan,
    cameras: &[String],
    options: &ExportOptions,
) -> Result<Vec<Take>, ExportError> {
    let episode_err = |source| ExportError::Episode {
        path: path.to_owned(),
        source,
    };
    if s.marks.is_empty() {
        let span = s.timeline.span(cameras).map_err(episode_err)?;
        let times = Timeline::sample_times(span, options.fps);
        if times.len() < 2 {
            return Err(episode_err(TimelineError::TooShort(
                (span.1 - span.0) as f64 / 1e9,
            )));
        }
        return Ok(vec![Take {
            times,
            task: options.task.clone(),
        }]);
    }
    let marked = episodes::from_marks(&s.marks).map_err(|e| bad(path, EPISODE, 0, e))?;
    let mut out = Vec::new();
    let data_start = std::iter::once(s.timeline.states.first().map(|st| st.t_ns))
        .chain(
            cameras
                .iter()
                .map(|c| s.timeline.images.get(c).and_then(|v| v.first().copied())),
        )
        .collect::<Option<Vec<u64>>>()
        .and_then(|v| v.into_iter().max());
    let Some(data_start) = data_start else {
        return Err(episode_err(TimelineError::NoState));
    };
    // and ends where the first camera's pictures or the arm's states end
    let data_end = std::iter::once(s.timeline.states.last().map(|st| st.t_ns))
        .chain(
            cameras
                .iter()
                .map(|c| s.timeline.images.get(c).and_then(|v| v.last().copied())),
        )
        .collect::<Option<Vec<u64>>>()
        .and_then(|v| v.into_iter().min())
        .unwrap_or(data_start);
    let first_h264 = cameras.iter().find_map(|c| s.h264.get(c));
    for (start, end, task) in episodes::kept(&marked) {
        let end = end.min(data_end);
        let mut from = start.max(data_start);
        if let Some(frames) = first_h264 {
            match frames
                .iter()
                .find(|f| f.keyframe && f.t_ns >= from && f.t_ns <= end)
            {
                Some(f) => from = f.t_ns,
                None => {
                    tracing::warn!(recording = %path.display(), %task, "a kept episode holds no keyframe: left out");
                    continue;
                }
            }
        }
        if end <= from {
            tracing::warn!(recording = %path.display(), %task, "a kept episode holds no data: left out");
            continue;
        }
        let times = Timeline::sample_times((from, end), options.fps);
        if times.len() < 2 {
            tracing::warn!(recording = %path.display(), %task, "a kept episode is shorter than two samples: left out");
            continue;
        }
        out.push(Take {
            times,
            task: if task.trim().is_empty() {
                options.task.clone()
            } else {
                task
            },
        });
    }
    Ok(out)
}

fn write_json(path: &Path, v: &Value) -> Result<(), ExportError> {
    let io = |source| ExportError::Io {
        path: path.to_owned(),
        source,
    };
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(io)?;
    }
    std::fs::write(path, serde_json::to_string_pretty(v).unwrap_or_default() + "\n").map_err(io)
}

/// File paths of a v3 dataset (everything in chunk 0, file 0).
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Video paths.
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// Exports `recordings` (one episode each) into the new dataset folder `out`.
pub fn export(
    recordings: &[PathBuf],
    out: &Path,
    options: &ExportOptions,
) -> Result<ExportSummary, ExportError> {
    if recordings.is_empty() {
        return Err(ExportError::Options("no recording to export".into()));
    }
    if !(1..=240).contains(&options.fps) {
        return Err(ExportError::Options(format!(
            "--fps must be 1..240, got {}",
            options.fps
        )));
    }
    if options.task.trim().is_empty() {
        return Err(ExportError::Options("--task must not be empty".into()));
    }
    if out.exists()
        && std::fs::read_dir(out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(ExportError::OutputExists(out.to_owned()));
    }
    let scans: Vec<Scan> = recordings.iter().map(|p| scan(p)).collect::<Result<_, _>>()?;
    // the cameras every recording holds, each at one size throughout
    let mut cameras: Vec<(String, (u32, u32))> = Vec::new();
    for (name, _) in CAMERAS {
        if scans.iter().all(|s| s.sizes.contains_key(name)) {
            let sizes: Vec<(u32, u32)> = scans.iter().map(|s| s.sizes[name]).collect();
            if sizes.windows(2).any(|w| w[0] != w[1]) {
                return Err(ExportError::Mismatch(format!(
                    "the {name} camera's images differ in size between the recordings: {sizes:?}"
                )));
            }
            cameras.push((name.to_owned(), sizes[0]));
        }
    }
    if cameras.is_empty() {
        return Err(ExportError::Mismatch(
            "the recordings hold no camera images".into(),
        ));
    }
    let joints = scans[0].joints;
    if scans.iter().any(|s| s.joints != joints) {
        return Err(ExportError::Mismatch(
            "the recordings are of arms with different joints".into(),
        ));
    }
    let camera_names: Vec<String> = cameras.iter().map(|(n, _)| n.clone()).collect();
    let takes: Vec<Vec<Take>> = recordings
        .iter()
        .zip(&scans)
        .map(|(path, s)| takes(path, s, &camera_names, options))
        .collect::<Result<_, _>>()?;
    if takes.iter().all(Vec::is_empty) {
        return Err(ExportError::Mismatch(
            "the recordings hold no kept episode (`teleop episode stop` keeps one)".into(),
        ));
    }
    // per camera and recording: the recorded H.264 frames that stand for the samples, if every
    // take of every recording allows it (one video file holds them all)
    let mut copies: Vec<Option<Vec<Vec<usize>>>> = Vec::new();
    for name in &camera_names {
        let per_recording: Option<Vec<Vec<usize>>> = scans
            .iter()
            .zip(&takes)
            .map(|(s, ts)| {
                let frames = s.h264.get(name)?;
                let mut wanted = Vec::new();
                for take in ts {
                    let j0 = episodes::aligned(frames, &take.times, options.fps)?;
                    wanted.extend(j0..j0 + take.times.len());
                }
                Some(wanted)
            })
            .collect();
        if per_recording.is_some() {
            tracing::info!(camera = %name, "its H.264 goes into the dataset as recorded");
        }
        copies.push(per_recording);
    }
    let mut outs: Vec<CameraOut> = Vec::new();
    for (ci, (name, (w, h))) in cameras.iter().enumerate() {
        let key = format!("observation.images.{name}");
        let path = out.join(format!("videos/{key}/chunk-000/file-000.mp4"));
        std::fs::create_dir_all(path.parent().expect("has a parent")).map_err(|source| ExportError::Io {
            path: path.clone(),
            source,
        })?;
        let video = if copies[ci].is_some() {
            VideoWriter::copy_h264(&path, *w, *h, options.fps)?
        } else {
            VideoWriter::create(&path, *w, *h, options.fps)?
        };
        outs.push(CameraOut {
            name: name.clone(),
            topic: CAMERAS.iter().find(|(n, _)| n == name).expect("a known camera").1,
            video,
            stats: ImageStats::new(16),
        });
    }
    let mut tasks: Vec<String> = Vec::new();
    let mut frames: Vec<FrameRow> = Vec::new();
    let mut episodes: Vec<EpisodeRow> = Vec::new();
    for (r, (path, s)) in recordings.iter().zip(&scans).enumerate() {
        if takes[r].is_empty() {
            tracing::warn!(recording = %path.display(), "no kept episode: nothing from it");
            continue;
        }
        let from_frames = outs[0].video.frames();
        let all_times: Vec<u64> = takes[r].iter().flat_map(|t| t.times.iter().copied()).collect();
        let copies_here: Vec<Option<Vec<usize>>> =
            copies.iter().map(|c| c.as_ref().map(|c| c[r].clone())).collect();
        stream_pictures(path, &all_times, &mut outs, &copies_here)?;
        let mut video_frames = from_frames;
        for take in &takes[r] {
            let e = episodes.len();
            let task_index = match tasks.iter().position(|t| *t == take.task) {
                Some(i) => i,
                None => {
                    tasks.push(take.task.clone());
                    tasks.len() - 1
                }
            };
            let first_index = frames.len() as i64;
            for (k, row) in s.timeline.rows(&take.times).into_iter().enumerate() {
                frames.push(FrameRow {
                    state: row.state,
                    action: row.action,
                    gripper_command: row.gripper_command,
                    timestamp: k as f32 / options.fps as f32,
                    frame_index: k as i64,
                    episode_index: e as i64,
                    index: frames.len() as i64,
                    task_index: task_index as i64,
                });
            }
            let from_s = video_frames as f64 / f64::from(options.fps);
            video_frames += take.times.len() as u64;
            let to_s = video_frames as f64 / f64::from(options.fps);
            episodes.push(EpisodeRow {
                episode_index: e as i64,
                tasks: vec![take.task.clone()],
                length: take.times.len() as i64,
                dataset_from_index: first_index,
                dataset_to_index: frames.len() as i64,
                videos: camera_names
                    .iter()
                    .map(|n| (format!("observation.images.{n}"), from_s, to_s))
                    .collect(),
            });
            tracing::info!(recording = %path.display(), frames = take.times.len(), task = %take.task, "episode {e}");
        }
    }
    let mut stats = serde_json::Map::new();
    for c in outs {
        stats.insert(format!("observation.images.{}", c.name), c.stats.to_json());
        c.video.finish()?;
    }
    write_frames(&out.join("data/chunk-000/file-000.parquet"), &frames)?;
    write_episodes(&out.join("meta/episodes/chunk-000/file-000.parquet"), &episodes)?;
    write_tasks(&out.join("meta/tasks.parquet"), &tasks)?;
    let col = |f: &dyn Fn(&FrameRow) -> Vec<f32>| -> Vec<Vec<f32>> { frames.iter().map(f).collect() };
    stats.insert(
        "observation.state".into(),
        vector_stats(&col(&|r| r.state.clone())),
    );
    stats.insert("action".into(), vector_stats(&col(&|r| r.action.clone())));
    stats.insert(
        GRIPPER_COMMAND.into(),
        vector_stats(&col(&|r| vec![r.gripper_command])),
    );
    stats.insert("timestamp".into(), vector_stats(&col(&|r| vec![r.timestamp])));
    for (key, f) in [
        (
            "frame_index",
            (|r: &FrameRow| r.frame_index) as fn(&FrameRow) -> i64,
        ),
        ("episode_index", |r| r.episode_index),
        ("index", |r| r.index),
        ("task_index", |r| r.task_index),
    ] {
        stats.insert(key.into(), vector_stats(&col(&|r| vec![f(r) as f32])));
    }
    write_json(&out.join("meta/stats.json"), &Value::Object(stats))?;
    let mut features = serde_json::Map::new();
    let sn = state_names(joints);
    features.insert(
        "observation.state".into(),
        json!({"dtype": "float32", "shape": [sn.len()], "names": sn}),
    );
    let an = action_names();
    features.insert(
        "action".into(),
        json!({"dtype": "float32", "shape": [an.len()], "names": an}),
    );
    for (name, (w, h)) in &cameras {
        features.insert(
            format!("observation.images.{name}"),
            json!({
                "dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                "info": {
                    "video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false, "video.fps": options.fps, "video.channels": 3, "has_audio": false,
                },
            }),
        );
    }
    features.insert(
        GRIPPER_COMMAND.into(),
        json!({"dtype": "float32", "shape": [1], "names": null}),
    );
    features.insert(
        "timestamp".into(),
        json!({"dtype": "float32", "shape": [1], "names": null}),
    );
    for key in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(key.into(), json!({"dtype": "int64", "shape": [1], "names": null}));
    }
    write_json(
        &out.join("meta/info.json"),
        &json!({
            "codebase_version": "v3.0",
            "robot_type": options.robot_type,
            "total_episodes": episodes.len(),
            "total_frames": frames.len(),
            "total_tasks": tasks.len(),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": options.fps,
            "splits": {"train": format!("0:{}", episodes.len())},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH,
            "features": features,
        }),
    )?;
    Ok(ExportSummary {
        out: out.to_owned(),
        episodes: episodes.len(),
        frames: frames.len(),
        episode_lengths: episodes.iter().map(|e| e.length as usize).collect(),
        videos: camera_names
            .iter()
            .map(|n| format!("observation.images.{n}"))
            .collect(),
        fps: options.fps,
    })
}
