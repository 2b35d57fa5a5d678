//! Opening input files so that a hostile path cannot hang or exhaust a tool: regular files
//! only (a FIFO or a device named like a bag blocks or never ends), and reads bounded by a size
//! the caller states.

use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;
use std::sync::OnceLock;

/// Largest text file (YAML, JSON, XML configuration) read whole: far above any real one.
pub const MAX_TEXT_BYTES: u64 = 256 << 20;

/// A cap read once per process: the whole number in environment variable `var` times `unit`,
/// or `default` when it is unset or not a whole number.
pub fn env_cap(cell: &'static OnceLock<u64>, var: &str, unit: u64, default: u64) -> u64 {
    *cell.get_or_init(|| {
        std::env::var(var)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map_or(default, |v| v.saturating_mul(unit))
    })
}

/// Opens `path` for reading if it is a regular file (after symlinks); anything else is an
/// [`io::ErrorKind::InvalidInput`] error saying what it is.
pub fn open_regular(path: &Path) -> io::Result<File> {
    // O_NONBLOCK: opening a FIFO with no writer would otherwise block here, before the check.
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    let kind = file.metadata()?.file_type();
    if !kind.is_file() {
        let what = if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_char_device() {
            "a character device"
        } else if kind.is_block_device() {
            "a block device"
        } else if kind.is_socket() {
            "a socket"
        } else if kind.is_dir() {
            "a directory"
        } else {
            "not a regular file"
        };
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{what}, not a regular file"),
        ));
    }
    // Regular files never block; the flag is harmless for them.
    Ok(file)
}

/// Reads a regular file whole, refusing one larger than `max` bytes before reading it.
pub fn read_bounded(path: &Path, max: u64) -> io::Result<Vec<u8>> {
    let file = open_regular(path)?;
    let len = file.metadata()?.len();
    if len > max {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{len} bytes, more than the {max} accepted"),
        ));
    }
    let mut out = Vec::with_capacity(len as usize);
    // `take`: a file that grows while it is read still stops at the bound.
    file.take(max + 1).read_to_end(&mut out)?;
    if out.len() as u64 > max {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("grew past the {max} bytes accepted while being read"),
        ));
    }
    Ok(out)
}

/// Whether `dir` is a folder with something in it (`false` when it does not exist).
pub fn dir_has_entries(dir: &Path) -> io::Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(mut entries) => Ok(entries.next().is_some()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

/// Reads a regular UTF-8 text file of at most [`MAX_TEXT_BYTES`].
pub fn read_text(path: &Path) -> io::Result<String> {
    let bytes = read_bounded(path, MAX_TEXT_BYTES)?;
    String::from_utf8(bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fifo_is_refused_at_once_and_named() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("x.mcap");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo only creates a file system entry.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let err = open_regular(&fifo).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("FIFO"), "{err}");
        let err = read_text(Path::new("/dev/zero")).unwrap_err();
        assert!(err.to_string().contains("character device"), "{err}");
        assert!(open_regular(dir.path()).is_err());
    }

    #[test]
    fn reads_stop_at_the_bound() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.bpk");
        std::fs::write(&p, vec![7u8; 1000]).unwrap();
        assert_eq!(read_bounded(&p, 1000).unwrap().len(), 1000);
        let err = read_bounded(&p, 999).unwrap_err();
        assert!(err.to_string().contains("1000 bytes"), "{err}");
    }
}
