//! What a service's event loop sleeps on, whatever the transport.

use super::*;

/// What a service's event loop sleeps on: an iceoryx2 WaitSet, or (over Unix
/// sockets) the subscriber's own sockets.
pub struct WaitSet {
    pub(crate) iox: Option<iceoryx2::prelude::WaitSet<Ipc>>,
}

/// A subscriber attached to a [`WaitSet`] with its deadline.
pub struct Guard<'w>(pub(crate) GuardKind<'w>);

pub(crate) enum GuardKind<'w> {
    Iox(iceoryx2::prelude::WaitSetGuard<'w, 'w, Ipc>),
    Uds {
        sub: &'w uds::Subscriber,
        deadline: Duration,
    },
}

/// Signals are the service's own to handle (a signal interrupts the wait;
/// the loop then checks its stop flag).
pub(crate) fn iox_waitset() -> Result<iceoryx2::prelude::WaitSet<Ipc>, BusError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| BusError::Node {
            name: "waitset".into(),
            reason: format!("{e:?}"),
        })
}

/// Sleep until the guarded subscriber is woken or its deadline passes.
/// Returns true when the deadline was missed (silence on the topic).
pub fn wait_or_deadline(ws: &WaitSet, guard: &Guard<'_>) -> Result<bool, BusError> {
    let err = |reason: String| BusError::Receive {
        service: "waitset".into(),
        reason,
    };
    match (&guard.0, &ws.iox) {
        (GuardKind::Iox(g), Some(iox)) => {
            let mut missed = false;
            iox.wait_and_process_once(|id| {
                if id.has_missed_deadline(g) {
                    missed = true;
                }
                CallbackProgression::Continue
            })
            .map_err(|e| err(format!("{e:?}")))?;
            Ok(missed)
        }
        (GuardKind::Uds { sub, deadline }, None) => Ok(!sub.wait(*deadline).map_err(err)?),
        _ => Err(err("the guard belongs to another wait set".into())),
    }
}
