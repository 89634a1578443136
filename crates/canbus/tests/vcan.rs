//! SocketCAN through a real kernel: these need a `vcan` interface and run in the vcan guest.
//!
//! ```text
//! ip link add dev vcan0 type vcan && ip link set vcan0 up      # as root, in the guest
//! HILGATE_VCAN_IFACE=vcan0 ./canbus-vcan-test-binary --ignored --test-threads=1
//! ```
//!
//! `HILGATE_VCAN_IFACE` names the interface (default `vcan0`). The link tests take it down and
//! up with `ip link`, and create and delete a scratch interface `hgscratch0`, so they need root;
//! every test here holds one lock, so they never overlap even with several test threads.
//! Timing is asserted only loosely (the guest runs under TCG emulation).

use std::process::Command;
use std::sync::{Mutex, MutexGuard};

use canbus::{
    Bus, BusError, BusEventKind, Filter, MonotonicClock, ReopenPolicy, SocketCanBus,
    SocketCanConfig, TokioCanBus,
};
use canopen::{CanId, Duration, Frame, NodeId};

const WAIT: Option<Duration> = Some(Duration::from_secs(2));

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn iface() -> String {
    std::env::var("HILGATE_VCAN_IFACE").unwrap_or_else(|_| "vcan0".to_owned())
}

fn ip(args: &[&str]) {
    let status = Command::new("ip").args(args).status().expect("run ip(8)");
    assert!(status.success(), "ip {} failed: {status}", args.join(" "));
}

/// `ip` whose failure does not matter (cleanup of what may not exist).
fn quiet_ip(args: &[&str]) {
    let _ = Command::new("ip")
        .args(args)
        .stderr(std::process::Stdio::null())
        .status();
}

fn f(id: u16, data: &[u8]) -> Frame {
    Frame::new(CanId::std(id), data).unwrap()
}

fn fast_reopen() -> ReopenPolicy {
    ReopenPolicy {
        auto: true,
        initial_backoff: Duration::from_millis(5),
        max_backoff: Duration::from_millis(50),
        max_attempts: None,
    }
}

fn open(cfg: SocketCanConfig) -> SocketCanBus {
    SocketCanBus::open(cfg).expect("open the vcan interface (is it up?)")
}

/// Receives until `n` frames or the wait runs out.
fn recv_n(bus: &mut SocketCanBus, n: usize) -> Vec<canbus::Received> {
    let mut out = vec![];
    while out.len() < n {
        match bus.recv(WAIT).unwrap() {
            Some(r) => out.push(r),
            None => break,
        }
    }
    out
}

/// Puts an interface back up however the test ends.
struct Up<'a>(&'a str);

impl Drop for Up<'_> {
    fn drop(&mut self) {
        quiet_ip(&["link", "set", self.0, "up"]);
    }
}

