//! The simulated CAN bus: two topics of `msgs::CanFrame` behind `can::Transport`.

use super::*;

/// Which end of the simulated CAN bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanSide {
    /// io: sends SYNC and commands, receives sensor frames.
    Gateway,
    /// The simulated devices: the other way round.
    Devices,
}

/// The simulated CAN bus carried over iceoryx2.
///
/// What a sender flushes at once is a burst (the devices' answer to a SYNC,
/// io's command frames); its last frame carries [`BURST_END`] in a reserved
/// byte, so the receiver knows the burst is over without waiting for a
/// deadline. A real bus cannot tell; its [`can::Transport::burst_ended`] is
/// always false and io waits for its sensor window instead.
pub struct SimCan {
    pub(crate) tx: Publisher<msgs::CanFrame>,
    pub(crate) rx: Subscriber<msgs::CanFrame>,
    /// The last frame sent, published by the next send or marked by flush.
    pub(crate) pending: Option<msgs::CanFrame>,
    pub(crate) burst_ended: bool,
}

/// Marks the last frame of a burst on the simulated bus (`_reserved[0]`).
pub const BURST_END: u8 = 1;

impl SimCan {
    fn publish(&self, frame: msgs::CanFrame) -> Result<(), can::TransportError> {
        self.tx
            .send_quietly(frame)
            .map_err(|e| can::TransportError(e.to_string()))
    }
}

impl can::Transport for SimCan {
    /// Frames are published one behind, so that [`can::Transport::flush`]
    /// can mark the last of a burst; flush publishes it and wakes the other side.
    fn send(&mut self, frame: &msgs::CanFrame) -> Result<(), can::TransportError> {
        let mut f = *frame;
        f._reserved[0] = 0;
        match self.pending.replace(f) {
            Some(previous) => self.publish(previous),
            None => Ok(()),
        }
    }

    fn flush(&mut self) -> Result<(), can::TransportError> {
        self.flush_unannounced()?;
        self.tx
            .notify()
            .map_err(|e| can::TransportError(e.to_string()))
    }

    fn flush_unannounced(&mut self) -> Result<(), can::TransportError> {
        if let Some(mut last) = self.pending.take() {
            last._reserved[0] = BURST_END;
            self.publish(last)?;
        }
        Ok(())
    }

    fn recv_timeout(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<msgs::CanFrame>, can::TransportError> {
        let got = self
            .rx
            .recv_timeout(timeout)
            .map_err(|e| can::TransportError(e.to_string()))?;
        Ok(got.map(|mut f| {
            self.burst_ended = f._reserved[0] == BURST_END;
            f._reserved[0] = 0;
            f
        }))
    }

    fn ready(&mut self) -> Option<bool> {
        Some(self.rx.has_sample().unwrap_or(true))
    }

    fn burst_ended(&self) -> bool {
        self.burst_ended
    }

    fn marks_bursts(&self) -> bool {
        true
    }
}
