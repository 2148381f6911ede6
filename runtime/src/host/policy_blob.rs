//! A policy blob read from a file, validated once at the edge (host only).
//!
//! Every host path that flies a blob (`tfdqn eval`, the SITL firmware, the
//! demo) starts from [`PolicyBlob::read`]: the file is read with a size cap,
//! validated by [`Blob::load`] exactly once, and the result (a name and a
//! [`Blob`]) is passed down. Nothing further along reads or validates the
//! bytes again.

use std::fmt;
use std::path::{Path, PathBuf};

use base::input_file::InputFileError;

use crate::blob::Blob;
use crate::error::LoadError;
use crate::format::Gate;

/// Largest file [`read_blob_file`] accepts, bytes.
///
/// The largest blob the runtime can load (`MAX_LAYERS` layers of
/// `MAX_WIDTH` x `MAX_WIDTH` int8 weights with their per-channel parameters,
/// plus metadata) is well under 128 KiB; a 1 MiB cap refuses a wrong file
/// (a log, a disk image) before allocating for it.
pub const MAX_BLOB_FILE_BYTES: u64 = 1 << 20;

/// Why a policy file could not be used.
#[derive(Debug)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read: missing, not a regular file, or larger
    /// than [`MAX_BLOB_FILE_BYTES`].
    File(InputFileError),
    /// The bytes are not a valid blob.
    Invalid {
        /// The file.
        path: PathBuf,
        /// The loader's verdict.
        source: LoadError,
    },
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::File(e) => write!(f, "policy blob: {e}"),
            ReadError::Invalid { path, .. } => {
                write!(f, "{} is not a valid policy blob", path.display())
            }
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::File(e) => e.source(),
            ReadError::Invalid { source, .. } => Some(source),
        }
    }
}

/// The bytes of the file at `path`: a regular file of at most
/// [`MAX_BLOB_FILE_BYTES`], not validated (`tfdqn inspect` shows a damaged
/// blob's structure).
pub fn read_blob_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    base::input_file::read(path, MAX_BLOB_FILE_BYTES).map_err(ReadError::File)
}

/// `name` with each control character written as its Rust escape, the rest
/// as it is.
fn printable(name: &str) -> String {
    name.chars()
        .map(|c| match c.is_control() {
            true => c.escape_default().to_string(),
            false => c.to_string(),
        })
        .collect()
}

/// A validated blob with the name it was loaded under.
///
/// The bytes live for the rest of the process, as a flashed blob does, so
/// the [`Blob`] borrows them for `'static` and clones are cheap.
#[derive(Clone, Debug)]
pub struct PolicyBlob {
    name: String,
    bytes: &'static [u8],
    blob: Blob<'static>,
}

impl PolicyBlob {
    /// Reads and validates the blob at `path`; its name is the file name.
    ///
    /// The bytes are leaked to get the `'static` lifetime a flashed blob has:
    /// one allocation per loaded policy, for the life of the process.
    pub fn read(path: &Path) -> Result<PolicyBlob, ReadError> {
        let bytes: &'static [u8] = Box::leak(read_blob_file(path)?.into_boxed_slice());
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        PolicyBlob::from_static(&name, bytes).map_err(|source| ReadError::Invalid {
            path: path.to_owned(),
            source,
        })
    }

    /// Validates bytes that already live for the whole program (a blob made
    /// in memory, or `include_bytes!`).
    pub fn from_static(name: &str, bytes: &'static [u8]) -> Result<PolicyBlob, LoadError> {
        Ok(PolicyBlob {
            name: printable(name),
            bytes,
            blob: Blob::load(bytes)?,
        })
    }

    /// Validates `bytes` made in memory (a test's or the demo's blob),
    /// leaking them as [`PolicyBlob::read`] does.
    pub fn from_vec(name: &str, bytes: Vec<u8>) -> Result<PolicyBlob, LoadError> {
        PolicyBlob::from_static(name, Box::leak(bytes.into_boxed_slice()))
    }

