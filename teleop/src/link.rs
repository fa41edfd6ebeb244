//! Two machines, one pipeline: the operator station (camera, pose, correspondence, console)
//! and the robot computer (arm-bridge and its cameras) each run their own iceoryx2 domain, and
//! our tunnel (`link-tunnel`, on iceoryx2's link library and its Zenoh carrier) mirrors the
//! streams that cross between them: commands to the robot, arm state and the robot cameras'
//! frames back. Everything about the tunnel (where its program is, its Zenoh configuration,
//! which streams it carries and what wakes it) is in this module: upstream calls the link
//! library a prototype, so it stays behind this one seam.
//!
//! Zenoh runs in peer mode with multicast scouting and gossip off: the machines find each
//! other only through the endpoints given (`link.peer`, `link.listen`).
//!
//! Beyond loopback the link runs over TLS with mutual authentication: `teleop link keys`
//! makes a lab CA and a certificate per machine, `link.keys` names the folder, and each side's
//! Zenoh refuses a peer without a certificate of that CA (a peer is the lab CA's, not a DNS
//! name's: machines in a lab are mostly reached by address). Plain TCP beyond loopback only
//! with `link.insecure`. What crosses is only what the robot side expects (the `--allow`
//! patterns: commands one way, arm state and robot frames the other).

use crate::config::{LinkConfig, Role};
use shared_types::Stage;
use std::path::{Path, PathBuf};
use transport::services;

/// Overrides where the tunnel program is (default: `link-tunnel` next to `teleop`).
pub const TUNNEL_ENV: &str = "RGBD_TELEOP_TUNNEL";

/// The tunnel's program name (the workspace's `link-tunnel` crate).
pub const TUNNEL_PROGRAM: &str = transport::LINK_TUNNEL_PROGRAM;

/// The port a robot computer's tunnel listens on unless `link.listen` says otherwise.
pub const DEFAULT_PORT: u16 = 7447;

/// How often the tunnel looks for services that came or went on either machine, ms. Samples
/// never wait for it: each wakes the tunnel through its stream's event service (or, coming from
/// the other machine, through the carrier).
const DISCOVER_MS: u64 = 500;

/// The stages that run on this machine for `role`.
pub fn local_stages(role: Role) -> &'static [Stage] {
    match role {
        Role::All => &Stage::ALL,
        Role::Operator => &[Stage::Camera, Stage::Pose, Stage::Correspondence],
        Role::Robot => &[Stage::Arm],
    }
}

/// The streams that cross between the machines: commands to the robot, arm state (and the
/// robot cameras' frames) back.
fn crossing_streams(link: &LinkConfig) -> Vec<&'static str> {
    let mut streams = vec![services::COMMANDS, services::ARM_STATE];
    if link.robot_cameras {
        streams.extend([services::ROBOT_WRIST_FRAMES, services::ROBOT_TRIPOD_FRAMES]);
    }
    streams
}

/// The streams the tunnel carries (iceoryx2 service patterns; each stream's event service
/// `<stream>/notify` is matched with it).
pub fn bridged_streams(link: &LinkConfig) -> Vec<String> {
    crossing_streams(link)
        .into_iter()
        .map(|s| format!("{s}*"))
        .collect()
}

/// The event services whose notifications wake the tunnel (so a sample crosses at once, not at
/// the next poll).
fn wake_events(link: &LinkConfig) -> Vec<String> {
    crossing_streams(link)
        .into_iter()
        .map(|s| format!("{s}{}", services::EVENT_SUFFIX))
        .collect()
}

/// A Zenoh endpoint (`tcp/HOST:PORT`) from `HOST:PORT` (or an endpoint already spelt
/// `tcp/HOST:PORT` or `tls/HOST:PORT`).
pub fn endpoint(address: &str) -> Result<String, String> {
    let (host, port) = host_port(address)?;
    Ok(format!("tcp/{host}:{port}"))
}

