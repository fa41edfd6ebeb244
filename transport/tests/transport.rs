//! The transport in one process: latest-wins delivery, rejection of malformed messages, and the
//! event loop's wake-ups.

use iceoryx2::prelude::*;
use shared_types::frame::{FrameError, FrameFormat, FrameHeader, Intrinsics, FLAG_HAS_DEPTH};
use shared_types::hands::HandPoses;
use shared_types::{FrameId, MessageHeader, MESSAGE_VERSION};
use std::ops::ControlFlow;
use std::time::Duration;
use transport::{
    run_event_loop, services, FramePublisher, FrameSubscriber, LoopExit, StreamPublisher, StreamSubscriber,
    TeleopNode, TransportError, Wake,
};

fn node(test: &str) -> TeleopNode {
    TeleopNode::in_domain(test, &format!("test_{test}")).expect("node")
}

fn poses(seq: u64) -> HandPoses {
    HandPoses {
        header: MessageHeader::new(
            FrameId {
                epoch: 1,
                sequence: seq,
            },
            seq * 10,
            Default::default(),
        ),
        ..Default::default()
    }
}

#[test]
fn a_slow_subscriber_gets_only_the_newest_message() {
    let node = node("latest");
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let subscriber = StreamSubscriber::<HandPoses>::new(&node).unwrap();
    for seq in 1..=5 {
        publisher.publish(&poses(seq)).unwrap();
    }
    let got = subscriber
        .wait_latest(Duration::from_millis(200))
        .unwrap()
        .unwrap();
    assert_eq!(got.header.frame_sequence, 5);
    assert_eq!(subscriber.latest().unwrap(), None, "no backlog is left behind");
}

#[test]
fn waiting_with_nothing_published_times_out_empty() {
    let node = node("timeout");
    let subscriber = StreamSubscriber::<HandPoses>::new(&node).unwrap();
    let start = std::time::Instant::now();
    assert_eq!(subscriber.wait_latest(Duration::from_millis(50)).unwrap(), None);
    assert!(start.elapsed() >= Duration::from_millis(45));
}

#[test]
fn a_message_with_an_unknown_version_is_rejected_with_a_clear_error() {
    let node = node("version");
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let subscriber = StreamSubscriber::<HandPoses>::new(&node).unwrap();
    let mut msg = poses(1);
    msg.header.version = MESSAGE_VERSION + 98;
    publisher.publish(&msg).unwrap();
    let err = subscriber.next().unwrap_err();
    assert!(
        err.is_rejection(),
        "a bad message is a rejection, not a broken transport: {err:?}"
    );
    assert!(matches!(err, TransportError::Rejected { .. }));
    assert_eq!(subscriber.rejected(), 1);
    let chain = format!("{:#}", anyhow_like(&err));
    assert!(
        chain.contains(&format!("message version {}", MESSAGE_VERSION + 98)),
        "{chain}"
    );
    assert!(chain.contains("rebuild every node"), "{chain}");
}

#[test]
fn the_latest_valid_message_is_delivered_past_a_rejected_one_and_the_rejection_is_counted() {
    let node = node("skiprejected");
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let subscriber = StreamSubscriber::<HandPoses>::with_buffer(&node, 4).unwrap();
    let mut bad = poses(2);
    bad.left.depth_source = 77;
    publisher.publish(&poses(1)).unwrap();
    publisher.publish(&bad).unwrap();
    publisher.publish(&poses(3)).unwrap();
    let got = subscriber.latest().unwrap().expect("the valid newest message");
    assert_eq!(got.header.frame_sequence, 3);
    assert_eq!(subscriber.rejected(), 1);
    let why = subscriber.last_rejection().unwrap().to_string();
    assert!(why.contains("depth_source") && why.contains("77"), "{why}");
}