    /// The name it was loaded under (the file name), with any control
    /// character escaped (`\u{1b}`, `\r`, `\u{0}`): it is printed in tables
    /// and messages, where a raw escape would drive the terminal.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The blob's bytes, as read (what a flashing tool writes).
    pub fn bytes(&self) -> &'static [u8] {
        self.bytes
    }

    /// The validated blob.
    pub fn blob(&self) -> &Blob<'static> {
        &self.blob
    }

    /// A loud warning if the blob failed its export gate (it was written
    /// with `--allow-low-agreement`); `None` if it passed or was never
    /// measured.
    pub fn gate_warning(&self) -> Option<String> {
        gate_warning(&self.name, &self.blob.metadata().gate)
    }
}

/// The warning for a blob called `name` whose export gate says `gate`:
/// `Some` only when it was measured and failed.
pub fn gate_warning(name: &str, gate: &Gate) -> Option<String> {
    if gate.passed() != Some(false) {
        return None;
    }
    Some(format!(
        "!!! {name} FAILED its export gate: its int8 network picks the trained network's move on \
         {:.2} % of {} calibration states, below the {:.0} % bar; it was written with \
         --allow-low-agreement and may not fly as it trained !!!",
        100.0 * gate.agreement().unwrap_or(0.0),
        gate.states,
        f64::from(gate.min_agreement_ppm) / 1e4
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tfdqn-policy-blob-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_name_with_control_characters_is_printed_escaped() {
        let (_, _, bytes) =
            crate::host::default_blob(crate::ActionSet::Paper, crate::host::DEFAULT_SEED);
        let p = PolicyBlob::from_vec("evil\u{1b}[2J\r\0.tfdqn", bytes).unwrap();
        assert_eq!(p.name(), "evil\\u{1b}[2J\\r\\u{0}.tfdqn");
        assert!(!p.name().chars().any(char::is_control));
        assert_eq!(printable("général.tfdqn"), "général.tfdqn");
    }

    #[test]
    fn reads_the_golden_blob_and_refuses_a_damaged_one_in_words() {
        let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/golden.tfdqn");
        let p = PolicyBlob::read(&golden).unwrap();
        assert_eq!(p.name(), "golden.tfdqn");
        assert_eq!(p.blob().len_bytes(), std::fs::read(&golden).unwrap().len());

        let mut bytes = std::fs::read(&golden).unwrap();
        bytes[100] ^= 1;
        let bad = scratch("bad.tfdqn");
        std::fs::write(&bad, &bytes).unwrap();
        let err = PolicyBlob::read(&bad).unwrap_err();
        assert!(err.to_string().contains("bad.tfdqn"), "{err}");
        let cause = err.source().expect("the loader's verdict").to_string();
        assert!(cause.contains("CRC"), "{cause}");
        std::fs::remove_file(&bad).unwrap();
    }

    #[test]
    fn refuses_what_is_not_a_blob_file_before_reading_it() {
        let missing = scratch("missing.tfdqn");
        assert!(matches!(
            PolicyBlob::read(&missing),
            Err(ReadError::File(InputFileError::Io { .. }))
        ));
        let dir = missing.parent().unwrap();
        assert!(matches!(
            read_blob_file(dir),
            Err(ReadError::File(InputFileError::NotAFile { .. }))
        ));
        let big = scratch("big.tfdqn");
        let f = std::fs::File::create(&big).unwrap();
        f.set_len(MAX_BLOB_FILE_BYTES + 1).unwrap();
        let err = read_blob_file(&big).unwrap_err();
        assert!(
            matches!(err, ReadError::File(InputFileError::TooLarge { .. })),
            "{err}"
        );
        assert!(err.to_string().contains("1048577 bytes"), "{err}");
        std::fs::remove_file(&big).unwrap();
    }
}
