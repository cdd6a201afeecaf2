//! The master in operation (`Master`, booting and asking by itself)
//! against the bench's devices on fake time: a device that restarts is
//! booted again alone and back; one that restarted unheard is lost, asked,
//! and booted again when it answers without its heartbeat.

use super::*;

/// The chair booted, then `Master` over it, cycling every 10 ms.
struct Running {
    bench: Bench,
    master: Master,
    events: Vec<NodeEvent>,
}

impl Running {
    fn new() -> Self {
        let mut bench = Bench::chair();
        bench.run();
        assert!(bench.boot.first_error().is_none());
        let master = Master::new(configs(), TIMES, 0.25);
        Self {
            bench,
            master,
            events: Vec::new(),
        }
    }

    /// `n` cycles of 10 ms: the master begins, frames go both ways.
    fn cycles(&mut self, n: u32) {
        for _ in 0..n {
            let now = self.bench.now_s;
            self.master.begin(now);
            for _ in 0..10 {
                let now = self.bench.now_s;
                let mut from_devices = Vec::new();
                for d in &mut self.bench.devices {
                    d.slave.poll(now, &mut |r| from_devices.push(r));
                }
                // Until the bus is quiet: the master's frames, the devices'
                // answers, the master's next steps.
                loop {
                    for f in from_devices.drain(..) {
                        self.master.on_frame(&f);
                    }
                    let to_devices = self.master.take_frames();
                    if to_devices.is_empty() {
                        break;
                    }
                    for f in to_devices {
                        for d in &mut self.bench.devices {
                            d.slave.on_frame(&f, now, &mut |r| from_devices.push(r));
                        }
                    }
                }
                self.bench.now_s += 0.001;
            }
            self.master.end_of_intake();
            self.events.extend(self.master.take_events());
        }
    }

    /// The kinds of what was told, in order (`Lost`, `Back`...).
    fn kinds(&self) -> Vec<String> {
        self.events
            .iter()
            .map(|e| {
                format!("{e:?}")
                    .split_whitespace()
                    .next()
                    .unwrap()
                    .to_string()
            })
            .collect()
    }

    fn index(&self, name: &str) -> usize {
        (0..self.master.len())
            .find(|&i| self.master.name(i) == name)
            .unwrap()
    }
}

#[test]
fn a_device_that_restarts_is_booted_again_alone_and_back() {
    let mut r = Running::new();
    r.cycles(20);
    assert!(r.events.is_empty(), "{:?}", r.events);
    let incl2 = r.index("incl2");
    assert!(r.master.is_up(incl2));
    let now = r.bench.now_s;
    let mut boot_up = Vec::new();
    r.bench
        .device(0x12)
        .slave
        .boot(true, now, &mut |f| boot_up.push(f));
    for f in &boot_up {
        r.master.on_frame(f);
    }
    assert!(!r.master.is_up(incl2), "down until booted again");
    r.cycles(50);
    assert_eq!(
        r.kinds(),
        ["Restarted", "Reconfigured", "Back"],
        "{:?}",
        r.events
    );
    assert!(r.master.is_up(incl2));
    assert_eq!(
        r.bench.device(0x12).slave.get(Object {
            index: 0x1017,
            sub: 0
        }),
        Some(100),
        "configured again"
    );
}

/// A device that restarted while nobody heard (its boot-up lost): its
/// heartbeat is off (0x1017 back to 0), so it is lost; asked, it answers,
/// and it is booted again and back.
#[test]
fn a_device_restarted_unheard_is_asked_and_booted_again_when_it_answers() {
    let mut r = Running::new();
    r.cycles(5);
    let now = r.bench.now_s;
    r.bench.device(0x21).slave.boot(true, now, &mut |_| {});
    r.cycles(40);
    let torque_left = r.index("torque_left");
    assert!(!r.master.is_up(torque_left));
    assert_eq!(
        r.events[0],
        NodeEvent::Lost {
            device: "torque_left".into()
        }
    );
    // Asked a second after it was lost, it answers its SDO.
    r.cycles(150);
    assert_eq!(
        r.kinds(),
        ["Lost", "Unheard", "Reconfigured", "Back"],
        "{:?}",
        r.events
    );
    assert!(r.master.is_up(torque_left));
}
