//! A frame publisher and subscriber that check the transport across processes: the publisher
//! writes a per-frame pattern in place; the subscriber checks every received byte and that
//! sequence numbers only increase, then prints a JSON summary. Used by the transport tests,
//! and handy to check a machine's shared memory by hand.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use shared_types::frame::{FrameFormat, Intrinsics};
use std::time::{Duration, Instant};
use transport::{FramePublisher, FrameSubscriber, TeleopNode};
use transport_bench::{check_pattern, fill_frame};

#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    role: Role,
}

#[derive(Subcommand)]
enum Role {
    /// Publish patterned 640x480 RGB-D frames.
    Publish {
        /// Frames to send (0 = until killed).
        #[arg(long, default_value_t = 1000)]
        frames: u64,
        /// Frames per second.
        #[arg(long, default_value_t = 200.0)]
        rate: f64,
    },
    /// Receive frames, check each one, print a JSON summary.
    Subscribe {
        /// Stop after this many frames.
        #[arg(long, default_value_t = 1000)]
        frames: u64,
        /// Give up when no frame arrives for this many seconds.
        #[arg(long, default_value_t = 5.0)]
        idle_timeout: f64,
    },
}

fn main() {
    if let Err(err) = run(Cli::parse()) {
        eprintln!("transport-probe: {err:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.role {
        Role::Publish { frames, rate } => publish(frames, rate),
        Role::Subscribe { frames, idle_timeout } => subscribe(frames, idle_timeout),
    }
}

fn publish(frames: u64, rate: f64) -> Result<()> {
    if rate.is_nan() || rate <= 0.0 {
        bail!("--rate must be positive, got {rate}");
    }
    let node = TeleopNode::new("transport-probe-pub")?;
    let mut publisher = FramePublisher::new(&node, FrameFormat::rgbd(640, 480))?;
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    let mut sent = 0u64;
    while frames == 0 || sent < frames {
        let seq = publisher.sequence() + 1;
        publisher.publish(
            stage_runtime::time::monotonic_ns(),
            Intrinsics::d435_like(640, 480),
            0.001,
            |c, d| fill_frame(seq, c, d),
        )?;
        sent += 1;
        if sent.is_multiple_of(100) {
            node.cleanup_dead_nodes();
        }
        let next = start + period.mul_f64(sent as f64);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    println!("{}", serde_json::json!({ "sent": sent }));
    Ok(())
}

fn subscribe(frames: u64, idle_timeout: f64) -> Result<()> {
    let node = TeleopNode::new("transport-probe-sub")?;
    let subscriber = FrameSubscriber::new(&node)?;
    println!("{}", serde_json::json!({ "ready": true }));
    let mut received = 0u64;
    let mut last_seq = 0u64;
    let mut first_seq = None;
    let mut last_frame = Instant::now();
    while received < frames {
        let Some(sample) = subscriber.wait_latest(Duration::from_millis(100))? else {
            if last_frame.elapsed().as_secs_f64() > idle_timeout {
                break;
            }
            continue;
        };
        last_frame = Instant::now();
        let view = sample.view().context("received a malformed frame")?;
        let seq = view.header.sequence;
        if seq <= last_seq {
            bail!("sequence went from {last_seq} to {seq}: frames must only move forward");
        }
        check_pattern(seq, 0, view.color)
            .map_err(|at| anyhow::anyhow!("frame {seq}: colour byte {at} is wrong"))?;
        let depth = view.depth.context("frame has no depth image")?;
        check_pattern(seq, view.color.len(), bytemuck::cast_slice(depth))
            .map_err(|at| anyhow::anyhow!("frame {seq}: depth byte {at} is wrong"))?;
        first_seq.get_or_insert(seq);
        last_seq = seq;
        received += 1;
    }
    println!(
        "{}",
        serde_json::json!({
            "received": received, "first_seq": first_seq, "last_seq": last_seq,
            "skipped": subscriber.skipped(), "verified": true
        })
    );
    Ok(())
}
