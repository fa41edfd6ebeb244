//! Image encoding off the recorder's path: one thread per image topic (H.264 keeps state from
//! frame to frame; the topics encode in parallel), fed copies of the frames. A camera whose
//! encoder has [`ImageSettings::queue`] frames waiting loses the next one, counted, so that a
//! slow encoder never holds up the recorder, and the recorder never holds up a frame or a
//! command: the pipeline's stages do not wait for it either way (its subscriptions overflow).

use crate::codec::{encode_depth, CodecError, ColorEncoder, ImageMessage, ImageSettings};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

/// One encoded image, ready for [`crate::McapWriter::write_image`].
#[derive(Debug)]
pub struct Encoded {
    /// Its topic.
    pub topic: &'static str,
    /// Its log time (the frame's capture time), ns.
    pub time_ns: u64,
    /// The message.
    pub image: ImageMessage,
    /// The encoder thread's CPU time for it, ns.
    pub cpu_ns: u64,
}

/// What came back from an encoder thread.
#[derive(Debug)]
pub enum Outcome {
    /// A frame, encoded.
    Done(Encoded),
    /// A frame that could not be encoded (the camera's frames keep coming).
    Failed {
        /// Its topic.
        topic: &'static str,
        /// Why.
        error: CodecError,
    },
}

/// Per topic: what its encoder did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TopicCounts {
    /// Frames handed to the encoder.
    pub submitted: u64,
    /// Frames lost because the encoder was behind.
    pub dropped: u64,
    /// Frames encoded and written.
    pub encoded: u64,
    /// Frames the codec refused.
    pub failed: u64,
    /// Bytes of the encoded messages.
    pub bytes: u64,
    /// The encoder thread's CPU time, ns.
    pub cpu_ns: u64,
}

enum Pixels {
    Color {
        rgb: Vec<u8>,
        frame_id: &'static str,
        keyframe: bool,
    },
    Depth {
        depth: Vec<u16>,
        codec: crate::codec::DepthCodec,
    },
}

struct Job {
    time_ns: u64,
    width: u32,
    height: u32,
    pixels: Pixels,
}

struct Worker {
    jobs: Sender<Job>,
    waiting: Arc<AtomicUsize>,
    thread: std::thread::JoinHandle<()>,
}

/// The encoder threads of one recording.
pub struct Encoders {
    settings: ImageSettings,
    workers: BTreeMap<&'static str, Worker>,
    done_tx: Sender<Outcome>,
    done: Receiver<Outcome>,
    counts: BTreeMap<&'static str, TopicCounts>,
    /// Colour topics whose next frame must be a keyframe (an episode started).
    owe_keyframe: BTreeMap<&'static str, bool>,
}

impl std::fmt::Debug for Encoders {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Encoders")
            .field("settings", &self.settings)
            .field("counts", &self.counts)
            .finish()
    }
}

/// This thread's CPU time, ns.
fn thread_cpu_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

impl Encoders {
    /// Encoders with `settings` (checked: [`ImageSettings::check`]).
    pub fn new(settings: ImageSettings) -> Self {
        let (done_tx, done) = channel();
        Self {
            settings,
            workers: BTreeMap::new(),
            done_tx,
            done,
            counts: BTreeMap::new(),
            owe_keyframe: BTreeMap::new(),
        }
    }

    /// The settings.
    pub fn settings(&self) -> &ImageSettings {
        &self.settings
    }

    fn worker(&mut self, topic: &'static str, rate_hz: f64) -> &Worker {
        let settings = self.settings;
        let done = self.done_tx.clone();
        self.workers.entry(topic).or_insert_with(|| {
            let (jobs, rx) = channel::<Job>();
            let waiting = Arc::new(AtomicUsize::new(0));
            let left = waiting.clone();
            let thread = std::thread::Builder::new()
                .name(format!("encode{}", topic.replace('/', "-")))
                .spawn(move || {
                    let mut color = ColorEncoder::new(settings, rate_hz);
                    for job in rx {
                        let t0 = thread_cpu_ns();
                        let stamp = crate::stamp(job.time_ns);
                        let result = match &job.pixels {
                            Pixels::Color {
                                rgb,
                                frame_id,
                                keyframe,
                            } => color.encode(rgb, job.width, job.height, stamp, frame_id, *keyframe),
                            Pixels::Depth { depth, codec } => encode_depth(
                                *codec,
                                depth,
                                job.width,
                                job.height,
                                stamp,
                                crate::topics::CAMERA_FRAME,
                            ),
                        };
                        let cpu_ns = thread_cpu_ns().saturating_sub(t0);
                        left.fetch_sub(1, Ordering::AcqRel);
                        let outcome = match result {
                            Ok(image) => Outcome::Done(Encoded {
                                topic,
                                time_ns: job.time_ns,
                                image,
                                cpu_ns,
                            }),
                            Err(error) => Outcome::Failed { topic, error },
                        };
                        if done.send(outcome).is_err() {
                            return;
                        }
                    }
                })
                .expect("the OS starts a thread");
            Worker {
                jobs,
                waiting,
                thread,
            }
        })
    }

