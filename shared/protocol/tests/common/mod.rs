//! An isolated iceoryx2 world per test: its own root directory and `global.prefix`, both removed
//! afterwards together with the prefix's files in `/dev/shm`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

use delta_protocol::ipc_config::{ipc_config, prepare_root_dir};
use iceoryx2::config::Config;

pub struct IpcSandbox {
    pub config: Config,
    pub prefix: String,
    root: PathBuf,
}

impl IpcSandbox {
    /// `tag`: a few letters naming the test, for whoever finds a leftover.
    pub fn new(tag: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos() & 0xffff)
            .unwrap_or(0);
        let prefix = format!("dt{tag}{}x{n}x{nanos:x}_", std::process::id());
        // Short on purpose: root + prefix must stay within MAX_ROOT_AND_PREFIX_LEN (62 bytes).
        let root = std::env::temp_dir().join(&prefix);
        prepare_root_dir(&root).expect("create the sandbox root");
        let config = ipc_config(&root, &prefix).expect("sandbox iceoryx2 config");
        Self {
            config,
            prefix,
            root,
        }
    }
}

impl Drop for IpcSandbox {
    fn drop(&mut self) {
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for entry in entries.flatten() {
                if entry
                    .file_name()
                    .to_string_lossy()
                    .starts_with(&self.prefix)
                {
                    let _ = std::fs::remove_file(entry.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}
