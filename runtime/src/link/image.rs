//! The camera's frames over MAVLink's image transmission protocol: what
//! the vehicle's camera sends ([`handshake_for`], [`packet_of`]) and how
//! the firmware puts a frame back together ([`ImageReceiver`]).
//!
//! A frame goes as one DATA_TRANSMISSION_HANDSHAKE (#130) announcing it
//! (`mavtype` MAVLINK_DATA_STREAM_IMG_RAW8U, 8-bit grayscale, row 0 the
//! northern edge; `width` = `height`, the camera's square picture; `size`
//! their product; `payload` [`IMAGE_PAYLOAD`] bytes a packet; `packets`
//! the count of them), then that many ENCAPSULATED_DATA (#131), `seqnr`
//! 0 up, each carrying the next [`IMAGE_PAYLOAD`] bytes, the last one
//! padded with zeros. The protocol's handshake is a request and its
//! acknowledgement; a camera that streams, as this one does, sends the
//! acknowledging form (every field set) unasked before each frame.
//!
//! The receiver writes each packet at its place in the caller's buffer,
//! whatever order packets come in, and holds the frame whole once every
//! packet has come. A new handshake begins a new frame: the one before,
//! whole or not, is gone. A handshake the receiver cannot take (another
//! format, not square, a size that disagrees with the sides or the
//! packets, a frame larger than the buffer) is refused with the reason;
//! a packet with no frame begun, past the frame's count, or already
//! received changes nothing and is counted.

use mavlink::dialects::common::{
    MavlinkDataStreamType, DATA_TRANSMISSION_HANDSHAKE_DATA, ENCAPSULATED_DATA_DATA,
};

use crate::limits::{MAX_IMAGE_PACKETS, MAX_IMAGE_SIDE};

/// Bytes of a frame one ENCAPSULATED_DATA carries: its whole `data` field.
pub const IMAGE_PAYLOAD: usize = 253;

/// Packets a frame of `side x side` pixels takes.
pub const fn packets_for(side: usize) -> usize {
    (side * side).div_ceil(IMAGE_PAYLOAD)
}

/// The handshake that announces a `side x side` grayscale frame. `None`
/// for a side of more than [`MAX_IMAGE_SIDE`] pixels.
pub fn handshake_for(side: usize) -> Option<DATA_TRANSMISSION_HANDSHAKE_DATA> {
    if side == 0 || side > MAX_IMAGE_SIDE {
        return None;
    }
    Some(DATA_TRANSMISSION_HANDSHAKE_DATA {
        size: (side * side) as u32,
        width: side as u16,
        height: side as u16,
        packets: packets_for(side) as u16,
        mavtype: MavlinkDataStreamType::MAVLINK_DATA_STREAM_IMG_RAW8U,
        payload: IMAGE_PAYLOAD as u8,
        // Meaningless for a raw frame; the protocol says 0-100.
        jpg_quality: 0,
    })
}

/// Packet `seqnr` of `pixels` (a whole frame), zero-padded; `None` past
/// its last packet.
pub fn packet_of(pixels: &[u8], seqnr: usize) -> Option<ENCAPSULATED_DATA_DATA> {
    let start = seqnr.checked_mul(IMAGE_PAYLOAD)?;
    let chunk = pixels
        .get(start..)?
        .get(..IMAGE_PAYLOAD.min(pixels.len() - start))?;
    if chunk.is_empty() {
        return None;
    }
    let mut data = [0u8; IMAGE_PAYLOAD];
    data[..chunk.len()].copy_from_slice(chunk);
    Some(ENCAPSULATED_DATA_DATA {
        seqnr: u16::try_from(seqnr).ok()?,
        data,
    })
}

/// Why a handshake was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageRefused {
    /// Not 8-bit grayscale (the protocol's type, as a number).
    NotRaw8(u8),
    /// Not a square picture.
    NotSquare {
        /// Pixels across.
        width: u16,
        /// Pixels down.
        height: u16,
    },
    /// Larger than the receiver's buffer (or [`MAX_IMAGE_SIDE`]).
    TooLarge {
        /// Bytes announced.
        size: u32,
        /// Bytes the receiver can hold.
        capacity: usize,
    },
    /// `size` is not `width x height`, or `packets` and `payload` do not
    /// carry exactly it.
    Inconsistent,
}

