//! An expedited SDO client (CiA 301, 7.2.4.3): reads (upload) and writes
//! (download) of objects of up to 4 bytes, one transfer at a time, what
//! configuring a drive or an inclinometer at boot takes. The server's abort
//! ends a transfer with its code; so does silence beyond the timeout, which
//! the client tells the server with an abort of its own. Segmented and
//! block transfers are refused (an abort: `0x05040001`).

use crate::{CanFrame, NodeId, cob};

/// An object of the device's dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Object {
    pub index: u16,
    pub sub: u8,
}

impl std::fmt::Display for Object {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:04X}sub{}", self.index, self.sub)
    }
}

/// How a transfer ended badly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoError {
    /// The server aborted it with this code.
    Abort {
        node: NodeId,
        object: Object,
        code: u32,
    },
    /// No answer within the timeout (the client has aborted it).
    Timeout { node: NodeId, object: Object },
    /// The server answered with something this client does not speak
    /// (a segmented upload, an answer to another object, a bad length).
    Unexpected {
        node: NodeId,
        object: Object,
        what: String,
    },
    /// A new transfer while one is under way, or a write of 0 or more than 4 bytes.
    Refused {
        node: NodeId,
        object: Object,
        what: String,
    },
}

impl std::fmt::Display for SdoError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Abort { node, object, code } => write!(
                f,
                "{node}: SDO abort 0x{code:08X} ({}) on object {object}",
                abort_meaning(*code)
            ),
            Self::Timeout { node, object } => {
                write!(f, "{node}: no SDO answer on object {object} in time")
            }
            Self::Unexpected { node, object, what } => {
                write!(
                    f,
                    "{node}: unexpected SDO answer on object {object}: {what}"
                )
            }
            Self::Refused { node, object, what } => {
                write!(f, "{node}: SDO transfer of object {object} refused: {what}")
            }
        }
    }
}

impl std::error::Error for SdoError {}

/// CiA 301's abort codes (Table 22), the ones a device commonly gives.
pub fn abort_meaning(code: u32) -> &'static str {
    match code {
        0x0503_0000 => "toggle bit not alternated",
        0x0504_0000 => "SDO protocol timed out",
        0x0504_0001 => "command specifier not valid or unknown",
        0x0601_0000 => "unsupported access to an object",
        0x0601_0001 => "attempt to read a write only object",
        0x0601_0002 => "attempt to write a read only object",
        0x0602_0000 => "object does not exist in the object dictionary",
        0x0604_0041 => "object cannot be mapped to the PDO",
        0x0604_0042 => "the objects to be mapped would exceed the PDO length",
        0x0607_0010 => "data type does not match, length of service parameter does not match",
        0x0609_0011 => "sub-index does not exist",
        0x0609_0030 => "invalid value for parameter",
        0x0609_0031 => "value of parameter written too high",
        0x0609_0032 => "value of parameter written too low",
        0x0800_0000 => "general error",
        0x0800_0020 => "data cannot be transferred or stored to the application",
        0x0800_0021 => "data cannot be transferred because of local control",
        0x0800_0022 => "data cannot be transferred because of the present device state",
        _ => "unknown abort code",
    }
}

