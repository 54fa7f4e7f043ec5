//! The ports over real iceoryx2 services, one graph name per test.

use super::*;
use crate::declare::{Declaration, Place};
use crate::payload::{ActionMsg, BodyKind, Flag, SensorFrame, WheelCommand};
use iceoryx2::prelude::ZeroCopySend;

/// A payload of another layout on the topic of `SensorFrame`: what a stale binary has.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("somnav::SensorFrame@0")]
#[repr(C)]
struct OldFrame {
    seq: u64,
}

impl Payload for OldFrame {
    const TOPIC: &'static str = "sensor_frame";
}

/// A body, a sensory map and a motor as their crates declare them (the topics they open).
const BODY: Declaration = Declaration {
    role: Role::BODY,
    body: Some(BodyKind::SIM),
    keys: Vec::new,
    live: &[],
    reads: || vec![WheelCommand::TOPIC],
    writes: || vec![SensorFrame::TOPIC],
    place: Place::Loop,
};
const MAP: Declaration = Declaration {
    role: Role::SENSORY_MAP,
    body: None,
    reads: || vec![SensorFrame::TOPIC],
    writes: Vec::new,
    ..BODY
};
const MOTOR: Declaration = Declaration {
    role: Role::MOTOR,
    body: None,
    reads: Vec::new,
    writes: || vec![WheelCommand::TOPIC],
    ..BODY
};

#[test]
fn a_port_opens_where_the_process_declares_it_or_the_table_lists_the_tool() {
    let graph = format!("unitmay{}", std::process::id());
    let body = Node::open(&graph, "sim", &BODY).unwrap();
    assert!(body.may(SensorFrame::TOPIC, false).is_ok());
    assert!(body.may(WheelCommand::TOPIC, true).is_ok());
    // Everyone writes the event log; nobody declared the body reads the actions.
    assert!(body.may(Event::TOPIC, false).is_ok());
    let e = body.may(ActionMsg::TOPIC, true).unwrap_err().0;
    assert!(
        e.contains("body role does not read topic 'action' in its crate's declaration"),
        "{e}"
    );
    assert!(body.reader::<ActionMsg>(1).is_err());
    // A tool by its role: the launcher reads the actions, a client may not write frames.
    let launcher = Node::open(&graph, "launcher", Role::LAUNCHER).unwrap();
    assert!(launcher.may(ActionMsg::TOPIC, true).is_ok());
    let client = Node::open(&graph, "client", Role::CLIENT).unwrap();
    let e = client.may(SensorFrame::TOPIC, false).unwrap_err().0;
    assert!(
        e.contains("client role does not write topic 'sensor_frame' in the topology table"),
        "{e}"
    );
    // A role taken as a tool has none of a process's topics.
    let bare = Node::open(&graph, "bare", Role::BODY).unwrap();
    assert!(bare.may(SensorFrame::TOPIC, false).is_err());
}

#[test]
fn a_process_numbers_its_events_across_its_writers_and_names_itself_in_each() {
    let graph = format!("unitev{}", std::process::id());
    let node = Node::open(&graph, "motor", &MOTOR).unwrap();
    // Two writers of one process (a task's and its checkpointer's) count together.
    let reader = Node::open(&graph, "bridge", Role::BRIDGE).unwrap();
    let inbox = reader.reader::<Event>(16).unwrap();
    let (a, b) = (node.events().unwrap(), node.events().unwrap());
    a.info(3, "first");
    b.info(4, "second");
    a.info(5, "third");
    let got: Vec<Event> = std::iter::from_fn(|| inbox.try_recv().unwrap()).collect();
    let seen: Vec<(u32, &str, u64)> = got.iter().map(|e| (e.number, e.text(), e.step)).collect();
    assert_eq!(seen, [(0, "first", 3), (1, "second", 4), (2, "third", 5)]);
    let e = got[2];
    assert_eq!((e.pid, e.process()), (std::process::id(), "motor"));
    assert_eq!(e.host(), std::env::var(HOST_ENV).unwrap_or_default());
}

