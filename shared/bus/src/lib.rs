//! The iceoryx2 glue every service uses.
//!
//! - One [`Bus`] (an iceoryx2 node with a readable name) per process.
//! - Topics are defined once, in [`topics`], with their limits; each is a
//!   publish-subscribe service plus an event service of the same name, so a
//!   subscriber's process sleeps in the kernel until a sample is announced
//!   (no sleep loops, no busy polling).
//! - `chair/command` admits exactly one publisher: a second controller is
//!   refused by iceoryx2 itself ([`BusError::PublisherRefused`]).
//! - The simulated CAN bus is two topics of [`msgs::CanFrame`] behind
//!   [`can::Transport`] ([`SimCan`]).
//! - Dead nodes (processes killed without cleanup) are found and their
//!   resources removed with [`cleanup_dead_nodes`].
//! - [`Transport::UnixSocket`] carries the same samples over Unix stream
//!   sockets instead ([`uds`]): the baseline of `chair-bench chain`.

mod census;
mod sim_can;
pub mod topics;
pub mod uds;
mod waitset;

pub use census::{NodeCensus, census, cleanup_dead_nodes, is_stale};
pub use iceoryx2::prelude::CallbackProgression;
pub use sim_can::{BURST_END, CanSide, SimCan};
pub use waitset::{Guard, WaitSet, wait_or_deadline};
use waitset::{GuardKind, iox_waitset};

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::{Duration, Instant};
pub use topics::Topic;

/// Services run as separate processes: one iceoryx2 service type for all.
pub type Ipc = ipc::Service;

/// What the bus carries: fixed-size plain-old-data samples (no padding, no
/// pointers; checked at compile time by the derives).
pub trait Sample: Debug + ZeroCopySend + bytemuck::Pod + 'static {}
impl<T: Debug + ZeroCopySend + bytemuck::Pod + 'static> Sample for T {}

/// How samples travel between processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Transport {
    /// iceoryx2 shared memory, woken by its event services (the chair's).
    #[default]
    Iceoryx2,
    /// Unix stream sockets, one per subscriber and publisher (the baseline).
    UnixSocket,
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "iceoryx2" => Ok(Self::Iceoryx2),
            "unix" => Ok(Self::UnixSocket),
            other => Err(format!("unknown transport {other:?}: iceoryx2 or unix")),
        }
    }
}

impl Transport {
    pub fn name(self) -> &'static str {
        match self {
            Self::Iceoryx2 => "iceoryx2",
            Self::UnixSocket => "unix",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("iceoryx2 node `{name}`: {reason}")]
    Node { name: String, reason: String },
    #[error("service `{service}`: {reason}")]
    Service { service: String, reason: String },
    #[error(
        "service `{service}` refused a publisher ({reason}): it admits {max} publisher(s) and one is already running"
    )]
    PublisherRefused {
        service: String,
        max: usize,
        reason: String,
    },
    #[error("service `{service}`: {reason}")]
    Port { service: String, reason: String },
    #[error("service `{service}`: send failed: {reason}")]
    Send { service: String, reason: String },
    #[error("service `{service}`: receive failed: {reason}")]
    Receive { service: String, reason: String },
    #[error("iceoryx2 config {path}: {reason}")]
    Config { path: String, reason: String },
}

/// How the services of one run are set up.
#[derive(Debug, Clone)]
pub struct BusConfig {
    /// Prefix of every service name (`chair` on the chair; tests use one per run).
    pub prefix: String,
    /// Lockstep: nothing is ever dropped (publishers wait for full buffers), so
    /// a run is deterministic. Real time: the oldest sample is overwritten
    /// instead, so a slow reader never stalls the control loop.
    pub lockstep: bool,
    pub transport: Transport,
}

/// Use the iceoryx2 config file shipped in `config/` (call before any [`Bus::open`]).
pub fn use_iceoryx2_config(path: &std::path::Path) -> Result<(), BusError> {
    let bad = |reason: String| BusError::Config {
        path: path.display().to_string(),
        reason,
    };
    let text = path
        .to_str()
        .ok_or_else(|| bad("path is not UTF-8".into()))?;
    let file = FilePath::new(text.as_bytes()).map_err(|e| bad(format!("{e:?}")))?;
    Config::setup_global_config_from_file(&file).map_err(|e| bad(format!("{e:?}")))?;
    Ok(())
}

