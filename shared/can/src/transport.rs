//! How frames reach a bus: the simulated one over iceoryx2 (`ipc`), the
//! kernel's socketcan (`socket`).

use msgs::CanFrame;

/// Moves frames to and from a bus; `recv_timeout` blocks (no polling) until a
/// frame arrives or the timeout passes.
pub trait Transport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError>;
    /// Deliver what was sent: the end of a burst (a bus that batches
    /// wake-ups wakes the other side here).
    fn flush(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
    /// Deliver what was sent without waking the other side, which takes it
    /// when the next burst wakes it (io's motor frames: the devices apply
    /// them at the next SYNC). A real bus cannot tell: a plain flush.
    fn flush_unannounced(&mut self) -> Result<(), TransportError> {
        self.flush()
    }
    fn recv_timeout(
        &mut self,
        timeout: std::time::Duration,
    ) -> Result<Option<CanFrame>, TransportError>;
    /// Whether a frame is waiting, if the transport can tell without a
    /// system call (shared memory); None: only `recv_timeout` can tell.
    fn ready(&mut self) -> Option<bool> {
        None
    }
    /// Whether the frame just received was the last of its sender's burst.
    /// Only a simulated bus can know; a real one never does (false), and the
    /// receiver waits for its deadline instead.
    fn burst_ended(&self) -> bool {
        false
    }
    /// Whether this transport marks the ends of bursts ([`Self::burst_ended`]).
    fn marks_bursts(&self) -> bool {
        false
    }
}

#[derive(Debug)]
pub struct TransportError(pub String);

impl std::fmt::Display for TransportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CAN transport: {}", self.0)
    }
}
impl std::error::Error for TransportError {}
