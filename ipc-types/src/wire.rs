//! The bytes of a payload on a socket transport: the [`Plain`] guarantee that makes a payload
//! safe to send and receive as raw bytes, the datagram framing (a small header before the payload)
//! and the [`Demux`] that queues received datagrams per topic.
//!
//! A datagram is `magic "HB" | layout version u16 | topic tag u16 | payload size u16 | payload`,
//! little-endian. A receiver accepts a datagram only if the header is well formed, the layout
//! version is [`LAYOUT_VERSION`], the topic is one this process reads, and the payload size is
//! exactly the size of that topic's payload; anything else is rejected with a [`Rejected`] that
//! names the problem. Accepted payloads wait in a per-topic queue of the topic's QoS buffer size;
//! a full queue drops its oldest payload, as an iceoryx2 subscriber with safe overflow does.

use std::collections::VecDeque;

use crate::names::{LEG_COUNT, Leg};
use crate::service::{LAYOUT_VERSION, Topic};

/// A type whose every byte is part of a field (no padding) and whose every bit pattern is a valid
/// value (only integers, `f32`, and arrays and structs of such), so that its memory can be sent as
/// bytes and any received bytes of its size can be read back as a value.
///
/// # Safety
///
/// Implement only through [`plain!`] (which checks both properties at compile time) or for a
/// primitive whose every bit pattern is valid.
pub unsafe trait Plain: Copy + 'static {}

// SAFETY: integers and floats have no padding and every bit pattern is a valid value.
unsafe impl Plain for u8 {}
// SAFETY: as above.
unsafe impl Plain for u16 {}
// SAFETY: as above.
unsafe impl Plain for i16 {}
// SAFETY: as above.
unsafe impl Plain for u32 {}
// SAFETY: as above.
unsafe impl Plain for u64 {}
// SAFETY: as above (NaN and infinities are valid `f32` values; `validate` rejects them).
unsafe impl Plain for f32 {}
// SAFETY: an array of plain elements has no padding between them (size is a multiple of align).
unsafe impl<T: Plain, const N: usize> Plain for [T; N] {}

/// Declares a `#[repr(C)]` struct [`Plain`]: lists every field with its type, and checks at
/// compile time that the list is complete and exact (a destructuring pattern without `..`), that
/// every field type is itself `Plain`, and that the field sizes add up to the struct's size, so
/// the compiler inserted no padding.
#[macro_export]
macro_rules! plain {
    ($t:ident { $($field:ident : $ty:ty),+ $(,)? }) => {
        const _: () = {
            #[allow(dead_code)]
            fn every_field_is_listed_with_its_type(value: $t) {
                let $t { $($field),+ } = value;
                $(let _: $ty = $field;)+
            }
            #[allow(dead_code)]
            fn every_field_is_plain() {
                fn plain<P: $crate::wire::Plain>() {}
                $(plain::<$ty>();)+
            }
            assert!(
                ::core::mem::size_of::<$t>() == 0 $(+ ::core::mem::size_of::<$ty>())+,
                concat!(stringify!($t), " has padding: give it explicit reserved fields")
            );
        };
        // SAFETY: checked above: no padding, and every field is plain.
        unsafe impl $crate::wire::Plain for $t {}
    };
}