/// One process's connection to the bus.
pub struct Bus {
    node: Node<Ipc>,
    name: String,
    cfg: BusConfig,
}

impl Bus {
    /// Create this process's node, `name` as it shows in `iox2 node list`.
    pub fn open(name: &str, cfg: &BusConfig) -> Result<Self, BusError> {
        let err = |reason: String| BusError::Node {
            name: name.to_string(),
            reason,
        };
        let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            // Signals are ours to handle; iceoryx2 only reports them to wait calls.
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(|e| err(format!("{e:?}")))?;
        Ok(Self {
            node,
            name: name.to_string(),
            cfg: cfg.clone(),
        })
    }

    /// A wait set for a service's event loop (see [`wait_or_deadline`]).
    pub fn waitset(&self) -> Result<WaitSet, BusError> {
        Ok(WaitSet {
            iox: match self.cfg.transport {
                Transport::Iceoryx2 => Some(iox_waitset()?),
                Transport::UnixSocket => None,
            },
        })
    }

    pub fn config(&self) -> &BusConfig {
        &self.cfg
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    fn names(&self, topic: &Topic) -> Result<(String, ServiceName), BusError> {
        let full = topic.name(&self.cfg.prefix);
        let service = ServiceName::new(&full).map_err(|e| BusError::Service {
            service: full.clone(),
            reason: format!("invalid name: {e:?}"),
        })?;
        Ok((full, service))
    }

    fn pubsub<T: Sample>(&self, topic: &Topic) -> Result<(String, PortFactoryPubSub<T>), BusError> {
        let (full, name) = self.names(topic)?;
        let service = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .history_size(topic.history)
            .subscriber_max_buffer_size(topic.recorder_buffer.max(topic.buffer))
            .enable_safe_overflow(!self.cfg.lockstep || topic.always_lossy)
            .open_or_create()
            .map_err(|e| BusError::Service {
                service: full.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok((full, service))
    }

    fn event(&self, topic: &Topic) -> Result<PortFactoryEvent, BusError> {
        let (full, name) = self.names(topic)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(topic.max_publishers)
            .max_listeners(topic.max_subscribers)
            // One event id is all we use: a listener drains a bit set this
            // large on every wake (255 by default, the largest cost of a wake
            // in a profile of the plant).
            .event_id_max_value(1)
            .open_or_create()
            .map_err(|e| BusError::Service {
                service: full,
                reason: format!("event: {e:?}"),
            })
    }

    pub fn publisher<T: Sample>(&self, topic: &Topic) -> Result<Publisher<T>, BusError> {
        if self.cfg.transport == Transport::UnixSocket {
            let full = topic.name(&self.cfg.prefix);
            let blocking = self.cfg.lockstep && !topic.always_lossy;
            let port = uds::Publisher::new(&full, &self.name, topic.max_publishers, blocking)
                .map_err(|reason| BusError::Port {
                    service: full.clone(),
                    reason,
                })?
                .ok_or_else(|| BusError::PublisherRefused {
                    service: full.clone(),
                    max: topic.max_publishers,
                    reason: "every publisher lock of the topic is held".into(),
                })?;
            return Ok(Publisher {
                port: PublisherPort::Uds(port),
                service: full,
            });
        }
        let (full, service) = self.pubsub::<T>(topic)?;
        let strategy = if self.cfg.lockstep && !topic.always_lossy {
            BackpressureStrategy::RetryUntilDelivered
        } else {
            BackpressureStrategy::DiscardData
        };
        let port = service
            .publisher_builder()
            .backpressure_strategy(strategy)
            .create()
            .map_err(|e| {
                let reason = format!("{e:?}");
                if reason.contains("ExceedsMaxSupportedPublishers") {
                    BusError::PublisherRefused {
                        service: full.clone(),
                        max: topic.max_publishers,
                        reason,
                    }
                } else {
                    BusError::Port {
                        service: full.clone(),
                        reason,
                    }
                }
            })?;
        let notifier = self
            .event(topic)?
            .notifier_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: full.clone(),
                reason: format!("notifier: {e:?}"),
            })?;
        Ok(Publisher {
            port: PublisherPort::Iox(Box::new(IoxPublisher { port, notifier })),
            service: full,
        })
    }

    /// A subscriber woken by every announced sample.
    pub fn subscriber<T: Sample>(&self, topic: &Topic) -> Result<Subscriber<T>, BusError> {
        self.make_subscriber(topic, topic.buffer, true)
    }

    /// A subscriber that is never woken (no cost to the publishers), with a
    /// buffer of `buffer` samples (at most the topic's `recorder_buffer`), for a
    /// recorder that drains it when something else wakes it.
    pub fn quiet_subscriber<T: Sample>(&self, topic: &Topic) -> Result<Subscriber<T>, BusError> {
        self.make_subscriber(topic, topic.recorder_buffer, false)
    }

    fn make_subscriber<T: Sample>(
        &self,
        topic: &Topic,
        buffer: usize,
        listen: bool,
    ) -> Result<Subscriber<T>, BusError> {
        if self.cfg.transport == Transport::UnixSocket {
            let full = topic.name(&self.cfg.prefix);
            let port = uds::Subscriber::new(&full, &self.name, std::mem::size_of::<T>()).map_err(
                |reason| BusError::Port {
                    service: full.clone(),
                    reason,
                },
            )?;
            return Ok(Subscriber {
                port: SubscriberPort::Uds(port),
                listen,
                service: full,
            });
        }
        let (full, service) = self.pubsub::<T>(topic)?;
        let port = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| BusError::Port {
                service: full.clone(),
                reason: format!("{e:?}"),
            })?;
        let listener = if listen {
            Some(
                self.event(topic)?
                    .listener_builder()
                    .create()
                    .map_err(|e| BusError::Port {
                        service: full.clone(),
                        reason: format!("listener: {e:?}"),
                    })?,
            )
        } else {
            None
        };
        Ok(Subscriber {
            port: SubscriberPort::Iox(Box::new(IoxSubscriber {
                port,
                listener,
                factory: service,
                origin: None,
            })),
            listen,
            service: full,
        })
    }

