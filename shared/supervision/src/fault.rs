//! The faults a supervisor carries out on its own processes: SIGKILL, or
//! SIGSTOP for a while and then SIGCONT. A scenario schedules them (the lab)
//! or `chair fault` asks for them on the `faults` topic (only heard where
//! `faults.enabled`); every other fault belongs to the devices.

use msgs::{FaultRequest, ServiceId};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProcessFaultKind {
    Kill,
    Stall { duration_s: f64 },
}

/// A fault of one service's process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessFault {
    pub service: ServiceId,
    pub kind: ProcessFaultKind,
}

impl ProcessFault {
    /// The process fault a request asks for; None for a device's fault, an
    /// unknown code, or a stall without a positive, finite duration.
    pub fn from_request(r: &FaultRequest) -> Option<Self> {
        let service = *FaultRequest::SERVICES.get(usize::from(r.target))?;
        let kind = match r.kind {
            FaultRequest::KILL => ProcessFaultKind::Kill,
            FaultRequest::STALL if r.duration_s.is_finite() && r.duration_s > 0.0 => {
                ProcessFaultKind::Stall {
                    duration_s: r.duration_s,
                }
            }
            _ => return None,
        };
        Some(Self { service, kind })
    }

    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            ProcessFaultKind::Kill => "kill",
            ProcessFaultKind::Stall { .. } => "stall",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(target: u8, kind: u8, duration_s: f64) -> FaultRequest {
        FaultRequest {
            target,
            kind,
            duration_s,
            ..FaultRequest::default()
        }
    }

    #[test]
    fn kills_and_stalls_of_services_are_read_everything_else_is_not() {
        assert_eq!(
            ProcessFault::from_request(&request(2, FaultRequest::KILL, 0.0)),
            Some(ProcessFault {
                service: ServiceId::Controller,
                kind: ProcessFaultKind::Kill
            })
        );
        assert_eq!(
            ProcessFault::from_request(&request(0, FaultRequest::STALL, 1.5)).map(|f| f.kind),
            Some(ProcessFaultKind::Stall { duration_s: 1.5 })
        );
        // A stall needs a duration; a sensor (target 5) is a device's; kind 7 is a device fault.
        for r in [
            request(0, FaultRequest::STALL, 0.0),
            request(0, FaultRequest::STALL, f64::NAN),
            request(5, FaultRequest::KILL, 0.0),
            request(1, 7, 1.0),
        ] {
            assert_eq!(ProcessFault::from_request(&r), None, "{r:?}");
        }
    }
}
