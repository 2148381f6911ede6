//! Writing an output file so that it is never half-written and never
//! replaces something that is not a regular file.
//!
//! A regular file (or a path that does not exist yet) is written to a
//! temporary file beside it, synced, and renamed over it, so a reader sees
//! the old bytes or the new ones, never a mix. Anything else is written
//! *through*: a character device (`/dev/null`, `/dev/stdout`), a FIFO or a
//! socket gets the bytes, and a symlink's target is written, the link kept.
//! A rename over `/dev/null` would make it a regular file for every program
//! on the machine, which is what this module exists to prevent.
//!
//! Three cases follow what the shell's `>` does rather than replace: a file
//! nobody may write (mode 444) is refused, saying so; a file with other
//! hard links is written in place (truncated, then written), so every link
//! sees the new bytes instead of the rename splitting them apart; and a
//! FIFO with no reader is an error at once instead of a write that blocks
//! forever after all the work.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};

/// Write `bytes` to `path`: atomically for a regular file or a new path,
/// straight through for a device, FIFO or socket, and to the target of a
/// symlink (the link stays). Every error names the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let target = resolve(path)?;
    let context = || format!("cannot write {}", path.display());
    match std::fs::metadata(&target) {
        Ok(meta) if meta.is_dir() => bail!("cannot write {}: it is a directory", path.display()),
        Ok(meta) if !meta.is_file() => write_through(&target, bytes).with_context(context),
        Ok(meta) if meta.permissions().readonly() => bail!(
            "cannot write {}: it is write-protected (nobody may write it); make it writable or \
             remove it first",
            path.display()
        ),
        Ok(meta) if hard_links(&meta) > 1 => write_in_place(&target, bytes).with_context(context),
        _ => replace(&target, bytes).with_context(context),
    }
}

/// How many names the file has (1 where the platform does not say).
fn hard_links(meta: &std::fs::Metadata) -> u64 {
    #[cfg(unix)]
    return std::os::unix::fs::MetadataExt::nlink(meta);
    #[cfg(not(unix))]
    return 1;
}

/// Truncate and write the file itself: its other hard links keep pointing
/// at it and see the new bytes. Not atomic, as the shell's `>` is not.
fn write_in_place(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// `path` with every symlink followed, or `path` itself when it does not
/// exist yet. A dangling symlink is an error: whatever it was meant to
/// point at, replacing the link with a file is not what its owner wants.
fn resolve(path: &Path) -> anyhow::Result<PathBuf> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_symlink() => std::fs::canonicalize(path)
            .with_context(|| format!("cannot write {}: a symlink to nowhere", path.display())),
        _ => Ok(path.to_owned()),
    }
}

/// Open without creating or truncating, and write: a device or FIFO has no
/// length to truncate and no directory entry to rename.
fn write_through(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    // Opening a FIFO to write blocks until a reader opens it. Opened
    // without blocking first, one with no reader fails at once (ENXIO);
    // one with a reader is then opened for the blocking writes while that
    // first handle still holds it (closing it first would give the reader
    // an end of file).
    #[cfg(unix)]
    let _probe = {
        use std::os::unix::fs::{FileTypeExt as _, OpenOptionsExt as _};
        let fifo = std::fs::metadata(path)?.file_type().is_fifo();
        match fifo {
            false => None,
            true => match std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(libc::O_NONBLOCK)
                .open(path)
            {
                Err(e) if e.raw_os_error() == Some(libc::ENXIO) => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::NotConnected,
                        "it is a FIFO with no reader: start the reader first",
                    ))
                }
                other => Some(other?),
            },
        }
    };
    let mut f = std::fs::OpenOptions::new().write(true).open(path)?;
    f.write_all(bytes)?;
    f.flush()
}

/// The name of a temporary file [`write_atomic`] writes beside its target
/// starts with this (a kill before the rename leaves it behind)...
pub const TEMP_PREFIX: &str = ".tfdqn-";
/// ...and ends with this.
pub const TEMP_SUFFIX: &str = ".tmp";

/// Whether `name` is one of [`write_atomic`]'s temporary files.
pub fn is_temporary(name: &str) -> bool {
    name.starts_with(TEMP_PREFIX) && name.ends_with(TEMP_SUFFIX)
}