    /// The simulated CAN bus as seen from `side`.
    pub fn sim_can(&self, side: CanSide) -> Result<SimCan, BusError> {
        let (tx, rx) = match side {
            CanSide::Gateway => (&topics::CAN_DOWN, &topics::CAN_UP),
            CanSide::Devices => (&topics::CAN_UP, &topics::CAN_DOWN),
        };
        Ok(SimCan {
            tx: self.publisher(tx)?,
            rx: self.subscriber(rx)?,
            pending: None,
            burst_ended: false,
        })
    }
}

type PortFactoryPubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>;
type PortFactoryEvent = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// A typed publisher that announces every sample to its subscribers.
pub struct Publisher<T: Sample> {
    port: PublisherPort<T>,
    service: String,
}

enum PublisherPort<T: Sample> {
    Iox(Box<IoxPublisher<T>>),
    Uds(uds::Publisher),
}

struct IoxPublisher<T: Sample> {
    port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
}

impl<T: Sample> Publisher<T> {
    /// Publish and wake the subscribers; returns how many subscribers got it.
    pub fn send(&self, value: T) -> Result<usize, BusError> {
        match &self.port {
            PublisherPort::Iox(p) => {
                let n = p
                    .port
                    .send_copy(value)
                    .map_err(|e| self.err(format!("{e:?}")))?;
                p.notifier
                    .notify()
                    .map_err(|e| self.err(format!("notify: {e:?}")))?;
                Ok(n)
            }
            PublisherPort::Uds(p) => Ok(p.send(bytemuck::bytes_of(&value))),
        }
    }

    /// Publish without waking anyone; [`Self::notify`] wakes subscribers once
    /// for a batch (a cycle's CAN frames). Over Unix sockets a sample is its
    /// own wake-up.
    pub fn send_quietly(&self, value: T) -> Result<(), BusError> {
        match &self.port {
            PublisherPort::Iox(p) => {
                p.port
                    .send_copy(value)
                    .map_err(|e| self.err(format!("{e:?}")))?;
            }
            PublisherPort::Uds(p) => {
                p.send(bytemuck::bytes_of(&value));
            }
        }
        Ok(())
    }

