//! A node's id and the predefined connection set's COB-IDs it gives.

/// A CANopen node id (1..=127).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

impl NodeId {
    /// A node id, or `None` outside 1..=127.
    pub const fn new(id: u8) -> Option<Self> {
        if id >= 1 && id <= 127 {
            Some(Self(id))
        } else {
            None
        }
    }

    pub const fn get(self) -> u8 {
        self.0
    }
}

impl std::fmt::Display for NodeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "node {}", self.0)
    }
}

/// The predefined connection set's COB-IDs (CiA 301, 7.3.5).
pub mod cob {
    use super::NodeId;

    pub const NMT: u32 = 0x000;
    pub const SYNC: u32 = 0x080;

    pub const fn emcy(node: NodeId) -> u32 {
        0x080 + node.0 as u32
    }
    /// Transmit PDO `n` (1..=4) of a node: the device's data to the master.
    pub const fn tpdo(n: u8, node: NodeId) -> u32 {
        0x080 + 0x100 * n as u32 + node.0 as u32
    }
    /// Receive PDO `n` (1..=4): the master's data to the device.
    pub const fn rpdo(n: u8, node: NodeId) -> u32 {
        0x100 + 0x100 * n as u32 + node.0 as u32
    }
    /// SDO server to client (the device's response).
    pub const fn sdo_tx(node: NodeId) -> u32 {
        0x580 + node.0 as u32
    }
    /// SDO client to server (the master's request).
    pub const fn sdo_rx(node: NodeId) -> u32 {
        0x600 + node.0 as u32
    }
    pub const fn heartbeat(node: NodeId) -> u32 {
        0x700 + node.0 as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids_are_1_to_127_and_cob_ids_follow_the_predefined_set() {
        assert!(NodeId::new(0).is_none() && NodeId::new(128).is_none());
        let n = NodeId::new(0x11).unwrap();
        assert_eq!(cob::emcy(n), 0x091);
        assert_eq!(cob::tpdo(1, n), 0x191);
        assert_eq!(cob::tpdo(2, n), 0x291);
        assert_eq!(cob::rpdo(1, n), 0x211);
        assert_eq!(cob::sdo_tx(n), 0x591);
        assert_eq!(cob::sdo_rx(n), 0x611);
        assert_eq!(cob::heartbeat(n), 0x711);
    }
}
