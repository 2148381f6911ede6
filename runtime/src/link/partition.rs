//! The flash partition a flight controller boots its policy from.
//!
//! The firmware image holds code only; the policy and the firmware's
//! settings live in a partition of their own, so a new blob is flashed (or,
//! in QEMU, loaded at the partition's address) without relinking. The
//! partition is [`PARTITION_MAGIC`] followed by a postcard-encoded
//! [`Partition`]. The blob is borrowed in place, never copied to RAM, and
//! [`Blob::load`](crate::Blob::load) checks it as it checks any other.

use serde::{Deserialize, Serialize};

use crate::link::FirmwareConfig;

/// The partition's first bytes: "TFDQN", "FW", and the layout's version.
pub const PARTITION_MAGIC: [u8; 8] = *b"TFDQNFW\x01";

/// Where the partition sits on the board the processor-in-the-loop runs
/// (QEMU's MPS2-AN386): the top MiB of its 4 MiB code memory, which the
/// firmware image's `memory.x` keeps free.
pub const MPS2_PARTITION_ADDR: usize = 0x0030_0000;
/// The partition's size there.
pub const MPS2_PARTITION_LEN: usize = 0x0010_0000;

/// What the partition holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Partition<'a> {
    /// The firmware's settings (the sweep, the envelope override, timing).
    pub config: FirmwareConfig,
    /// The `.tfdqn` policy blob, as written by `tfdqn export`.
    #[serde(borrow)]
    pub blob: &'a [u8],
}

/// Why a partition was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PartitionError {
    /// The partition does not start with [`PARTITION_MAGIC`] (nothing was
    /// flashed there, or something else was).
    NoMagic {
        /// The first bytes found (zero-padded when the partition is shorter).
        found: [u8; 8],
    },
    /// The magic is there but the contents do not decode (cut short, or
    /// written by another version).
    Malformed,
}

impl core::fmt::Display for PartitionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PartitionError::NoMagic { found } => write!(
                f,
                "no policy partition: it starts with {found:02x?}, not {PARTITION_MAGIC:02x?}"
            ),
            PartitionError::Malformed => {
                write!(f, "the policy partition is cut short or of another version")
            }
        }
    }
}

impl core::error::Error for PartitionError {}

impl<'a> Partition<'a> {
    /// Reads the partition at the start of `flash` (trailing bytes, the
    /// rest of an erased partition, are ignored).
    pub fn parse(flash: &'a [u8]) -> Result<Partition<'a>, PartitionError> {
        let mut found = [0u8; 8];
        for (f, b) in found.iter_mut().zip(flash) {
            *f = *b;
        }
        let rest = flash
            .strip_prefix(&PARTITION_MAGIC[..])
            .ok_or(PartitionError::NoMagic { found })?;
        postcard::take_from_bytes(rest)
            .map(|(p, _)| p)
            .map_err(|_| PartitionError::Malformed)
    }

    /// The partition's bytes, as a flashing tool writes them.
    #[cfg(feature = "std")]
    pub fn to_vec(&self) -> std::vec::Vec<u8> {
        let mut bytes = PARTITION_MAGIC.to_vec();
        bytes.extend(postcard::to_stdvec(self).expect("a partition always serializes"));
        bytes
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    #[test]
    fn a_partition_reads_back_what_was_written_with_erased_flash_behind_it() {
        let blob = [1u8, 2, 3, 250];
        let config = FirmwareConfig {
            sweep: false,
            ..FirmwareConfig::default()
        };
        let mut flash = Partition {
            config,
            blob: &blob,
        }
        .to_vec();
        flash.extend([0xFF; 64]);
        let p = Partition::parse(&flash).unwrap();
        assert_eq!(p.config, config);
        assert_eq!(p.blob, &blob);
    }

    #[test]
    fn empty_or_cut_partitions_are_refused_with_what_was_found() {
        assert_eq!(
            Partition::parse(&[0u8; 32]),
            Err(PartitionError::NoMagic { found: [0; 8] })
        );
        assert!(Partition::parse(b"TFD").is_err());
        let full = Partition {
            config: FirmwareConfig::default(),
            blob: &[7; 100],
        }
        .to_vec();
        assert_eq!(
            Partition::parse(&full[..full.len() - 1]),
            Err(PartitionError::Malformed)
        );
        let text = Partition::parse(&[0u8; 32]).unwrap_err().to_string();
        assert!(text.contains("no policy partition"), "{text}");
    }
}
