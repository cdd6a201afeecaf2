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
mod ports;
mod sim_can;
pub mod topics;
pub mod uds;
mod wait;

pub use census::{NodeCensus, census, cleanup_dead_nodes, is_stale, remove_abandoned_segments};
pub use iceoryx2::prelude::CallbackProgression;
use ports::{IoxPublisher, IoxSubscriber, PublisherPort, SubscriberPort};
pub use ports::{Publisher, Subscriber};
pub use sim_can::{BURST_END, CanSide, SimCan};
pub use wait::{
    Due, MIN_SLEEP_NS, PollWindow, WaitStrategy, Waiter, monotonic_ns, sleep_until_ns, spin,
    spin_until, tight_timers,
};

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

#[cfg(test)]
mod tests;