/// The bytes of a plain value.
pub fn bytes_of<T: Plain>(value: &T) -> &[u8] {
    // SAFETY: `T: Plain` has no padding, so all `size_of::<T>()` bytes are initialised.
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// Reads a plain value from exactly `size_of::<T>()` bytes.
pub fn from_bytes<T: Plain>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != size_of::<T>() {
        return None;
    }
    // SAFETY: the length is checked, every bit pattern is a valid `T`, and the read is unaligned.
    Some(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// The two bytes every datagram of the stack starts with.
pub const MAGIC: [u8; 2] = *b"HB";
/// Bytes of the datagram header.
pub const HEADER_LEN: usize = 8;
/// Largest payload a datagram may carry (the largest payload of the stack fits).
pub const MAX_PAYLOAD: usize = 336;
/// Largest datagram of the stack.
pub const MAX_DATAGRAM: usize = HEADER_LEN + MAX_PAYLOAD;

const _: () = assert!(LAYOUT_VERSION <= u16::MAX as u32, "the layout version travels as a u16");

/// Number of topic tags (sensor frames of each leg, then the other topics).
pub const TOPIC_TAGS: usize = LEG_COUNT + 13;

impl Topic {
    /// The topic's tag in a datagram header.
    pub fn tag(self) -> u16 {
        match self {
            Topic::Sensor(leg) => leg.index() as u16,
            Topic::Servo => LEG_COUNT as u16,
            Topic::LegStatus => LEG_COUNT as u16 + 1,
            Topic::Injury => LEG_COUNT as u16 + 2,
            Topic::Gait => LEG_COUNT as u16 + 3,
            Topic::Body => LEG_COUNT as u16 + 4,
            Topic::Truth => LEG_COUNT as u16 + 5,
            Topic::Fault => LEG_COUNT as u16 + 6,
            Topic::Finding => LEG_COUNT as u16 + 7,
            Topic::FindingVerdict => LEG_COUNT as u16 + 8,
            Topic::AppliedFault => LEG_COUNT as u16 + 9,
            Topic::ProcessRequest => LEG_COUNT as u16 + 10,
            Topic::SensorInjury => LEG_COUNT as u16 + 11,
            Topic::LegLesion => LEG_COUNT as u16 + 12,
        }
    }

    /// The topic of a datagram tag, if there is one.
    pub fn from_tag(tag: u16) -> Option<Topic> {
        let t = tag as usize;
        if t < LEG_COUNT {
            return Leg::from_index(t).map(Topic::Sensor);
        }
        Some(match t - LEG_COUNT {
            0 => Topic::Servo,
            1 => Topic::LegStatus,
            2 => Topic::Injury,
            3 => Topic::Gait,
            4 => Topic::Body,
            5 => Topic::Truth,
            6 => Topic::Fault,
            7 => Topic::Finding,
            8 => Topic::FindingVerdict,
            9 => Topic::AppliedFault,
            10 => Topic::ProcessRequest,
            11 => Topic::SensorInjury,
            12 => Topic::LegLesion,
            _ => return None,
        })
    }
}

/// Why a received datagram was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Rejected {
    #[error("datagram of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    TooShort { len: usize },
    #[error("datagram of {len} bytes is longer than the largest of the stack ({MAX_DATAGRAM} bytes)")]
    TooLong { len: usize },
    #[error("datagram does not start with the stack's magic bytes (got {got:?})")]
    BadMagic { got: [u8; 2] },
    #[error("datagram of layout version {got}, this build speaks version {LAYOUT_VERSION}")]
    WrongVersion { got: u16 },
    #[error("datagram with unknown topic tag {tag}")]
    UnknownTopic { tag: u16 },
    #[error("datagram on topic `{topic}`, which this process does not read")]
    NotRead { topic: String },
    #[error("datagram header says {header} payload bytes but {actual} follow")]
    LengthMismatch { header: usize, actual: usize },
    #[error("datagram on topic `{topic}` carries {got} payload bytes, its payload has {expected}")]
    WrongSize { topic: String, got: usize, expected: usize },
}

/// Writes the datagram of `payload` on `topic` into `buf`; returns its bytes.
pub fn encode<'b, T: Plain>(topic: Topic, payload: &T, buf: &'b mut [u8; MAX_DATAGRAM]) -> &'b [u8] {
    const { assert!(size_of::<T>() <= MAX_PAYLOAD, "payload too large for a datagram") };
    let size = size_of::<T>();
    buf[0..2].copy_from_slice(&MAGIC);
    buf[2..4].copy_from_slice(&(LAYOUT_VERSION as u16).to_le_bytes());
    buf[4..6].copy_from_slice(&topic.tag().to_le_bytes());
    buf[6..8].copy_from_slice(&(size as u16).to_le_bytes());
    buf[HEADER_LEN..HEADER_LEN + size].copy_from_slice(bytes_of(payload));
    &buf[..HEADER_LEN + size]
}

