//! The kernel socketcan transport (a real bus or vcan). Reads block in the
//! kernel (poll with a timeout) until a frame arrives: no busy polling.

use crate::{Transport, TransportError};
use msgs::CanFrame;
use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};
use std::time::Duration;

pub struct SocketTransport {
    socket: CanSocket,
    interface: String,
}

impl SocketTransport {
    pub fn open(interface: &str) -> Result<Self, TransportError> {
        let socket = CanSocket::open(interface).map_err(|e| {
            TransportError(format!("cannot open socketcan interface {interface}: {e}"))
        })?;
        // The controller's own state (bus-off, error passive, restarted)
        // comes as error frames (crate::error_frame).
        socket
            .set_error_filter(crate::error_frame::ERR_MASK)
            .map_err(|e| TransportError(format!("{interface}: error frames: {e}")))?;
        Ok(Self {
            socket,
            interface: interface.to_string(),
        })
    }
}

impl Transport for SocketTransport {
    fn send(&mut self, f: &CanFrame) -> Result<(), TransportError> {
        let id = u16::try_from(f.id)
            .ok()
            .and_then(StandardId::new)
            .ok_or_else(|| TransportError(format!("id {:#x} is not an 11-bit identifier", f.id)))?;
        let frame = socketcan::CanFrame::new(id, f.payload())
            .ok_or_else(|| TransportError(format!("frame {:#x} has more than 8 bytes", f.id)))?;
        self.socket
            .write_frame(&frame)
            .map_err(|e| TransportError(format!("{}: write: {e}", self.interface)))
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, TransportError> {
        match self.socket.read_frame_timeout(timeout) {
            // An error frame keeps its flag and class bits (its id word).
            Ok(frame @ socketcan::CanFrame::Error(_)) => {
                Ok(Some(CanFrame::new(frame.id_word(), frame.data())))
            }
            Ok(frame) => Ok(Some(CanFrame::new(frame.raw_id(), frame.data()))),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(None),
            Err(e) => Err(TransportError(format!("{}: read: {e}", self.interface))),
        }
    }
}
