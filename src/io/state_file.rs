//! Reading a state file (parameters, mission, signing key) at start-up:
//! only a regular file of bounded size is read. A FIFO would block the
//! start forever, a link to `/dev/zero` would fill the memory, and a
//! dangling link must not read as "no file" (for the signing key that
//! would start the vehicle unsigned).

use std::io::{self, Read};
use std::path::Path;

/// Largest parameter or mission state file read (a full 20,000-item
/// mission is about 2 MB).
pub const MAX_STATE_FILE_BYTES: u64 = 8 << 20;
/// Largest signing key file read.
pub const MAX_KEY_FILE_BYTES: u64 = 4096;
/// Largest experiment log read by `identify`, `linearity` and `tune` (a
/// 10,000 s log at 100 Hz is about 40 MB).
pub const MAX_LOG_FILE_BYTES: u64 = 512 << 20;
/// Largest mission, plan or model file a command reads.
pub const MAX_INPUT_FILE_BYTES: u64 = MAX_STATE_FILE_BYTES;

/// Read `path` as text. `NotFound` only when nothing is there at all; a
/// dangling symbolic link, a file that is not regular, one larger than
/// `max_bytes` or not UTF-8 is an error of another kind.
pub fn read_state_file(path: &Path, max_bytes: u64) -> io::Result<String> {
    let link = std::fs::symlink_metadata(path)?;
    if link.file_type().is_symlink() {
        if let Err(e) = std::fs::metadata(path) {
            if e.kind() == io::ErrorKind::NotFound {
                return Err(io::Error::other(
                    "a symbolic link to a file that does not exist",
                ));
            }
            return Err(e);
        }
    }
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    // Opening a FIFO for reading would wait for a writer: don't.
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.custom_flags(libc::O_NONBLOCK);
    }
    let file = opts.open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("larger than {max_bytes} bytes"),
        ));
    }
    String::from_utf8(bytes)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "not UTF-8 text"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_bounded_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a");
        assert_eq!(
            read_state_file(&p, 10).unwrap_err().kind(),
            io::ErrorKind::NotFound
        );
        std::fs::write(&p, "hello").unwrap();
        assert_eq!(read_state_file(&p, 10).unwrap(), "hello");
        assert!(read_state_file(&p, 4).is_err(), "too large");
        #[cfg(unix)]
        {
            let dangling = dir.path().join("dangling");
            std::os::unix::fs::symlink(dir.path().join("nothing"), &dangling).unwrap();
            let e = read_state_file(&dangling, 10).unwrap_err();
            assert_ne!(e.kind(), io::ErrorKind::NotFound, "{e}");
            let zero = dir.path().join("zero");
            std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
            assert!(read_state_file(&zero, 1 << 20).is_err());
            let fifo = dir.path().join("fifo");
            let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
            // SAFETY: a valid NUL-terminated path.
            assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
            // Returns at once (no writer), refused.
            assert!(read_state_file(&fifo, 10).is_err());
        }
    }
}
