//! One-hop latency of rgbd-teleop's transport (iceoryx2, frames written in place) against a
//! Unix domain socket carrying the same bytes, in one run, between two processes.
//!
//! A hop runs from the moment the publisher has finished writing the message (the stamp it
//! puts in the header) to the moment the subscriber process holds all of it in its own address
//! space (iceoryx2: the sample is received and mapped; socket: the last byte is read into the
//! subscriber's buffer). The subscriber then checks every byte against the frame's pattern,
//! outside the timed part, and acknowledges, so messages never queue.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use iceoryx2::prelude::*;
use metrics::stats::Percentiles;
use shared_types::frame::{FrameFormat, Intrinsics};
use shared_types::hands::HandPoses;
use shared_types::Stage;
use stage_runtime::time::monotonic_ns;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use transport::{FramePublisher, FrameSubscriber, StreamPublisher, StreamSubscriber, TeleopNode};
use transport_bench::{check_pattern, fill_frame, fill_pattern};

#[derive(Parser)]
#[command(
    version,
    about = "One-hop latency: iceoryx2 (zero copy) vs a Unix domain socket, same bytes"
)]
struct Cli {
    /// Frames per measurement (640x480 RGB-D, 1.5 MB each).
    #[arg(long, default_value_t = 1000)]
    frames: u64,
    /// Pose messages per measurement.
    #[arg(long, default_value_t = 2000)]
    poses: u64,
    #[command(subcommand)]
    role: Option<Role>,
}