#[test]
fn a_held_topic_outlives_its_last_writer_with_the_graphs_settings() {
    let graph = format!("unithold{}", std::process::id());
    let exists = || {
        let name = service_name(&graph, SensorFrame::TOPIC);
        let sn: ServiceName = name.as_str().try_into().unwrap();
        ipc::Service::does_exist(
            &sn,
            Config::global_config(),
            MessagingPattern::PublishSubscribe,
        )
        .unwrap()
    };
    let bridge = Node::open(&graph, "bridge", Role::BRIDGE).unwrap();
    let held = bridge.hold::<SensorFrame>().unwrap();
    assert_eq!(held.topic, "sensor_frame");
    // The body that wrote the frames stops (a swap); the service stays, as it was made.
    let body = Node::open(&graph, "sim", &BODY).unwrap();
    drop(body.publisher::<SensorFrame>().unwrap());
    drop(body);
    assert!(exists());
    let other = Node::open(&graph, "khepera", &BODY).unwrap();
    let out = other.publisher::<SensorFrame>().unwrap();
    // The graph's publishers, and the clients' seats beyond them.
    assert_eq!(
        out.service.static_config().max_publishers(),
        SensorFrame::MAX_PUBLISHERS + crate::payload::CLIENT_SEATS
    );
    drop((out, other));
    // Unheld, it goes with its last holder.
    drop((held, bridge));
    assert!(!exists());
}

