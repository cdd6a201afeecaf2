//! Network management (CiA 301, 7.2.8.3.1): the master's commands, one frame
//! on COB-ID 0 each, and the node states a heartbeat reports.

use crate::{CanFrame, NodeId, cob};

/// An NMT command's specifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Start = 0x01,
    Stop = 0x02,
    EnterPreOperational = 0x80,
    ResetNode = 0x81,
    ResetCommunication = 0x82,
}

/// The frame that sends `command` to `node` (`None`: to every node).
pub fn command(command: Command, node: Option<NodeId>) -> CanFrame {
    CanFrame::new(cob::NMT, &[command as u8, node.map_or(0, NodeId::get)])
}

/// A node's NMT state as its heartbeat (or boot-up message) says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// The boot-up message: the node has just (re)started and is pre-operational.
    BootUp,
    Stopped,
    Operational,
    PreOperational,
}

impl State {
    /// The state byte's meaning (the toggle bit, 0x80, of node guarding ignored).
    pub fn from_byte(b: u8) -> Option<Self> {
        match b & 0x7F {
            0x00 => Some(Self::BootUp),
            0x04 => Some(Self::Stopped),
            0x05 => Some(Self::Operational),
            0x7F => Some(Self::PreOperational),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::BootUp => "boot-up",
            Self::Stopped => "stopped",
            Self::Operational => "operational",
            Self::PreOperational => "pre-operational",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_two_bytes_on_cob_id_0() {
        let n = NodeId::new(0x21).unwrap();
        let f = command(Command::Start, Some(n));
        assert_eq!((f.id, f.payload()), (0, &[0x01, 0x21][..]));
        let f = command(Command::ResetCommunication, None);
        assert_eq!(f.payload(), &[0x82, 0x00]);
    }

    #[test]
    fn heartbeat_states_are_read_and_unknown_ones_refused() {
        assert_eq!(State::from_byte(0x00), Some(State::BootUp));
        assert_eq!(State::from_byte(0x05), Some(State::Operational));
        assert_eq!(State::from_byte(0x85), Some(State::Operational));
        assert_eq!(State::from_byte(0x7F), Some(State::PreOperational));
        assert_eq!(State::from_byte(0x04), Some(State::Stopped));
        assert_eq!(State::from_byte(0x03), None);
    }
}
