//! Reading a file the user named, safely (host only, feature `std`).
//!
//! Every input file of the tools (a scenario, a training config, a policy
//! blob, a replay) goes through [`read`]:
//!
//! - the path must name a regular file (a symlink to one is fine). It is
//!   checked before opening, because opening a FIFO for reading blocks until
//!   a writer appears: `tfdqn eval --scenario some.fifo` would hang instead
//!   of failing;
//! - the file may hold at most `max_bytes`, checked before anything is
//!   allocated and again while reading (a file can grow in between), so a
//!   wrong path (a disk image, a log) is refused instead of read into memory.

use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};

/// Why an input file could not be read.
#[derive(Debug)]
#[non_exhaustive]
pub enum InputFileError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The path is not a regular file (a directory, a FIFO, a device).
    NotAFile {
        /// The path.
        path: PathBuf,
    },
    /// The file is larger than its kind of input can be.
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its length, bytes (at least `max + 1` when it grew while read).
        len: u64,
        /// The cap, bytes.
        max: u64,
    },
    /// The file is not UTF-8 text ([`read_to_string`]).
    NotText {
        /// The file.
        path: PathBuf,
    },
}

impl InputFileError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            InputFileError::Io { path, .. }
            | InputFileError::NotAFile { path }
            | InputFileError::TooLarge { path, .. }
            | InputFileError::NotText { path } => path,
        }
    }
}

impl fmt::Display for InputFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            // The OS's words are the `source`, as error chains expect.
            InputFileError::Io { path, .. } => write!(f, "cannot read {}", path.display()),
            InputFileError::NotAFile { path } => write!(
                f,
                "{} is not a regular file (a directory, FIFO or device cannot be read as input)",
                path.display()
            ),
            InputFileError::TooLarge { path, len, max } => write!(
                f,
                "{} is {len} bytes, more than this kind of file can be ({max} at most)",
                path.display()
            ),
            InputFileError::NotText { path } => {
                write!(f, "{} is not UTF-8 text", path.display())
            }
        }
    }
}

impl std::error::Error for InputFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            InputFileError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The bytes of the regular file at `path`, at most `max_bytes` of them.
pub fn read(path: &Path, max_bytes: u64) -> Result<Vec<u8>, InputFileError> {
    let io = |source| InputFileError::Io {
        path: path.to_owned(),
        source,
    };
    let not_a_file = || InputFileError::NotAFile {
        path: path.to_owned(),
    };
    let too_large = |len| InputFileError::TooLarge {
        path: path.to_owned(),
        len,
        max: max_bytes,
    };
    // Before opening: opening a FIFO blocks.
    if !std::fs::metadata(path).map_err(io)?.is_file() {
        return Err(not_a_file());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // Again on what was opened, in case the path changed in between.
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(not_a_file());
    }
    if meta.len() > max_bytes {
        return Err(too_large(meta.len()));
    }
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// The text of the regular file at `path`, at most `max_bytes` long.
pub fn read_to_string(path: &Path, max_bytes: u64) -> Result<String, InputFileError> {
    String::from_utf8(read(path, max_bytes)?).map_err(|_| InputFileError::NotText {
        path: path.to_owned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("tfdqn-base-input-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn reads_a_regular_file_and_a_symlink_to_one() {
        let dir = scratch("regular");
        let file = dir.join("a.toml");
        std::fs::write(&file, "x = 1\n").unwrap();
        let link = dir.join("link.toml");
        std::os::unix::fs::symlink(&file, &link).unwrap();
        assert_eq!(read_to_string(&file, 64).unwrap(), "x = 1\n");
        assert_eq!(read_to_string(&link, 64).unwrap(), "x = 1\n");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn refuses_directories_fifos_and_devices_without_blocking() {
        let dir = scratch("special");
        let fifo = dir.join("pipe");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success(), "mkfifo failed");
        // Opening the FIFO would block this test forever; it must not be opened.
        for path in [dir.as_path(), fifo.as_path(), Path::new("/dev/null")] {
            let err = read(path, 64).unwrap_err();
            assert!(
                matches!(err, InputFileError::NotAFile { .. }),
                "{}: {err}",
                path.display()
            );
            assert!(err.to_string().contains("not a regular file"), "{err}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn refuses_a_file_over_the_cap_and_names_both_sizes() {
        let dir = scratch("large");
        let file = dir.join("big");
        std::fs::write(&file, [0u8; 65]).unwrap();
        let err = read(&file, 64).unwrap_err();
        assert!(
            matches!(
                err,
                InputFileError::TooLarge {
                    len: 65,
                    max: 64,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(read(&file, 65).is_ok());
        std::fs::write(&file, [0xff, 0xfe]).unwrap();
        assert!(matches!(
            read_to_string(&file, 64),
            Err(InputFileError::NotText { .. })
        ));
        assert!(matches!(
            read(&dir.join("missing"), 64),
            Err(InputFileError::Io { .. })
        ));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
