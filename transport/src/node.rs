//! One iceoryx2 node per process, created with dead-node cleanup so that a process killed with
//! SIGKILL never blocks its successor.

use super::{Ipc, TransportError};
use iceoryx2::config::Config;
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once a node of this process saw SIGINT or SIGTERM. iceoryx2 hands the signal to one
/// wait and forgets it; a program that runs several pipelines one after another (the ablation's
/// trials) must stop them all, so it is kept here.
static TERMINATION_REQUESTED: AtomicBool = AtomicBool::new(false);

/// Whether this process was asked to stop (SIGINT or SIGTERM, as a node's wait saw it): from
/// then on every [`TeleopNode::sleep`] returns false at once.
pub fn termination_requested() -> bool {
    TERMINATION_REQUESTED.load(Ordering::SeqCst)
}

/// Environment variable naming a transport domain: processes only see streams of their own
/// domain (tests and parallel benchmarks use it to stay apart). Default: `rgbd_teleop`.
pub const DOMAIN_ENV: &str = "RGBD_TELEOP_DOMAIN";

/// The iceoryx2 configuration of `domain`: its own file prefix, and service defaults equal to
/// the limits every stream is opened with ([`super::services`]), so that a service created by a
/// program that only knows the configuration (the Zenoh tunnel creating the mirror of a remote
/// stream) admits our publishers and subscribers.
pub fn domain_config(domain: &str) -> Result<Config, String> {
    use super::services::{MAX_BORROWED_FRAMES, MAX_BUFFER, MAX_NOTIFIERS, MAX_PUBLISHERS, MAX_SUBSCRIBERS};
    if domain.is_empty() || !domain.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
        return Err(format!(
            "domain `{domain}` may only hold letters, digits and `_` (set {DOMAIN_ENV})"
        ));
    }
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(format!("{domain}_").as_bytes()).map_err(|e| format!("domain `{domain}`: {e:?}"))?;
    let ps = &mut config.defaults.publish_subscribe;
    ps.max_publishers = MAX_PUBLISHERS;
    ps.max_subscribers = MAX_SUBSCRIBERS;
    ps.subscriber_max_buffer_size = MAX_BUFFER;
    ps.subscriber_max_borrowed_samples = MAX_BORROWED_FRAMES;
    ps.publisher_history_size = 0;
    ps.enable_safe_overflow = true;
    let ev = &mut config.defaults.event;
    ev.max_notifiers = MAX_NOTIFIERS;
    ev.max_listeners = MAX_SUBSCRIBERS;
    Ok(config)
}

/// Where iceoryx2 keeps its shared-memory segments.
const SHM_DIR: &str = "/dev/shm";

/// Makes the domain's one world-writable file owner-only. iceoryx2 creates every data segment,
/// service and event of a domain for its owner alone (0600, its folders 0750), but the node
/// counter it shares across users (`<prefix>...node.<version>.global_mgmt` in /dev/shm) with
/// global access (0666): another user could then open it, and by writing it make two of our
/// nodes draw the same id. A domain is one user's; once this has run, another user's node
/// cannot be created in it at all. Files of other users are left as they are.
pub fn owner_only(domain: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return;
    };
    let me = rustix::process::geteuid().as_raw();
    let prefix = format!("{domain}_");
    for entry in dir.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !name.starts_with(&prefix) || !name.ends_with(".global_mgmt") {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        if meta.uid() != me || meta.mode() & 0o077 == 0 {
            continue;
        }
        match std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600)) {
            Ok(()) => tracing::debug!(file = %name, "domain's node counter made owner-only"),
            Err(e) => {
                tracing::warn!(file = %name, error = %e, "cannot make the domain's node counter owner-only")
            }
        }
    }
}

/// Why an open (or create) of a service failed, as [`open_retrying`] treats it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum OpenFailure {
    /// For good: a wrong layout, no permission, no memory.
    Lasting,
    /// The service is in transition: the previous owner's copy still being removed (a stage
    /// restarted, a pipeline started again at once) or another process creating it right now.
    InFlux,
    /// Its details are half written: another process is creating it, or died while creating
    /// it (killed between writing them and making them final).
    HalfMade,
}

