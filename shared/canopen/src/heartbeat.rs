//! A heartbeat consumer (CiA 301, 7.2.8.3.2.2): per node, the last state it
//! reported and when; a node silent for longer than its consumer time is
//! lost. Time is the caller's (seconds, monotonic), so a test drives it.

use crate::nmt::State;
use crate::{CanFrame, NodeId, cob};

/// What a frame or the passing of time told of the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// The boot-up message: the node (re)started (a reset, a power cycle).
    BootUp,
    /// Its state changed (the first heartbeat counts as a change).
    State(State),
    /// No heartbeat for longer than the consumer time.
    Lost,
}

#[derive(Debug, Clone)]
pub struct Consumer {
    node: NodeId,
    timeout_s: f64,
    last_s: Option<f64>,
    state: Option<State>,
    lost: bool,
}

impl Consumer {
    /// Watch `node`, lost after `timeout_s` of silence once it has been heard
    /// (CiA 301: the consumer starts at the first heartbeat received).
    pub fn new(node: NodeId, timeout_s: f64) -> Self {
        Self {
            node,
            timeout_s,
            last_s: None,
            state: None,
            lost: false,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    /// The last state heard, `None` before the first heartbeat or once lost.
    pub fn state(&self) -> Option<State> {
        if self.lost { None } else { self.state }
    }

    /// Start watching at `now_s` as if `state` had just been heard (the
    /// boot heard it: from then on, silence is a loss).
    pub fn assume(&mut self, state: State, now_s: f64) {
        self.last_s = Some(now_s);
        self.state = Some(state);
        self.lost = false;
    }

    /// The watcher itself was not running until `now_s` (its process
    /// stalled): the silence it did not see is not the node's, so a node
    /// not yet lost gets a whole consumer time from now.
    pub fn resume(&mut self, now_s: f64) {
        if !self.lost
            && let Some(last) = self.last_s.as_mut()
        {
            *last = last.max(now_s);
        }
    }

    /// A frame from the bus: `Some` if it is this node's heartbeat and says
    /// something new. A heartbeat of the wrong length is not one.
    pub fn on_frame(&mut self, frame: &CanFrame, now_s: f64) -> Option<Event> {
        if frame.id != cob::heartbeat(self.node) || frame.payload().len() != 1 {
            return None;
        }
        let state = State::from_byte(frame.payload()[0])?;
        self.last_s = Some(now_s);
        let was = self.state();
        self.lost = false;
        self.state = Some(state);
        match state {
            State::BootUp => Some(Event::BootUp),
            s if was != Some(s) => Some(Event::State(s)),
            _ => None,
        }
    }

    /// The passing of time: `Some(Event::Lost)` once, when the node has
    /// been silent beyond the consumer time.
    pub fn poll(&mut self, now_s: f64) -> Option<Event> {
        let last = self.last_s?;
        if !self.lost && now_s - last > self.timeout_s {
            self.lost = true;
            return Some(Event::Lost);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beat(node: u8, state: u8) -> CanFrame {
        CanFrame::new(0x700 + u32::from(node), &[state])
    }

    #[test]
    fn a_node_boots_goes_operational_and_is_lost_when_silent() {
        let mut c = Consumer::new(NodeId::new(5).unwrap(), 0.15);
        assert_eq!(c.poll(10.0), None, "not heard yet: nothing to lose");
        assert_eq!(c.on_frame(&beat(5, 0x00), 0.0), Some(Event::BootUp));
        assert_eq!(
            c.on_frame(&beat(5, 0x7F), 0.1),
            Some(Event::State(State::PreOperational))
        );
        assert_eq!(c.on_frame(&beat(5, 0x7F), 0.2), None, "no change");
        assert_eq!(c.on_frame(&beat(6, 0x05), 0.25), None, "another node's");
        assert_eq!(
            c.on_frame(&beat(5, 0x05), 0.3),
            Some(Event::State(State::Operational))
        );
        assert_eq!(c.poll(0.44), None, "within the consumer time");
        assert_eq!(c.poll(0.46), Some(Event::Lost));
        assert_eq!(c.poll(0.5), None, "told once");
        assert_eq!(c.state(), None);
        // Heard again: its state is news.
        assert_eq!(
            c.on_frame(&beat(5, 0x05), 0.6),
            Some(Event::State(State::Operational))
        );
    }

    #[test]
    fn a_frame_of_the_wrong_length_or_state_is_no_heartbeat() {
        let mut c = Consumer::new(NodeId::new(5).unwrap(), 0.15);
        assert_eq!(c.on_frame(&CanFrame::new(0x705, &[5, 0]), 0.0), None);
        assert_eq!(c.on_frame(&CanFrame::new(0x705, &[0x33]), 0.0), None);
        assert_eq!(c.poll(1.0), None, "never heard");
    }
}