fn host_port(address: &str) -> Result<(&str, u16), String> {
    let a = address.trim();
    let hostport = a
        .strip_prefix("tcp/")
        .or_else(|| a.strip_prefix("tls/"))
        .unwrap_or(a);
    let (host, port) = hostport.rsplit_once(':').ok_or_else(|| {
        format!("`{address}` has no port: give HOST:PORT, e.g. 192.168.1.20:{DEFAULT_PORT}")
    })?;
    let host_ok = !host.is_empty()
        && host
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-.[]:".contains(&b));
    if !host_ok {
        return Err(format!("`{address}`: `{host}` is not a host name or IP address"));
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok((host, p)),
        _ => Err(format!("`{address}`: `{port}` is not a port (1..65535)")),
    }
}

/// Whether `host` is this machine only (127.0.0.0/8, ::1, localhost).
fn is_loopback(host: &str) -> bool {
    let bare = host.trim_start_matches('[').trim_end_matches(']');
    bare.eq_ignore_ascii_case("localhost")
        || bare.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Where this machine's tunnel listens: `link.listen`, else every interface on
/// [`DEFAULT_PORT`] for the robot computer, else nowhere (the operator station connects).
pub fn listen_address(link: &LinkConfig) -> Option<String> {
    link.listen
        .clone()
        .or_else(|| (link.role == Role::Robot).then(|| format!("0.0.0.0:{DEFAULT_PORT}")))
}

/// A machine's files in the folder `teleop link keys` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct MachineKeys {
    /// The lab CA's certificate (both machines have it).
    pub ca: PathBuf,
    /// This machine's certificate.
    pub cert: PathBuf,
    /// Its key.
    pub key: PathBuf,
}

/// The CA's certificate in a keys folder.
pub const CA_CERT: &str = "ca.pem";
/// The CA's key in a keys folder (it signs more machines; it need not leave the machine that
/// made it).
pub const CA_KEY: &str = "ca.key";

/// This machine's keys, when `link.keys` is set: `<keys>/ca.pem`, `<keys>/<machine>.pem` and
/// `<keys>/<machine>.key` (machine: `link.machine`, else the role).
pub fn machine_keys(link: &LinkConfig) -> Result<Option<MachineKeys>, String> {
    let Some(dir) = &link.keys else { return Ok(None) };
    let machine = link.machine.clone().unwrap_or_else(|| match link.role {
        Role::Robot => "robot".into(),
        _ => "operator".into(),
    });
    let keys = MachineKeys {
        ca: dir.join(CA_CERT),
        cert: dir.join(format!("{machine}.pem")),
        key: dir.join(format!("{machine}.key")),
    };
    for f in [&keys.ca, &keys.cert, &keys.key] {
        if !f.is_file() {
            return Err(format!(
                "link.keys: {} is missing: make the keys with `teleop link keys --out {}` and copy ca.pem, {machine}.pem and {machine}.key to this machine",
                f.display(),
                dir.display()
            ));
        }
    }
    Ok(Some(keys))
}

