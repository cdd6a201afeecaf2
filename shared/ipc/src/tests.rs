use super::*;
use msgs::{Header, Message, MotorCommand};

fn cfg(tag: &str) -> BusConfig {
    cfg_over(tag, Transport::Iceoryx2)
}

fn cfg_over(tag: &str, transport: Transport) -> BusConfig {
    BusConfig {
        prefix: format!(
            "chair-test-{tag}-{}-{}",
            transport.name(),
            std::process::id()
        ),
        lockstep: true,
        transport,
    }
}

const BOTH: [Transport; 2] = [Transport::Iceoryx2, Transport::UnixSocket];

#[test]
fn a_published_sample_wakes_the_subscriber() {
    BOTH.into_iter()
        .for_each(a_published_sample_wakes_the_subscriber_over);
}

fn a_published_sample_wakes_the_subscriber_over(t: Transport) {
    let c = cfg_over("wake", t);
    let a = Bus::open("pub", &c).unwrap();
    let b = Bus::open("sub", &c).unwrap();
    let sub = b.subscriber::<MotorCommand>(&topics::COMMAND).unwrap();
    let publ = a.publisher::<MotorCommand>(&topics::COMMAND).unwrap();
    assert_eq!(sub.try_recv().unwrap(), None);
    let cmd = MotorCommand {
        header: Header::new(MotorCommand::VERSION, 7, 70),
        tau_m_left_nm: 1.5,
        ..Default::default()
    };
    publ.send(cmd).unwrap();
    let got = sub.recv_timeout(Duration::from_secs(2)).unwrap().unwrap();
    assert_eq!(got, cmd, "{t:?}");
    // A burst arrives whole and in order.
    for k in 0..50 {
        publ.send(MotorCommand {
            header: Header::new(MotorCommand::VERSION, k, 0),
            ..cmd
        })
        .unwrap();
    }
    for k in 0..50 {
        let got = sub.recv_timeout(Duration::from_secs(2)).unwrap().unwrap();
        assert_eq!(got.header.tick, k, "{t:?}");
    }
    assert_eq!(sub.try_recv().unwrap(), None, "{t:?}");
}

#[test]
fn silence_is_noticed_by_the_timeout() {
    BOTH.into_iter()
        .for_each(silence_is_noticed_by_the_timeout_over);
}

fn silence_is_noticed_by_the_timeout_over(t: Transport) {
    let c = cfg_over("silence", t);
    let b = Bus::open("sub", &c).unwrap();
    let sub = b.subscriber::<MotorCommand>(&topics::COMMAND).unwrap();
    let t0 = Instant::now();
    assert_eq!(sub.recv_timeout(Duration::from_millis(50)).unwrap(), None);
    assert!(t0.elapsed() >= Duration::from_millis(50));
}

#[test]
fn a_second_command_publisher_is_refused_by_iceoryx2() {
    BOTH.into_iter()
        .for_each(a_second_command_publisher_is_refused_over);
}

