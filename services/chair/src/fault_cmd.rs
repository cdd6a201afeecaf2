//! `chair fault`: one fault request onto a running set's `faults` topic
//! (refused unless `faults.enabled`).

use anyhow::{Context, Result, bail};
use ipc::{Bus, BusConfig};
use msgs::FaultRequest;
use sim::faults::{FaultKind, FaultSpec, FaultTarget};
use std::time::{Duration, Instant};

/// `chair fault`: one fault request onto a running set's `faults` topic.
pub fn inject_fault(
    dir: &chair_config::ConfigDir,
    cfg: &chair_config::ChairConfig,
    prefix: &str,
    target: &str,
    kind: &str,
    duration_s: f64,
    magnitude: f64,
) -> Result<()> {
    if !cfg.faults.enabled {
        bail!(
            "fault injection is disabled in {} (faults.enabled = false); \
             a chair in use must not accept injected faults",
            dir.chair_file().display()
        );
    }
    let names = |all: &[&str]| all.join(", ");
    let t = FaultTarget::parse(target).with_context(|| {
        format!(
            "unknown target {target:?}; one of {}",
            names(&FaultTarget::ALL.map(|t| t.name()))
        )
    })?;
    let k = FaultKind::parse(kind).with_context(|| {
        format!(
            "unknown kind {kind:?}; one of {}",
            names(&FaultKind::ALL.map(|k| k.name()))
        )
    })?;
    let spec = FaultSpec {
        at_s: 0.0,
        target: t,
        kind: k,
        duration_s: if k.has_duration() { duration_s } else { 0.0 },
        magnitude,
    };
    if let Some(p) = spec.problem() {
        bail!("{p}");
    }
    let iox = dir.0.join("iceoryx2.toml");
    if iox.exists() {
        ipc::use_iceoryx2_config(&iox)?;
    }
    // The faults topic is the same in real time and lockstep (always lossy).
    let bus = Bus::open(
        &format!("{prefix}/fault"),
        &BusConfig {
            prefix: prefix.into(),
            lockstep: false,
            transport: service::transport(cfg),
        },
    )?;
    let publisher = bus.publisher::<FaultRequest>(&ipc::topics::FAULTS)?;
    let index = |i: Option<usize>| i.map_or(0, |i| i as u8);
    let request = FaultRequest {
        header: msgs::Header::new(<FaultRequest as msgs::Message>::VERSION, 0, 0),
        duration_s: spec.duration_s,
        magnitude,
        target: index(FaultTarget::ALL.iter().position(|x| *x == t)),
        kind: index(FaultKind::ALL.iter().position(|x| *x == k)),
        _reserved: [0; 6],
    };
    // Subscribers connect to a new publisher on their next receive: retry briefly.
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        if publisher.send(request)? > 0 {
            // The sample lives in this publisher's memory: a subscriber that
            // reads it later (the launcher polls every 10 ms, but not while
            // its services start) needs the publisher still there.
            std::thread::sleep(Duration::from_millis(500));
            println!("injected {} {} into {prefix}", t.name(), k.name());
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!(
                "nobody in {prefix} listens for faults: is a set running with that prefix \
                 and faults.enabled = true?"
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
