//! One hop woken by the other notification iceoryx2 0.10 ships: a POSIX
//! semaphore in shared memory (`event::SemaphoreShmCountingBitSet`, a futex
//! wake, no file descriptor) instead of `ipc::Service`'s datagram socket.
//! iceoryx2 selects the event implementation by the service type, so this is
//! `ipc::Service` with that one type changed. It has no file descriptor, so
//! it cannot join a WaitSet (a service waiting on more than one input, or on
//! a deadline, cannot use it); measured here beside the chain's options.

use anyhow::{Context, Result, bail};
use core::fmt::Debug;
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;
use std::time::{Duration, Instant};

/// `ipc::Service` woken by a semaphore in shared memory.
#[derive(Debug, Clone)]
pub struct SemaphoreIpc {}

impl iceoryx2::service::Service for SemaphoreIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    // The one change.
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<SemaphoreIpc> for SemaphoreIpc {}

type Payload = [u8; 64];

/// A publisher and the notifier that wakes its subscriber.
struct Out {
    port: iceoryx2::port::publisher::Publisher<SemaphoreIpc, Payload, ()>,
    notifier: iceoryx2::port::notifier::Notifier<SemaphoreIpc>,
}

/// A subscriber and the listener it sleeps on.
struct In {
    port: iceoryx2::port::subscriber::Subscriber<SemaphoreIpc, Payload, ()>,
    listener: iceoryx2::port::listener::Listener<SemaphoreIpc>,
}

fn err(e: impl Debug) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

fn open(name: &str, side: &str) -> Result<Node<SemaphoreIpc>> {
    let node = NodeBuilder::new()
        .name(&NodeName::new(&format!("{name}/{side}")).map_err(err)?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<SemaphoreIpc>()
        .map_err(err)?;
    Ok(node)
}

type Topic = (
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<SemaphoreIpc, Payload, ()>,
    iceoryx2::service::port_factory::event::PortFactory<SemaphoreIpc>,
);

/// A topic as the bus makes one: a publish-subscribe service and an event
/// service of the same name (one event id).
fn topic(node: &Node<SemaphoreIpc>, name: &str) -> Result<Topic> {
    let name = ServiceName::new(name).map_err(err)?;
    let samples = node
        .service_builder(&name)
        .publish_subscribe::<Payload>()
        .subscriber_max_buffer_size(4)
        .open_or_create()
        .map_err(err)?;
    let event = node
        .service_builder(&name)
        .event()
        .event_id_max_value(1)
        .open_or_create()
        .map_err(err)?;
    Ok((samples, event))
}

fn out(node: &Node<SemaphoreIpc>, name: &str) -> Result<Out> {
    let (samples, event) = topic(node, name)?;
    Ok(Out {
        port: samples.publisher_builder().create().map_err(err)?,
        notifier: event.notifier_builder().create().map_err(err)?,
    })
}

fn input(node: &Node<SemaphoreIpc>, name: &str) -> Result<In> {
    let (samples, event) = topic(node, name)?;
    Ok(In {
        port: samples
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(err)?,
        listener: event.listener_builder().create().map_err(err)?,
    })
}

impl Out {
    fn send(&self, m: Payload) -> Result<()> {
        self.port.send_copy(m).map_err(err)?;
        self.notifier.notify().map_err(err)?;
        Ok(())
    }
}

impl In {
    /// The next message, sleeping on the semaphore until one is announced.
    fn recv(&self, timeout: Duration) -> Result<Option<Payload>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.port.receive().map_err(err)? {
                return Ok(Some(*s));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.listener.timed_wait(|_| {}, left).map_err(err)?;
        }
    }
}

/// One-way latencies (round trip / 2) of `n` round trips after `warmup`,
/// `gap` apart, against an echo process (`chair-bench echo --transport
/// iceoryx2-semaphore`).
pub fn ping(
    name: &str,
    warmup: u64,
    n: u64,
    gap: Duration,
    h: &mut Histogram<u64>,
    spawn_echo: impl FnOnce(u64) -> Result<std::process::Child>,
) -> Result<()> {
    let node = open(name, "ping")?;
    let ping = out(&node, &format!("{name}/ping"))?;
    let pong = input(&node, &format!("{name}/pong"))?;
    let total = warmup + n;
    let mut echo = spawn_echo(total)?;
    // Probes (byte 1 set) until the echo side answers.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut msg = [0u8; 64];
    msg[1] = super::PROBE;
    while pong.recv(Duration::from_millis(50))?.is_none() {
        if Instant::now() > deadline {
            bail!("the echo process did not connect");
        }
        ping.send(msg)?;
    }
    msg[1] = 0;
    for i in 0..total {
        msg[0] = i as u8;
        if !gap.is_zero() {
            std::thread::sleep(gap);
        }
        let t0 = Instant::now();
        ping.send(msg)?;
        loop {
            let m = pong.recv(Duration::from_secs(5))?.context("no pong")?;
            if m[1] != super::PROBE {
                break;
            }
        }
        if i >= warmup {
            h.saturating_record(t0.elapsed().as_nanos() as u64 / 2);
        }
    }
    echo.wait()?;
    Ok(())
}

/// The echo side: answer probes and `count` pings.
pub fn echo(name: &str, count: u64) -> Result<()> {
    let node = open(name, "echo")?;
    let pong = out(&node, &format!("{name}/pong"))?;
    let ping = input(&node, &format!("{name}/ping"))?;
    let mut seen = 0;
    while seen < count {
        let m = ping.recv(Duration::from_secs(10))?.context("no ping")?;
        pong.send(m)?;
        if m[1] != super::PROBE {
            seen += 1;
        }
    }
    Ok(())
}
