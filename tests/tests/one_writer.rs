//! One writer per stream: a second camera, or a second correspondence, started on a domain
//! whose stream already has a live writer is refused at start with the pid that holds it; the
//! first goes on, and once it is gone the stream can be taken.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::binary;

/// `bin ARGS` on `domain`, its output to files in a scratch folder.
fn start(bin: &str, args: &[&str], domain: &str) -> Child {
    Command::new(binary(bin))
        .args(args)
        .env("RGBD_TELEOP_DOMAIN", domain)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Runs `bin ARGS` to its end (at most 20 s): its exit code and standard error.
fn refused(bin: &str, args: &[&str], domain: &str) -> (Option<i32>, String) {
    let child = start(bin, args, domain);
    let started = Instant::now();
    let out = child.wait_with_output().unwrap();
    assert!(started.elapsed() < Duration::from_secs(20));
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Waits until `child` has run `secs` seconds (it must still run).
fn running_after(child: &mut Child, secs: u64) {
    std::thread::sleep(Duration::from_secs(secs));
    assert!(child.try_wait().unwrap().is_none(), "the first writer died");
}

fn stop(mut child: Child) {
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn a_second_camera_on_a_domain_is_refused_naming_the_first_and_the_first_goes_on() {
    let domain = "test_one_camera";
    let mut first = start("camera-node", &["--loop"], domain);
    running_after(&mut first, 3);
    let (code, err) = refused("camera-node", &["--loop"], domain);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "already has a writer: process {} (camera-node)",
            first.id()
        )),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    running_after(&mut first, 1);
    stop(first);
    // the holder gone, a camera starts again
    let mut again = start("camera-node", &["--loop"], domain);
    running_after(&mut again, 3);
    stop(again);
}

#[test]
fn a_second_correspondence_is_refused_so_no_stray_writer_commands_the_arm() {
    let domain = "test_one_correspondence";
    let mut first = start("correspondence-node", &["run"], domain);
    running_after(&mut first, 2);
    let (code, err) = refused("correspondence-node", &["run"], domain);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "rgbd-teleop/correspondence/commands` already has a writer: process {} (correspondence-node)",
            first.id()
        )),
        "{err}"
    );
    stop(first);
}

/// The files of `domain` (named for it) under `dir`, recursively: (path, mode).
fn domain_files(dir: &std::path::Path, domain: &str, out: &mut Vec<(String, u32)>) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
            continue;
        };
        if meta.is_dir() {
            domain_files(&e.path(), domain, out);
        } else if e.file_name().to_string_lossy().starts_with(&format!("{domain}_")) {
            out.push((e.path().display().to_string(), meta.permissions().mode() & 0o777));
        }
    }
}

#[test]
fn the_domain_is_its_owners_alone_and_another_user_cannot_open_the_command_stream() {
    let domain = "test_owner_only";
    // the correspondence writes the command stream
    let mut first = start("correspondence-node", &["run"], domain);
    running_after(&mut first, 3);
    let mut files = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        domain_files(std::path::Path::new(dir), domain, &mut files);
    }
    assert!(
        files.iter().any(|(p, _)| p.ends_with(".global_mgmt")),
        "the domain's node counter: {files:?}"
    );
    assert!(files.len() > 5, "{files:?}");
    for (path, mode) in &files {
        assert_eq!(mode & 0o077, 0, "{path} is {mode:o}: open to others");
    }
    // Another user (nobody), running the same program on the same domain, cannot even open it.
    if rustix::process::geteuid().is_root() && std::path::Path::new("/usr/bin/setpriv").exists() {
        let dir = std::env::temp_dir().join("teleop_other_user");
        std::fs::create_dir_all(&dir).unwrap();
        let copy = dir.join("correspondence-node");
        std::fs::copy(binary("correspondence-node"), &copy).unwrap();
        use std::os::unix::fs::PermissionsExt;
        for p in [&dir, &copy] {
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let started = Instant::now();
        let out = Command::new("/usr/bin/setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(&copy)
            .arg("run")
            .env("RGBD_TELEOP_DOMAIN", domain)
            .env("RUST_LOG", "warn")
            .env("HOME", &dir)
            .env("RGBD_TELEOP_HOME", &dir)
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(started.elapsed() < Duration::from_secs(20));
        assert!(!out.status.success(), "nobody opened the domain: {err}");
        assert!(
            !err.contains("already has a writer"),
            "it got as far as the stream: {err}"
        );
        // the node counter is owner-only: the node is refused before any stream
        assert!(err.contains("could not create the iceoryx2 node"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        eprintln!("as nobody: {}", err.trim());
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        eprintln!("not root: the other-user half of this test needs root (setpriv)");
    }
    running_after(&mut first, 1);
    stop(first);
}
