//! Bit sets carried in messages. Plain `u32` newtypes so they cross process
//! boundaries as they are; each bit is a named constant.

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

macro_rules! bit_set {
    ($(#[$doc:meta])* $name:ident, $type_name:literal, { $($(#[$bdoc:meta])* $bit:ident = $val:expr),* $(,)? }) => {
        $(#[$doc])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Pod, Zeroable)]
        #[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name($type_name))]
        pub struct $name {
            pub bits: u32,
        }

        impl $name {
            $($(#[$bdoc])* pub const $bit: Self = Self { bits: $val };)*
            pub const EMPTY: Self = Self { bits: 0 };
            /// Every named bit, with its name, for logs and summaries.
            pub const NAMED: &'static [(&'static str, Self)] = &[$((stringify!($bit), Self::$bit)),*];

            pub const fn contains(self, other: Self) -> bool {
                self.bits & other.bits == other.bits
            }
            pub const fn intersects(self, other: Self) -> bool {
                self.bits & other.bits != 0
            }
            pub const fn union(self, other: Self) -> Self {
                Self { bits: self.bits | other.bits }
            }
            pub fn insert(&mut self, other: Self) {
                self.bits |= other.bits;
            }
            pub fn set(&mut self, other: Self, on: bool) {
                if on { self.bits |= other.bits } else { self.bits &= !other.bits }
            }
            pub const fn is_empty(self) -> bool {
                self.bits == 0
            }
            /// Names of the bits set, `|`-separated (empty string when none).
            pub fn names(self) -> String {
                Self::NAMED
                    .iter()
                    .filter(|(_, b)| self.contains(*b))
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join("|")
            }
        }

        impl core::ops::BitOr for $name {
            type Output = Self;
            fn bitor(self, other: Self) -> Self {
                self.union(other)
            }
        }
    };
}

bit_set!(
    /// Which readings of a cycle arrived and decoded as valid, and which
    /// actuators can act (io's CANopen monitor, `can::monitor`).
    SensorStatus, "chair::SensorStatus", {
        TORQUE_LEFT = 1 << 0,
        TORQUE_RIGHT = 1 << 1,
        ENCODER_LEFT = 1 << 2,
        ENCODER_RIGHT = 1 << 3,
        INCL1 = 1 << 4,
        INCL2 = 1 << 5,
        /// The left drive is up (heartbeat, operational), in Operation
        /// enabled and without an emergency outstanding.
        DRIVE_LEFT = 1 << 6,
        DRIVE_RIGHT = 1 << 7,
        /// The brake is up: it takes io's commands (one that does not holds).
        BRAKE = 1 << 8,
    }
);

impl SensorStatus {
    /// Every reading present.
    pub const ALL: Self = Self { bits: 0b11_1111 };
    /// Every actuator able to act.
    pub const ACTUATORS: Self = Self {
        bits: Self::DRIVE_LEFT.bits | Self::DRIVE_RIGHT.bits | Self::BRAKE.bits,
    };
    /// A healthy cycle: every reading in, every actuator able to act.
    pub const HEALTHY: Self = Self {
        bits: Self::ALL.bits | Self::ACTUATORS.bits,
    };
}

bit_set!(
    /// Quality of an estimate; any bit set means "do not trust blindly".
    EstimateFlags, "chair::EstimateFlags", {
        /// The two inclinometers disagree beyond the configured bound.
        INCL_DISAGREE = 1 << 0,
        /// An encoder reading, or both inclinometers, missing this cycle (a
        /// torque reading missing is a `TORQUE_FAULT`).
        INPUT_MISSING = 1 << 1,
        /// An encoder or inclinometer reading was outside its physical range
        /// or not finite (a torque reading so is a `TORQUE_FAULT`).
        IMPLAUSIBLE = 1 << 2,
        /// The estimator has not yet converged after a (re)start.
        WARMING_UP = 1 << 3,
        /// A push-rim torque sensor looks stuck.
        TORQUE_STUCK = 1 << 4,
        /// One inclinometer is missing or implausible; the other one is used.
        INCL_LOST = 1 << 5,
        /// The inclinometers disagree, not yet for `disagree_s`: which one is
        /// right is unknown, so the slope is held at its last agreed value.
        INCL_SUSPECT = 1 << 6,
        /// The inclinometers pitch faster than the road under the chair can:
        /// the front casters are off the ground; the slope is the road's
        /// (held from before the lift), the pitch is `Estimate::pitch_rad`.
        CASTER_LIFT = 1 << 7,
        /// A push-rim torque reading is missing, out of range or stuck, or
        /// was within the last half second: what the hands do is unknown
        /// (the speed and the slope are not: their inputs are others).
        TORQUE_FAULT = 1 << 8,
        /// The front casters landed this tick, soon after the lift began
        /// and before the chair had travelled half a wheelbase: the lift
        /// was one (a rise of the road under the casters, a crease or a
        /// lip, is not told so: `onboard::estimator::RoadPitch`).
        CASTER_LANDED = 1 << 9,
    }
);

impl EstimateFlags {
    /// Flags under which the chair assists only in the degraded state.
    /// A lifted front is one: the slope is held from before the lift, and
    /// only a trusted estimate may say "level" and let a held chair go.
    pub const DEGRADING: Self = Self {
        bits: Self::INCL_LOST.bits
            | Self::WARMING_UP.bits
            | Self::INCL_SUSPECT.bits
            | Self::CASTER_LIFT.bits,
    };

    /// Flags after which the slope estimate must not drive the motors.
    pub const UNUSABLE: Self = Self {
        bits: Self::INCL_DISAGREE.bits
            | Self::IMPLAUSIBLE.bits
            | Self::TORQUE_STUCK.bits
            | Self::INPUT_MISSING.bits
            | Self::TORQUE_FAULT.bits,
    };

    /// Flags of the rim torque alone (the hands unknown, the motion known).
    pub const RIM_TORQUE: Self = Self {
        bits: Self::TORQUE_STUCK.bits | Self::TORQUE_FAULT.bits,
    };
}

bit_set!(
    /// Why the safety layer limited or overrode the control law.
    SafetyReason, "chair::SafetyReason", {
        TORQUE_LIMIT = 1 << 0,
        SPEED_LIMIT = 1 << 1,
        DOWNHILL_LIMIT = 1 << 2,
        HILL_HOLD = 1 << 3,
        ROLLBACK = 1 << 4,
        NON_FINITE_INPUT = 1 << 5,
        ESTIMATE_FAULT = 1 << 6,
        SENSOR_MISSING = 1 << 7,
        /// No estimate of this tick; the last one is older than the bound.
        ESTIMATE_STALE = 1 << 8,
        /// Assisting on a degraded input (see the estimate's flags).
        DEGRADED_INPUT = 1 << 9,
        /// The controller (re)started this tick or resumed after an outage.
        RESUMED = 1 << 10,
        /// Hands off, moving downhill, the motors at their limit and still
        /// not stopping the chair: the brake holds it.
        RUNAWAY = 1 << 11,
        /// The assist was cut so the front casters keep their load (anti-tip).
        TIP_LIMIT = 1 << 12,
        /// Up a slope steeper than this chair can be held on with its casters
        /// down: no forward assist, and stopped it descends under the motors
        /// within the casters' margin instead of being held; or rolling back
        /// on one its motors cannot hold, too fast for the brake to stop it
        /// without lifting the front: it descends with them at their limit
        /// (anti-tip).
        STEEP_SLOPE = 1 << 13,
        /// A push-rim torque the chair's motion contradicts (eq. (2), beyond
        /// the model's error): the hands are taken as off until the rims
        /// read at rest again (`control::safety::rim_motion`).
        RIM_TORQUE_IMPLAUSIBLE = 1 << 14,
        /// A drive or the brake cannot act (lost, not operational, in
        /// Fault, an emergency outstanding): zero torque, the brake's
        /// fallback rule (io quick stops the drives).
        ACTUATOR_DOWN = 1 << 15,
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_insert_and_name() {
        let mut f = EstimateFlags::EMPTY;
        assert!(f.is_empty());
        f.insert(EstimateFlags::INCL_DISAGREE);
        f.set(EstimateFlags::WARMING_UP, true);
        assert!(f.contains(EstimateFlags::INCL_DISAGREE));
        assert!(f.intersects(EstimateFlags::UNUSABLE));
        assert_eq!(f.names(), "INCL_DISAGREE|WARMING_UP");
        f.set(EstimateFlags::INCL_DISAGREE, false);
        assert!(!f.intersects(EstimateFlags::UNUSABLE));
    }
}
