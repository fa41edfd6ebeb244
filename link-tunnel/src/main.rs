//! `link-tunnel`: joins this machine's iceoryx2 domain to the other machine's over Zenoh, so
//! the streams that cross (commands to the robot, arm state and robot frames back) reach the
//! other side as if it were local. The supervisor starts one on each machine (`teleop run
//! --role operator|robot`); by hand it takes the same arguments `teleop::link::prepare` writes.
//!
//! It is built on iceoryx2's link library (`iceoryx2-link`, its Zenoh carrier), as is upstream's
//! `iox2-link-tunnel-zenoh`, with one difference that matters on a teleoperation link:
//! upstream re-runs discovery (it lists every service of the domain) on every wake-up, that is
//! on every sample, which cost ~40% of a core and 6-25 ms a hop here. This tunnel discovers on
//! a timer (`--discover-every-ms`) and, on a wake-up (a local stream's notification or data
//! from the other machine), only forwards what is pending ([`cadence`]).

mod cadence;

use anyhow::Context;
use cadence::Cadence;
use clap::Parser;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::AllowList;
use iceoryx2_link_tunnel::Tunnel;
use std::path::PathBuf;
use std::time::{Duration, Instant};

type ZenohTunnel = Link<ipc::Service, Tunnel<ZenohCarrier>>;

/// Mirrors the named iceoryx2 streams between this machine's domain and the other machine's,
/// over Zenoh.
#[derive(Parser, Debug)]
#[command(name = transport::LINK_TUNNEL_PROGRAM, version, about, long_about = None)]
struct Args {
    /// The iceoryx2 domain of this machine's stages (what `RGBD_TELEOP_DOMAIN` names for them).
    #[arg(long, value_name = "NAME")]
    domain: String,
    /// The Zenoh configuration (JSON5) `teleop` writes: endpoints, TLS, no scouting.
    #[arg(long, value_name = "PATH")]
    zenoh_config: PathBuf,
    /// Bridge the services whose names match this pattern ('*': any characters, '?': one).
    /// Repeatable; at least one (a tunnel that bridges everything is never what is wanted
    /// between an operator station and a robot).
    #[arg(long = "allow", value_name = "PATTERN", required = true)]
    allow: Vec<String>,
    /// Forward at once when this event service fires (a stream's `<stream>/notify`).
    /// Repeatable.
    #[arg(long = "wake", value_name = "EVENT_SERVICE")]
    wake: Vec<String>,
    /// How often to look for services that appeared or went, on either machine, in ms.
    /// Samples never wait for it: they are forwarded when they wake the tunnel.
    #[arg(long, value_name = "MS", default_value_t = 500, value_parser = clap::value_parser!(u64).range(10..=10_000))]
    discover_every_ms: u64,
    /// Also forward at this period in ms, for streams that do not notify (0: never).
    #[arg(long, value_name = "MS", default_value_t = 100)]
    sweep_every_ms: u64,
}

fn main() {
    stage_runtime::cli::run_main(transport::LINK_TUNNEL_PROGRAM, "info", || run(Args::parse()));
}

fn open(args: &Args) -> anyhow::Result<ZenohTunnel> {
    let iceoryx = transport::domain_config(&args.domain).map_err(anyhow::Error::msg)?;
    let zenoh = zenoh::Config::from_file(&args.zenoh_config)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| {
            format!(
                "cannot read the Zenoh configuration {}: `teleop run --role ...` writes it under the run folder's link/",
                args.zenoh_config.display()
            )
        })?;
    let node = NodeBuilder::new()
        .name(&NodeName::new(transport::LINK_TUNNEL_PROGRAM).context("node name")?)
        .config(&iceoryx)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("cannot join the iceoryx2 domain `{}`: {e:?}", args.domain))?;
    let carrier = ZenohCarrier::create(zenoh).map_err(|e| {
        anyhow::anyhow!(
            "cannot open the Zenoh session ({e:?}): is the address in {} free (robot side) or reachable (operator side), and are the keys it names readable?",
            args.zenoh_config.display()
        )
    })?;
    let allow = AllowList::new(&args.allow);
    Ok(Link::new(node, Tunnel::new(carrier, &iceoryx)).with_filter(move |name| allow.admits(name.as_str())))
}