    pub fn notify(&self) -> Result<(), BusError> {
        if let PublisherPort::Iox(p) = &self.port {
            p.notifier
                .notify()
                .map_err(|e| self.err(format!("notify: {e:?}")))?;
        }
        Ok(())
    }

    fn err(&self, reason: String) -> BusError {
        BusError::Send {
            service: self.service.clone(),
            reason,
        }
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// A typed subscriber with what wakes it.
pub struct Subscriber<T: Sample> {
    port: SubscriberPort<T>,
    /// False for a quiet subscriber, which is drained when its owner wakes
    /// for another reason and cannot wait.
    listen: bool,
    service: String,
}

enum SubscriberPort<T: Sample> {
    Iox(Box<IoxSubscriber<T>>),
    Uds(uds::Subscriber),
}

struct IoxSubscriber<T: Sample> {
    port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    /// None for a quiet subscriber.
    listener: Option<Listener<Ipc>>,
    factory: PortFactoryPubSub<T>,
    /// Accept only samples whose publisher belongs to the node of this name.
    origin: Option<Origin>,
}

/// The origin check of a subscriber: verdicts per publisher, and rejections.
struct Origin {
    node_name: String,
    verdicts: std::cell::RefCell<Vec<(iceoryx2::identifiers::UniquePublisherId, bool)>>,
    rejected: std::cell::Cell<u64>,
}

impl<T: Sample> Subscriber<T> {
    /// From now on accept only samples published by the node named
    /// `node_name` (for example `chair/controller`); any other sample is
    /// dropped, counted in [`Subscriber::rejected`] and logged.
    pub fn only_from_node(mut self, node_name: &str) -> Self {
        match &mut self.port {
            SubscriberPort::Iox(s) => {
                s.origin = Some(Origin {
                    node_name: node_name.to_string(),
                    verdicts: Default::default(),
                    rejected: Default::default(),
                });
            }
            SubscriberPort::Uds(s) => s.only_from_node(node_name),
        }
        self
    }

    /// Samples dropped by the origin check.
    pub fn rejected(&self) -> u64 {
        match &self.port {
            SubscriberPort::Iox(s) => s.origin.as_ref().map_or(0, |o| o.rejected.get()),
            SubscriberPort::Uds(s) => s.rejected(),
        }
    }

    /// The next sample, if one is waiting (never blocks).
    ///
    /// iceoryx2: pending wake-ups are consumed only when no sample is left
    /// (once per wake, not once per sample), and the samples checked again
    /// after that: a sample announced in between is then either received now
    /// or its wake-up is still pending for the next wait.
    pub fn try_recv(&self) -> Result<Option<T>, BusError> {
        let s = match &self.port {
            SubscriberPort::Iox(s) => s,
            SubscriberPort::Uds(s) => {
                let mut v = T::zeroed();
                let got = s
                    .try_recv(bytemuck::bytes_of_mut(&mut v))
                    .map_err(|reason| self.err(reason))?;
                return Ok(got.then_some(v));
            }
        };
        if let Some(v) = s.receive(&self.service)? {
            return Ok(Some(v));
        }
        let Some(l) = &s.listener else {
            return Ok(None);
        };
        let _ = l.try_wait(|_| {});
        s.receive(&self.service)
    }

    fn err(&self, reason: String) -> BusError {
        BusError::Receive {
            service: self.service.clone(),
            reason,
        }
    }

    /// The next sample, sleeping until one is announced or `timeout` passes.
    ///
    /// iceoryx2: sleeps in poll(2) on the listener's socket. Its own
    /// `timed_wait` switches the socket between blocking and non-blocking and
    /// sets a receive timeout on every call (five system calls more per
    /// sample, measured with strace; docs/PERFORMANCE.md).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, BusError> {
        let deadline = Instant::now() + timeout;
        if !self.listen {
            return Err(self.err("a quiet subscriber cannot wait".into()));
        }
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let woke = match &self.port {
                SubscriberPort::Iox(s) => s.listener.as_ref().map_or(Ok(false), |l| {
                    poll_listener(l, deadline - now).map_err(|r| self.err(r))
                }),
                SubscriberPort::Uds(s) => s.wait(deadline - now).map_err(|r| self.err(r)),
            }?;
            if !woke && Instant::now() >= deadline {
                return self.try_recv();
            }
        }
    }