/// How long [`open_retrying`] tries again while a service is in flux.
const IN_FLUX_FOR: std::time::Duration = std::time::Duration::from_secs(1);

/// Opens (or creates) a service of `domain` with `open`, trying again for up to a second while
/// the service is in flux, and up to [`STUCK_AFTER`] and a second more while it is half made: a
/// creator that died at it (a stage killed with SIGKILL while it started) would otherwise block
/// every later open of that service, forever. Once half made for longer than [`STUCK_AFTER`]
/// the service is removed ([`remove_stuck_services`]) and made anew.
pub(crate) fn open_retrying<T, E: std::fmt::Debug>(
    domain: &str,
    mut open: impl FnMut() -> Result<T, E>,
    failure: impl Fn(&E) -> OpenFailure,
) -> Result<T, E> {
    let start = std::time::Instant::now();
    let mut warned = false;
    loop {
        let e = match open() {
            Ok(service) => return Ok(service),
            Err(e) => e,
        };
        let waited = start.elapsed();
        match failure(&e) {
            OpenFailure::InFlux if waited < IN_FLUX_FOR => {}
            OpenFailure::HalfMade if waited < STUCK_AFTER + IN_FLUX_FOR => {
                if !warned {
                    tracing::warn!(
                        error = ?e,
                        "a service is half made: another process is creating it or died while \
                         creating it; waiting up to {} s before it counts as stuck",
                        STUCK_AFTER.as_secs()
                    );
                    warned = true;
                }
                remove_stuck_services(domain);
            }
            _ => return Err(e),
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// How a publish-subscribe open failed.
pub(crate) fn pubsub_failure(
    e: &iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError,
) -> OpenFailure {
    use iceoryx2::service::builder::publish_subscribe::{
        PublishSubscribeOpenError as Open, PublishSubscribeOpenOrCreateError as E,
    };
    match e {
        E::SystemInFlux | E::PublishSubscribeOpenError(Open::IsMarkedForDestruction) => OpenFailure::InFlux,
        E::PublishSubscribeOpenError(Open::HangsInCreation) => OpenFailure::HalfMade,
        _ => OpenFailure::Lasting,
    }
}

/// How an event open failed.
fn event_failure(e: &iceoryx2::service::builder::event::EventOpenOrCreateError) -> OpenFailure {
    use iceoryx2::service::builder::event::{EventOpenError as Open, EventOpenOrCreateError as E};
    match e {
        E::SystemInFlux | E::EventOpenError(Open::IsMarkedForDestruction) => OpenFailure::InFlux,
        E::EventOpenError(Open::HangsInCreation) => OpenFailure::HalfMade,
        _ => OpenFailure::Lasting,
    }
}

/// A process's handle on the transport.
pub struct TeleopNode {
    node: Node<Ipc>,
    name: String,
    domain: String,
}

impl std::fmt::Debug for TeleopNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TeleopNode")
            .field("name", &self.name)
            .field("domain", &self.domain)
            .finish()
    }
}

impl TeleopNode {
    /// Creates the node `name` in the domain from [`DOMAIN_ENV`], after removing what dead
    /// processes left behind.
    pub fn new(name: &str) -> Result<Self, TransportError> {
        let domain = std::env::var(DOMAIN_ENV).unwrap_or_else(|_| "rgbd_teleop".to_owned());
        Self::in_domain(name, &domain)
    }

    /// Creates the node `name` in `domain` (letters, digits and `_` only).
    pub fn in_domain(name: &str, domain: &str) -> Result<Self, TransportError> {
        let err = |source: Box<dyn std::error::Error + Send + Sync>| TransportError::NodeCreate {
            node: name.to_owned(),
            source,
        };
        // iceoryx2 warns on every start when no config file exists; we hand it a config of our
        // own (see `domain_config`).
        iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
        let config = domain_config(domain).map_err(|e| err(e.into()))?;
        let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}").into()))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(|e| err(Box::new(e)))?;
        let this = Self {
            node,
            name: name.to_owned(),
            domain: domain.to_owned(),
        };
        owner_only(domain);
        this.cleanup_dead_nodes();
        // iceoryx2 installs its SIGINT/SIGTERM handler at a node's first wait: until then a
        // SIGTERM kills the process outright, without the stage's clean-up (an arm's torque
        // turned off, a recording closed). Waiting once here installs it now.
        if let Err(NodeWaitFailure::TerminationRequest) = this.node.wait(std::time::Duration::ZERO) {
            TERMINATION_REQUESTED.store(true, Ordering::SeqCst);
        }
        Ok(this)
    }

    /// Removes the resources of nodes whose processes died; returns how many were cleaned.
    /// The event loop calls this on every tick.
    pub fn cleanup_dead_nodes(&self) -> usize {
        let state = self.node.try_cleanup_dead_nodes();
        let cleaned = state.cleanups as usize;
        if cleaned > 0 {
            tracing::info!(cleaned, "removed the resources of dead nodes");
        }
        cleaned
    }

    /// Sleeps for `duration` (a loop's pacing) and says whether to go on: `false` once SIGINT or
    /// SIGTERM has arrived.
    pub fn sleep(&self, duration: std::time::Duration) -> bool {
        match self.node.wait(duration) {
            Ok(()) => !termination_requested(),
            Err(NodeWaitFailure::TerminationRequest) => {
                TERMINATION_REQUESTED.store(true, Ordering::SeqCst);
                false
            }
            Err(_) => false,
        }
    }

    /// The underlying iceoryx2 node.
    pub fn raw(&self) -> &Node<Ipc> {
        &self.node
    }

    /// This node's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// This node's domain.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    pub(crate) fn service_name(&self, name: &str) -> Result<ServiceName, TransportError> {
        ServiceName::new(name).map_err(|e| TransportError::service_open(name, e))
    }

    /// Opens (or creates) the event service that wakes the subscribers of stream `stream`.
    pub(crate) fn event_service(
        &self,
        stream: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
        let name = format!("{stream}{}", super::services::EVENT_SUFFIX);
        let service_name = self.service_name(&name)?;
        open_retrying(
            &self.domain,
            || {
                self.node
                    .service_builder(&service_name)
                    .event()
                    .max_notifiers(super::services::MAX_NOTIFIERS)
                    .max_listeners(super::services::MAX_SUBSCRIBERS)
                    .open_or_create()
            },
            event_failure,
        )
        .map_err(|e| TransportError::service_open(&name, e))
    }
}

