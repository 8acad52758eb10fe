//! The vocabulary of the stack: legs, joints, sensor channels and fault modes,
//! with the exact names the command line and the campaign files use (DESIGN §9.1).

use std::fmt;
use std::str::FromStr;

use crate::NameError;

/// Number of legs.
pub const LEG_COUNT: usize = 6;
/// Number of joints per leg.
pub const JOINTS_PER_LEG: usize = 3;
/// Number of sensor channels per leg (DESIGN §5).
pub const CHANNELS_PER_LEG: usize = 10;

macro_rules! named_enum {
    ($(#[$meta:meta])* $name:ident, $what:literal, { $($variant:ident => $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum $name { $($variant),+ }

        impl $name {
            /// Every value, in index order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The index of this value (its position in [`Self::ALL`]).
            pub const fn index(self) -> usize { self as usize }

            /// The value at `index`, if there is one.
            pub fn from_index(index: usize) -> Option<Self> { Self::ALL.get(index).copied() }

            /// The name used on the command line and in files.
            pub const fn name(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result { f.write_str(self.name()) }
        }

        impl FromStr for $name {
            type Err = NameError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::ALL.iter().copied().find(|v| v.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
                    NameError::Unknown {
                        what: $what,
                        given: s.to_string(),
                        expected: Self::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(" "),
                    }
                })
            }
        }
    };
}

named_enum!(
    /// A leg: L1 L2 L3 are left front, middle, rear; R1 R2 R3 the right ones.
    Leg, "leg", { L1 => "L1", L2 => "L2", L3 => "L3", R1 => "R1", R2 => "R2", R3 => "R3" }
);

impl Leg {
    /// True for the legs on the left side of the body.
    pub const fn is_left(self) -> bool {
        matches!(self, Leg::L1 | Leg::L2 | Leg::L3)
    }

    /// True for the two front legs, which find cliffs.
    pub const fn is_front(self) -> bool {
        matches!(self, Leg::L1 | Leg::R1)
    }

    /// The leg's mirror image across the body's centre line (L1 and R1, L2 and R2, L3 and R3).
    pub const fn mirrored(self) -> Leg {
        match self {
            Leg::L1 => Leg::R1,
            Leg::L2 => Leg::R2,
            Leg::L3 => Leg::R3,
            Leg::R1 => Leg::L1,
            Leg::R2 => Leg::L2,
            Leg::R3 => Leg::L3,
        }
    }
}

named_enum!(
    /// A joint of a leg (DESIGN §2).
    Joint, "joint", { Hip => "hip", Shoulder => "shoulder", Knee => "knee" }
);

named_enum!(
    /// A sensor channel of a leg, in the order of a sensor frame's counts (DESIGN §5).
    Channel, "channel", {
        HipPos => "hip-pos",
        ShoulderPos => "shoulder-pos",
        KneePos => "knee-pos",
        HipVel => "hip-vel",
        ShoulderVel => "shoulder-vel",
        KneeVel => "knee-vel",
        HipForce => "hip-force",
        ShoulderForce => "shoulder-force",
        KneeForce => "knee-force",
        Ankle => "ankle",
    }
);

impl Channel {
    /// The potentiometer channel of a joint.
    pub const fn position_of(joint: Joint) -> Channel {
        match joint {
            Joint::Hip => Channel::HipPos,
            Joint::Shoulder => Channel::ShoulderPos,
            Joint::Knee => Channel::KneePos,
        }
    }

    /// The joint whose potentiometer this channel is, if it is one.
    pub const fn potentiometer_joint(self) -> Option<Joint> {
        match self {
            Channel::HipPos => Some(Joint::Hip),
            Channel::ShoulderPos => Some(Joint::Shoulder),
            Channel::KneePos => Some(Joint::Knee),
            _ => None,
        }
    }

    /// The velocity channel of a joint.
    pub const fn velocity_of(joint: Joint) -> Channel {
        match joint {
            Joint::Hip => Channel::HipVel,
            Joint::Shoulder => Channel::ShoulderVel,
            Joint::Knee => Channel::KneeVel,
        }
    }