/// The subscriber side, run as a child process.
#[derive(Subcommand)]
enum Role {
    #[command(hide = true)]
    Sub {
        #[arg(long)]
        kind: Kind,
        #[arg(long)]
        count: u64,
        #[arg(long)]
        domain: String,
        #[arg(long)]
        socket: Option<String>,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
enum Kind {
    IoxFrame,
    IoxPose,
    UdsFrame,
    UdsPose,
}

const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;
const ACK_SERVICE: &str = "rgbd-teleop/bench/ack";
/// Bytes in front of the payload on the socket: sequence and publish stamp.
const UDS_HEADER: usize = 16;

fn main() {
    let cli = Cli::parse();
    let result = match cli.role {
        Some(Role::Sub {
            kind,
            count,
            domain,
            socket,
        }) => subscriber(kind, count, &domain, socket),
        None => parent(cli.frames, cli.poses),
    };
    if let Err(err) = result {
        eprintln!("transport-bench: {err:#}");
        std::process::exit(1);
    }
}

/// Pins this process to one CPU, when the machine has more than one, so that the publisher
/// and the subscriber never wait for each other's CPU: a woken subscriber placed on the busy
/// publisher's CPU would otherwise measure the scheduler, not the transport.
fn pin_to_cpu(cpu: usize) {
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    if cpus < 2 {
        return;
    }
    let mut set = rustix::thread::CpuSet::new();
    set.set(cpu % cpus);
    let _ = rustix::thread::sched_setaffinity(None, &set);
}

fn frame_bytes() -> usize {
    FrameFormat::rgbd(WIDTH, HEIGHT).payload_bytes()
}

fn pose_bytes() -> usize {
    std::mem::size_of::<HandPoses>()
}

fn parent(frames: u64, poses: u64) -> Result<()> {
    if frames == 0 || poses == 0 {
        bail!("--frames and --poses must be at least 1");
    }
    // One fixed domain: iceoryx2 keeps one small management segment per domain.
    let domain = "transport_bench".to_owned();
    pin_to_cpu(0);
    let mut rows = Vec::new();
    // The transports take turns in rounds, so a change in the machine's load during the run
    // weighs on both alike.
    const ROUNDS: u64 = 4;
    let kinds = [
        (Kind::IoxFrame, frames),
        (Kind::UdsFrame, frames),
        (Kind::IoxPose, poses),
        (Kind::UdsPose, poses),
    ];
    let mut samples: Vec<Vec<f64>> = vec![Vec::new(); kinds.len()];
    for _ in 0..ROUNDS {
        for (i, (kind, count)) in kinds.iter().enumerate() {
            // The first hops of a fresh connection (segments mapped, sockets connected) are not
            // the steady state: WARMUP extra hops per round are measured and dropped.
            const WARMUP: u64 = 5;
            let n = count.div_ceil(ROUNDS);
            let lat_us =
                measure(*kind, n + WARMUP, &domain).with_context(|| format!("measuring {kind:?}"))?;
            samples[i].extend(&lat_us[WARMUP as usize..]);
        }
    }
    for (i, (kind, _)) in kinds.iter().enumerate() {
        let p = Percentiles::of(&samples[i]).context("no latency samples")?;
        rows.push((*kind, p));
    }
    let size = |k: Kind| match k {
        Kind::IoxFrame | Kind::UdsFrame => frame_bytes(),
        _ => pose_bytes(),
    };
    let label = |k: Kind| match k {
        Kind::IoxFrame => "frame 640x480 RGB-D, iceoryx2 (in place)",
        Kind::UdsFrame => "frame 640x480 RGB-D, unix socket",
        Kind::IoxPose => "hand poses, iceoryx2",
        Kind::UdsPose => "hand poses, unix socket",
    };
    println!(
        "{:<42} {:>9} {:>7} {:>10} {:>10} {:>10}",
        "one hop", "bytes", "n", "p50 us", "p99 us", "max us"
    );
    for (kind, p) in &rows {
        println!(
            "{:<42} {:>9} {:>7} {:>10.1} {:>10.1} {:>10.1}",
            label(*kind),
            size(*kind),
            p.count,
            p.p50,
            p.p99,
            p.max
        );
    }
    let get = |k: Kind| {
        rows.iter()
            .find(|(kind, _)| *kind == k)
            .map(|(_, p)| *p)
            .expect("measured")
    };
    println!(
        "pose p50 ratio (unix socket / iceoryx2): {:.1}",
        get(Kind::UdsPose).p50 / get(Kind::IoxPose).p50
    );
    println!(
        "frame p50 ratio (unix socket / iceoryx2): {:.1}",
        get(Kind::UdsFrame).p50 / get(Kind::IoxFrame).p50
    );
    Ok(())
}

fn spawn_sub(
    kind: Kind,
    count: u64,
    domain: &str,
    socket: Option<&str>,
) -> Result<(Child, BufReader<std::process::ChildStdout>)> {
    let exe = std::env::current_exe().context("cannot find this executable to start the subscriber")?;
    let mut cmd = Command::new(exe);
    cmd.arg("sub")
        .arg("--kind")
        .arg(
            clap::ValueEnum::to_possible_value(&kind)
                .expect("named")
                .get_name(),
        )
        .arg("--count")
        .arg(count.to_string())
        .arg("--domain")
        .arg(domain)
        .stdout(Stdio::piped());
    if let Some(socket) = socket {
        cmd.arg("--socket").arg(socket);
    }
    let mut child = cmd.spawn().context("starting the subscriber process")?;
    let mut out = BufReader::new(child.stdout.take().context("subscriber stdout")?);
    let mut line = String::new();
    out.read_line(&mut line)?;
    if line.trim() != "ready" {
        bail!("subscriber did not start (said {line:?})");
    }
    Ok((child, out))
}

fn finish_sub(mut child: Child, mut out: BufReader<std::process::ChildStdout>) -> Result<Vec<f64>> {
    let mut text = String::new();
    out.read_to_string(&mut text)?;
    let status = child.wait()?;
    if !status.success() {
        bail!("subscriber failed ({status}); it printed {text:?}");
    }
    let lat: Vec<f64> = serde_json::from_str(text.trim()).context("subscriber output")?;
    Ok(lat)
}

fn measure(kind: Kind, count: u64, domain: &str) -> Result<Vec<f64>> {
    match kind {
        Kind::IoxFrame | Kind::IoxPose => {
            let node = TeleopNode::in_domain("bench-pub", domain)?;
            let ack = node
                .raw()
                .service_builder(&ServiceName::new(ACK_SERVICE)?)
                .event()
                .open_or_create()?;
            let ack_listener = ack.listener_builder().create()?;
            let (child, out) = spawn_sub(kind, count, domain, None)?;
            let wait_ack = || -> Result<()> {
                if ack_listener.timed_wait(|_| {}, Duration::from_secs(5))? == 0 {
                    bail!("the subscriber did not acknowledge within 5 s");
                }
                Ok(())
            };
            if kind != Kind::IoxPose {
                // Write, send, wait for the acknowledgement: the next frame is only written once
                // the subscriber is done, so the writing never competes with a hop for memory.
                let mut publisher = FramePublisher::new(&node, FrameFormat::rgbd(WIDTH, HEIGHT))?;
                let intrinsics = Intrinsics::d435_like(WIDTH, HEIGHT);
                for seq in 1..=count {
                    let mut frame = publisher.loan()?;
                    let (c, d) = frame.images_mut();
                    fill_frame(seq, c, d);
                    publisher.send(frame, monotonic_ns(), intrinsics, 0.001)?;
                    wait_ack()?;
                }
            } else {
                let publisher = StreamPublisher::<HandPoses>::new(&node)?;
                let mut msg = HandPoses::default();
                for seq in 1..=count {
                    msg.header = shared_types::MessageHeader::new(
                        shared_types::FrameId {
                            epoch: 1,
                            sequence: seq,
                        },
                        0,
                        Default::default(),
                    );
                    fill_pose(seq, &mut msg);
                    msg.header.stamps.set(Stage::Pose, monotonic_ns());
                    publisher.publish(&msg)?;
                    wait_ack()?;
                }
            }
            finish_sub(child, out)
        }
        Kind::UdsFrame | Kind::UdsPose => {
            let path = std::env::temp_dir().join(format!("{domain}_{kind:?}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener =
                UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
            let (child, out) = spawn_sub(kind, count, domain, Some(path.to_str().context("socket path")?))?;
            let (mut stream, _) = listener.accept()?;
            let _ = std::fs::remove_file(&path);
            let payload = if kind == Kind::UdsFrame {
                frame_bytes()
            } else {
                pose_bytes()
            };
            let mut buf = vec![0u8; UDS_HEADER + payload];
            let mut ack = [0u8; 1];
            // As for iceoryx2: write, send, wait for the acknowledgement.
            for seq in 1..=count {
                fill_pattern(seq, 0, &mut buf[UDS_HEADER..]);
                buf[..8].copy_from_slice(&seq.to_ne_bytes());
                buf[8..16].copy_from_slice(&monotonic_ns().to_ne_bytes());
                stream.write_all(&buf)?;
                stream.read_exact(&mut ack)?;
            }
            drop(stream);
            finish_sub(child, out)
        }
    }
}

/// The float arrays of a pose message, which carry the pattern (its tags stay valid).
fn pose_regions(msg: &mut HandPoses) -> [&mut [u8]; 4] {
    let HandPoses { left, right, .. } = msg;
    [
        bytemuck::cast_slice_mut(&mut left.keypoints_px),
        bytemuck::cast_slice_mut(&mut left.world_m),
        bytemuck::cast_slice_mut(&mut right.keypoints_px),
        bytemuck::cast_slice_mut(&mut right.world_m),
    ]
}

fn fill_pose(seq: u64, msg: &mut HandPoses) {
    let mut offset = 0;
    for region in pose_regions(msg) {
        fill_pattern(seq, offset, region);
        offset += region.len();
    }
}

fn check_pose(seq: u64, mut msg: HandPoses) -> Result<(), usize> {
    let mut offset = 0;
    for region in pose_regions(&mut msg) {
        check_pattern(seq, offset, region)?;
        offset += region.len();
    }
    Ok(())
}

fn subscriber(kind: Kind, count: u64, domain: &str, socket: Option<String>) -> Result<()> {
    pin_to_cpu(1);
    let mut lat_us = Vec::with_capacity(count as usize);
    let stdout = std::io::stdout();
    match kind {
        Kind::IoxFrame | Kind::IoxPose => {
            let node = TeleopNode::in_domain("bench-sub", domain)?;
            let ack = node
                .raw()
                .service_builder(&ServiceName::new(ACK_SERVICE)?)
                .event()
                .open_or_create()?;
            let notifier = ack.notifier_builder().create()?;
            let frames = (kind != Kind::IoxPose)
                .then(|| FrameSubscriber::new(&node))
                .transpose()?;
            let poses = (kind == Kind::IoxPose)
                .then(|| StreamSubscriber::<HandPoses>::new(&node))
                .transpose()?;
            writeln!(stdout.lock(), "ready")?;
            for expected in 1..=count {
                if let Some(frames) = &frames {
                    let sample = frames
                        .wait_latest(Duration::from_secs(5))?
                        .context("no frame within 5 s")?;
                    let t1 = monotonic_ns();
                    let view = sample.view()?;
                    lat_us.push((t1 - view.header.stamps.get(Stage::Camera)) as f64 / 1e3);
                    let seq = view.header.sequence;
                    if seq != expected {
                        bail!("expected frame {expected}, got {seq}");
                    }
                    check_pattern(seq, 0, view.color)
                        .map_err(|at| anyhow::anyhow!("frame {seq} byte {at} wrong"))?;
                    let depth = view.depth.context("no depth")?;
                    check_pattern(seq, view.color.len(), bytemuck::cast_slice(depth))
                        .map_err(|at| anyhow::anyhow!("frame {seq} depth byte {at} wrong"))?;
                } else if let Some(poses) = &poses {
                    let msg = poses
                        .wait_latest(Duration::from_secs(5))?
                        .context("no pose within 5 s")?;
                    let t1 = monotonic_ns();
                    lat_us.push((t1 - msg.header.stamps.get(Stage::Pose)) as f64 / 1e3);
                    let seq = msg.header.frame_sequence;
                    if seq != expected {
                        bail!("expected pose {expected}, got {seq}");
                    }
                    check_pose(seq, msg).map_err(|at| anyhow::anyhow!("pose {seq} byte {at} wrong"))?;
                }
                notifier.notify()?;
            }
        }
        Kind::UdsFrame | Kind::UdsPose => {
            let path = socket.context("--socket is required for socket measurements")?;
            writeln!(stdout.lock(), "ready")?;
            let mut stream = UnixStream::connect(&path).with_context(|| format!("connecting {path}"))?;
            let payload = if kind == Kind::UdsFrame {
                frame_bytes()
            } else {
                pose_bytes()
            };
            let mut buf = vec![0u8; UDS_HEADER + payload];
            for expected in 1..=count {
                stream.read_exact(&mut buf)?;
                let t1 = monotonic_ns();
                let seq = u64::from_ne_bytes(buf[..8].try_into().expect("8 bytes"));
                let t0 = u64::from_ne_bytes(buf[8..16].try_into().expect("8 bytes"));
                lat_us.push((t1 - t0) as f64 / 1e3);
                if seq != expected {
                    bail!("expected message {expected}, got {seq}");
                }
                check_pattern(seq, 0, &buf[UDS_HEADER..])
                    .map_err(|at| anyhow::anyhow!("message {seq} byte {at} wrong"))?;
                stream.write_all(&[1])?;
            }
        }
    }
    writeln!(stdout.lock(), "{}", serde_json::to_string(&lat_us)?)?;
    Ok(())
}