    /// Attach this subscriber to `ws`, expecting a sample at least every `deadline`.
    pub fn attach_deadline<'w>(
        &'w self,
        ws: &'w WaitSet,
        deadline: Duration,
    ) -> Result<Guard<'w>, BusError> {
        let port_err = |reason: String| BusError::Port {
            service: self.service.clone(),
            reason,
        };
        if !self.listen {
            return Err(port_err("a quiet subscriber cannot be attached".into()));
        }
        match (&self.port, &ws.iox) {
            (SubscriberPort::Iox(s), Some(iox)) => {
                let listener = s
                    .listener
                    .as_ref()
                    .ok_or_else(|| port_err("no listener".into()))?;
                let guard = iox
                    .attach_deadline(listener, deadline)
                    .map_err(|e| port_err(format!("attach: {e:?}")))?;
                Ok(Guard(GuardKind::Iox(guard)))
            }
            (SubscriberPort::Uds(s), None) => Ok(Guard(GuardKind::Uds { sub: s, deadline })),
            _ => Err(port_err("the wait set belongs to another transport".into())),
        }
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

impl<T: Sample> IoxSubscriber<T> {
    fn receive(&self, service: &str) -> Result<Option<T>, BusError> {
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    if self.trusted(service, sample.header().publisher_id()) {
                        return Ok(Some(*sample));
                    }
                    if let Some(o) = &self.origin {
                        o.rejected.set(o.rejected.get() + 1);
                    }
                }
                Ok(None) => return Ok(None),
                Err(e) => {
                    return Err(BusError::Receive {
                        service: service.to_string(),
                        reason: format!("{e:?}"),
                    });
                }
            }
        }
    }

    /// Whether `publisher` belongs to the expected node (looked up once per publisher).
    fn trusted(&self, service: &str, publisher: iceoryx2::identifiers::UniquePublisherId) -> bool {
        let Some(o) = &self.origin else { return true };
        if let Some((_, ok)) = o.verdicts.borrow().iter().find(|(p, _)| *p == publisher) {
            return *ok;
        }
        let mut node = None;
        self.factory.dynamic_config().list_publishers(|p| {
            if p.publisher_id == publisher {
                node = Some(p.node_id);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        let mut name = None;
        if let Some(id) = node {
            let _ = Node::<Ipc>::list(Config::global_config(), |state| {
                if let NodeState::Alive(view) = &state
                    && *view.id() == id
                {
                    name = view
                        .details()
                        .as_ref()
                        .map(|d| d.name().as_str().to_string());
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            });
        }
        let ok = name.as_deref() == Some(o.node_name.as_str());
        if !ok {
            tracing::error!(
                service,
                expected = %o.node_name,
                publisher_node = ?name,
                "samples from an unexpected publisher are ignored"
            );
        }
        let mut v = o.verdicts.borrow_mut();
        if v.len() >= 16 {
            v.remove(0);
        }
        v.push((publisher, ok));
        ok
    }
}

/// Sleep in ppoll(2) until `l`'s socket is readable or `timeout` passes;
/// false on timeout. A signal counts as a wake-up (the caller looks).
fn poll_listener(l: &Listener<Ipc>, timeout: Duration) -> Result<bool, String> {
    use iceoryx2::prelude::FileDescriptorBased;
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        // SAFETY: used for this one call only, never stored or closed.
        fd: unsafe { l.file_descriptor().native_handle() },
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd and timespec; the listener (and its fd)
    // outlives the call; a null signal mask leaves the mask as it is.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(true);
        }
        return Err(format!("poll: {e}"));
    }
    Ok(r > 0)
}

#[cfg(test)]
mod tests;