/// Checks a datagram's header; returns its topic and payload bytes.
pub fn decode(datagram: &[u8]) -> Result<(Topic, &[u8]), Rejected> {
    let len = datagram.len();
    if len < HEADER_LEN {
        return Err(Rejected::TooShort { len });
    }
    if len > MAX_DATAGRAM {
        return Err(Rejected::TooLong { len });
    }
    let magic = [datagram[0], datagram[1]];
    if magic != MAGIC {
        return Err(Rejected::BadMagic { got: magic });
    }
    let version = u16::from_le_bytes([datagram[2], datagram[3]]);
    if version as u32 != LAYOUT_VERSION {
        return Err(Rejected::WrongVersion { got: version });
    }
    let tag = u16::from_le_bytes([datagram[4], datagram[5]]);
    let topic = Topic::from_tag(tag).ok_or(Rejected::UnknownTopic { tag })?;
    let size = u16::from_le_bytes([datagram[6], datagram[7]]) as usize;
    let payload = &datagram[HEADER_LEN..];
    if payload.len() != size {
        return Err(Rejected::LengthMismatch {
            header: size,
            actual: payload.len(),
        });
    }
    Ok((topic, payload))
}

/// One topic's queue of received payloads.
#[derive(Debug)]
struct TopicQueue {
    payload_size: usize,
    capacity: usize,
    items: VecDeque<[u8; MAX_PAYLOAD]>,
    overwritten: u64,
}

/// Received datagrams, checked and queued per topic with drop-oldest buffers.
#[derive(Debug)]
pub struct Demux {
    queues: [Option<TopicQueue>; TOPIC_TAGS],
}

impl Default for Demux {
    fn default() -> Self {
        Demux {
            queues: std::array::from_fn(|_| None),
        }
    }
}

/// A topic was registered twice with different payload sizes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("topic `{topic}` is already read with a {existing}-byte payload, not {requested} bytes")]
pub struct SizeConflict {
    pub topic: String,
    pub existing: usize,
    pub requested: usize,
}

impl Demux {
    /// Starts accepting `topic`, whose payload is `T`, keeping at most `capacity` payloads.
    pub fn register<T: Plain>(&mut self, topic: Topic, capacity: usize) -> Result<(), SizeConflict> {
        let size = size_of::<T>();
        let slot = &mut self.queues[topic.tag() as usize];
        match slot {
            Some(q) if q.payload_size != size => Err(SizeConflict {
                topic: topic.path(),
                existing: q.payload_size,
                requested: size,
            }),
            Some(q) => {
                q.capacity = q.capacity.max(capacity.max(1));
                Ok(())
            }
            None => {
                let capacity = capacity.max(1);
                *slot = Some(TopicQueue {
                    payload_size: size,
                    capacity,
                    items: VecDeque::with_capacity(capacity),
                    overwritten: 0,
                });
                Ok(())
            }
        }
    }

    /// True if `topic` is registered.
    pub fn reads(&self, topic: Topic) -> bool {
        self.queues[topic.tag() as usize].is_some()
    }

    /// Checks a received datagram and queues its payload; returns its topic.
    pub fn accept(&mut self, datagram: &[u8]) -> Result<Topic, Rejected> {
        let (topic, payload) = decode(datagram)?;
        let Some(q) = self.queues[topic.tag() as usize].as_mut() else {
            return Err(Rejected::NotRead { topic: topic.path() });
        };
        if payload.len() != q.payload_size {
            return Err(Rejected::WrongSize {
                topic: topic.path(),
                got: payload.len(),
                expected: q.payload_size,
            });
        }
        if q.items.len() >= q.capacity {
            q.items.pop_front();
            q.overwritten += 1;
        }
        let mut item = [0u8; MAX_PAYLOAD];
        item[..payload.len()].copy_from_slice(payload);
        q.items.push_back(item);
        Ok(topic)
    }

