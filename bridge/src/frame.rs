//! What crosses Zenoh: a [`Header`] (source host, sequence number, one extra word) followed
//! by the message's own `#[repr(C)]` bytes, as it travels through shared memory. Both
//! hosts must run the same build on the same kind of CPU (the heartbeat carries the
//! sizes of the records, and a bridge refuses a peer whose sizes differ); every record
//! type here has no padding, and decoding checks every `bool` byte, so any frame decodes
//! to valid values or to an error.

use common::cut::Cut;
use common::ipc::{ControlMsg, EpisodeMsg, WeightsHeader};
use common::Transition;
use std::mem::{offset_of, size_of};

/// The first word of every frame ("EBE1").
pub const MAGIC: u32 = u32::from_le_bytes(*b"EBE1");

/// Precedes every frame's payload (three little-endian words: magic and source, seq, aux).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    pub magic: u32,
    /// The host (bridge) that sent it, so a receiver tells several remote hosts apart.
    pub source: u32,
    /// Per source and key, 0, 1, 2, ...: a gap means the link lost frames.
    pub seq: u64,
    /// Episodes: how many transitions frames the source had sent before this one (the
    /// receiver forwards the episode end only after them). Otherwise 0.
    pub aux: u64,
}

pub const HEADER_BYTES: usize = 24;

/// A `#[repr(C)]` record that travels as its bytes.
///
/// # Safety
/// `Self` has no padding bytes, and every bit pattern is a valid value except at
/// `BOOL_OFFSETS`, where only 0 and 1 are.
pub unsafe trait Wire: Copy {
    const BOOL_OFFSETS: &'static [usize];
}

// Every record: its size is the sum of its fields' (no padding), checked at compile time.
const _: () = assert!(size_of::<Transition>() == 171 * 4 + 4 + 3 * 4 + 2 + 2);
const _: () = assert!(
    size_of::<EpisodeMsg>() == 6 * 4 + 3 + 5 + 8 + 8 + common::transition::MAX_TERMS * 8 + 4 * 8
);
const _: () = assert!(size_of::<Cut>() == 2 * 4 * common::cut::MAX_ACTORS);
const _: () = assert!(size_of::<WeightsHeader>() == 8 * 8 + 4 + 4 + size_of::<Cut>());

// SAFETY: f32/u32/u16/u8 fields and four bools, no padding (asserted above).
unsafe impl Wire for Transition {
    const BOOL_OFFSETS: &'static [usize] = &[
        offset_of!(Transition, terminal),
        offset_of!(Transition, truncated),
        offset_of!(Transition, last),
        offset_of!(Transition, relabelled),
    ];
}

// SAFETY: integers, floats, three bools and explicit padding bytes, no implicit padding.
unsafe impl Wire for EpisodeMsg {
    const BOOL_OFFSETS: &'static [usize] = &[
        offset_of!(EpisodeMsg, success),
        offset_of!(EpisodeMsg, failure),
        offset_of!(EpisodeMsg, timeout),
    ];
}

// SAFETY: integers and a Cut of integers, no padding.
unsafe impl Wire for WeightsHeader {
    const BOOL_OFFSETS: &'static [usize] = &[];
}

// SAFETY: every bit pattern of an f32 is an f32.
unsafe impl Wire for f32 {
    const BOOL_OFFSETS: &'static [usize] = &[];
}

/// The sizes of the records, as the heartbeat carries them.
pub fn record_sizes() -> [usize; 3] {
    [
        size_of::<Transition>(),
        size_of::<EpisodeMsg>(),
        size_of::<WeightsHeader>(),
    ]
}

fn bytes_of<T: Wire>(items: &[T]) -> &[u8] {
    // SAFETY: `Wire` types have no padding, so every byte of `items` is initialised.
    unsafe { std::slice::from_raw_parts(items.as_ptr().cast::<u8>(), std::mem::size_of_val(items)) }
}

/// Appends `items`' bytes to `out`.
pub fn push<T: Wire>(out: &mut Vec<u8>, items: &[T]) {
    out.extend_from_slice(bytes_of(items));
}

/// A frame: `header` then the bytes of each part in turn.
pub fn frame(header: Header, parts: &[&[u8]]) -> Vec<u8> {
    let len = HEADER_BYTES + parts.iter().map(|p| p.len()).sum::<usize>();
    let mut out = Vec::with_capacity(len);
    let h = [
        header.magic as u64 | (header.source as u64) << 32,
        header.seq,
        header.aux,
    ];
    for w in h {
        out.extend_from_slice(&w.to_le_bytes());
    }
    for p in parts {
        out.extend_from_slice(p);
    }
    out
}

/// A frame that cannot be read.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FrameError {
    #[error("frame of {0} bytes: shorter than its header")]
    Short(usize),
    #[error("frame without the magic word: not from a bridge of this build")]
    Magic,
    #[error("payload of {len} bytes: not a whole number of {size}-byte records")]
    Length { len: usize, size: usize },
    #[error("record {index}: byte {offset} is {value}, a bool must be 0 or 1")]
    Bool {
        index: usize,
        offset: usize,
        value: u8,
    },
    #[error("control message {0}: expected 1 (start) or 2 (shutdown)")]
    Control(u32),
}

