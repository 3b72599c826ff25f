//! A read-only memory map of an input file: the commands read a large file where the page
//! cache already holds it, instead of copying it into fresh memory (whose zeroing, on a
//! virtual machine, costs more than reading the text does).
//!
//! The map is private and read-only. As for every program that maps its input (ripgrep
//! does too), a file truncated by another process while it is mapped ends the process with
//! SIGBUS; a file changed in place is read as it is at each moment. Inputs of the commands
//! are files written before the command starts.

use std::fs::File;
use std::os::fd::AsRawFd as _;

/// A whole file mapped read-only into memory.
#[derive(Debug)]
pub struct Mapped {
    ptr: *mut libc::c_void,
    len: usize,
}

// SAFETY: the mapping is read-only and owned by this value alone.
unsafe impl Send for Mapped {}
// SAFETY: as above; shared references only read.
unsafe impl Sync for Mapped {}

impl Mapped {
    /// Maps `file` whole; `None` when it is empty or cannot be mapped (not a regular file,
    /// too large for the address space), and then the caller reads it instead.
    pub fn of(file: &File) -> Option<Self> {
        let meta = file.metadata().ok()?;
        if !meta.is_file() {
            return None;
        }
        let len = usize::try_from(meta.len()).ok().filter(|&l| l > 0)?;
        // SAFETY: a fresh private read-only mapping of a file descriptor we hold open; the
        // result is checked against MAP_FAILED before it is used.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ,
                libc::MAP_PRIVATE | map_populate(),
                file.as_raw_fd(),
                0,
            )
        };
        (ptr != libc::MAP_FAILED).then_some(Self { ptr, len })
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr` maps `len` readable bytes for the lifetime of `self`.
        unsafe { std::slice::from_raw_parts(self.ptr.cast::<u8>(), self.len) }
    }
}

impl Drop for Mapped {
    fn drop(&mut self) {
        // SAFETY: `ptr` and `len` are the mapping made in `of`, unmapped once.
        unsafe {
            libc::munmap(self.ptr, self.len);
        }
    }
}

/// `MAP_POPULATE` where there is one: the pages are mapped in one go at the start rather
/// than each at its first read.
fn map_populate() -> libc::c_int {
    #[cfg(target_os = "linux")]
    {
        libc::MAP_POPULATE
    }
    #[cfg(not(target_os = "linux"))]
    {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mapped_file_reads_as_its_bytes_and_an_empty_one_is_not_mapped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.csv");
        std::fs::write(&path, "a,b\n1,2\n").unwrap();
        let map = Mapped::of(&File::open(&path).unwrap()).unwrap();
        assert_eq!(map.bytes(), b"a,b\n1,2\n");
        std::fs::write(&path, "").unwrap();
        assert!(Mapped::of(&File::open(&path).unwrap()).is_none());
        assert!(Mapped::of(&File::open(dir.path()).unwrap()).is_none());
    }
}