/// A temporary file in the same directory (so the rename cannot cross file
/// systems), synced, then renamed over `path`. The temporary file is removed
/// on any error (`tempfile` deletes it when dropped unpersisted).
///
/// It gets the mode of the file it replaces, or for a new file the mode
/// `std::fs::write` would give it (0o666 less the umask):
/// `tempfile`'s own 0o600 would leave every output readable by its owner
/// only, and turn a shared file private the first time it is rewritten.
fn replace(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if path.file_name().is_none() {
        bail!("not a file path");
    }
    let mut builder = tempfile::Builder::new();
    builder.prefix(TEMP_PREFIX).suffix(TEMP_SUFFIX);
    // The umask applies to the mode asked for at creation, as for any
    // `open`; a replaced file's own mode is then set as it was.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut tmp = builder.tempfile_in(dir)?;
    if let Ok(meta) = std::fs::metadata(path) {
        tmp.as_file().set_permissions(meta.permissions())?;
    }
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("tfdqn-output-file-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_regular_file_is_replaced_whole_and_no_temporary_file_stays() {
        let dir = scratch("regular");
        let path = dir.join("out.json");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("out.json")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A new output gets the mode any other new file gets here; a rewritten
    /// one keeps its own.
    #[cfg(unix)]
    #[test]
    fn outputs_get_the_usual_mode_and_keep_their_own() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = scratch("mode");
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o7777;
        let plain = dir.join("plain");
        std::fs::write(&plain, b"x").unwrap();
        let ours = dir.join("ours.json");
        write_atomic(&ours, b"first").unwrap();
        assert_eq!(mode(&ours), mode(&plain));
        std::fs::set_permissions(&ours, std::fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&ours, b"second").unwrap();
        assert_eq!(mode(&ours), 0o640);
        assert_eq!(std::fs::read(&ours).unwrap(), b"second");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_fifo_is_written_through_and_stays_a_fifo() {
        // A FIFO made here stands for `/dev/null` and other special files:
        // the test must not risk the machine's own devices.
        use std::os::unix::fs::FileTypeExt as _;
        let dir = scratch("fifo");
        let fifo = dir.join("out.fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        // The reader holds the FIFO open before anything is written (read
        // and write, which Linux opens without waiting for a writer), as a
        // reader started first does.
        let (ready, opened) = std::sync::mpsc::channel();
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || {
                use std::io::Read as _;
                let mut f = std::fs::OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(fifo)
                    .unwrap();
                ready.send(()).unwrap();
                let mut got = [0u8; 7];
                f.read_exact(&mut got).unwrap();
                got
            })
        };
        opened.recv().unwrap();
        write_atomic(&fifo, b"through").unwrap();
        assert_eq!(&reader.join().unwrap(), b"through");
        assert!(std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_fifo_with_no_reader_is_an_error_at_once() {
        let dir = scratch("fifo-alone");
        let fifo = dir.join("out.fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let err = format!("{:#}", write_atomic(&fifo, b"x").unwrap_err());
        assert!(
            err.contains("out.fifo") && err.contains("no reader"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_write_protected_file_is_refused_and_left_as_it_was() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = scratch("readonly");
        let path = dir.join("out.json");
        std::fs::write(&path, b"keep").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
        let err = format!("{:#}", write_atomic(&path, b"new").unwrap_err());
        assert!(
            err.contains("out.json") && err.contains("write-protected"),
            "{err}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"keep");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_hard_linked_file_is_written_in_place_for_every_link() {
        use std::os::unix::fs::MetadataExt as _;
        let dir = scratch("hardlink");
        let path = dir.join("out.json");
        let other = dir.join("also.json");
        std::fs::write(&path, b"old").unwrap();
        std::fs::hard_link(&path, &other).unwrap();
        write_atomic(&path, b"new bytes").unwrap();
        assert_eq!(std::fs::read(&other).unwrap(), b"new bytes");
        assert_eq!(std::fs::metadata(&path).unwrap().nlink(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_symlink_is_kept_and_its_target_written() {
        let dir = scratch("symlink");
        let target = dir.join("target.json");
        std::fs::write(&target, b"old").unwrap();
        let link = dir.join("link.json");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&target).unwrap(), b"new");

        let dangling = dir.join("dangling.json");
        std::os::unix::fs::symlink(dir.join("missing"), &dangling).unwrap();
        let err = format!("{:#}", write_atomic(&dangling, b"x").unwrap_err());
        assert!(
            err.contains("dangling.json") && err.contains("nowhere"),
            "{err}"
        );
        assert!(std::fs::symlink_metadata(&dangling)
            .unwrap()
            .file_type()
            .is_symlink());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_directory_or_a_missing_folder_is_an_error_naming_the_path() {
        let dir = scratch("errors");
        let err = format!("{:#}", write_atomic(&dir, b"x").unwrap_err());
        assert!(err.contains("is a directory"), "{err}");
        let deep = dir.join("no/such/folder/out.json");
        let err = format!("{:#}", write_atomic(&deep, b"x").unwrap_err());
        assert!(err.contains("out.json"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
