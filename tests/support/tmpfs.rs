//! A small tmpfs made and removed by one test: a disk that fills, for the tests of what a full
//! disk costs. Mounting needs root (CI runs as root); elsewhere the test skips, saying so.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A mounted tmpfs, unmounted and removed when dropped (also when the test fails).
pub struct Tmpfs {
    dir: PathBuf,
}

fn skip(test: &str, reason: &str) {
    println!("SKIPPED {test}: {reason}");
    eprintln!("SKIPPED {test}: {reason}");
}

impl Tmpfs {
    /// A tmpfs of `size_kib` KiB at a directory of its own, or `None` (said why) where this
    /// machine cannot mount one.
    pub fn mount_or_skip(test: &str, size_kib: u64) -> Option<Tmpfs> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            skip(test, "not root (needs to mount a tmpfs)");
            return None;
        }
        let dir =
            std::env::temp_dir().join(format!("delta-rt-tmpfs-{test}-{}", std::process::id()));
        if let Err(e) = std::fs::create_dir_all(&dir) {
            skip(test, &format!("cannot create {}: {e}", dir.display()));
            return None;
        }
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
            .arg(&dir)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Tmpfs { dir }),
            Ok(o) => {
                let _ = std::fs::remove_dir(&dir);
                skip(
                    test,
                    &format!(
                        "cannot mount a tmpfs: {}",
                        String::from_utf8_lossy(&o.stderr).trim()
                    ),
                );
                None
            }
            Err(e) => {
                let _ = std::fs::remove_dir(&dir);
                skip(test, &format!("no `mount` (util-linux): {e}"));
                None
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Free bytes for an unprivileged writer (statvfs `f_bavail`).
    pub fn free_bytes(&self) -> u64 {
        let c = std::ffi::CString::new(self.dir.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: statvfs writes into the zeroed struct it is given; the path is NUL-terminated.
        unsafe {
            let mut s: libc::statvfs = std::mem::zeroed();
            assert_eq!(libc::statvfs(c.as_ptr(), &mut s), 0);
            s.f_bavail as u64 * s.f_frsize as u64
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
        let _ = std::fs::remove_dir(&self.dir);
    }
}