/// The Zenoh configuration (JSON5): peer mode, explicit endpoints only; TLS with mutual
/// authentication when `link.keys` is set. A link beyond loopback without keys is refused
/// unless `link.insecure`.
pub fn zenoh_config(link: &LinkConfig) -> Result<String, String> {
    let keys = machine_keys(link)?;
    let scheme = if keys.is_some() { "tls" } else { "tcp" };
    let mut beyond = Vec::new();
    let mut endpoints = |addresses: Vec<String>| -> Result<Vec<String>, String> {
        addresses
            .iter()
            .map(|a| {
                let (host, port) = host_port(a)?;
                if !is_loopback(host) {
                    beyond.push(format!("{host}:{port}"));
                }
                Ok(format!("{scheme}/{host}:{port}"))
            })
            .collect()
    };
    let listen = endpoints(listen_address(link).into_iter().collect())?;
    let connect = endpoints(link.peer.iter().cloned().collect())?;
    if keys.is_none() && !link.insecure && !beyond.is_empty() {
        return Err(format!(
            "the link on {} would be plain TCP beyond this machine: anyone who reaches it could command the arm and read the frames. Make keys with `teleop link keys --out DIR`, give each machine ca.pem and its own certificate, and set link.keys = \"DIR\" (or link.insecure = true to accept an open link)",
            beyond.join(", ")
        ));
    }
    let mut value = serde_json::json!({
        "mode": "peer",
        "listen": { "endpoints": listen },
        "connect": { "endpoints": connect },
        "scouting": {
            "multicast": { "enabled": false },
            "gossip": { "enabled": false },
        },
    });
    if let Some(k) = keys {
        let path = |p: &Path| p.display().to_string();
        value["transport"] = serde_json::json!({
            "link": { "tls": {
                "root_ca_certificate": path(&k.ca),
                "listen_certificate": path(&k.cert),
                "listen_private_key": path(&k.key),
                "connect_certificate": path(&k.cert),
                "connect_private_key": path(&k.key),
                "enable_mtls": true,
                "verify_name_on_connect": false,
            }}
        });
    }
    serde_json::to_string_pretty(&value).map_err(|e| e.to_string())
}

/// Makes a lab CA and a certificate for each of `machines` in `out` (keys owner-only); refuses
/// to replace a CA that is there (machines already hold its certificates) unless `force`.
pub fn make_keys(out: &Path, machines: &[String], force: bool) -> anyhow::Result<Vec<PathBuf>> {
    use crate::certs::{write_private, Authority};
    anyhow::ensure!(!machines.is_empty(), "name at least one machine (--machine)");
    for m in machines {
        anyhow::ensure!(
            !m.is_empty()
                && m.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
                && m != "ca",
            "machine name `{m}`: letters, digits, - and _ only (and not `ca`)"
        );
    }
    anyhow::ensure!(
        force || !out.join(CA_KEY).exists(),
        "{} already holds a CA: machines may hold its certificates; pass --force to replace it (and give every machine new files)",
        out.display()
    );
    {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(out)?;
    }
    let ca = Authority::new("rgbd-teleop link CA")?;
    let mut written = vec![out.join(CA_CERT), out.join(CA_KEY)];
    std::fs::write(&written[0], &ca.pem.cert)?;
    write_private(&written[1], &ca.pem.key)?;
    for m in machines {
        let pem = ca.issue(m, std::slice::from_ref(m))?;
        let (c, k) = (out.join(format!("{m}.pem")), out.join(format!("{m}.key")));
        std::fs::write(&c, &pem.cert)?;
        write_private(&k, &pem.key)?;
        written.extend([c, k]);
    }
    Ok(written)
}

/// The tunnel program: `link.tunnel`, else `$RGBD_TELEOP_TUNNEL`, else `link-tunnel` next to
/// `teleop` (the workspace's build).
pub fn tunnel_program(link: &LinkConfig) -> Result<PathBuf, stage_runtime::paths::MissingInstall> {
    let path = link
        .tunnel
        .clone()
        .or_else(|| std::env::var_os(TUNNEL_ENV).map(PathBuf::from))
        .unwrap_or_else(|| match crate::stages::bin_dir() {
            Ok(dir) => dir.join(TUNNEL_PROGRAM),
            Err(_) => PathBuf::from(TUNNEL_PROGRAM),
        });
    stage_runtime::paths::require(path, "the link tunnel (link-tunnel, built with the workspace)")
}

/// A tunnel ready to start: its program, arguments and working folder (which holds the Zenoh
/// configuration it reads).
#[derive(Debug, Clone)]
pub struct TunnelLaunch {
    /// The program.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// Its working folder.
    pub dir: PathBuf,
}

