//! What the tests over a veth pair share: the two network namespaces joined by the pair, the `ip`
//! command they are made with, and a child process stopped when the test lets go of it.

use std::process::{Child, Command};
use std::time::{Duration, Instant};

pub fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Two namespaces joined by a veth pair; deleted on drop (which deletes the pair too).
pub struct Netns {
    pub main: String,
    pub sim: String,
    pub main_if: String,
    pub sim_if: String,
}

impl Netns {
    /// Namespaces `<ns>…m` / `<ns>…s` and interfaces `<iface>m…` / `<iface>s…`, unique to this
    /// test process (an interface name has at most 15 characters: keep `iface` to two).
    pub fn create(ns: &str, iface: &str) -> Result<Netns, String> {
        let id = std::process::id();
        let n = Netns {
            main: format!("{ns}{id}m"),
            sim: format!("{ns}{id}s"),
            main_if: format!("{iface}m{id}"),
            sim_if: format!("{iface}s{id}"),
        };
        ip(&["netns", "add", &n.main])?;
        ip(&["netns", "add", &n.sim])?;
        ip(&[
            "link", "add", &n.main_if, "type", "veth", "peer", "name", &n.sim_if,
        ])?;
        ip(&["link", "set", &n.main_if, "netns", &n.main])?;
        ip(&["link", "set", &n.sim_if, "netns", &n.sim])?;
        ip(&["-n", &n.main, "link", "set", &n.main_if, "up"])?;
        ip(&["-n", &n.sim, "link", "set", &n.sim_if, "up"])?;
        Ok(n)
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.main]);
        let _ = ip(&["netns", "del", &self.sim]);
        let _ = ip(&["link", "del", &self.main_if]);
    }
}

/// A child asked to stop (SIGTERM) on drop, killed if it has not within 5 s.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        // SAFETY: the pid is our own unreaped child's.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