/// The error and its sources, as `anyhow`'s `{:#}` prints them.
fn anyhow_like(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

#[test]
fn a_frame_written_in_place_arrives_intact() {
    let node = node("frame");
    let subscriber = FrameSubscriber::new(&node).unwrap();
    let mut publisher = FramePublisher::new(&node, FrameFormat::rgbd(640, 480)).unwrap();
    let k = Intrinsics::d435_like(640, 480);
    let seq = publisher
        .publish(42, k, 0.001, |color, depth| {
            color
                .iter_mut()
                .enumerate()
                .for_each(|(i, b)| *b = (i % 251) as u8);
            depth
                .unwrap()
                .iter_mut()
                .enumerate()
                .for_each(|(i, d)| *d = (i % 4000) as u16);
        })
        .unwrap();
    let sample = subscriber
        .wait_latest(Duration::from_millis(200))
        .unwrap()
        .unwrap();
    let view = sample.view().unwrap();
    assert_eq!((view.header.sequence, view.header.capture_time_ns), (seq, 42));
    assert_eq!(view.header.intrinsics, k);
    assert!(view.color.iter().enumerate().all(|(i, b)| *b == (i % 251) as u8));
    assert!(view
        .depth
        .unwrap()
        .iter()
        .enumerate()
        .all(|(i, d)| *d == (i % 4000) as u16));
    assert_eq!(view.depth_m(10, 0), Some(0.010));
}

#[test]
fn a_frame_of_the_wrong_size_is_rejected_not_read() {
    let node = node("badframe");
    let subscriber = FrameSubscriber::new(&node).unwrap();
    // A foreign publisher that announces 640x480 RGB-D but sends only the colour image.
    let service = node
        .raw()
        .service_builder(&ServiceName::new(services::FRAMES).unwrap())
        .publish_subscribe::<[u64]>()
        .user_header::<FrameHeader>()
        .max_publishers(services::MAX_PUBLISHERS)
        .max_subscribers(services::MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(services::MAX_FRAME_BUFFER)
        .subscriber_max_borrowed_samples(services::MAX_BORROWED_FRAMES)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .unwrap();
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(640 * 480 * 3 / 8)
        .create()
        .unwrap();
    let mut sample = publisher.loan_slice(640 * 480 * 3 / 8).unwrap();
    *sample.user_header_mut() = FrameHeader {
        version: MESSAGE_VERSION,
        sequence: 1,
        width: 640,
        height: 480,
        intrinsics: Intrinsics::d435_like(640, 480),
        depth_scale_m: 0.001,
        flags: FLAG_HAS_DEPTH,
        ..Default::default()
    };
    sample.send().unwrap();
    let frame = subscriber.latest().unwrap().expect("the frame is delivered");
    let err = frame.view().unwrap_err();
    assert!(
        matches!(
            err,
            FrameError::WrongPayloadSize {
                expected: 1_536_000,
                found: 921_600,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn the_event_loop_wakes_on_data_and_on_ticks() {
    let node = node("loop");
    let publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
    let subscriber = StreamSubscriber::<HandPoses>::new(&node).unwrap();
    publisher.publish(&poses(7)).unwrap();
    let (mut data, mut ticks) = (Vec::new(), 0);
    let exit = run_event_loop::<TransportError, _>(
        &node,
        &[subscriber.listener()],
        Duration::from_millis(20),
        |wake| {
            match wake {
                Wake::Stream(0) => data.extend(subscriber.latest()?.map(|m| m.header.frame_sequence)),
                Wake::Stream(_) => unreachable!("one listener"),
                Wake::Tick => ticks += 1,
            }
            Ok(if ticks >= 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            })
        },
    )
    .unwrap();
    assert_eq!(exit, LoopExit::Stopped);
    assert_eq!(data, vec![7]);
    assert_eq!(ticks, 3);
}

#[test]
fn a_service_whose_creator_died_while_creating_it_is_removed_and_made_anew() {
    use std::os::unix::fs::PermissionsExt;
    let domain = "test_stuck_service";
    let service_dir = |d: &str| {
        std::path::PathBuf::from(
            transport::domain_config(d)
                .unwrap()
                .global
                .service_dir()
                .to_string(),
        )
    };
    let ours = || -> Vec<std::path::PathBuf> {
        std::fs::read_dir(service_dir(domain))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(&format!("{domain}_"))
            })
            .collect()
    };
    // the service's details as iceoryx2 wrote them, then left half made: iceoryx2 writes them
    // owner read-write and makes them read-only at the end, so a creator killed in between
    // leaves this
    // (the stream's data and its wake-up event)
    let made: Vec<_> = {
        let node = TeleopNode::in_domain("creator", domain).unwrap();
        let _publisher = StreamPublisher::<HandPoses>::new(&node).unwrap();
        ours()
            .into_iter()
            .map(|p| {
                let d = std::fs::read(&p).unwrap();
                (p, d)
            })
            .collect()
    };
    assert!(!made.is_empty());
    let half_make = || {
        for (path, details) in &made {
            assert!(!path.exists(), "the service outlived its only node");
            std::fs::write(path, details).unwrap();
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
    };
    let read_only =
        |path: &std::path::Path| std::fs::metadata(path).unwrap().permissions().mode() & 0o777 == 0o400;
    half_make();
    // just written: another process may be creating them right now
    assert_eq!(transport::remove_stuck_services(domain), 0);
    let an_hour_ago = std::time::SystemTime::now() - Duration::from_secs(3600);
    for (path, _) in &made {
        std::fs::File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(an_hour_ago)
            .unwrap();
    }
    // another domain's are not touched, not even one whose name begins like it
    assert_eq!(transport::remove_stuck_services("test_stuck"), 0);
    assert!(made.iter().all(|(p, _)| p.exists()));
    // the supervisor's sweep before it starts the stages
    assert_eq!(transport::remove_stuck_services(domain), made.len());
    assert!(ours().is_empty());
    // a stage started on its own (restarted by hand) meets one just left half made: it waits
    // until the service counts as stuck, then makes it anew
    half_make();
    let node = TeleopNode::in_domain("successor", domain).unwrap();
    let subscriber =
        StreamSubscriber::<HandPoses>::new(&node).expect("the stream once the half-made one is stuck");
    for (path, _) in &made {
        assert!(read_only(path), "{} was not made anew", path.display());
    }
    drop(subscriber);
}