    /// Whether `topic`'s encoder can take one more frame; counts a drop when not.
    fn admit(&mut self, topic: &'static str, rate_hz: f64) -> bool {
        let queue = self.settings.queue;
        let free = self.worker(topic, rate_hz).waiting.load(Ordering::Acquire) < queue;
        let c = self.counts.entry(topic).or_default();
        c.submitted += 1;
        if !free {
            c.dropped += 1;
        }
        free
    }

    fn send(&mut self, topic: &'static str, job: Job) {
        let worker = &self.workers[topic];
        worker.waiting.fetch_add(1, Ordering::AcqRel);
        if worker.jobs.send(job).is_err() {
            // the thread is gone (it cannot panic short of a bug in the codec): count it lost
            worker.waiting.fetch_sub(1, Ordering::AcqRel);
            self.counts.entry(topic).or_default().failed += 1;
        }
    }

    /// Hands a copy of an rgb8 frame of `topic` (about `rate_hz` frames a second) to its
    /// encoder; false when it was dropped because the encoder is behind.
    pub fn submit_color(
        &mut self,
        topic: &'static str,
        rate_hz: f64,
        rgb: &[u8],
        width: u32,
        height: u32,
        time_ns: u64,
    ) -> bool {
        if !self.admit(topic, rate_hz) {
            return false;
        }
        let keyframe = self.owe_keyframe.insert(topic, false).unwrap_or(false);
        let job = Job {
            time_ns,
            width,
            height,
            pixels: Pixels::Color {
                rgb: rgb.to_vec(),
                frame_id: crate::writer::color_frame_id(topic),
                keyframe,
            },
        };
        self.send(topic, job);
        true
    }

    /// Hands a copy of a depth image of `topic` to its encoder; false when dropped.
    pub fn submit_depth(
        &mut self,
        topic: &'static str,
        depth: &[u16],
        width: u32,
        height: u32,
        time_ns: u64,
    ) -> bool {
        if !self.admit(topic, 30.0) {
            return false;
        }
        let job = Job {
            time_ns,
            width,
            height,
            pixels: Pixels::Depth {
                depth: depth.to_vec(),
                codec: self.settings.depth,
            },
        };
        self.send(topic, job);
        true
    }

    /// The next frame of every colour topic is a keyframe (an episode starts there).
    pub fn request_keyframes(&mut self) {
        for v in self.owe_keyframe.values_mut() {
            *v = true;
        }
    }

    fn count(&mut self, outcome: &Outcome) {
        match outcome {
            Outcome::Done(e) => {
                let c = self.counts.entry(e.topic).or_default();
                c.encoded += 1;
                c.bytes += e.image.data.len() as u64;
                c.cpu_ns += e.cpu_ns;
            }
            Outcome::Failed { topic, .. } => self.counts.entry(topic).or_default().failed += 1,
        }
    }

    /// What the encoders have finished so far, in each topic's order.
    pub fn ready(&mut self) -> Vec<Outcome> {
        let out: Vec<Outcome> = self.done.try_iter().collect();
        out.iter().for_each(|o| self.count(o));
        out
    }

    /// Waits for every frame handed over, stops the threads; what they finished.
    pub fn finish(mut self) -> (Vec<Outcome>, BTreeMap<&'static str, TopicCounts>) {
        let workers = std::mem::take(&mut self.workers);
        for (_, w) in workers {
            drop(w.jobs);
            let _ = w.thread.join();
        }
        let out = self.ready();
        (out, self.counts)
    }

    /// Per topic: what its encoder did.
    pub fn counts(&self) -> &BTreeMap<&'static str, TopicCounts> {
        &self.counts
    }
}