/// What a finished transfer gives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Done {
    /// An upload's data (1 to 4 bytes, little-endian as on the bus).
    Uploaded {
        object: Object,
        data: Vec<u8>,
    },
    Downloaded {
        object: Object,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pending {
    Upload(Object, f64),
    Download(Object, f64),
}

/// One node's SDO client.
#[derive(Debug, Clone)]
pub struct Client {
    node: NodeId,
    timeout_s: f64,
    pending: Option<Pending>,
}

const ABORT: u8 = 0x80;
const INVALID_COMMAND: u32 = 0x0504_0001;
const TIMED_OUT: u32 = 0x0504_0000;

fn request(node: NodeId, cs: u8, object: Object, data: &[u8]) -> CanFrame {
    let mut b = [0u8; 8];
    b[0] = cs;
    b[1..3].copy_from_slice(&object.index.to_le_bytes());
    b[3] = object.sub;
    b[4..4 + data.len()].copy_from_slice(data);
    CanFrame::new(cob::sdo_rx(node), &b)
}

fn abort(node: NodeId, object: Object, code: u32) -> CanFrame {
    request(node, ABORT, object, &code.to_le_bytes())
}

impl Client {
    pub fn new(node: NodeId, timeout_s: f64) -> Self {
        Self {
            node,
            timeout_s,
            pending: None,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    pub fn busy(&self) -> bool {
        self.pending.is_some()
    }

    fn refuse(&self, object: Object, what: &str) -> SdoError {
        SdoError::Refused {
            node: self.node,
            object,
            what: what.into(),
        }
    }

    /// Read `object`: the request to send.
    pub fn upload(&mut self, object: Object, now_s: f64) -> Result<CanFrame, SdoError> {
        if self.busy() {
            return Err(self.refuse(object, "another transfer is under way"));
        }
        self.pending = Some(Pending::Upload(object, now_s));
        Ok(request(self.node, 0x40, object, &[]))
    }

    /// Write `data` (1 to 4 bytes, little-endian) to `object`: the request to send.
    pub fn download(
        &mut self,
        object: Object,
        data: &[u8],
        now_s: f64,
    ) -> Result<CanFrame, SdoError> {
        if self.busy() {
            return Err(self.refuse(object, "another transfer is under way"));
        }
        if data.is_empty() || data.len() > 4 {
            return Err(self.refuse(
                object,
                &format!("{} bytes: expedited is 1 to 4", data.len()),
            ));
        }
        self.pending = Some(Pending::Download(object, now_s));
        // ccs 1, expedited, size indicated, n = 4 - len unused bytes.
        let cs = 0x23 | (((4 - data.len()) as u8) << 2);
        Ok(request(self.node, cs, object, data))
    }

    /// A frame from the bus. `None`: not this transfer's. Otherwise how it
    /// ended, and a frame to send back (an abort) where the answer was not
    /// one this client speaks.
    pub fn on_frame(
        &mut self,
        frame: &CanFrame,
    ) -> Option<(Result<Done, SdoError>, Option<CanFrame>)> {
        if frame.id != cob::sdo_tx(self.node) {
            return None;
        }
        let pending = self.pending?;
        let (Pending::Upload(object, _) | Pending::Download(object, _)) = pending;
        let p = frame.payload();
        let node = self.node;
        let unexpected = |what: String| SdoError::Unexpected { node, object, what };
        if p.len() != 8 {
            self.pending = None;
            return Some((
                Err(unexpected(format!("{} bytes, not 8", p.len()))),
                Some(abort(node, object, INVALID_COMMAND)),
            ));
        }
        let answered = Object {
            index: u16::from_le_bytes([p[1], p[2]]),
            sub: p[3],
        };
        let cs = p[0];
        if cs == ABORT {
            // An abort ends the one transfer in flight, whatever object it
            // names: a server that cannot parse a request aborts with its
            // own multiplexer (often 0), and waiting would only time out.
            self.pending = None;
            let code = u32::from_le_bytes([p[4], p[5], p[6], p[7]]);
            return Some((Err(SdoError::Abort { node, object, code }), None));
        }
        if answered != object {
            // An answer to another transfer (a late one): not ours; keep waiting.
            return None;
        }
        self.pending = None;
        let out = match (pending, cs >> 5) {
            (Pending::Download(..), 3) => Ok(Done::Downloaded { object }),
            (Pending::Upload(..), 2) if cs & 0x02 != 0 => {
                // Expedited: the size indicated (s) or all four bytes.
                let len = if cs & 0x01 != 0 {
                    4 - usize::from((cs >> 2) & 0x03)
                } else {
                    4
                };
                Ok(Done::Uploaded {
                    object,
                    data: p[4..4 + len].to_vec(),
                })
            }
            (Pending::Upload(..), 2) => {
                return Some((
                    Err(unexpected("a segmented upload (more than 4 bytes)".into())),
                    Some(abort(node, object, INVALID_COMMAND)),
                ));
            }
            _ => {
                return Some((
                    Err(unexpected(format!("command specifier 0x{cs:02X}"))),
                    Some(abort(node, object, INVALID_COMMAND)),
                ));
            }
        };
        Some((out, None))
    }

    /// The passing of time: a transfer unanswered beyond the timeout ends,
    /// with the abort to send the server.
    pub fn poll(&mut self, now_s: f64) -> Option<(SdoError, CanFrame)> {
        let (Pending::Upload(object, since) | Pending::Download(object, since)) = self.pending?;
        if now_s - since <= self.timeout_s {
            return None;
        }
        self.pending = None;
        Some((
            SdoError::Timeout {
                node: self.node,
                object,
            },
            abort(self.node, object, TIMED_OUT),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NODE: u8 = 0x21;
    const IDENTITY_VENDOR: Object = Object {
        index: 0x1018,
        sub: 1,
    };

    fn client() -> Client {
        Client::new(NodeId::new(NODE).unwrap(), 0.1)
    }

    fn answer(bytes: [u8; 8]) -> CanFrame {
        CanFrame::new(0x580 + u32::from(NODE), &bytes)
    }

    /// Issue 34, deviation 7: a server that aborts naming another object
    /// (CANopenNode answers a request it cannot parse with its own
    /// multiplexer) ends the transfer at once; it used to be dropped, and
    /// the client waited for its timeout.
    #[test]
    fn an_abort_naming_another_object_ends_the_transfer_in_flight() {
        let mut c = client();
        c.upload(IDENTITY_VENDOR, 0.0).unwrap();
        let abort = answer([0x80, 0x00, 0x00, 0x00, 0x01, 0x00, 0x04, 0x05]);
        let (done, reply) = c.on_frame(&abort).expect("the abort is this transfer's");
        assert_eq!(
            done,
            Err(SdoError::Abort {
                node: NodeId::new(NODE).unwrap(),
                object: IDENTITY_VENDOR,
                code: 0x0504_0001
            })
        );
        assert!(reply.is_none() && !c.busy(), "no abort answers an abort");
        // A late answer naming another object is still not ours.
        c.upload(IDENTITY_VENDOR, 0.0).unwrap();
        assert!(
            c.on_frame(&answer([0x43, 0x00, 0x10, 0, 1, 2, 3, 4]))
                .is_none()
        );
        assert!(c.busy());
    }

    #[test]
    fn an_upload_reads_the_vendor_id_frame_by_frame() {
        let mut c = client();
        let req = c.upload(IDENTITY_VENDOR, 0.0).unwrap();
        assert_eq!(req.id, 0x621);
        assert_eq!(req.payload(), &[0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0]);
        // Another node's answer, or one to another object, is not ours.
        assert!(
            c.on_frame(&CanFrame::new(0x5A2, &[0x43, 0x18, 0x10, 1, 1, 2, 3, 4]))
                .is_none()
        );
        assert!(
            c.on_frame(&answer([0x43, 0x00, 0x10, 0, 1, 2, 3, 4]))
                .is_none()
        );
        let (done, reply) = c
            .on_frame(&answer([0x43, 0x18, 0x10, 0x01, 0x9A, 0x02, 0x00, 0x00]))
            .unwrap();
        assert_eq!(
            done,
            Ok(Done::Uploaded {
                object: IDENTITY_VENDOR,
                data: vec![0x9A, 0x02, 0, 0]
            })
        );
        assert!(reply.is_none() && !c.busy());
        // One byte indicated (0x4F): one byte given.
        c.upload(
            Object {
                index: 0x6061,
                sub: 0,
            },
            0.0,
        )
        .unwrap();
        let (done, _) = c
            .on_frame(&answer([0x4F, 0x61, 0x60, 0, 10, 0, 0, 0]))
            .unwrap();
        assert_eq!(
            done,
            Ok(Done::Uploaded {
                object: Object {
                    index: 0x6061,
                    sub: 0
                },
                data: vec![10]
            })
        );
    }

    #[test]
    fn a_download_writes_one_to_four_bytes_with_the_size_indicated() {
        let mut c = client();
        let mode = Object {
            index: 0x6060,
            sub: 0,
        };
        let req = c.download(mode, &[10], 0.0).unwrap();
        assert_eq!(req.payload(), &[0x2F, 0x60, 0x60, 0x00, 10, 0, 0, 0]);
        let (done, _) = c
            .on_frame(&answer([0x60, 0x60, 0x60, 0, 0, 0, 0, 0]))
            .unwrap();
        assert_eq!(done, Ok(Done::Downloaded { object: mode }));
        let hb = Object {
            index: 0x1017,
            sub: 0,
        };
        let written = Ok(Done::Downloaded { object: hb });
        assert_eq!(c.download(hb, &[100, 0], 0.0).unwrap().payload()[0], 0x2B);
        let (done, _) = c
            .on_frame(&answer([0x60, 0x17, 0x10, 0, 0, 0, 0, 0]))
            .unwrap();
        assert_eq!(done, written);
        assert_eq!(
            c.download(hb, &[1, 2, 3, 4], 0.0).unwrap().payload()[0],
            0x23
        );
        let (done, _) = c
            .on_frame(&answer([0x60, 0x17, 0x10, 0, 0, 0, 0, 0]))
            .unwrap();
        assert_eq!(done, written);
        assert!(matches!(
            c.download(hb, &[], 0.0),
            Err(SdoError::Refused { .. })
        ));
        assert!(matches!(
            c.download(hb, &[0; 5], 0.0),
            Err(SdoError::Refused { .. })
        ));
    }

    #[test]
    fn an_abort_ends_the_transfer_with_its_code_named() {
        let mut c = client();
        let mode = Object {
            index: 0x6060,
            sub: 0,
        };
        c.download(mode, &[10], 0.0).unwrap();
        let (done, reply) = c
            .on_frame(&answer([0x80, 0x60, 0x60, 0, 0x30, 0x00, 0x09, 0x06]))
            .unwrap();
        let e = done.unwrap_err();
        assert_eq!(
            e,
            SdoError::Abort {
                node: NodeId::new(NODE).unwrap(),
                object: mode,
                code: 0x0609_0030
            }
        );
        assert_eq!(
            e.to_string(),
            "node 33: SDO abort 0x06090030 (invalid value for parameter) on object 0x6060sub0"
        );
        assert!(reply.is_none() && !c.busy());
    }

    #[test]
    fn silence_times_out_and_the_client_aborts() {
        let mut c = client();
        c.upload(IDENTITY_VENDOR, 1.0).unwrap();
        assert!(c.poll(1.09).is_none(), "within 0.1 s");
        let (e, frame) = c.poll(1.11).unwrap();
        assert_eq!(
            e.to_string(),
            "node 33: no SDO answer on object 0x1018sub1 in time"
        );
        assert_eq!(
            frame.payload(),
            &[0x80, 0x18, 0x10, 0x01, 0x00, 0x00, 0x04, 0x05]
        );
        assert!(!c.busy() && c.poll(2.0).is_none());
        // A late answer after the timeout is no one's.
        assert!(
            c.on_frame(&answer([0x43, 0x18, 0x10, 1, 1, 2, 3, 4]))
                .is_none()
        );
    }

    #[test]
    fn a_segmented_or_garbled_answer_is_refused_with_an_abort() {
        let mut c = client();
        c.upload(
            Object {
                index: 0x1008,
                sub: 0,
            },
            0.0,
        )
        .unwrap();
        let (done, reply) = c
            .on_frame(&answer([0x41, 0x08, 0x10, 0, 20, 0, 0, 0]))
            .unwrap();
        assert!(matches!(done, Err(SdoError::Unexpected { .. })));
        assert_eq!(reply.unwrap().payload()[..4], [0x80, 0x08, 0x10, 0]);
        c.upload(IDENTITY_VENDOR, 0.0).unwrap();
        let (done, _) = c.on_frame(&CanFrame::new(0x5A1, &[0x43, 0x18])).unwrap();
        assert!(done.unwrap_err().to_string().contains("2 bytes, not 8"));
        assert!(c.upload(IDENTITY_VENDOR, 0.0).is_ok());
        assert!(matches!(
            c.upload(IDENTITY_VENDOR, 0.0),
            Err(SdoError::Refused { .. })
        ));
    }
}
