//! The flash partition a flight controller boots its policy from.
//!
//! The firmware image holds code only; the policy and the firmware's
//! settings live in a partition of their own, so a new blob is flashed (or,
//! in QEMU, loaded at the partition's address) without relinking. The
//! partition is [`PARTITION_MAGIC`] followed by a postcard-encoded
//! [`Partition`]: the settings, the blob and, optionally, the road map of
//! the area the vehicle flies (`crate::roadmap`). The blob and the map are
//! borrowed in place, never copied to RAM; [`Blob::load`](crate::Blob::load)
//! checks the blob as it checks any other, and
//! [`Firmware::set_road_map`](crate::link::Firmware::set_road_map) the map.
//!
//! Layout version 2 added the road map, version 3 the camera on board (the
//! detector blob and the association's settings); a partition of another
//! version is refused with both versions named ([`PartitionError::Version`]).

use serde::{Deserialize, Serialize};

use crate::belief::{BeliefConfig, Clutter};
use crate::link::FirmwareConfig;

/// The partition's first bytes: "TFDQN", "FW", and the layout's version
/// ([`PARTITION_VERSION`]).
pub const PARTITION_MAGIC: [u8; 8] = *b"TFDQNFW\x03";

/// The layout version this firmware reads: the magic's last byte.
pub const PARTITION_VERSION: u8 = PARTITION_MAGIC[7];

/// Where the partition sits on the board the processor-in-the-loop runs
/// (QEMU's MPS2-AN386): the top MiB of its 4 MiB code memory, which the
/// firmware image's `memory.x` keeps free.
pub const MPS2_PARTITION_ADDR: usize = 0x0030_0000;
/// The partition's size there.
pub const MPS2_PARTITION_LEN: usize = 0x0010_0000;

/// What the partition holds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partition<'a> {
    /// The firmware's settings (the sweep, the envelope override, timing).
    pub config: FirmwareConfig,
    /// The `.tfdqn` policy blob, as written by `tfdqn export`.
    #[serde(borrow)]
    pub blob: &'a [u8],
    /// The road map the target drives on (`crate::roadmap`'s file form, as
    /// `perception::road_map_of` writes it), if the vehicle flies with one:
    /// the lost-target sweep then searches a belief of where the target is
    /// on it instead of flying its grid.
    #[serde(borrow)]
    pub road_map: Option<&'a [u8]>,
    /// The camera on board, if the vehicle sends its frames
    /// ([`Firmware::set_camera`](crate::link::Firmware::set_camera)).
    #[serde(borrow)]
    pub camera: Option<PartitionCamera<'a>>,
}

/// The camera on board as the partition holds it: the detector blob
/// (`.tfdet`, borrowed in place) and the association's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartitionCamera<'a> {
    /// The detector blob.
    #[serde(borrow)]
    pub detector: &'a [u8],
    /// The association's belief settings.
    pub belief: BeliefConfig,
    /// The other cars it expects.
    pub clutter: Clutter,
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
    /// A partition of another layout version (written by another
    /// release of `tfdqn`).
    Version {
        /// The version found.
        found: u8,
        /// [`PARTITION_VERSION`].
        supported: u8,
    },
    /// The magic is there but the contents do not decode (cut short).
    Malformed,
}

impl core::fmt::Display for PartitionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PartitionError::NoMagic { found } => write!(
                f,
                "no policy partition: it starts with {found:02x?}, not {PARTITION_MAGIC:02x?}"
            ),
            PartitionError::Version { found, supported } => write!(
                f,
                "the policy partition has layout version {found}, this firmware reads version \
                 {supported}: write it again with this release's `tfdqn`"
            ),
            PartitionError::Malformed => write!(f, "the policy partition is cut short"),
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
        let [.., version] = found;
        if found[..7] == PARTITION_MAGIC[..7] && version != PARTITION_VERSION {
            return Err(PartitionError::Version {
                found: version,
                supported: PARTITION_VERSION,
            });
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
        let map = [9u8; 40];
        let camera = PartitionCamera {
            detector: &[5u8; 20],
            belief: BeliefConfig::for_speeds(0.5, 1.5),
            clutter: Clutter {
                look_alikes: 4.0,
                false_alarms_per_frame: 0.01,
            },
        };
        for (road_map, camera) in [(None, None), (Some(&map[..]), Some(camera))] {
            let mut flash = Partition {
                config,
                blob: &blob,
                road_map,
                camera,
            }
            .to_vec();
            flash.extend([0xFF; 64]);
            let p = Partition::parse(&flash).unwrap();
            assert_eq!(p.config, config);
            assert_eq!(p.blob, &blob);
            assert_eq!(p.road_map, road_map);
            assert_eq!(p.camera, camera);
        }
    }

    #[test]
    fn a_partition_of_another_layout_version_is_refused_naming_both() {
        let mut old = Partition {
            config: FirmwareConfig::default(),
            blob: &[1, 2, 3],
            road_map: None,
            camera: None,
        }
        .to_vec();
        old[7] = 2;
        let err = Partition::parse(&old).unwrap_err();
        assert_eq!(
            err,
            PartitionError::Version {
                found: 2,
                supported: 3
            }
        );
        let text = err.to_string();
        assert!(
            text.contains("version 2") && text.contains("version 3"),
            "{text}"
        );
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
            road_map: Some(&[8; 30]),
            camera: None,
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