impl core::fmt::Display for ImageRefused {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ImageRefused::NotRaw8(t) => write!(
                f,
                "image type {t} is not MAVLINK_DATA_STREAM_IMG_RAW8U (2): only 8-bit grayscale is read"
            ),
            ImageRefused::NotSquare { width, height } => write!(
                f,
                "a {width} x {height} image is not square: the camera's frame is"
            ),
            ImageRefused::TooLarge { size, capacity } => write!(
                f,
                "a {size}-byte image does not fit the {capacity}-byte frame buffer"
            ),
            ImageRefused::Inconsistent => write!(
                f,
                "the handshake's size, sides, packets and payload disagree"
            ),
        }
    }
}

/// What became of the camera's frames (the receiver's counts, and the
/// firmware's once a frame is looked at).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ImageCounters {
    /// Frames announced and accepted.
    pub begun: u64,
    /// Frames that came whole.
    pub whole: u64,
    /// Frames replaced by a new handshake before they were whole.
    pub broken: u64,
    /// Handshakes refused.
    pub refused: u64,
    /// Packets that changed nothing: no frame begun, past its count, or a
    /// repeat.
    pub packets_ignored: u64,
    /// Ticks decided without their frame: a frame stamped, then replaced
    /// or broken before its tick was decided (real time, a lossy link).
    pub missing: u64,
    /// Frames the detector refused (a side it does not run on).
    pub undetected: u64,
}

impl core::ops::AddAssign for ImageCounters {
    fn add_assign(&mut self, other: ImageCounters) {
        // Every field by name, so that a new one cannot be left out.
        let ImageCounters {
            begun,
            whole,
            broken,
            refused,
            packets_ignored,
            missing,
            undetected,
        } = other;
        self.begun += begun;
        self.whole += whole;
        self.broken += broken;
        self.refused += refused;
        self.packets_ignored += packets_ignored;
        self.missing += missing;
        self.undetected += undetected;
    }
}

/// Puts frames back together in a buffer the caller provides (module
/// docs).
#[derive(Debug)]
pub struct ImageReceiver<'a> {
    buffer: &'a mut [u8],
    /// The frame in progress or whole: its side, its packets.
    side: usize,
    packets: usize,
    /// Which packets have come, a bit each.
    got: [u32; MAX_IMAGE_PACKETS.div_ceil(32)],
    received: usize,
    /// Frames begun so far: which frame is in the buffer.
    frame_id: u32,
}