fn wake_listeners(
    tunnel: &ZenohTunnel,
    names: &[String],
) -> anyhow::Result<Vec<iceoryx2::port::listener::Listener<ipc::Service>>> {
    names
        .iter()
        .map(|name| {
            let service_name = ServiceName::new(name).map_err(|e| anyhow::anyhow!("--wake {name}: {e:?}"))?;
            let service = tunnel
                .node()
                .service_builder(&service_name)
                .event()
                .open_or_create()
                .map_err(|e| anyhow::anyhow!("--wake {name}: cannot open the event service: {e:?}"))?;
            service
                .listener_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("--wake {name}: cannot listen: {e:?}"))
        })
        .collect()
}

fn run(args: Args) -> anyhow::Result<()> {
    let mut tunnel = open(&args)?;
    let remote = tunnel
        .listener()
        .map_err(|e| anyhow::anyhow!("cannot create the tunnel's wake service: {e:?}"))?;
    let locals = wake_listeners(&tunnel, &args.wake)?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("cannot create the wait set: {e:?}"))?;
    let attach_err = |e| anyhow::anyhow!("cannot attach to the wait set: {e:?}");
    let _remote_guard = waitset.attach_notification(&remote).map_err(attach_err)?;
    let _local_guards = locals
        .iter()
        .map(|l| waitset.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(attach_err)?;
    let mut cadence = Cadence::new(
        Duration::from_millis(args.discover_every_ms),
        (args.sweep_every_ms > 0).then(|| Duration::from_millis(args.sweep_every_ms)),
    );
    tracing::info!(
        domain = %args.domain,
        allow = ?args.allow,
        wakes = args.wake.len(),
        discover_every_ms = args.discover_every_ms,
        "link tunnel up; waiting for the other machine"
    );
    let mut bridged = false;
    let (mut discovery, mut forwarding) = (Failures::default(), Failures::default());
    loop {
        let now = Instant::now();
        let work = cadence.due(now);
        if work.discover {
            discovery.note("discovery", tunnel.discover());
            let up = !tunnel.bridges().empty();
            if up != bridged {
                if up {
                    tracing::info!("bridging: the other machine's tunnel is there");
                } else {
                    tracing::warn!("nothing bridged: the other machine's tunnel or its streams went");
                }
                bridged = up;
            }
        }
        // Every pending notification is read first, so the wake-up is consumed, then what is
        // pending crosses (samples before their notifications, in the library's order).
        drain(&remote);
        locals.iter().for_each(drain);
        forwarding.note("forwarding", tunnel.propagate());
        let timeout = cadence.until_next(Instant::now());
        match waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout) {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::StopRequest) => break,
            Ok(_) => {}
            Err(e) => anyhow::bail!("waiting for work failed: {e:?}"),
        }
    }
    tracing::info!("link tunnel stopped");
    Ok(())
}

/// Logs a failing step once when it starts failing and once when it works again, not on every
/// retry (discovery retries twice a second, forwarding on every wake-up).
#[derive(Default)]
struct Failures {
    failing: bool,
}

impl Failures {
    fn note<E: std::fmt::Display>(&mut self, step: &str, result: Result<(), E>) {
        let failed = result.is_err();
        match result {
            Err(e) if !self.failing => {
                tracing::warn!("{step} failed: {e} (retried; logged again once it works)")
            }
            Ok(()) if self.failing => tracing::info!("{step} works again"),
            _ => {}
        }
        self.failing = failed;
    }
}

fn drain<S: Service>(listener: &iceoryx2::port::listener::Listener<S>) {
    if let Err(e) = listener.try_wait(|_| {}) {
        tracing::debug!("reading a wake-up failed: {e:?}");
    }
}
