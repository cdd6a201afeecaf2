//! The CiA 402 drive state machine (IEC 61800-7-201, 4.2.2 "Power drive
//! system state machine"), master side: a statusword read as the drive's
//! state, and the controlword that takes it one step towards where the
//! master wants it. The boot enables a drive with Shutdown, Switch on and
//! Enable operation; the safe stop is Quick stop (with the parking brake);
//! a drive in Fault comes back through Fault reset, a rising edge of bit 7.

/// The drive's state, from the statusword's bits 0-3, 5 and 6.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl State {
    /// The state a statusword says (`None`: a pattern the profile does not define).
    pub fn from_statusword(sw: u16) -> Option<Self> {
        // Bits: 0 ready to switch on, 1 switched on, 2 operation enabled,
        // 3 fault, 5 quick stop (active low), 6 switch on disabled.
        let masked_6f = sw & 0x6F;
        let masked_4f = sw & 0x4F;
        Some(match (masked_4f, masked_6f) {
            (0x00, _) => Self::NotReadyToSwitchOn,
            (0x40, _) => Self::SwitchOnDisabled,
            (_, 0x21) => Self::ReadyToSwitchOn,
            (_, 0x23) => Self::SwitchedOn,
            (_, 0x27) => Self::OperationEnabled,
            (_, 0x07) => Self::QuickStopActive,
            (0x0F, _) => Self::FaultReactionActive,
            (0x08, _) => Self::Fault,
            _ => return None,
        })
    }

    /// The statusword a drive in this state reports (the simulated drives' side).
    pub fn statusword(self) -> u16 {
        match self {
            Self::NotReadyToSwitchOn => 0x0000,
            Self::SwitchOnDisabled => 0x0040,
            Self::ReadyToSwitchOn => 0x0021,
            Self::SwitchedOn => 0x0023,
            Self::OperationEnabled => 0x0027,
            Self::QuickStopActive => 0x0007,
            Self::FaultReactionActive => 0x000F,
            Self::Fault => 0x0008,
        }
    }
}

/// Controlword commands (bits 0-3 and 7).
pub mod controlword {
    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON: u16 = 0x0007;
    pub const ENABLE_OPERATION: u16 = 0x000F;
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    /// Its rising edge resets a fault: sent after a word without it.
    pub const FAULT_RESET: u16 = 0x0080;
}

/// The controlword that takes a drive in `state` one step towards
/// Operation enabled; `None` where there is nothing to send but to wait
/// (not ready yet, a fault reaction under way) or it is there. From Fault,
/// Fault reset (the caller sends a word without bit 7 first: the edge).
pub fn towards_operation(state: State) -> Option<u16> {
    use controlword::*;
    match state {
        State::NotReadyToSwitchOn | State::FaultReactionActive | State::OperationEnabled => None,
        State::Fault => Some(FAULT_RESET),
        State::SwitchOnDisabled => Some(SHUTDOWN),
        // Transition 12 (Disable voltage): the way out every quick stop
        // option code allows (16, back to enabled, only some do).
        State::QuickStopActive => Some(DISABLE_VOLTAGE),
        State::ReadyToSwitchOn => Some(SWITCH_ON),
        State::SwitchedOn => Some(ENABLE_OPERATION),
    }
}

/// A simulated drive's state machine (the slave side): the state a
/// controlword takes it to from `state`, as the profile's transitions go
/// (a Fault is left on bit 7 set: the slave tracking the edge is the caller's).
pub fn transition(state: State, cw: u16) -> State {
    use State::*;
    let cmd = cw & 0x8F;
    if state == Fault {
        return if cmd & 0x80 != 0 {
            SwitchOnDisabled
        } else {
            Fault
        };
    }
    let disable_voltage = cmd & 0x02 == 0;
    let quick_stop = cmd & 0x06 == 0x02;
    match state {
        NotReadyToSwitchOn | FaultReactionActive | Fault => state,
        _ if disable_voltage && state != QuickStopActive => SwitchOnDisabled,
        OperationEnabled | QuickStopActive if quick_stop => QuickStopActive,
        ReadyToSwitchOn | SwitchedOn if quick_stop => SwitchOnDisabled,
        QuickStopActive if disable_voltage => SwitchOnDisabled,
        SwitchOnDisabled if cmd & 0x07 == 0x06 => ReadyToSwitchOn,
        ReadyToSwitchOn | SwitchedOn | OperationEnabled if cmd & 0x07 == 0x06 => ReadyToSwitchOn,
        ReadyToSwitchOn if cmd & 0x0F == 0x07 => SwitchedOn,
        ReadyToSwitchOn | SwitchedOn if cmd & 0x0F == 0x0F => OperationEnabled,
        OperationEnabled if cmd & 0x0F == 0x07 => SwitchedOn,
        SwitchedOn if cmd & 0x0F == 0x07 => SwitchedOn,
        OperationEnabled if cmd & 0x0F == 0x0F => OperationEnabled,
        s => s,
    }
}

