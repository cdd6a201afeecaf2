//! Emergency messages (CiA 301, 7.2.7): a device tells a fault (or its end)
//! once, on its EMCY COB-ID: error code, error register, 5 vendor bytes.

use crate::{CanFrame, NodeId, cob};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    pub node: NodeId,
    /// CiA 301 Table 21 (and the device profile's): 0x0000 is "error reset
    /// or no error", the fault cleared.
    pub code: u16,
    /// Object 0x1001: bit 0 generic, 1 current, 2 voltage, 3 temperature, ...
    pub register: u8,
    pub vendor: [u8; 5],
}

impl Emergency {
    /// `frame` as `node`'s emergency message: `None` if it is not one (a
    /// SYNC shares 0x080; an EMCY has 8 bytes).
    pub fn parse(frame: &CanFrame, node: NodeId) -> Option<Self> {
        let p = frame.payload();
        if frame.id != cob::emcy(node) || p.len() != 8 {
            return None;
        }
        let mut vendor = [0u8; 5];
        vendor.copy_from_slice(&p[3..8]);
        Some(Self {
            node,
            code: u16::from_le_bytes([p[0], p[1]]),
            register: p[2],
            vendor,
        })
    }

    /// The frame a device sends (the simulated devices' side).
    pub fn frame(&self) -> CanFrame {
        let c = self.code.to_le_bytes();
        let v = self.vendor;
        CanFrame::new(
            cob::emcy(self.node),
            &[c[0], c[1], self.register, v[0], v[1], v[2], v[3], v[4]],
        )
    }

    /// The fault cleared (code 0x0000).
    pub fn is_reset(&self) -> bool {
        self.code == 0
    }

    /// What the code means, by its class (CiA 301 Table 21; CiA 402's
    /// common ones by name).
    pub fn meaning(&self) -> &'static str {
        match self.code {
            0x0000 => "error reset or no error",
            0x2310 => "continuous over-current (output)",
            0x3210 => "DC link over-voltage",
            0x3220 => "DC link under-voltage",
            0x4310 => "excess temperature of the drive",
            0x5530 => "EEPROM or data storage",
            0x8110 => "CAN overrun (objects lost)",
            0x8120 => "CAN in error passive mode",
            0x8130 => "life guard or heartbeat error",
            0x8140 => "recovered from bus off",
            0x8611 => "following error",
            0xFF00..=0xFFFF => "device specific",
            c => match c >> 12 {
                0x1 => "generic error",
                0x2 => "current",
                0x3 => "voltage",
                0x4 => "temperature",
                0x5 => "device hardware",
                0x6 => "device software",
                0x7 => "additional modules",
                0x8 => "monitoring (communication or control)",
                0x9 => "external error",
                0xF => "additional functions",
                _ => "unknown",
            },
        }
    }
}

impl std::fmt::Display for Emergency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: EMCY 0x{:04X} ({}), error register 0x{:02X}",
            self.node,
            self.code,
            self.meaning(),
            self.register
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drives_over_current_and_its_reset_round_trip() {
        let node = NodeId::new(0x11).unwrap();
        let e = Emergency {
            node,
            code: 0x2310,
            register: 0x03,
            vendor: [1, 2, 3, 4, 5],
        };
        let f = e.frame();
        assert_eq!(f.id, 0x091);
        assert_eq!(f.payload(), &[0x10, 0x23, 0x03, 1, 2, 3, 4, 5]);
        assert_eq!(Emergency::parse(&f, node), Some(e));
        assert_eq!(
            e.to_string(),
            "node 17: EMCY 0x2310 (continuous over-current (output)), error register 0x03"
        );
        let reset = Emergency::parse(&CanFrame::new(0x091, &[0; 8]), node).unwrap();
        assert!(reset.is_reset());
        assert_eq!(
            Emergency { code: 0x4310, ..e }.meaning(),
            "excess temperature of the drive"
        );
        assert_eq!(Emergency { code: 0x4210, ..e }.meaning(), "temperature");
    }

    #[test]
    fn a_sync_or_another_nodes_frame_is_no_emergency() {
        let node = NodeId::new(0x11).unwrap();
        assert!(Emergency::parse(&CanFrame::new(0x080, &[1, 0, 0, 0]), node).is_none());
        assert!(Emergency::parse(&CanFrame::new(0x092, &[0; 8]), node).is_none());
        assert!(Emergency::parse(&CanFrame::new(0x091, &[0; 4]), node).is_none());
    }
}