    /// The oldest queued payload of `topic`, if any (`None` also if `T` is not its payload type).
    pub fn pop<T: Plain>(&mut self, topic: Topic) -> Option<T> {
        let q = self.queues[topic.tag() as usize].as_mut()?;
        if q.payload_size != size_of::<T>() {
            return None;
        }
        let item = q.items.pop_front()?;
        from_bytes(&item[..q.payload_size])
    }

    /// Payloads of `topic` dropped because its queue was full.
    pub fn overwritten(&self, topic: Topic) -> u64 {
        self.queues[topic.tag() as usize].as_ref().map_or(0, |q| q.overwritten)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{GaitCommand, SensorFrame, ServoCommand, Stamp};

    fn frame(seq: u64) -> SensorFrame {
        SensorFrame {
            stamp: Stamp {
                seq,
                sim_time_ns: seq * 5_000_000,
                mono_ns: 42,
            },
            leg: 3,
            counts: [7; 10],
            ..Default::default()
        }
    }

    #[test]
    fn every_tag_names_its_topic_and_unknown_tags_none() {
        let mut topics: Vec<Topic> = Leg::ALL.iter().map(|l| Topic::Sensor(*l)).collect();
        topics.extend([
            Topic::Servo,
            Topic::LegStatus,
            Topic::Injury,
            Topic::Gait,
            Topic::Body,
            Topic::Truth,
            Topic::Fault,
            Topic::Finding,
            Topic::FindingVerdict,
            Topic::AppliedFault,
            Topic::ProcessRequest,
            Topic::SensorInjury,
            Topic::LegLesion,
        ]);
        assert_eq!(topics.len(), TOPIC_TAGS);
        for (i, t) in topics.iter().enumerate() {
            assert_eq!(t.tag() as usize, i);
            assert_eq!(Topic::from_tag(t.tag()), Some(*t));
        }
        assert_eq!(Topic::from_tag(TOPIC_TAGS as u16), None);
        assert_eq!(Topic::from_tag(u16::MAX), None);
    }

    #[test]
    fn a_payload_round_trips_through_a_datagram() {
        let mut demux = Demux::default();
        demux.register::<SensorFrame>(Topic::Sensor(Leg::R1), 4).unwrap();
        let mut buf = [0u8; MAX_DATAGRAM];
        let bytes = encode(Topic::Sensor(Leg::R1), &frame(9), &mut buf);
        assert_eq!(bytes.len(), HEADER_LEN + size_of::<SensorFrame>());
        assert_eq!(demux.accept(bytes), Ok(Topic::Sensor(Leg::R1)));
        assert_eq!(demux.pop::<SensorFrame>(Topic::Sensor(Leg::R1)), Some(frame(9)));
        assert_eq!(demux.pop::<SensorFrame>(Topic::Sensor(Leg::R1)), None);
    }

    #[test]
    fn malformed_datagrams_are_rejected_by_name() {
        let mut demux = Demux::default();
        demux.register::<SensorFrame>(Topic::Sensor(Leg::L1), 4).unwrap();
        let mut buf = [0u8; MAX_DATAGRAM];
        let good = encode(Topic::Sensor(Leg::L1), &frame(1), &mut buf).to_vec();

        assert_eq!(demux.accept(&good[..5]), Err(Rejected::TooShort { len: 5 }));
        assert_eq!(
            demux.accept(&[0u8; MAX_DATAGRAM + 1]),
            Err(Rejected::TooLong { len: MAX_DATAGRAM + 1 })
        );
        let mut bad = good.clone();
        bad[0] = b'X';
        assert_eq!(demux.accept(&bad), Err(Rejected::BadMagic { got: *b"XB" }));
        let mut bad = good.clone();
        bad[2..4].copy_from_slice(&(LAYOUT_VERSION as u16 + 1).to_le_bytes());
        assert!(matches!(demux.accept(&bad), Err(Rejected::WrongVersion { .. })));
        let mut bad = good.clone();
        bad[4..6].copy_from_slice(&999u16.to_le_bytes());
        assert_eq!(demux.accept(&bad), Err(Rejected::UnknownTopic { tag: 999 }));
        // A topic this process does not read.
        let mut buf2 = [0u8; MAX_DATAGRAM];
        let other = encode(Topic::Sensor(Leg::L2), &frame(1), &mut buf2);
        assert!(matches!(demux.accept(other), Err(Rejected::NotRead { .. })));
        // Header and body disagree.
        assert_eq!(
            demux.accept(&good[..good.len() - 1]),
            Err(Rejected::LengthMismatch {
                header: size_of::<SensorFrame>(),
                actual: size_of::<SensorFrame>() - 1
            })
        );
        // A well-formed datagram of the wrong payload for the topic.
        let mut buf3 = [0u8; MAX_DATAGRAM];
        let mut wrong = encode(Topic::Servo, &ServoCommand::default(), &mut buf3).to_vec();
        wrong[4..6].copy_from_slice(&Topic::Sensor(Leg::L1).tag().to_le_bytes());
        let err = demux.accept(&wrong).unwrap_err();
        assert_eq!(
            err,
            Rejected::WrongSize {
                topic: Topic::Sensor(Leg::L1).path(),
                got: size_of::<ServoCommand>(),
                expected: size_of::<SensorFrame>()
            }
        );
        assert!(err.to_string().contains("leg/L1/sensor"), "{err}");
        // Nothing of it was queued.
        assert_eq!(demux.pop::<SensorFrame>(Topic::Sensor(Leg::L1)), None);
    }

    #[test]
    fn a_full_queue_drops_its_oldest_payload() {
        let mut demux = Demux::default();
        demux.register::<SensorFrame>(Topic::Sensor(Leg::L3), 3).unwrap();
        let mut buf = [0u8; MAX_DATAGRAM];
        for seq in 1..=5 {
            demux
                .accept(encode(Topic::Sensor(Leg::L3), &frame(seq), &mut buf))
                .unwrap();
        }
        assert_eq!(demux.overwritten(Topic::Sensor(Leg::L3)), 2);
        let got: Vec<u64> = std::iter::from_fn(|| demux.pop::<SensorFrame>(Topic::Sensor(Leg::L3)))
            .map(|f| f.stamp.seq)
            .collect();
        assert_eq!(got, vec![3, 4, 5]);
    }

    #[test]
    fn a_topic_cannot_be_read_as_two_payload_types() {
        let mut demux = Demux::default();
        demux.register::<GaitCommand>(Topic::Gait, 4).unwrap();
        demux.register::<GaitCommand>(Topic::Gait, 8).unwrap();
        assert!(demux.register::<ServoCommand>(Topic::Gait, 4).is_err());
        assert!(demux.reads(Topic::Gait));
        assert!(!demux.reads(Topic::Servo));
        // Popping with the wrong type gives nothing rather than misread bytes.
        let mut buf = [0u8; MAX_DATAGRAM];
        demux
            .accept(encode(Topic::Gait, &GaitCommand::default(), &mut buf))
            .unwrap();
        assert_eq!(demux.pop::<ServoCommand>(Topic::Gait), None);
        assert_eq!(demux.pop::<GaitCommand>(Topic::Gait), Some(GaitCommand::default()));
    }

    #[test]
    fn plain_bytes_read_back_only_at_their_exact_size() {
        let f = frame(3);
        let bytes = bytes_of(&f);
        assert_eq!(bytes.len(), size_of::<SensorFrame>());
        assert_eq!(from_bytes::<SensorFrame>(bytes), Some(f));
        assert_eq!(from_bytes::<SensorFrame>(&bytes[1..]), None);
        // Any bytes of the right size are a value (here all ones: a NaN duty that validate rejects).
        let junk = [0xffu8; size_of::<ServoCommand>()];
        let cmd = from_bytes::<ServoCommand>(&junk).unwrap();
        assert!(cmd.validate().is_err());
    }
}
