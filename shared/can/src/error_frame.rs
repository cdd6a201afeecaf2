//! The CAN controller's own state as socketcan reports it: error frames
//! (the ERR flag in the id word; the classes io acts on, as
//! `linux/can/error.h` defines them and the `socketcan` crate's `CanError`
//! decodes them): bus-off, the controller's error-passive and warning
//! levels and its return to error active, a restart after bus-off. Decoded
//! here, without a socket, so the rules are tested frame by frame and the
//! simulated bus can carry them too.

use msgs::CanFrame;

/// The error flag of socketcan's id word (`CAN_ERR_FLAG`).
pub const ERROR_FRAME_FLAG: u32 = 0x2000_0000;
/// Error classes in the id word (`CAN_ERR_CRTL`, `CAN_ERR_BUSOFF`, `CAN_ERR_RESTARTED`).
pub const ERR_CRTL: u32 = 0x0000_0004;
pub const ERR_BUSOFF: u32 = 0x0000_0040;
pub const ERR_RESTARTED: u32 = 0x0000_0100;
/// The classes io asks the socket for.
pub const ERR_MASK: u32 = ERR_CRTL | ERR_BUSOFF | ERR_RESTARTED;
/// `CAN_ERR_CRTL` details in data byte 1.
const CRTL_RX_WARNING: u8 = 0x04;
const CRTL_TX_WARNING: u8 = 0x08;
const CRTL_RX_PASSIVE: u8 = 0x10;
const CRTL_TX_PASSIVE: u8 = 0x20;
const CRTL_ACTIVE: u8 = 0x40;

/// What the controller said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerEvent {
    /// Too many errors: the controller left the bus (it sends and takes nothing).
    BusOff,
    /// Restarted after a bus-off (the kernel's `restart-ms` or by hand).
    Restarted,
    /// Its error counters passed 127: it still takes part, but signals its
    /// errors passively (a failing cable, a missing termination).
    ErrorPassive,
    /// Its error counters passed 96.
    ErrorWarning,
    /// Back to error active.
    Active,
}

impl ControllerEvent {
    /// The error frame that says it (the simulated bus's, the tests').
    pub fn frame(self) -> CanFrame {
        let (class, detail) = match self {
            Self::BusOff => (ERR_BUSOFF, 0),
            Self::Restarted => (ERR_RESTARTED, 0),
            Self::ErrorPassive => (ERR_CRTL, CRTL_RX_PASSIVE | CRTL_TX_PASSIVE),
            Self::ErrorWarning => (ERR_CRTL, CRTL_RX_WARNING | CRTL_TX_WARNING),
            Self::Active => (ERR_CRTL, CRTL_ACTIVE),
        };
        CanFrame::new(ERROR_FRAME_FLAG | class, &[0, detail, 0, 0, 0, 0, 0, 0])
    }
}

/// Whether `f` is an error frame (not a frame of the bus).
pub fn is_error_frame(f: &CanFrame) -> bool {
    f.id & ERROR_FRAME_FLAG != 0
}

/// What an error frame says of the controller; `None` for other frames
/// and for classes io does not act on (a lost arbitration, a protocol
/// violation: the frames' own checks and the heartbeats see their effect).
/// A frame with several classes says the gravest.
pub fn controller_event(f: &CanFrame) -> Option<ControllerEvent> {
    if !is_error_frame(f) {
        return None;
    }
    let detail = f.data[1];
    if f.id & ERR_BUSOFF != 0 {
        Some(ControllerEvent::BusOff)
    } else if f.id & ERR_RESTARTED != 0 {
        Some(ControllerEvent::Restarted)
    } else if f.id & ERR_CRTL == 0 {
        None
    } else if detail & (CRTL_RX_PASSIVE | CRTL_TX_PASSIVE) != 0 {
        Some(ControllerEvent::ErrorPassive)
    } else if detail & (CRTL_RX_WARNING | CRTL_TX_WARNING) != 0 {
        Some(ControllerEvent::ErrorWarning)
    } else if detail & CRTL_ACTIVE != 0 {
        Some(ControllerEvent::Active)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_frames_read_as_the_controllers_state_and_round_trip() {
        for e in [
            ControllerEvent::BusOff,
            ControllerEvent::Restarted,
            ControllerEvent::ErrorPassive,
            ControllerEvent::ErrorWarning,
            ControllerEvent::Active,
        ] {
            assert_eq!(controller_event(&e.frame()), Some(e));
        }
        // As cansend writes them (8 hex digits with the ERR flag).
        let bus_off = CanFrame::new(0x2000_0040, &[0; 8]);
        assert_eq!(controller_event(&bus_off), Some(ControllerEvent::BusOff));
        let rx_passive = CanFrame::new(0x2000_0004, &[0, 0x10, 0, 0, 0, 0, 0, 0]);
        assert_eq!(
            controller_event(&rx_passive),
            Some(ControllerEvent::ErrorPassive)
        );
        // A lost arbitration (class 0x02) is not acted on; a data frame is none.
        assert_eq!(controller_event(&CanFrame::new(0x2000_0002, &[0; 8])), None);
        assert_eq!(controller_event(&CanFrame::new(0x040, &[0; 8])), None);
        assert!(!is_error_frame(&CanFrame::new(0x181, &[0; 2])));
    }
}