/// How long a service may stay half made before it counts as stuck: iceoryx2 finishes one in
/// milliseconds, and every other process gives up opening it after its 1 s creation timeout.
const STUCK_AFTER: std::time::Duration = std::time::Duration::from_secs(3);

/// Removes the services of `domain` whose creator died while creating them (killed between
/// writing a service's details and making them final): every later open fails with
/// `HangsInCreation`, forever, and a dead node's cleanup does not reach them. Only ones half
/// made for longer than [`STUCK_AFTER`] go, so that a service another live process is creating
/// at that moment is not taken from it. The supervisor calls this before it starts the stages;
/// every stage's open of a service calls it when the service stays half made. Returns how many
/// were removed.
pub fn remove_stuck_services(domain: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(config) = domain_config(domain) else {
        return 0;
    };
    let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let prefix = format!("{domain}_");
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        // `<domain>_<40 hex digits of the service's hash>.service`: the hash's length keeps
        // domain `a` off domain `a_b`'s services
        let of_domain = name.to_string_lossy().strip_prefix(&prefix).is_some_and(|rest| {
            rest.split_once('.')
                .is_some_and(|(hash, _)| hash.len() == 40 && hash.bytes().all(|b| b.is_ascii_hexdigit()))
        });
        if !of_domain {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        // iceoryx2 writes a service's details owner read-write and makes them read-only once
        // the service is complete
        let in_creation = meta.is_file() && meta.permissions().mode() & 0o777 == 0o600;
        let old = meta
            .modified()
            .ok()
            .and_then(|m| m.elapsed().ok())
            .is_some_and(|age| age > STUCK_AFTER);
        if in_creation && old && std::fs::remove_file(entry.path()).is_ok() {
            tracing::warn!(
                file = %entry.path().display(),
                "removed a service whose creator died while creating it"
            );
            removed += 1;
        }
    }
    removed
}