/// The header and the payload of a frame.
pub fn split(bytes: &[u8]) -> Result<(Header, &[u8]), FrameError> {
    if bytes.len() < HEADER_BYTES {
        return Err(FrameError::Short(bytes.len()));
    }
    let word = |i: usize| u64::from_le_bytes(bytes[8 * i..8 * i + 8].try_into().expect("8 bytes"));
    let h = Header {
        magic: word(0) as u32,
        source: (word(0) >> 32) as u32,
        seq: word(1),
        aux: word(2),
    };
    if h.magic != MAGIC {
        return Err(FrameError::Magic);
    }
    Ok((h, &bytes[HEADER_BYTES..]))
}

/// The records of `payload` (checked: whole records, bools 0 or 1).
pub fn records<T: Wire>(payload: &[u8]) -> Result<Vec<T>, FrameError> {
    let size = size_of::<T>();
    if !payload.len().is_multiple_of(size) {
        return Err(FrameError::Length {
            len: payload.len(),
            size,
        });
    }
    for (index, record) in payload.chunks_exact(size).enumerate() {
        for &offset in T::BOOL_OFFSETS {
            if record[offset] > 1 {
                return Err(FrameError::Bool {
                    index,
                    offset,
                    value: record[offset],
                });
            }
        }
    }
    let n = payload.len() / size;
    let mut out = Vec::<T>::with_capacity(n);
    // SAFETY: `n` records of `size` bytes each, every byte pattern valid (bools checked
    // above, `Wire`'s contract for the rest); the copy is bytewise, so alignment of
    // `payload` does not matter.
    unsafe {
        std::ptr::copy_nonoverlapping(
            payload.as_ptr(),
            out.as_mut_ptr().cast::<u8>(),
            payload.len(),
        );
        out.set_len(n);
    }
    Ok(out)
}

/// A weights message as one payload: the header, then the f32 weights.
pub fn weights_payload(header: &WeightsHeader, weights: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(size_of::<WeightsHeader>() + 4 * weights.len());
    push(&mut out, std::slice::from_ref(header));
    push(&mut out, weights);
    out
}

/// The header and weights of a weights payload.
pub fn weights_of(payload: &[u8]) -> Result<(WeightsHeader, Vec<f32>), FrameError> {
    let n = size_of::<WeightsHeader>();
    if payload.len() < n {
        return Err(FrameError::Short(payload.len()));
    }
    let header = records::<WeightsHeader>(&payload[..n])?[0];
    Ok((header, records::<f32>(&payload[n..])?))
}

/// A control message as 4 bytes.
pub fn control_payload(m: ControlMsg) -> [u8; 4] {
    (m as u32).to_le_bytes()
}

pub fn control_of(payload: &[u8]) -> Result<ControlMsg, FrameError> {
    let word: [u8; 4] = payload.try_into().map_err(|_| FrameError::Length {
        len: payload.len(),
        size: 4,
    })?;
    match u32::from_le_bytes(word) {
        1 => Ok(ControlMsg::Start),
        2 => Ok(ControlMsg::Shutdown),
        other => Err(FrameError::Control(other)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn transition(step: u32) -> Transition {
        let mut t = Transition {
            step,
            actor: 3,
            episode: 7,
            last: step == 2,
            reward: -0.5 * step as f32,
            ..Default::default()
        };
        t.state[68] = 1.25;
        t
    }

    #[test]
    fn records_round_trip_through_a_frame() {
        let items: Vec<Transition> = (0..3).map(transition).collect();
        let h = Header {
            magic: MAGIC,
            source: 9,
            seq: 41,
            aux: 5,
        };
        let bytes = frame(h, &[bytes_of(&items)]);
        let (back, payload) = split(&bytes).unwrap();
        assert_eq!(back, h);
        assert_eq!(records::<Transition>(payload).unwrap(), items);
    }

    #[test]
    fn bad_frames_are_named() {
        assert_eq!(split(&[0; 10]), Err(FrameError::Short(10)));
        assert_eq!(split(&[0; 30]), Err(FrameError::Magic));
        let one = bytes_of(std::slice::from_ref(&transition(0))).to_vec();
        assert!(matches!(
            records::<Transition>(&one[..100]),
            Err(FrameError::Length { len: 100, .. })
        ));
        let mut bad = one.clone();
        bad[offset_of!(Transition, last)] = 2;
        assert!(matches!(
            records::<Transition>(&bad),
            Err(FrameError::Bool {
                index: 0,
                value: 2,
                ..
            })
        ));
        assert_eq!(control_of(&7u32.to_le_bytes()), Err(FrameError::Control(7)));
        assert_eq!(
            control_of(&control_payload(ControlMsg::Shutdown)),
            Ok(ControlMsg::Shutdown)
        );
    }

    #[test]
    fn weights_round_trip() {
        let mut h = WeightsHeader {
            version: 12,
            policies: 1,
            ..Default::default()
        };
        h.lengths[0] = 3;
        h.accounted.episodes[2] = 5;
        let (back, w) = weights_of(&weights_payload(&h, &[1.0, -2.0, 3.5])).unwrap();
        assert_eq!(back, h);
        assert_eq!(w, vec![1.0, -2.0, 3.5]);
    }
}
