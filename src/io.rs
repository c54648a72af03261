//! Bounded reading of the files the crate and its examples read (URDF,
//! scenario).
//!
//! [`read_to_string_bounded`] is the one reader: it refuses anything that is
//! not a regular file (a FIFO, a character or block device such as
//! `/dev/zero`, a socket, a directory) **before opening it**, so it never
//! blocks on a FIFO without a writer, and it stops reading at its cap
//! whatever size the file claims (`/proc` files claim 0 bytes, a file can
//! grow while it is read), so no file can exhaust memory.
//!
//! The file type is checked twice: on the path before opening (opening a
//! FIFO for reading blocks until a writer comes) and on the open handle
//! (the path may have been replaced in between). A FIFO swapped in between
//! the two checks can still block the `open` itself; a reader that must
//! rule that out too needs `O_NONBLOCK`, which the standard library does not
//! name portably.

use std::io::Read as _;
use std::path::{Path, PathBuf};

/// A file that could not be read by [`read_to_string_bounded`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The operating system refused (no such file, no permission, ...) or
    /// the text is not UTF-8 ([`std::io::ErrorKind::InvalidData`]).
    #[error("cannot read `{}`", path.display())]
    Io {
        /// The path given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The path is not a regular file (after following symbolic links).
    #[error("`{}` is a {kind}, not a regular file", path.display())]
    NotAFile {
        /// The path given.
        path: PathBuf,
        /// What it is: "directory", "FIFO", "character device", "block
        /// device", "socket" or "special file".
        kind: &'static str,
    },
    /// The file holds more than the reader's cap; reading stopped at the
    /// cap.
    #[error("`{}` is larger than the {max} bytes accepted", path.display())]
    TooLarge {
        /// The path given.
        path: PathBuf,
        /// The cap \[bytes\].
        max: usize,
    },
}

impl ReadError {
    /// The path the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::NotAFile { path, .. }
            | ReadError::TooLarge { path, .. } => path,
        }
    }
}

/// What a file type is, in words, for [`ReadError::NotAFile`].
fn kind_of(file_type: std::fs::FileType) -> &'static str {
    if file_type.is_dir() {
        return "directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if file_type.is_fifo() {
            return "FIFO";
        }
        if file_type.is_char_device() {
            return "character device";
        }
        if file_type.is_block_device() {
            return "block device";
        }
        if file_type.is_socket() {
            return "socket";
        }
    }
    "special file"
}

/// Reads a regular file of at most `max_bytes` bytes as UTF-8 text.
///
/// Never blocks on a FIFO or device (refused before opening), never reads
/// more than `max_bytes + 1` bytes (whatever the file's metadata says), and
/// allocates at most about `max_bytes`.
///
/// # Errors
/// [`ReadError::NotAFile`] for a directory, FIFO, device or socket;
/// [`ReadError::TooLarge`] for more than `max_bytes` bytes;
/// [`ReadError::Io`] for an operating-system error or text that is not
/// UTF-8.
pub fn read_to_string_bounded(
    path: impl AsRef<Path>,
    max_bytes: usize,
) -> Result<String, ReadError> {
    let path = path.as_ref();
    let bytes = read_bounded(path, max_bytes)?;
    String::from_utf8(bytes).map_err(|e| ReadError::Io {
        path: path.to_owned(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("the file is not UTF-8 text ({e})"),
        ),
    })
}

/// Reads a regular file of at most `max_bytes` bytes (a binary mesh),
/// with the guarantees of [`read_to_string_bounded`].
///
/// # Errors
/// As [`read_to_string_bounded`], but any bytes are accepted.
pub fn read_bounded(path: impl AsRef<Path>, max_bytes: usize) -> Result<Vec<u8>, ReadError> {
    let path = path.as_ref();
    let io = |source| ReadError::Io {
        path: path.to_owned(),
        source,
    };
    let not_a_file = |file_type: std::fs::FileType| ReadError::NotAFile {
        path: path.to_owned(),
        kind: kind_of(file_type),
    };
    // Before opening: opening a FIFO for reading blocks until a writer comes.
    let metadata = std::fs::metadata(path).map_err(io)?;
    if !metadata.file_type().is_file() {
        return Err(not_a_file(metadata.file_type()));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // The open handle: the path may have been swapped since.
    let metadata = file.metadata().map_err(io)?;
    if !metadata.file_type().is_file() {
        return Err(not_a_file(metadata.file_type()));
    }
    // The claimed size is only a hint for the first allocation.
    let hint = usize::try_from(metadata.len()).map_or(max_bytes, |n| n.min(max_bytes));
    let mut bytes = Vec::with_capacity(hint.saturating_add(1));
    let limit = u64::try_from(max_bytes).map_or(u64::MAX, |m| m.saturating_add(1));
    file.take(limit).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() > max_bytes {
        return Err(ReadError::TooLarge {
            path: path.to_owned(),
            max: max_bytes,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hqp-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn a_file_at_the_cap_is_read_and_one_byte_more_is_refused() {
        let path = temp("cap.txt", b"0123456789");
        assert_eq!(read_to_string_bounded(&path, 10).unwrap(), "0123456789");
        let e = read_to_string_bounded(&path, 9).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { max: 9, .. }), "{e:?}");
    }

    #[test]
    fn a_directory_is_not_a_file() {
        let e = read_to_string_bounded(std::env::temp_dir(), 10).unwrap_err();
        assert!(
            matches!(
                e,
                ReadError::NotAFile {
                    kind: "directory",
                    ..
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn text_that_is_not_utf8_is_an_io_error() {
        let path = temp("latin1.txt", &[0x61, 0xe9, 0x62]);
        let e = read_to_string_bounded(&path, 10).unwrap_err();
        match e {
            ReadError::Io { source, .. } => {
                assert_eq!(source.kind(), std::io::ErrorKind::InvalidData)
            }
            e => panic!("{e:?}"),
        }
    }
}