    /// The strain-gauge channel of a joint.
    pub const fn force_of(joint: Joint) -> Channel {
        match joint {
            Joint::Hip => Channel::HipForce,
            Joint::Shoulder => Channel::ShoulderForce,
            Joint::Knee => Channel::KneeForce,
        }
    }
}

named_enum!(
    /// A fault mode that body-sim can inject (DESIGN §5).
    FaultMode, "fault mode", {
        Disconnect => "disconnect",
        Stuck => "stuck",
        Offset => "offset",
        Drift => "drift",
        Noise => "noise",
        MotorOff => "motor-off",
        ShaftShear => "shaft-shear",
    }
);

impl FaultMode {
    /// True for the modes that act on a joint's actuator rather than a channel.
    pub const fn is_actuator(self) -> bool {
        matches!(self, FaultMode::MotorOff | FaultMode::ShaftShear)
    }

    /// True for the modes that need a value (`offset N`, `drift R`, `noise P`).
    pub const fn takes_value(self) -> bool {
        matches!(self, FaultMode::Offset | FaultMode::Drift | FaultMode::Noise)
    }
}

named_enum!(
    /// The phase of a leg's step cycle, as main-proc commands it.
    StepPhase, "step phase", {
        Stance => "stance",
        Lift => "lift",
        Swing => "swing",
        StepDown => "step-down",
    }
);

named_enum!(
    /// What the walking behaviour is doing.
    WalkState, "walk state", {
        Standing => "standing",
        Walking => "walking",
        Paused => "paused",
        BackingOff => "backing-off",
        StoppedAtCliff => "stopped-at-cliff",
        ChangingGait => "changing-gait",
        SafeStand => "safe-stand",
    }
);

named_enum!(
    /// A change of a leg's lesion state, made by main-proc's lesion mechanism (paper §7.5.3,
    /// §7.5.4); the names are the event kinds of DESIGN §9.3.
    LesionEvent, "lesion event", {
        Lesioned => "leg-lesioned",
        Retried => "leg-retried",
        Reintegrated => "leg-reintegrated",
    }
);

named_enum!(
    /// What the walking behaviour found about the ground under a foot (DESIGN §9.3): each is an
    /// event, judged against ground truth (a finding where truth disagrees is a false alarm).
    Finding, "walk finding", {
        Hole => "hole-found",
        Perch => "perch-found",
        Slip => "slip-found",
        Cliff => "cliff-found",
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_named_in_the_error() {
        for leg in Leg::ALL {
            assert_eq!(leg.name().parse::<Leg>().unwrap(), *leg);
        }
        for ch in Channel::ALL {
            assert_eq!(ch.name().parse::<Channel>().unwrap(), *ch);
        }
        let err = "L4".parse::<Leg>().unwrap_err().to_string();
        assert!(err.contains("L4") && err.contains("L1 L2 L3 R1 R2 R3"), "{err}");
        let err = "elbow-pos".parse::<Channel>().unwrap_err().to_string();
        assert!(err.contains("elbow-pos") && err.contains("ankle"), "{err}");
    }

    #[test]
    fn a_legs_mirror_is_on_the_other_side_at_the_same_place_along_the_body() {
        for leg in Leg::ALL {
            let m = leg.mirrored();
            assert_ne!(m.is_left(), leg.is_left());
            assert_eq!(m.is_front(), leg.is_front());
            assert_eq!(&m.name()[1..], &leg.name()[1..]);
            assert_eq!(m.mirrored(), *leg);
        }
    }

    #[test]
    fn channel_indices_follow_the_frame_order() {
        assert_eq!(Channel::ALL.len(), CHANNELS_PER_LEG);
        assert_eq!(Channel::HipPos.index(), 0);
        assert_eq!(Channel::Ankle.index(), 9);
        assert_eq!(Channel::position_of(Joint::Knee), Channel::KneePos);
        assert_eq!(Channel::force_of(Joint::Shoulder), Channel::ShoulderForce);
        assert_eq!(Leg::ALL.len(), LEG_COUNT);
    }
}