/// A simulated drive's state machine (the slave side) with the fault
/// reset's edge: a Fault is left on bit 7 rising, not on bit 7 held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Drive {
    state: State,
    last_controlword: u16,
}

impl Default for Drive {
    fn default() -> Self {
        Self::new()
    }
}

impl Drive {
    /// Powered up: switch on disabled (after its own initialisation).
    pub const fn new() -> Self {
        Self {
            state: State::SwitchOnDisabled,
            last_controlword: 0,
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// A controlword from the master: the state it leads to.
    pub fn controlword(&mut self, cw: u16) -> State {
        let rising_reset = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.state = match self.state {
            State::Fault if rising_reset => State::SwitchOnDisabled,
            State::Fault => State::Fault,
            s => transition(s, cw & !0x80),
        };
        self.last_controlword = cw;
        self.state
    }

    /// A fault of the drive's own (over-current, over-temperature).
    pub fn fault(&mut self) {
        self.state = State::Fault;
    }

    /// Whether it applies torque.
    pub fn enabled(&self) -> bool {
        self.state == State::OperationEnabled
    }
}

/// What the master wants of a drive this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Want {
    /// Operation enabled (from Fault only by a reset the caller allows).
    Operation,
    /// The safe stop: Quick stop (valid in every state; a drive in Fault
    /// ignores it).
    QuickStop,
}

/// The master's side of one drive in operation: each cycle, from the
/// state its statusword said, the controlword to send. A fault reset is a
/// rising edge of bit 7: a word without it goes first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Enabler {
    last: u16,
}

impl Default for Enabler {
    fn default() -> Self {
        Self::new()
    }
}

impl Enabler {
    /// After the boot, which left the drive in Operation enabled.
    pub const fn new() -> Self {
        Self {
            last: controlword::ENABLE_OPERATION,
        }
    }

    /// The controlword for this cycle. `state`: what this cycle's
    /// statusword said (`None`: none came, or a pattern the profile does
    /// not define: the last word again, never a new reset edge).
    /// `reset`: a drive in Fault may be reset now.
    pub fn controlword(&mut self, state: Option<State>, want: Want, reset: bool) -> u16 {
        use controlword::*;
        let held = self.last & !FAULT_RESET;
        let cw = match (want, state) {
            (Want::QuickStop, Some(State::Fault)) | (_, Some(State::FaultReactionActive)) => {
                DISABLE_VOLTAGE
            }
            (Want::QuickStop, _) => QUICK_STOP,
            (Want::Operation, None) => held,
            (Want::Operation, Some(State::Fault)) if reset && self.last & FAULT_RESET == 0 => {
                FAULT_RESET
            }
            (Want::Operation, Some(State::Fault)) => DISABLE_VOLTAGE,
            (Want::Operation, Some(State::OperationEnabled)) => ENABLE_OPERATION,
            (Want::Operation, Some(s)) => towards_operation(s).unwrap_or(DISABLE_VOLTAGE),
        };
        self.last = cw;
        cw
    }