impl<'a> ImageReceiver<'a> {
    /// A receiver writing into `buffer`: the largest frame it takes is
    /// `buffer.len()` pixels (and at most [`MAX_IMAGE_SIDE`] a side).
    pub fn new(buffer: &'a mut [u8]) -> ImageReceiver<'a> {
        ImageReceiver {
            buffer,
            side: 0,
            packets: 0,
            got: [0; MAX_IMAGE_PACKETS.div_ceil(32)],
            received: 0,
            frame_id: 0,
        }
    }

    /// A new frame announced by `h`; the one before is gone. Counted in
    /// `c`.
    pub fn on_handshake(
        &mut self,
        h: &DATA_TRANSMISSION_HANDSHAKE_DATA,
        c: &mut ImageCounters,
    ) -> Result<(), ImageRefused> {
        if self.packets > 0 && self.received < self.packets {
            c.broken += 1;
        }
        self.side = 0;
        self.packets = 0;
        self.received = 0;
        self.got = [0; MAX_IMAGE_PACKETS.div_ceil(32)];
        self.frame_id = self.frame_id.wrapping_add(1);
        let checked = self.check(h);
        match checked {
            Ok(side) => {
                self.side = side;
                self.packets = packets_for(side);
                c.begun += 1;
            }
            Err(_) => c.refused += 1,
        }
        checked.map(|_| ())
    }

    fn check(&self, h: &DATA_TRANSMISSION_HANDSHAKE_DATA) -> Result<usize, ImageRefused> {
        if h.mavtype != MavlinkDataStreamType::MAVLINK_DATA_STREAM_IMG_RAW8U {
            return Err(ImageRefused::NotRaw8(h.mavtype as u8));
        }
        if h.width != h.height {
            return Err(ImageRefused::NotSquare {
                width: h.width,
                height: h.height,
            });
        }
        let side = usize::from(h.width);
        let capacity = self.buffer.len().min(MAX_IMAGE_SIDE * MAX_IMAGE_SIDE);
        if h.size as usize > capacity || side > MAX_IMAGE_SIDE {
            return Err(ImageRefused::TooLarge {
                size: h.size,
                capacity,
            });
        }
        let consistent = side > 0
            && h.size as usize == side * side
            && usize::from(h.payload) == IMAGE_PAYLOAD
            && usize::from(h.packets) == packets_for(side);
        if !consistent {
            return Err(ImageRefused::Inconsistent);
        }
        Ok(side)
    }

    /// One packet of the frame in progress; `true` when it made the frame
    /// whole. Counted in `c`.
    pub fn on_packet(&mut self, p: &ENCAPSULATED_DATA_DATA, c: &mut ImageCounters) -> bool {
        let seq = usize::from(p.seqnr);
        let (word, bit) = (seq / 32, 1u32 << (seq % 32));
        if seq >= self.packets || self.got[word] & bit != 0 {
            c.packets_ignored += 1;
            return false;
        }
        let size = self.side * self.side;
        let start = seq * IMAGE_PAYLOAD;
        let n = IMAGE_PAYLOAD.min(size - start);
        self.buffer[start..start + n].copy_from_slice(&p.data[..n]);
        self.got[word] |= bit;
        self.received += 1;
        if self.received == self.packets {
            c.whole += 1;
            true
        } else {
            false
        }
    }

    /// Which frame the buffer holds (or is filling): a new handshake
    /// makes a new one.
    pub fn frame_id(&self) -> u32 {
        self.frame_id
    }

    /// The frame, when every packet of it has come: its pixels and side.
    pub fn whole(&self) -> Option<(&[u8], usize)> {
        (self.packets > 0 && self.received == self.packets)
            .then(|| (&self.buffer[..self.side * self.side], self.side))
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    fn frame(side: usize) -> std::vec::Vec<u8> {
        (0..side * side).map(|i| (i * 7 % 251) as u8).collect()
    }

    /// A frame sent packet by packet, in any order, with repeats, comes
    /// back byte for byte, and only once every packet has come.
    #[test]
    fn a_frame_comes_back_whole_in_any_order() {
        let side = 96;
        let sent = frame(side);
        let mut buf = [0u8; 96 * 96];
        let mut rx = ImageReceiver::new(&mut buf);
        let mut c = ImageCounters::default();
        rx.on_handshake(&handshake_for(side).unwrap(), &mut c)
            .unwrap();
        let n = packets_for(side);
        assert_eq!(n, 37);
        let mut order: std::vec::Vec<usize> = (0..n).rev().collect();
        order.insert(3, n - 1);
        for (k, &seq) in order.iter().enumerate() {
            assert!(rx.whole().is_none(), "whole after {k} packets");
            let whole = rx.on_packet(&packet_of(&sent, seq).unwrap(), &mut c);
            assert_eq!(whole, k == order.len() - 1);
        }
        let (pixels, got_side) = rx.whole().unwrap();
        assert_eq!((pixels, got_side), (&sent[..], side));
        assert_eq!(c.whole, 1);
        assert_eq!(c.packets_ignored, 1);
        assert!(packet_of(&sent, n).is_none());
    }

    /// Each bad handshake is refused with its reason, and no packet
    /// before a good one writes anything.
    #[test]
    fn bad_handshakes_are_refused_and_stray_packets_ignored() {
        let mut buf = [0u8; 32 * 32];
        let mut rx = ImageReceiver::new(&mut buf);
        let mut c = ImageCounters::default();
        assert!(!rx.on_packet(&packet_of(&frame(32), 0).unwrap(), &mut c));
        let good = handshake_for(32).unwrap();
        let jpeg = DATA_TRANSMISSION_HANDSHAKE_DATA {
            mavtype: MavlinkDataStreamType::MAVLINK_DATA_STREAM_IMG_JPEG,
            ..good
        };
        let wide = DATA_TRANSMISSION_HANDSHAKE_DATA { width: 33, ..good };
        let large = handshake_for(33).unwrap();
        let lying = DATA_TRANSMISSION_HANDSHAKE_DATA { packets: 3, ..good };
        assert_eq!(
            rx.on_handshake(&jpeg, &mut c),
            Err(ImageRefused::NotRaw8(0))
        );
        assert!(matches!(
            rx.on_handshake(&wide, &mut c),
            Err(ImageRefused::NotSquare { .. })
        ));
        assert!(matches!(
            rx.on_handshake(&large, &mut c),
            Err(ImageRefused::TooLarge { .. })
        ));
        assert_eq!(
            rx.on_handshake(&lying, &mut c),
            Err(ImageRefused::Inconsistent)
        );
        assert!(!rx.on_packet(&packet_of(&frame(32), 0).unwrap(), &mut c));
        assert_eq!(c.refused, 4);
        assert_eq!(c.packets_ignored, 2);
        // A frame begun and replaced before it is whole is counted broken.
        rx.on_handshake(&good, &mut c).unwrap();
        rx.on_packet(&packet_of(&frame(32), 0).unwrap(), &mut c);
        rx.on_handshake(&good, &mut c).unwrap();
        assert_eq!(c.broken, 1);
        assert!(rx.whole().is_none());
    }
}
