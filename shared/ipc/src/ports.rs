//! Typed publishers and subscribers, over iceoryx2 or Unix sockets, with the
//! wake-up of each sample and the origin check of the command topic.

use super::*;

/// A typed publisher that announces every sample to its subscribers.
pub struct Publisher<T: Sample> {
    pub(crate) port: PublisherPort<T>,
    pub(crate) service: String,
}

pub(crate) enum PublisherPort<T: Sample> {
    Iox(Box<IoxPublisher<T>>),
    Uds(uds::Publisher),
}

pub(crate) struct IoxPublisher<T: Sample> {
    pub(crate) port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    pub(crate) notifier: Notifier<Ipc>,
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
    pub(crate) port: SubscriberPort<T>,
    /// False for a quiet subscriber, which is drained when its owner wakes
    /// for another reason and cannot wait.
    pub(crate) listen: bool,
    pub(crate) service: String,
}

pub(crate) enum SubscriberPort<T: Sample> {
    Iox(Box<IoxSubscriber<T>>),
    Uds(uds::Subscriber),
}

pub(crate) struct IoxSubscriber<T: Sample> {
    pub(crate) port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    /// None for a quiet subscriber.
    pub(crate) listener: Option<Listener<Ipc>>,
    pub(crate) factory: PortFactoryPubSub<T>,
    /// Accept only samples whose publisher belongs to the node of this name.
    pub(crate) origin: Option<Origin>,
}

/// The origin check of a subscriber: verdicts per publisher, and rejections.
pub(crate) struct Origin {
    pub(crate) node_name: String,
    pub(crate) verdicts: std::cell::RefCell<Vec<(iceoryx2::identifiers::UniquePublisherId, bool)>>,
    pub(crate) rejected: std::cell::Cell<u64>,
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
            let woke = self.sleep_until_woken(deadline - now)?;
            if !woke && Instant::now() >= deadline {
                return self.try_recv();
            }
        }
    }

    /// Whether a sample is waiting, without taking it. iceoryx2: a look at
    /// the shared memory, no system call (a time-triggered wait polls this).
    pub fn has_sample(&self) -> Result<bool, BusError> {
        match &self.port {
            SubscriberPort::Iox(s) => s.port.has_samples().map_err(|e| self.err(format!("{e:?}"))),
            SubscriberPort::Uds(s) => s.ready().map_err(|r| self.err(r)),
        }
    }

    /// Sleep until a sample is waiting or the CLOCK_MONOTONIC instant
    /// `deadline_ns` passes. Time-triggered (`waiter`), for the input of
    /// `tick` (`None`: due now): the event wait until its poll window opens,
    /// polling through the window, then the event wait again. True when a
    /// sample waits (take it with [`Self::try_recv`]).
    pub fn wait_until(
        &self,
        waiter: &Waiter,
        tick: Option<u64>,
        deadline_ns: u64,
    ) -> Result<bool, BusError> {
        if !self.listen {
            return Err(self.err("a quiet subscriber cannot wait".into()));
        }
        if let Some(w) = waiter.plan(tick, deadline_ns) {
            if w.from_ns > monotonic_ns() + crate::wait::MIN_SLEEP_NS
                && self.event_wait_until(w.from_ns)?
            {
                return Ok(true);
            }
            if waiter.spin(w.until_ns, || self.has_sample().unwrap_or(true)) {
                return Ok(true);
            }
        }
        self.event_wait_until(deadline_ns)
    }

    /// The event wait: sleep until a sample is announced or `deadline_ns`.
    fn event_wait_until(&self, deadline_ns: u64) -> Result<bool, BusError> {
        loop {
            if self.has_sample()? {
                return Ok(true);
            }
            let left = deadline_ns.saturating_sub(monotonic_ns());
            if left == 0 {
                return Ok(false);
            }
            // Wake-ups of samples already taken (a poll outran their
            // notification) are consumed first, so the sleep is real.
            if let SubscriberPort::Iox(s) = &self.port
                && let Some(l) = &s.listener
            {
                let _ = l.try_wait(|_| {});
                if self.has_sample()? {
                    return Ok(true);
                }
            }
            if !self.sleep_until_woken(Duration::from_nanos(left))? {
                return self.has_sample();
            }
            // Woken: a sample, a stale wake-up (drained above next time
            // round) or a signal (the deadline bounds the wait).
        }
    }

    /// Sleep until this subscriber's wake-up (iceoryx2: its listener's
    /// socket; Unix: its sockets) or `timeout`; false on timeout.
    fn sleep_until_woken(&self, timeout: Duration) -> Result<bool, BusError> {
        match &self.port {
            SubscriberPort::Iox(s) => s.listener.as_ref().map_or(Ok(false), |l| {
                poll_listener(l, timeout).map_err(|r| self.err(r))
            }),
            SubscriberPort::Uds(s) => s.wait(timeout).map_err(|r| self.err(r)),
        }
    }

    /// Take the next sample within `timeout`: `waiter`'s poll (the input is
    /// due now: the caller has just sent what it answers), then the event.
    pub fn recv_within(&self, waiter: &Waiter, timeout: Duration) -> Result<Option<T>, BusError> {
        if let Some(v) = self.try_recv()? {
            return Ok(Some(v));
        }
        let deadline = monotonic_ns().saturating_add(timeout.as_nanos() as u64);
        if let Some(w) = waiter.plan(None, deadline) {
            waiter.spin(w.until_ns, || self.has_sample().unwrap_or(true));
        }
        self.recv_timeout(Duration::from_nanos(
            deadline.saturating_sub(monotonic_ns()),
        ))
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