fn a_second_command_publisher_is_refused_over(t: Transport) {
    let c = cfg_over("second", t);
    let a = Bus::open("controller-1", &c).unwrap();
    let b = Bus::open("controller-2", &c).unwrap();
    let _first = a.publisher::<MotorCommand>(&topics::COMMAND).unwrap();
    let err = b.publisher::<MotorCommand>(&topics::COMMAND).err().unwrap();
    assert!(
        matches!(err, BusError::PublisherRefused { max: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("command"));
}

#[test]
fn the_simulated_can_bus_carries_frames_both_ways() {
    BOTH.into_iter()
        .for_each(the_simulated_can_bus_carries_frames_both_ways_over);
}

fn the_simulated_can_bus_carries_frames_both_ways_over(t: Transport) {
    use can::Transport as _;
    let c = cfg_over("can", t);
    let io = Bus::open("io", &c).unwrap();
    let plant = Bus::open("plant", &c).unwrap();
    let mut gw = io.sim_can(CanSide::Gateway).unwrap();
    let mut dev = plant.sim_can(CanSide::Devices).unwrap();
    let f = msgs::CanFrame::new(0x80, &[1, 0, 0, 0]);
    gw.send(&f).unwrap();
    gw.flush().unwrap();
    assert_eq!(dev.recv_timeout(Duration::from_secs(2)).unwrap(), Some(f));
    assert!(dev.burst_ended(), "a lone flushed frame is a whole burst");
    // A burst of three: only its last frame ends it, and the mark never
    // reaches the frame's bytes.
    let burst = [0x181, 0x182, 0x191].map(|id| msgs::CanFrame::new(id, &[2, 0]));
    for g in &burst {
        dev.send(g).unwrap();
    }
    dev.flush().unwrap();
    for (i, g) in burst.iter().enumerate() {
        assert_eq!(gw.recv_timeout(Duration::from_secs(2)).unwrap(), Some(*g));
        assert_eq!(gw.burst_ended(), i == burst.len() - 1, "frame {i}");
    }
    assert_eq!(gw.recv_timeout(Duration::from_millis(10)).unwrap(), None);
}

#[test]
fn our_nodes_are_listed_alive() {
    let c = cfg("census");
    let _bus = Bus::open("census-probe", &c).unwrap();
    let n = census(false);
    assert!(n.alive.iter().any(|name| name == "census-probe"), "{n:?}");
}

#[test]
fn staleness_by_tick() {
    assert!(!is_stale(10, 12, 2));
    assert!(is_stale(10, 13, 2));
    assert!(
        !is_stale(15, 12, 2),
        "a sample from the future is not stale"
    );
}

/// io hears commands only from the controller's node: a command published by
/// any other node (while no controller holds the one publisher slot) is
/// dropped and counted.
#[test]
fn commands_from_an_unexpected_node_are_ignored() {
    BOTH.into_iter()
        .for_each(commands_from_an_unexpected_node_are_ignored_over);
}

fn commands_from_an_unexpected_node_are_ignored_over(t: Transport) {
    let c = cfg_over("origin", t);
    let expected = format!("{}/controller", c.prefix);
    let io = Bus::open("io", &c).unwrap();
    let commands = io
        .subscriber::<MotorCommand>(&topics::COMMAND)
        .unwrap()
        .only_from_node(&expected);
    let cmd = |tick| MotorCommand {
        header: Header::new(MotorCommand::VERSION, tick, 0),
        tau_m_left_nm: 30.0,
        ..Default::default()
    };
    {
        let rogue = Bus::open(&format!("{}/rogue", c.prefix), &c).unwrap();
        let p = rogue.publisher::<MotorCommand>(&topics::COMMAND).unwrap();
        p.send(cmd(1)).unwrap();
        assert_eq!(commands.try_recv().unwrap(), None);
        assert_eq!(commands.rejected(), 1);
    }
    let controller = Bus::open(&expected, &c).unwrap();
    let p = controller
        .publisher::<MotorCommand>(&topics::COMMAND)
        .unwrap();
    p.send(cmd(2)).unwrap();
    assert_eq!(commands.try_recv().unwrap(), Some(cmd(2)));
    assert_eq!(commands.rejected(), 1);
}

/// A service's wait, both ways (`ipc.wait`), over both transports: woken by
/// a sample (announced or polled), or back at its deadline without one.
#[test]
fn a_wait_wakes_on_a_sample_and_returns_at_its_deadline_without_one() {
    let time_triggered = WaitStrategy::TimeTriggered {
        lead: Duration::from_micros(50),
        window: Duration::from_micros(500),
    };
    for t in BOTH {
        for strategy in [WaitStrategy::Event, time_triggered] {
            let c = cfg_over("wait", t);
            let b = Bus::open("sub", &c).unwrap();
            let sub = b.subscriber::<MotorCommand>(&topics::COMMAND).unwrap();
            let waiter = Waiter::new(strategy, Some(1_000_000));
            let label = format!("{t:?} {}", strategy.name());
            // Sent by another thread (its own node) while the subscriber waits.
            let (done, finished) = std::sync::mpsc::channel::<()>();
            let sender = {
                let c = c.clone();
                std::thread::spawn(move || {
                    let a = Bus::open("pub", &c).unwrap();
                    let publ = a.publisher::<MotorCommand>(&topics::COMMAND).unwrap();
                    std::thread::sleep(Duration::from_millis(20));
                    publ.send(MotorCommand::default()).unwrap();
                    let _ = finished.recv_timeout(Duration::from_secs(5));
                })
            };
            let deadline = monotonic_ns() + 2_000_000_000;
            assert!(sub.wait_until(&waiter, None, deadline).unwrap(), "{label}");
            assert!(monotonic_ns() < deadline, "{label}: woke by the sample");
            assert!(sub.try_recv().unwrap().is_some(), "{label}");
            done.send(()).unwrap();
            sender.join().unwrap();
            assert!(sub.try_recv().unwrap().is_none(), "{label}");
            // Nothing comes: back at the deadline, not before.
            let t0 = Instant::now();
            let deadline = monotonic_ns() + 30_000_000;
            assert!(
                !sub.wait_until(&waiter, None, deadline).unwrap(),
                "{label}: silence"
            );
            assert!(t0.elapsed() >= Duration::from_millis(29), "{label}");
        }
    }
}

/// Real time over Unix sockets: a subscriber that does not read fills its
/// socket; the publisher then drops samples for it (never blocks) and the
/// stream stays framed: what arrives is whole samples, in order.
#[test]
fn a_full_unix_subscriber_loses_samples_but_never_a_frame() {
    let c = BusConfig {
        lockstep: false,
        ..cfg_over("full", Transport::UnixSocket)
    };
    let a = Bus::open("pub", &c).unwrap();
    let b = Bus::open("sub", &c).unwrap();
    let sub = b.subscriber::<MotorCommand>(&topics::COMMAND).unwrap();
    let publ = a.publisher::<MotorCommand>(&topics::COMMAND).unwrap();
    let n = 20_000u64;
    let t0 = Instant::now();
    for k in 0..n {
        publ.send(MotorCommand {
            header: Header::new(MotorCommand::VERSION, k, 0),
            tau_m_left_nm: k as f64,
            ..Default::default()
        })
        .unwrap();
    }
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "the publisher blocked"
    );
    let mut last = None;
    let mut got = 0u64;
    while let Some(m) = sub.try_recv().unwrap() {
        assert_eq!(m.tau_m_left_nm, m.header.tick as f64, "a torn sample");
        assert!(last.is_none_or(|l| m.header.tick > l), "out of order");
        last = Some(m.header.tick);
        got += 1;
    }
    assert!(
        got > 0 && got < n,
        "{got} of {n}: the socket buffer should have filled"
    );
}

/// Only `iox2_` files left write-only beyond the age go; a live service's
/// segments (read-write) and young ones stay.
#[test]
fn abandoned_write_only_segments_are_removed_and_nothing_else() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let make = |name: &str, mode: u32| {
        let p = dir.path().join(name);
        std::fs::write(&p, b"").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        p
    };
    let abandoned = make("iox2_abc.connection", 0o200);
    let live = make("iox2_def.connection", 0o600);
    let other = make("not_ours", 0o200);
    assert_eq!(
        remove_abandoned_segments(dir.path(), Duration::from_secs(3600)),
        0
    );
    assert!(abandoned.exists(), "a young one may still be in the making");
    assert_eq!(remove_abandoned_segments(dir.path(), Duration::ZERO), 1);
    assert!(!abandoned.exists() && live.exists() && other.exists());
}