    /// The word sent last.
    pub fn last(&self) -> u16 {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuswords_read_as_the_profiles_states_and_back() {
        for s in [
            State::NotReadyToSwitchOn,
            State::SwitchOnDisabled,
            State::ReadyToSwitchOn,
            State::SwitchedOn,
            State::OperationEnabled,
            State::QuickStopActive,
            State::FaultReactionActive,
            State::Fault,
        ] {
            assert_eq!(State::from_statusword(s.statusword()), Some(s));
            // Bits the state does not use (voltage enabled, remote, target
            // reached, warning) change nothing.
            assert_eq!(
                State::from_statusword(s.statusword() | 0x0610),
                Some(s),
                "{s:?}"
            );
        }
        assert_eq!(
            State::from_statusword(0x0027),
            Some(State::OperationEnabled)
        );
        assert_eq!(State::from_statusword(0x0003), None);
    }

    #[test]
    fn a_drive_is_enabled_in_three_words_and_a_fault_is_reset_on_its_edge() {
        let mut s = State::SwitchOnDisabled;
        let mut words = Vec::new();
        while let Some(cw) = towards_operation(s) {
            words.push(cw);
            s = transition(s, cw);
            assert!(words.len() < 10, "stuck at {s:?}");
        }
        assert_eq!(s, State::OperationEnabled);
        assert_eq!(
            words,
            [
                controlword::SHUTDOWN,
                controlword::SWITCH_ON,
                controlword::ENABLE_OPERATION
            ]
        );
        // Quick stop before the drive is enabled: voltage off.
        assert_eq!(
            transition(State::SwitchedOn, controlword::QUICK_STOP),
            State::SwitchOnDisabled
        );
        // The safe stop: Quick stop, then Disable voltage.
        let s = transition(State::OperationEnabled, controlword::QUICK_STOP);
        assert_eq!(s, State::QuickStopActive);
        assert_eq!(
            transition(s, controlword::DISABLE_VOLTAGE),
            State::SwitchOnDisabled
        );
        // A fault: reset, then enabled again.
        assert_eq!(
            towards_operation(State::Fault),
            Some(controlword::FAULT_RESET)
        );
        assert_eq!(
            transition(State::Fault, controlword::ENABLE_OPERATION),
            State::Fault
        );
        let s = transition(State::Fault, controlword::FAULT_RESET);
        assert_eq!(s, State::SwitchOnDisabled);
        assert_eq!(
            towards_operation(State::FaultReactionActive),
            None,
            "wait for it"
        );
    }

    #[test]
    fn a_simulated_drive_leaves_fault_on_the_reset_edge_only() {
        let mut d = Drive::new();
        for cw in [
            controlword::SHUTDOWN,
            controlword::SWITCH_ON,
            controlword::ENABLE_OPERATION,
        ] {
            d.controlword(cw);
        }
        assert!(d.enabled());
        d.fault();
        assert_eq!(d.controlword(controlword::ENABLE_OPERATION), State::Fault);
        assert_eq!(
            d.controlword(controlword::FAULT_RESET),
            State::SwitchOnDisabled
        );
        d.fault();
        assert_eq!(
            d.controlword(controlword::FAULT_RESET),
            State::Fault,
            "bit 7 held is no edge"
        );
        d.controlword(0);
        assert_eq!(
            d.controlword(controlword::FAULT_RESET),
            State::SwitchOnDisabled
        );
    }

    /// The master's enabler against the simulated drive: enabled, quick
    /// stopped, faulted, reset on its edge, enabled again.
    #[test]
    fn the_enabler_brings_a_drive_back_through_quick_stop_and_fault() {
        let mut d = Drive::new();
        let mut e = Enabler::new();
        let step = |d: &mut Drive, e: &mut Enabler, want, reset| {
            let cw = e.controlword(Some(d.state()), want, reset);
            d.controlword(cw)
        };
        for _ in 0..3 {
            step(&mut d, &mut e, Want::Operation, false);
        }
        assert!(d.enabled());
        assert_eq!(
            step(&mut d, &mut e, Want::QuickStop, false),
            State::QuickStopActive
        );
        assert_eq!(
            step(&mut d, &mut e, Want::QuickStop, false),
            State::QuickStopActive,
            "the safe stop holds"
        );
        // Disable voltage (out of Quick stop active), then the three words.
        for _ in 0..4 {
            step(&mut d, &mut e, Want::Operation, false);
        }
        assert!(d.enabled(), "{:?}", d.state());
        d.fault();
        for _ in 0..5 {
            assert_eq!(
                step(&mut d, &mut e, Want::Operation, false),
                State::Fault,
                "no reset until allowed"
            );
        }
        assert_eq!(
            step(&mut d, &mut e, Want::Operation, true),
            State::SwitchOnDisabled
        );
        for _ in 0..3 {
            step(&mut d, &mut e, Want::Operation, true);
        }
        assert!(d.enabled());
        // A reset that did not take (the cause persists): the edge again.
        d.fault();
        assert_eq!(
            e.controlword(Some(State::Fault), Want::Operation, true),
            0x80
        );
        assert_eq!(
            e.controlword(Some(State::Fault), Want::Operation, true),
            0x00
        );
        assert_eq!(
            e.controlword(Some(State::Fault), Want::Operation, true),
            0x80
        );
        // No statusword: the last word without its reset bit.
        assert_eq!(e.controlword(None, Want::Operation, true), 0x00);
        assert_eq!(
            e.controlword(None, Want::QuickStop, true),
            controlword::QUICK_STOP
        );
    }
}