#[test]
fn a_port_of_another_layout_fails_with_a_clear_error() {
    let graph = format!("unit{}", std::process::id());
    let node = Node::open(&graph, "new", &BODY).unwrap();
    let _new = node.publisher::<SensorFrame>().unwrap();
    let old = Node::open(&graph, "old", &MAP).unwrap();
    let e = match old.subscriber::<OldFrame>(1) {
        Ok(_) => panic!("a stale layout connected"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("IncompatibleTypes"), "{e}");
    assert!(e.contains("rebuild and restart"), "{e}");
    assert!(e.contains(&format!("somnav/{graph}/sensor_frame")), "{e}");
}

/// A forward move at step `step`.
fn forward(step: u64) -> WheelCommand {
    WheelCommand {
        step,
        stamp_ns: 0,
        body: BodyKind::SIM,
        robot: 0,
        pose: [0.0; 3],
        action: 2,
        stop: Flag::NO,
        left: 4.0,
        right: 4.0,
        duration_ms: 250,
    }
}

/// One run of 15 commands sent every 20 ms to an adaptive reader: per message, when the
/// reader had it, whether a notification woke the reader early for it, and whether the
/// reader had the cadence then.
fn periodic_run(graph: &str) -> Vec<(Instant, bool, bool)> {
    use crate::wait::{Relax, Strategy};
    let body = Node::open(graph, "sim", &BODY).unwrap();
    let inbox = body.subscriber::<WheelCommand>(4).unwrap();
    let g = graph.to_string();
    let writer = std::thread::spawn(move || {
        let motor = Node::open(&g, "motor", &MOTOR).unwrap();
        let outbox = motor.publisher::<WheelCommand>().unwrap();
        let t0 = Instant::now();
        for k in 1..=15u32 {
            let due = t0 + Duration::from_millis(20) * k;
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            outbox.send(forward(u64::from(k))).unwrap();
        }
    });
    let wait = Wait {
        strategy: Strategy::Adaptive,
        spin: Duration::from_micros(1000),
        relax: Relax::Yield,
    };
    let mut run = Vec::new();
    let mut early = 0;
    while run.len() < 15 {
        if let Some(_m) = inbox.wait_recv(&wait, Duration::from_millis(50)).unwrap() {
            let woken = inbox.woken_early.get();
            let due = inbox.cadence.get().due().is_some();
            run.push((Instant::now(), woken > early, due));
            early = woken;
        }
    }
    writer.join().unwrap();
    run
}

#[test]
fn an_adaptive_reader_polls_across_a_periodic_message_it_expects() {
    // Once the cadence is known (after 4 steady gaps) the reader sleeps until just before
    // each message and finds it polling, no notification waking it early. A loaded machine
    // delays a send, or wakes the reader past the message (then its notification wakes it:
    // the right fallback, not a fault), so this asserts the mechanism on real shared memory
    // and timers, not its rate: a message that came after 5 gaps within 1 ms of the period
    // was found polling, in one of at most 5 runs. The sleep's plan is tested exactly, on
    // made-up times, in `wait`; how often it wins is `somnav-bench ipc`'s to measure.
    let mut tried = Vec::new();
    for attempt in 0..5 {
        let run = periodic_run(&format!("unit3-{}-{attempt}", std::process::id()));
        let steady = |i: usize| {
            (i - 4..=i).all(|j| {
                let gap = run[j].0 - run[j - 1].0;
                gap.abs_diff(Duration::from_millis(20)) <= Duration::from_millis(1)
            })
        };
        let judged: Vec<usize> = (5..15).filter(|&i| steady(i)).collect();
        let polled = judged
            .iter()
            .filter(|&&i| (run[i].1, run[i].2) == (false, true));
        let polled = polled.count();
        if polled > 0 {
            return;
        }
        let gaps: Vec<_> = (1..15)
            .map(|j| ((run[j].0 - run[j - 1].0).as_micros(), run[j].1, run[j].2))
            .collect();
        tried.push(format!(
            "{polled} of {judged:?} polled; gaps (µs, woken early, due) {gaps:?}"
        ));
    }
    panic!(
        "an adaptive reader did not find its messages polling:\n{}",
        tried.join("\n")
    );
}

#[test]
fn a_notification_with_no_message_behind_it_does_not_end_a_sleep() {
    let graph = format!("unit4-{}", std::process::id());
    let body = Node::open(&graph, "sim", &BODY).unwrap();
    let inbox = body.subscriber::<WheelCommand>(4).unwrap();
    let (go, started) = std::sync::mpsc::channel();
    let (ready, opened) = std::sync::mpsc::channel();
    let g = graph.clone();
    let writer = std::thread::spawn(move || {
        let motor = Node::open(&g, "motor", &MOTOR).unwrap();
        let outbox = motor.publisher::<WheelCommand>().unwrap();
        ready.send(()).unwrap();
        started.recv().unwrap();
        // The late notify of a message the reader already found polling...
        std::thread::sleep(Duration::from_millis(10));
        outbox.notifier.notify().unwrap();
        // ... then the next message.
        std::thread::sleep(Duration::from_millis(40));
        outbox.send(forward(2)).unwrap();
    });
    opened.recv().unwrap();
    go.send(()).unwrap();
    inbox
        .sleep_until(Instant::now() + Duration::from_secs(10))
        .unwrap();
    // The sleep went on past the notify that had no message, and the message ended it.
    assert_eq!(inbox.try_recv().unwrap(), Some(forward(2)));
    assert_eq!(inbox.woken_early.get(), 1);
    writer.join().unwrap();
}

#[test]
fn a_message_reaches_a_subscriber_that_was_there_first() {
    let graph = format!("unit2-{}", std::process::id());
    let body = Node::open(&graph, "sim", &BODY).unwrap();
    let motor = Node::open(&graph, "motor", &MOTOR).unwrap();
    let inbox = body.subscriber::<WheelCommand>(4).unwrap();
    let outbox = motor.publisher::<WheelCommand>().unwrap();
    assert!(
        motor.subscriber::<WheelCommand>(4).is_err(),
        "the motor does not read its own output"
    );
    assert_eq!(outbox.subscribers(), 1);
    let cmd = forward(9);
    outbox.send(cmd).unwrap();
    assert_eq!(
        inbox.recv_timeout(Duration::from_secs(1)).unwrap(),
        Some(cmd)
    );
    assert_eq!(inbox.recv_timeout(Duration::from_millis(10)).unwrap(), None);
    // Less than a microsecond left, and no writer will notify: no wait at all (iceoryx2's
    // receive timeout is whole microseconds, and one of 0 waited for good: a held body hung).
    for ns in [1, 300, 999] {
        assert_eq!(inbox.recv_timeout(Duration::from_nanos(ns)).unwrap(), None);
    }
    assert_eq!(service_name("g", "percept"), "somnav/g/percept");
}

#[test]
fn the_close_grace_is_whole_seconds_from_1_to_3600_else_refused_with_the_default_named() {
    assert_eq!(parse_close_grace(None), Ok(DEFAULT_CLOSE_GRACE));
    assert_eq!(parse_close_grace(Some("5")), Ok(Duration::from_secs(5)));
    assert_eq!(
        parse_close_grace(Some(" 3600 ")),
        Ok(Duration::from_secs(3600))
    );
    for bad in ["0", "3601", "-1", "1.5", "", "nan", "2s"] {
        let e = parse_close_grace(Some(bad)).unwrap_err();
        assert!(
            e.contains("SOMNAV_CLOSE_GRACE_S") && e.contains("default 120 s"),
            "{bad}: {e}"
        );
    }
}

#[test]
fn a_monitor_beyond_the_seats_is_refused_and_a_seat_freed_is_taken_again() {
    use super::Seat;
    use crate::payload::MONITOR_SEATS;
    let graph = format!("unitseat{}", std::process::id());
    let open = |i: usize| Node::open(&graph, &format!("tap-{i}"), Role::CLIENT).unwrap();
    let seated: Vec<Node> = (0..MONITOR_SEATS)
        .map(|i| {
            let n = open(i);
            n.seat(Seat::Monitor, Duration::ZERO).unwrap();
            // Asked again, the node keeps its seat.
            n.seat(Seat::Monitor, Duration::ZERO).unwrap();
            n
        })
        .collect();
    let one_more = open(99);
    let e = one_more.seat(Seat::Monitor, Duration::ZERO).unwrap_err();
    assert!(
        e.0.contains(&format!(
            "has {MONITOR_SEATS} monitors on this host already"
        )),
        "{e}"
    );
    // The clients' seats are others: a client is seated while the monitors' are all taken.
    let client = open(100);
    client.seat(Seat::Client, Duration::ZERO).unwrap();
    // A client waiting for a seat takes the one a client leaves.
    let mut clients: Vec<Node> = (1..crate::payload::CLIENT_SEATS)
        .map(|i| {
            let n = open(200 + i);
            n.seat(Seat::Client, Duration::ZERO).unwrap();
            n
        })
        .collect();
    let waiting = open(300);
    let e = waiting
        .seat(Seat::Client, Duration::from_millis(30))
        .unwrap_err();
    assert!(
        e.0.contains("client seats on this host stayed taken"),
        "{e}"
    );
    clients.pop();
    waiting.seat(Seat::Client, Duration::from_secs(5)).unwrap();
    drop(seated);
    one_more.seat(Seat::Monitor, Duration::ZERO).unwrap();
}

#[test]
fn a_restarted_loop_reader_gets_each_writers_last_four_commands_and_an_observer_none() {
    let graph = format!("unit5-{}", std::process::id());
    let motor = Node::open(&graph, "motor", &MOTOR).unwrap();
    let outbox = motor.publisher::<WheelCommand>().unwrap();
    // The commands of steps 1-6 go out before any body reads them (it is down).
    for step in 1..=6 {
        outbox.send(forward(step)).unwrap();
    }
    let body = Node::open(&graph, "sim", &BODY).unwrap();
    let restarted = body.subscriber_with_history::<WheelCommand>(16).unwrap();
    let observer = body.subscriber::<WheelCommand>(16).unwrap();
    // Nothing until the writer, waiting, connects them: then the last four (HISTORY), in
    // the order sent.
    assert_eq!(WheelCommand::HISTORY, 4);
    assert_eq!(restarted.try_recv().unwrap(), None);
    outbox.update_connections();
    for step in 3..=6 {
        assert_eq!(restarted.try_recv().unwrap(), Some(forward(step)));
    }
    assert_eq!(restarted.try_recv().unwrap(), None);
    assert_eq!(observer.try_recv().unwrap(), None);
    // From then on both take what is sent, once.
    outbox.send(forward(7)).unwrap();
    assert_eq!(restarted.try_recv().unwrap(), Some(forward(7)));
    assert_eq!(observer.try_recv().unwrap(), Some(forward(7)));
    assert_eq!(restarted.try_recv().unwrap(), None);
}
