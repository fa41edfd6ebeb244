//! One writer per stream. Every stream of the pipeline has one writer by design (one camera,
//! one pose node, one correspondence, one arm bridge); a second one on the same domain, say a
//! forgotten `scripts/realsense-camera` beside `teleop record`'s synthetic camera, would
//! interleave two sources silently. A stage's publisher checks, when it is created, that no
//! other live process already publishes on its stream, and refuses with that process's pid.
//! (The designed hand-over of the arm to a policy stops the correspondence first.)

use super::{Ipc, TransportError};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;
use std::fmt::Debug;

/// Programs that only relay a stream between machines (the link's tunnel, which `teleop run
/// --role` starts): on the robot computer it writes the commands the operator station's
/// correspondence published, so it is no second writer. One writer across the two machines is
/// each machine's own check.
const RELAYS: [&str; 1] = [LINK_TUNNEL_PROGRAM];

/// The link tunnel's program name (the workspace's `link-tunnel` crate): what `teleop` starts
/// and what the one-writer check exempts.
pub const LINK_TUNNEL_PROGRAM: &str = "link-tunnel";

/// Refuses when another live process has a publisher on `service` (the stream `name`).
pub(crate) fn ensure_sole_writer<P, H>(
    service: &PortFactory<Ipc, P, H>,
    name: &str,
) -> Result<(), TransportError>
where
    P: IceoryxSend + Debug + ?Sized,
    H: Debug + ZeroCopySend,
{
    let me = std::process::id();
    let mut holder = None;
    service.dynamic_config().list_publishers(|p| {
        let Some(pid) = p.node_id.pid::<Ipc>().ok().map(|pid| pid.value()) else {
            return CallbackProgression::Continue;
        };
        // a process that died keeps its entry until its resources are cleaned up; a relay
        // (the link's tunnel) writes what a stage on the other machine published
        if u32::try_from(pid).is_ok_and(|p| p != me) && stage_runtime::process::is_alive(pid) {
            let program = program_of(pid as u32);
            if !RELAYS.contains(&program.as_str()) {
                holder = Some((pid as u32, program));
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    match holder {
        None => Ok(()),
        Some((pid, program)) => Err(TransportError::StreamTaken {
            service: name.to_owned(),
            pid,
            program,
        }),
    }
}

/// The program a process runs (its argv[0]'s file name), "?" when it cannot be read.
fn program_of(pid: u32) -> String {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .ok()
        .and_then(|c| {
            let argv0 = c.split(|b| *b == 0).next()?.to_vec();
            let argv0 = String::from_utf8(argv0).ok()?;
            Some(
                std::path::Path::new(&argv0)
                    .file_name()?
                    .to_string_lossy()
                    .into_owned(),
            )
        })
        .unwrap_or_else(|| "?".to_owned())
}
