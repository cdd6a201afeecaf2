//! `canprobe boot`: the chair's CANopen master (`canopen::master`) on a real
//! socket: boot every device of a bus description, then SYNC cycles with
//! io's watch over the bus (`can::BusMonitor`) and each drive's command,
//! reading back every synchronous transmit PDO.

use can::{BusMonitor, Transport};
use canopen::CanFrame;
use canopen::bus::Bus;
use canopen::master::Boot;
use canopen::pdo::Pdo;
use canopen::sdo::Object;
use std::path::Path;
use std::time::{Duration, Instant};

fn send_all(t: &mut dyn Transport, out: &mut Vec<CanFrame>) -> Result<(), String> {
    for f in out.drain(..) {
        t.send(&f).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The value a command PDO carries for `object`: the drive's controlword
/// and torque, the brake left engaged (its output 0).
fn command_value(object: Object, controlword: u16, torque_per_mille: i16) -> i64 {
    match (object.index, object.sub) {
        (0x6040, 0) => i64::from(controlword),
        (0x6071, 0) => i64::from(torque_per_mille),
        _ => 0,
    }
}

/// The cycles after the boot.
pub struct Cycles {
    pub count: u32,
    pub period: Duration,
    pub torque_per_mille: i16,
    pub allow_missing: bool,
}

pub fn run(t: &mut dyn Transport, bus_path: &Path, c: Cycles) -> Result<(), String> {
    let (cycles, period, torque_per_mille) = (c.count, c.period, c.torque_per_mille);
    let bus = Bus::load(bus_path)?;
    let named: Vec<_> = bus.nodes.iter().map(|n| (n.name.clone(), n.node)).collect();
    let at = |name: &str| {
        named.iter().position(|(n, _)| n == name).ok_or_else(|| {
            format!(
                "{}: no device {name} (io watches the chair's drives and brake)",
                bus_path.display()
            )
        })
    };
    let drives = [at("drive_left")?, at("drive_right")?];
    let mut monitor = BusMonitor::new(&named, drives, at("brake")?, bus.heartbeat_lost_s);
    let start = Instant::now();
    let now = || start.elapsed().as_secs_f64();
    let mut out = Vec::new();
    let mut boot = Boot::new(bus.nodes.clone(), bus.times, now(), &mut |f| out.push(f));
    send_all(t, &mut out)?;
    while !boot.finished() {
        if let Some(f) = t
            .recv_timeout(Duration::from_millis(2))
            .map_err(|e| e.to_string())?
        {
            boot.on_frame(&f, now(), &mut |f| out.push(f));
        }
        boot.poll(now(), &mut |f| out.push(f));
        send_all(t, &mut out)?;
    }
    let mut longest = 0.0f64;
    let mut failed = 0;
    for r in boot.reports() {
        match r.outcome {
            Ok(s) => {
                longest = longest.max(s);
                println!("{} ({}): booted in {s:.3} s", r.name, r.node);
                for (object, v) in &r.read {
                    println!("boot: {} read {object} = {v}", r.name);
                }
            }
            Err(e) => {
                failed += 1;
                println!("{e}");
            }
        }
    }
    if failed > 0 {
        return Err(format!("{failed} device(s) did not boot"));
    }
    println!("boot: {longest:.3} s");

    // Every SYNC's transmit PDOs, and the commands each way.
    let mut tpdos = Vec::new();
    let mut rpdos = Vec::new();
    for n in &bus.nodes {
        for transmit in [true, false] {
            for k in Pdo::numbers(&n.device, transmit) {
                let Ok(Some(p)) = Pdo::of(&n.device, n.node, transmit, k) else {
                    continue;
                };
                if !p.valid {
                    continue;
                }
                if !transmit {
                    rpdos.push((n.name.clone(), p));
                } else if p.transmission_type == 1 {
                    tpdos.push((n.name.clone(), p));
                }
            }
        }
    }
    let mut last: Vec<Option<CanFrame>> = vec![None; tpdos.len()];
    let mut missed = 0u32;
    let mut next = Instant::now();
    let side_of = |name: &str| drives.iter().position(|d| named[*d].0 == name);
    let statusword = Object {
        index: 0x6041,
        sub: 0,
    };
    for k in 0..cycles {
        let counter = can::sync_counter(u64::from(k), bus.sync_counter_overflow);
        let payload: &[u8] = if counter == 0 { &[] } else { &[counter] };
        monitor.begin(now());
        t.send(&CanFrame::new(canopen::cob::SYNC, payload))
            .map_err(|e| e.to_string())?;
        let deadline = Instant::now() + period.mul_f64(0.8);
        let mut seen = vec![false; tpdos.len()];
        while seen.iter().any(|s| !s) {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(f) = t.recv_timeout(left).map_err(|e| e.to_string())? else {
                break;
            };
            if can::is_service(f.id) {
                monitor.on_frame(&f);
            }
            if let Some(event) = can::error_frame::controller_event(&f) {
                monitor.on_controller(event);
            }
            for (i, (name, p)) in tpdos.iter().enumerate() {
                if p.matches(&f) == Ok(true) {
                    seen[i] = true;
                    last[i] = Some(f);
                    if let (Some(side), Some(field)) = (side_of(name), p.field(statusword)) {
                        monitor.on_statusword(side, field.read(f.payload()) as u16);
                    }
                }
            }
        }
        missed += seen.iter().filter(|s| !**s).count() as u32;
        monitor.end_of_intake();
        // Nothing moves on the bench: the chair is at rest.
        let words = monitor.controlwords(true);
        let torque = if monitor.may_drive() {
            torque_per_mille
        } else {
            0
        };
        for event in monitor.take_events() {
            println!("event: {event}");
        }
        for (name, p) in &rpdos {
            let word = side_of(name).map_or(0, |side| words[side]);
            let values: Vec<i64> = p
                .fields
                .iter()
                .map(|f| command_value(f.object, word, torque))
                .collect();
            t.send(&p.pack(&values)).map_err(|e| e.to_string())?;
        }
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    for ((name, p), f) in tpdos.iter().zip(&last) {
        let Some(f) = f else { continue };
        for field in &p.fields {
            println!("{name} {}={}", field.object, field.read(f.payload()));
        }
    }
    if missed > 0 && c.allow_missing {
        println!("missing: {missed} transmit PDO(s) over {cycles} cycles");
    } else if missed > 0 {
        return Err(format!(
            "{missed} transmit PDO(s) missing over {cycles} cycles"
        ));
    }
    Ok(())
}