/// Writes the tunnel's configuration for `domain` under `dir` and says how to start it.
pub fn prepare(link: &LinkConfig, domain: &str, dir: &Path) -> anyhow::Result<TunnelLaunch> {
    let program = tunnel_program(link)?;
    transport::domain_config(domain).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(dir)?;
    let zenoh = dir.join("zenoh.json5");
    std::fs::write(&zenoh, zenoh_config(link).map_err(anyhow::Error::msg)?)?;
    let mut args = vec![
        "--domain".to_owned(),
        domain.to_owned(),
        "--zenoh-config".to_owned(),
        zenoh.display().to_string(),
        "--discover-every-ms".to_owned(),
        DISCOVER_MS.to_string(),
    ];
    for s in bridged_streams(link) {
        args.extend(["--allow".to_owned(), s]);
    }
    for e in wake_events(link) {
        args.extend(["--wake".to_owned(), e]);
    }
    Ok(TunnelLaunch {
        program,
        args,
        dir: dir.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link(role: Role, peer: Option<&str>) -> LinkConfig {
        LinkConfig {
            role,
            peer: peer.map(str::to_owned),
            ..Default::default()
        }
    }

    #[test]
    fn the_tunnel_is_built_on_the_stages_iceoryx2() {
        let lock = include_str!("../../Cargo.lock");
        let version = |name: &str| {
            let at = lock
                .find(&format!("name = \"{name}\"\nversion = \""))
                .unwrap_or_else(|| panic!("{name} is in Cargo.lock"));
            lock[at..].lines().nth(1).unwrap().to_owned()
        };
        for link_crate in ["iceoryx2-link", "iceoryx2-integrations-zenoh-link-carrier"] {
            assert_eq!(
                version(link_crate),
                version("iceoryx2"),
                "the tunnel must speak the stages' iceoryx2"
            );
        }
    }

    #[test]
    fn endpoints_are_tcp_with_a_port() {
        assert_eq!(endpoint("10.0.0.2:7447").unwrap(), "tcp/10.0.0.2:7447");
        assert_eq!(endpoint("tcp/robot.local:9000").unwrap(), "tcp/robot.local:9000");
        assert_eq!(endpoint("[::1]:7447").unwrap(), "tcp/[::1]:7447");
        for bad in ["10.0.0.2", "10.0.0.2:0", "10.0.0.2:http", ":7447", "a b:1"] {
            assert!(endpoint(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_robot_listens_and_the_operator_connects_without_scouting() {
        let mut open = link(Role::Robot, None);
        open.insecure = true;
        let robot: serde_json::Value = serde_json::from_str(&zenoh_config(&open).unwrap()).unwrap();
        assert_eq!(robot["listen"]["endpoints"][0], "tcp/0.0.0.0:7447");
        assert_eq!(robot["connect"]["endpoints"].as_array().unwrap().len(), 0);
        assert_eq!(robot["scouting"]["multicast"]["enabled"], false);
        let op: serde_json::Value =
            serde_json::from_str(&zenoh_config(&link(Role::Operator, Some("127.0.0.1:7447"))).unwrap())
                .unwrap();
        assert_eq!(op["connect"]["endpoints"][0], "tcp/127.0.0.1:7447");
        assert_eq!(op["listen"]["endpoints"].as_array().unwrap().len(), 0);
        assert!(op.get("transport").is_none(), "loopback: plain TCP");
    }

    #[test]
    fn beyond_loopback_the_link_needs_keys_or_insecure() {
        for l in [
            link(Role::Robot, None),
            link(Role::Operator, Some("10.0.0.2:7447")),
        ] {
            let e = zenoh_config(&l).unwrap_err();
            assert!(
                e.contains("teleop link keys") && e.contains("link.insecure"),
                "{e}"
            );
        }
        let e = zenoh_config(&LinkConfig {
            keys: Some("/nonexistent/keys".into()),
            ..link(Role::Robot, None)
        })
        .unwrap_err();
        assert!(e.contains("/nonexistent/keys/ca.pem is missing"), "{e}");
    }

    #[test]
    fn with_keys_both_ends_speak_mutual_tls_with_their_own_certificate() {
        let dir = std::env::temp_dir().join(format!("teleop-link-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let machines = ["operator".to_owned(), "robot".to_owned()];
        make_keys(&dir, &machines, false).unwrap();
        let again = make_keys(&dir, &machines, false).unwrap_err().to_string();
        assert!(again.contains("--force"), "{again}");
        use std::os::unix::fs::PermissionsExt;
        for f in ["ca.key", "robot.key", "operator.key"] {
            let mode = std::fs::metadata(dir.join(f)).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{f}");
        }
        let robot = LinkConfig {
            keys: Some(dir.clone()),
            ..link(Role::Robot, None)
        };
        let v: serde_json::Value = serde_json::from_str(&zenoh_config(&robot).unwrap()).unwrap();
        assert_eq!(v["listen"]["endpoints"][0], "tls/0.0.0.0:7447");
        let tls = &v["transport"]["link"]["tls"];
        assert_eq!(tls["enable_mtls"], true);
        assert!(tls["listen_certificate"]
            .as_str()
            .unwrap()
            .ends_with("/robot.pem"));
        assert!(tls["connect_private_key"]
            .as_str()
            .unwrap()
            .ends_with("/robot.key"));
        assert!(tls["root_ca_certificate"].as_str().unwrap().ends_with("/ca.pem"));
        let op = LinkConfig {
            keys: Some(dir.clone()),
            ..link(Role::Operator, Some("tcp/10.0.0.2:7447"))
        };
        let v: serde_json::Value = serde_json::from_str(&zenoh_config(&op).unwrap()).unwrap();
        assert_eq!(v["connect"]["endpoints"][0], "tls/10.0.0.2:7447");
        assert!(v["transport"]["link"]["tls"]["listen_certificate"]
            .as_str()
            .unwrap()
            .ends_with("/operator.pem"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn each_stage_runs_on_exactly_one_machine() {
        let mut all: Vec<Stage> = [Role::Operator, Role::Robot]
            .iter()
            .flat_map(|r| local_stages(*r).iter().copied())
            .collect();
        all.sort();
        assert_eq!(all, Stage::ALL);
    }

    #[test]
    fn the_tunnel_carries_what_crosses_and_not_the_operator_camera() {
        let mut l = link(Role::Operator, Some("h:1"));
        l.robot_cameras = false;
        let s = bridged_streams(&l);
        assert!(s.iter().any(|p| p.starts_with(services::COMMANDS)));
        assert!(s.iter().any(|p| p.starts_with(services::ARM_STATE)));
        assert!(!s.iter().any(|p| p.starts_with("rgbd-teleop/robot")));
        assert!(!s
            .iter()
            .any(|p| p.starts_with(services::FRAMES) || p.starts_with(services::HANDS)));
    }

    #[test]
    fn the_tunnel_is_told_its_domain_its_zenoh_config_and_what_wakes_it() {
        let dir = std::env::temp_dir().join(format!("teleop-link-test-{}", std::process::id()));
        let mut l = link(Role::Robot, None);
        l.insecure = true;
        l.tunnel = Some(std::env::current_exe().unwrap());
        let launch = prepare(&l, "dom_a", &dir).unwrap();
        let after = |flag: &str| -> Vec<&str> {
            launch
                .args
                .windows(2)
                .filter(|w| w[0] == flag)
                .map(|w| w[1].as_str())
                .collect()
        };
        assert_eq!(after("--domain"), ["dom_a"]);
        let zenoh = after("--zenoh-config");
        let written: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(zenoh[0]).unwrap()).unwrap();
        assert_eq!(written["mode"], "peer");
        assert_eq!(after("--allow").len(), bridged_streams(&l).len());
        let wakes = after("--wake");
        assert!(!wakes.is_empty() && wakes.iter().all(|w| w.ends_with("/notify")));
        assert!(prepare(&l, "bad domain", &dir).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