/// Deletes a scratch interface however the test ends.
struct Scratch(&'static str);

impl Drop for Scratch {
    fn drop(&mut self) {
        quiet_ip(&["link", "del", "dev", self.0]);
    }
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_frames_pass_between_two_sockets_in_order() {
    let _g = serial();
    let clock = MonotonicClock::new();
    let mut a = open(SocketCanConfig::new(&iface()).with_clock(clock));
    let mut b = open(SocketCanConfig::new(&iface()).with_clock(clock));
    let sent = [
        f(0x080, &[]),
        f(0x181, &[1, 2, 3, 4, 5, 6, 7, 8]),
        Frame::remote(CanId::std(0x701), 1),
        Frame::from_array(CanId::Extended(0x1234_5678), [0xAA]),
    ];
    for fr in &sent {
        a.send(fr).unwrap();
    }
    let got: Vec<Frame> = recv_n(&mut b, sent.len()).iter().map(|r| r.frame).collect();
    assert_eq!(got, sent);
    assert_eq!(
        a.recv(Some(Duration::from_millis(50))).unwrap(),
        None,
        "own frames not looped back"
    );
    assert_eq!(a.stats().tx, 4);
    assert_eq!(b.stats().rx, 4);
    assert_eq!(b.stats().drops, 0);
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_own_frames_only_when_asked() {
    let _g = serial();
    let mut a = open(SocketCanConfig::new(&iface()).with_recv_own(true));
    a.send(&f(0x123, &[9])).unwrap();
    assert_eq!(a.recv(WAIT).unwrap().map(|r| r.frame), Some(f(0x123, &[9])));
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_kernel_filters_block_foreign_ids() {
    let _g = serial();
    let mut master = open(SocketCanConfig::new(&iface()));
    let node5 = vec![Filter::canopen_node(NodeId::new(5).unwrap())];
    let mut drive5 = open(SocketCanConfig::new(&iface()).with_filters(node5));
    let mut deaf = open(SocketCanConfig::new(&iface()).with_filters(vec![]));
    for id in [0x181, 0x185, 0x123, 0x705, 0x606] {
        master.send(&f(id, &[id as u8])).unwrap();
    }
    master
        .send(&Frame::from_array(CanId::Extended(0x185), [0]))
        .unwrap();
    let got: Vec<CanId> = recv_n(&mut drive5, 3)
        .iter()
        .map(|r| r.frame.id())
        .collect();
    assert_eq!(got, [CanId::std(0x185), CanId::std(0x705)]);
    assert_eq!(
        drive5.stats().drops,
        0,
        "blocked in the kernel, not by the shell"
    );
    assert_eq!(deaf.recv(Some(Duration::from_millis(50))).unwrap(), None);
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_timestamps_are_monotonic_and_near_now() {
    let _g = serial();
    let clock = MonotonicClock::new();
    let mut a = open(SocketCanConfig::new(&iface()).with_clock(clock));
    let mut b = open(SocketCanConfig::new(&iface()).with_clock(clock));
    let mut last = canopen::Instant::ZERO;
    for i in 0..50u8 {
        let before = clock.now();
        a.send(&f(0x181, &[i])).unwrap();
        let r = b.recv(WAIT).unwrap().expect("frame within 2 s");
        let after = clock.now();
        assert_eq!(r.frame, f(0x181, &[i]));
        assert!(r.at >= last, "non-decreasing");
        assert!(r.at <= after, "not in the future: {:?} > {:?}", r.at, after);
        // The kernel stamped it between our send and our read, give or take clock mapping
        // noise; 100 ms is generous for an emulated guest.
        assert!(
            r.at + Duration::from_millis(100) >= before,
            "{:?} long before {:?}",
            r.at,
            before
        );
        last = r.at;
    }
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_interface_down_gives_enetdown_then_reopens() {
    let _g = serial();
    let name = iface();
    let mut a = open(SocketCanConfig::new(&name).with_reopen(fast_reopen()));
    let _restore = Up(&name);

    ip(&["link", "set", &name, "down"]);
    let err = a.send(&f(0x080, &[])).unwrap_err();
    assert!(matches!(err, BusError::NetDown { .. }), "{err}");
    assert!(!a.is_up());
    assert_eq!(a.poll_event().map(|e| e.kind), Some(BusEventKind::LinkDown));
    // Still down: attempts fail (sysfs says down) and report the same error.
    let err = a.recv(Some(Duration::from_millis(50))).unwrap_err();
    assert!(matches!(err, BusError::NetDown { .. }), "{err}");

    ip(&["link", "set", &name, "up"]);
    let start = std::time::Instant::now();
    while !a.is_up() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(5),
            "no reopen within 5 s"
        );
        match a.recv(Some(Duration::from_millis(20))) {
            Ok(_) | Err(BusError::NetDown { .. }) => {}
            Err(e) => panic!("{e}"),
        }
    }
    assert!(a.stats().reopens >= 1);
    assert!(std::iter::from_fn(|| a.poll_event()).any(|e| e.kind == BusEventKind::LinkUp));

    let mut b = open(SocketCanConfig::new(&name));
    b.send(&f(0x181, &[1])).unwrap();
    assert_eq!(a.recv(WAIT).unwrap().map(|r| r.frame), Some(f(0x181, &[1])));
    a.send(&f(0x201, &[2])).unwrap();
    assert_eq!(b.recv(WAIT).unwrap().map(|r| r.frame), Some(f(0x201, &[2])));
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_removed_interface_gives_enodev_then_reopens_when_it_returns() {
    let _g = serial();
    const NAME: &str = "hgscratch0";
    quiet_ip(&["link", "del", "dev", NAME]);
    ip(&["link", "add", "dev", NAME, "type", "vcan"]);
    let _cleanup = Scratch(NAME);
    ip(&["link", "set", NAME, "up"]);
    let mut a = open(SocketCanConfig::new(NAME).with_reopen(fast_reopen()));

    ip(&["link", "del", "dev", NAME]);
    let err = a.send(&f(0x080, &[])).unwrap_err();
    assert!(
        matches!(err, BusError::NoDevice { .. } | BusError::NetDown { .. }),
        "{err}"
    );
    // Reopen attempts now fail in if_nametoindex: ENODEV.
    std::thread::sleep(std::time::Duration::from_millis(20));
    let err = a.send(&f(0x080, &[])).unwrap_err();
    assert!(matches!(err, BusError::NoDevice { .. }), "{err}");

    ip(&["link", "add", "dev", NAME, "type", "vcan"]);
    ip(&["link", "set", NAME, "up"]);
    let start = std::time::Instant::now();
    while !a.is_up() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(5),
            "no reopen within 5 s"
        );
        let _ = a.recv(Some(Duration::from_millis(20)));
    }
    let mut b = open(SocketCanConfig::new(NAME));
    b.send(&f(0x181, &[7])).unwrap();
    assert_eq!(a.recv(WAIT).unwrap().map(|r| r.frame), Some(f(0x181, &[7])));
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_tokio_socket_sends_and_receives() {
    let _g = serial();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut a = TokioCanBus::open(SocketCanConfig::new(&iface())).unwrap();
        let filters = vec![Filter::id(CanId::std(0x581))];
        let mut b =
            TokioCanBus::open(SocketCanConfig::new(&iface()).with_filters(filters)).unwrap();
        a.send(&f(0x123, &[0])).await.unwrap();
        a.send(&f(0x581, &[0x4B, 0x41, 0x60])).await.unwrap();
        let r = tokio::time::timeout(std::time::Duration::from_secs(2), b.recv())
            .await
            .expect("frame within 2 s")
            .unwrap()
            .unwrap();
        assert_eq!(r.frame, f(0x581, &[0x4B, 0x41, 0x60]));
        assert!(r.at <= b.now());
        assert_eq!(a.stats().tx, 2);
        assert_eq!(b.stats().rx, 1);
    });
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_error_frames_become_bus_state_events() {
    use canbus::event::{CAN_ERR_BUSOFF, CAN_ERR_RESTARTED};
    use canbus::{BusState, ErrorFrame};
    use socketcan::{CanErrorFrame, CanFrame, Frame as _, Socket};
    let _g = serial();
    // A controller's error frames, forged by a raw socket: vcan delivers them like a driver's.
    let raw = socketcan::CanSocket::open(&iface()).unwrap();
    let mut watcher = open(SocketCanConfig::new(&iface()));
    let mut blind = open(SocketCanConfig::new(&iface()).with_error_mask(0));
    let busoff = CanErrorFrame::new_error(CAN_ERR_BUSOFF, &[]).unwrap();
    raw.write_frame(&CanFrame::Error(busoff)).unwrap();
    assert_eq!(
        watcher.recv(WAIT).unwrap(),
        None,
        "recv returns for the event"
    );
    let ev = watcher.poll_event().expect("bus-off event");
    assert_eq!(ev.kind, BusEventKind::State(BusState::BusOff));
    assert_eq!(
        ev.error_frame,
        Some(ErrorFrame::new(CAN_ERR_BUSOFF, [0; 8]))
    );
    assert_eq!(watcher.bus_state(), BusState::BusOff);
    let restarted = CanErrorFrame::new_error(CAN_ERR_RESTARTED, &[]).unwrap();
    raw.write_frame(&CanFrame::Error(restarted)).unwrap();
    assert_eq!(watcher.recv(WAIT).unwrap(), None);
    assert_eq!(
        watcher.poll_event().map(|e| e.kind),
        Some(BusEventKind::Restarted)
    );
    assert_eq!(watcher.bus_state(), BusState::ErrorActive);
    assert_eq!(watcher.stats().error_frames, 2);
    // Data frames still flow, and a socket with an empty error mask never saw the errors.
    raw.write_frame(&CanFrame::from_raw_id(0x181, &[1]).unwrap())
        .unwrap();
    assert_eq!(
        watcher.recv(WAIT).unwrap().map(|r| r.frame),
        Some(f(0x181, &[1]))
    );
    assert_eq!(
        blind.recv(WAIT).unwrap().map(|r| r.frame),
        Some(f(0x181, &[1]))
    );
    assert_eq!(blind.poll_event(), None);
    assert_eq!(blind.stats().error_frames, 0);
}

#[test]
#[ignore = "needs vcan0: run in the vcan guest (scripts/test-all)"]
fn vcan_tokio_recv_wakes_when_the_interface_goes_down() {
    let _g = serial();
    const NAME: &str = "hgscratch1";
    quiet_ip(&["link", "del", "dev", NAME]);
    ip(&["link", "add", "dev", NAME, "type", "vcan"]);
    let _cleanup = Scratch(NAME);
    ip(&["link", "set", NAME, "up"]);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let cfg = SocketCanConfig::new(NAME).with_reopen(fast_reopen());
        let mut a = TokioCanBus::open(cfg).unwrap();
        let down = tokio::task::spawn_blocking(|| {
            std::thread::sleep(std::time::Duration::from_millis(100));
            ip(&["link", "set", NAME, "down"]);
        });
        // Only EPOLLERR signals the pending ENETDOWN: recv must wake for it.
        let res = tokio::time::timeout(std::time::Duration::from_secs(3), a.recv())
            .await
            .expect("recv woke up for ENETDOWN");
        assert!(matches!(res, Err(BusError::NetDown { .. })), "{res:?}");
        down.await.unwrap();
        ip(&["link", "set", NAME, "up"]);
        let start = std::time::Instant::now();
        while !a.is_up() {
            assert!(
                start.elapsed() < std::time::Duration::from_secs(5),
                "no reopen"
            );
            let _ = tokio::time::timeout(std::time::Duration::from_millis(50), a.recv()).await;
        }
        assert!(a.stats().reopens >= 1);
    });
}

// These two need no CAN support: they check the errors a missing or non-CAN interface gives.

#[test]
fn lazy_open_waits_for_a_missing_interface() {
    let cfg = SocketCanConfig::new("hgmissing0").with_reopen(fast_reopen());
    let mut a = SocketCanBus::open_lazy(cfg).expect("lazy open tolerates a missing interface");
    assert!(!a.is_up());
    // The first attempt is due at once and fails in if_nametoindex: ENODEV.
    let err = a.send(&f(0x080, &[])).unwrap_err();
    assert!(matches!(err, BusError::NoDevice { .. }), "{err}");
    let err = a.recv(Some(Duration::from_millis(1))).unwrap_err();
    assert!(matches!(err, BusError::NoDevice { .. }), "{err}");
    assert_eq!(a.stats().reopens, 0);
    let strict = SocketCanBus::open(SocketCanConfig::new("hgmissing0"));
    assert!(
        matches!(strict, Err(BusError::NoDevice { .. })),
        "{strict:?}"
    );
}

#[test]
fn opening_a_non_can_interface_is_a_typed_error() {
    // Without kernel CAN support socket(AF_CAN) fails (EAFNOSUPPORT, an I/O error); with it,
    // binding a CAN socket to a non-CAN interface fails with ENODEV.
    match SocketCanBus::open(SocketCanConfig::new("lo")) {
        Err(BusError::Io { source, .. }) => assert!(source.raw_os_error().is_some(), "{source}"),
        Err(BusError::NoDevice { .. }) => {}
        other => panic!("{other:?}"),
    }
    let long = SocketCanBus::open(SocketCanConfig::new("a-name-over-15-bytes"));
    assert!(
        matches!(
            long,
            Err(BusError::Io {
                op: "interface name",
                ..
            })
        ),
        "{long:?}"
    );
}
