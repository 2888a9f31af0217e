//! The machine as the checks see it: files below a root directory, and a [`Probe`] for what is
//! not a file.

use std::ffi::CString;
use std::io;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};

/// A resource limit of this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resource {
    /// RLIMIT_RTPRIO: the highest SCHED_FIFO priority an unprivileged process may take.
    RtPrio,
    /// RLIMIT_MEMLOCK: bytes an unprivileged process may lock.
    MemLock,
}

/// Soft and hard limit; `None` is unlimited (RLIM_INFINITY).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rlimit {
    pub soft: Option<u64>,
    pub hard: Option<u64>,
}

/// Space of a file system (statvfs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FsSpace {
    pub total_bytes: u64,
    /// Free for an unprivileged process (`f_bavail`).
    pub available_bytes: u64,
}

/// Owner, mode and type of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileMeta {
    pub uid: u32,
    pub gid: u32,
    /// Permission bits (`mode & 0o7777`).
    pub mode: u32,
    pub is_dir: bool,
}

/// A user account.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UserInfo {
    pub name: String,
    pub uid: u32,
    pub gid: u32,
}

/// Interrupt coalescing of a NIC (`ethtool -c`), the fields that delay a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Coalescing {
    pub rx_usecs: u32,
    pub rx_frames: u32,
    pub tx_usecs: u32,
    pub adaptive_rx: bool,
    pub adaptive_tx: bool,
}

/// What the checks need that is not a file under `/proc` or `/sys`. [`HostProbe`] asks the
/// kernel; tests inject values.
pub trait Probe {
    /// A resource limit of this process.
    fn rlimit(&self, resource: Resource) -> io::Result<Rlimit>;
    /// statvfs of `path` (already mapped below the view's root).
    fn fs_space(&self, path: &Path) -> io::Result<FsSpace>;
    /// Owner and mode of `path` (already mapped), `None` when it does not exist.
    fn metadata(&self, path: &Path) -> io::Result<Option<FileMeta>>;
    /// Effective uid of this process.
    fn effective_uid(&self) -> u32;
    /// The account called `name`, `None` when there is none.
    fn user_by_name(&self, name: &str) -> io::Result<Option<UserInfo>>;
    /// The account with `uid`, `None` when there is none.
    fn user_by_uid(&self, uid: u32) -> io::Result<Option<UserInfo>>;
    /// Interrupt coalescing of `interface`; `None` when the driver does not report it.
    fn coalescing(&self, interface: &str) -> io::Result<Option<Coalescing>>;
}

/// The machine: a root directory for `/proc`, `/sys`, `/dev` and the iceoryx2 root path, and a
/// probe for everything else.
pub struct SystemView {
    root: PathBuf,
    probe: Box<dyn Probe>,
}

impl SystemView {
    /// This machine: root `/`, the kernel as probe.
    pub fn host() -> Self {
        Self::new("/", Box::new(HostProbe))
    }

    /// Files below `root` (a fixture tree in tests), the rest from `probe`.
    pub fn new(root: impl Into<PathBuf>, probe: Box<dyn Probe>) -> Self {
        Self {
            root: root.into(),
            probe,
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn probe(&self) -> &dyn Probe {
        self.probe.as_ref()
    }

    /// `path` (absolute, as on the machine: `/proc/cmdline`) below the root.
    pub fn path(&self, path: impl AsRef<Path>) -> PathBuf {
        let p = path.as_ref();
        self.root.join(p.strip_prefix("/").unwrap_or(p))
    }

    /// The contents of `path` (absolute, as on the machine), trimmed of trailing whitespace.
    pub fn read(&self, path: impl AsRef<Path>) -> Result<String, ReadError> {
        let mapped = self.path(&path);
        std::fs::read_to_string(&mapped)
            .map(|s| s.trim_end().to_string())
            .map_err(|source| ReadError {
                path: path.as_ref().to_path_buf(),
                source,
            })
    }

    /// `read`, `None` when the file does not exist (other errors are errors).
    pub fn read_optional(&self, path: impl AsRef<Path>) -> Result<Option<String>, ReadError> {
        match self.read(path) {
            Ok(s) => Ok(Some(s)),
            Err(e) if e.source.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Whether `path` (absolute, as on the machine) exists below the root.
    pub fn exists(&self, path: impl AsRef<Path>) -> bool {
        self.path(path).exists()
    }

    /// Names of the entries of directory `path`, sorted.
    pub fn list(&self, path: impl AsRef<Path>) -> Result<Vec<String>, ReadError> {
        let mapped = self.path(&path);
        let fail = |source| ReadError {
            path: path.as_ref().to_path_buf(),
            source,
        };
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&mapped).map_err(fail)? {
            let entry = entry.map_err(fail)?;
            names.push(entry.file_name().to_string_lossy().into_owned());
        }
        names.sort();
        Ok(names)
    }

    pub fn fs_space(&self, path: impl AsRef<Path>) -> io::Result<FsSpace> {
        self.probe.fs_space(&self.path(path))
    }

    pub fn metadata(&self, path: impl AsRef<Path>) -> io::Result<Option<FileMeta>> {
        self.probe.metadata(&self.path(path))
    }
}

/// A file that could not be read; names the path as on the machine.
#[derive(Debug, thiserror::Error)]
#[error("cannot read {}: {source}", .path.display())]
pub struct ReadError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

/// The real machine's kernel.
#[derive(Debug, Clone, Copy, Default)]
pub struct HostProbe;

impl Probe for HostProbe {
    fn rlimit(&self, resource: Resource) -> io::Result<Rlimit> {
        let which = match resource {
            Resource::RtPrio => libc::RLIMIT_RTPRIO,
            Resource::MemLock => libc::RLIMIT_MEMLOCK,
        };
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: `lim` is a valid, writable rlimit and `which` a valid resource constant.
        let rc = unsafe { libc::getrlimit(which, &mut lim) };
        if rc != 0 {
            return Err(io::Error::last_os_error());
        }
        let value = |v: libc::rlim_t| (v != libc::RLIM_INFINITY).then_some(v);
        Ok(Rlimit {
            soft: value(lim.rlim_cur),
            hard: value(lim.rlim_max),
        })
    }

    fn fs_space(&self, path: &Path) -> io::Result<FsSpace> {
        let c = c_path(path)?;
        // SAFETY: all-zero is a valid statvfs (plain integers); it is only an out-parameter.
        let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
        // SAFETY: `c` is a NUL-terminated path and `st` a writable statvfs, both live for the call.
        let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
        if rc != 0 {
            return Err(io::Error::last_os_error());
        }
        let frsize = st.f_frsize as u64;
        Ok(FsSpace {
            total_bytes: (st.f_blocks as u64).saturating_mul(frsize),
            available_bytes: (st.f_bavail as u64).saturating_mul(frsize),
        })
    }

    fn metadata(&self, path: &Path) -> io::Result<Option<FileMeta>> {
        use std::os::unix::fs::MetadataExt;
        match std::fs::metadata(path) {
            Ok(m) => Ok(Some(FileMeta {
                uid: m.uid(),
                gid: m.gid(),
                mode: m.mode() & 0o7777,
                is_dir: m.is_dir(),
            })),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn effective_uid(&self) -> u32 {
        // SAFETY: geteuid has no arguments and cannot fail.
        unsafe { libc::geteuid() }
    }

    fn user_by_name(&self, name: &str) -> io::Result<Option<UserInfo>> {
        let c = CString::new(name).map_err(|_| {
            io::Error::new(io::ErrorKind::InvalidInput, "user name contains a NUL byte")
        })?;
        lookup_user(|pwd, buf, len, result| {
            // SAFETY: `c` is NUL-terminated; `pwd`, `buf` (of `len` bytes) and `result` are valid
            // writable pointers supplied by `lookup_user` for the duration of the call.
            unsafe { libc::getpwnam_r(c.as_ptr(), pwd, buf, len, result) }
        })
    }

    fn user_by_uid(&self, uid: u32) -> io::Result<Option<UserInfo>> {
        lookup_user(|pwd, buf, len, result| {
            // SAFETY: `pwd`, `buf` (of `len` bytes) and `result` are valid writable pointers
            // supplied by `lookup_user` for the duration of the call.
            unsafe { libc::getpwuid_r(uid, pwd, buf, len, result) }
        })
    }

    fn coalescing(&self, interface: &str) -> io::Result<Option<Coalescing>> {
        ethtool_coalescing(interface)
    }
}

fn c_path(path: &Path) -> io::Result<CString> {
    CString::new(path.as_os_str().as_bytes())
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "path contains a NUL byte"))
}

/// Calls a `getpw*_r` function with a buffer that grows on ERANGE.
fn lookup_user(
    call: impl Fn(*mut libc::passwd, *mut libc::c_char, usize, *mut *mut libc::passwd) -> libc::c_int,
) -> io::Result<Option<UserInfo>> {
    let mut len = 1024usize;
    loop {
        let mut buf = vec![0 as libc::c_char; len];
        // SAFETY: all-zero is a valid passwd (integers and null pointers); it is an out-parameter.
        let mut pwd: libc::passwd = unsafe { std::mem::zeroed() };
        let mut result: *mut libc::passwd = std::ptr::null_mut();
        let rc = call(&mut pwd, buf.as_mut_ptr(), buf.len(), &mut result);
        if rc == libc::ERANGE && len < 1 << 20 {
            len *= 4;
            continue;
        }
        if rc != 0 {
            return Err(io::Error::from_raw_os_error(rc));
        }
        if result.is_null() {
            return Ok(None);
        }
        // SAFETY: on success `pwd.pw_name` points to a NUL-terminated string inside `buf`, which
        // is still alive here.
        let name = unsafe { std::ffi::CStr::from_ptr(pwd.pw_name) }
            .to_string_lossy()
            .into_owned();
        return Ok(Some(UserInfo {
            name,
            uid: pwd.pw_uid,
            gid: pwd.pw_gid,
        }));
    }
}

/// `struct ethtool_coalesce` of `<linux/ethtool.h>`: 23 `u32`s.
#[repr(C)]
#[derive(Default)]
struct EthtoolCoalesce {
    cmd: u32,
    rx_coalesce_usecs: u32,
    rx_max_coalesced_frames: u32,
    rx_coalesce_usecs_irq: u32,
    rx_max_coalesced_frames_irq: u32,
    tx_coalesce_usecs: u32,
    tx_max_coalesced_frames: u32,
    tx_coalesce_usecs_irq: u32,
    tx_max_coalesced_frames_irq: u32,
    stats_block_coalesce_usecs: u32,
    use_adaptive_rx_coalesce: u32,
    use_adaptive_tx_coalesce: u32,
    rest: [u32; 11],
}

const ETHTOOL_GCOALESCE: u32 = 0x0000_000e;

/// `ethtool -c IF` through the SIOCETHTOOL ioctl (no privilege needed).
fn ethtool_coalescing(interface: &str) -> io::Result<Option<Coalescing>> {
    let name = interface.as_bytes();
    if let Err(rule) = delta_config::InterfaceName::new(interface) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("interface name {interface:?}: allowed {rule}"),
        ));
    }
    // SAFETY: plain socket(2) call with constant arguments.
    let fd = unsafe { libc::socket(libc::AF_INET, libc::SOCK_DGRAM | libc::SOCK_CLOEXEC, 0) };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    let mut data = EthtoolCoalesce {
        cmd: ETHTOOL_GCOALESCE,
        ..Default::default()
    };
    // SAFETY: all-zero is a valid ifreq (a name array and a union of plain data and pointers).
    let mut req: libc::ifreq = unsafe { std::mem::zeroed() };
    for (dst, &src) in req.ifr_name.iter_mut().zip(name) {
        *dst = src as libc::c_char;
    }
    req.ifr_ifru.ifru_data = (&mut data as *mut EthtoolCoalesce).cast();
    // SAFETY: `fd` is an open socket; `req` is a valid ifreq whose data pointer points to `data`,
    // an ethtool_coalesce that outlives the call; the kernel writes at most its 92 bytes.
    let rc = unsafe { libc::ioctl(fd, libc::SIOCETHTOOL as _, &mut req) };
    let err = io::Error::last_os_error();
    // SAFETY: `fd` was opened above and is closed exactly once.
    unsafe { libc::close(fd) };
    if rc < 0 {
        return match err.raw_os_error() {
            Some(libc::EOPNOTSUPP) | Some(libc::EINVAL) => Ok(None),
            _ => Err(err),
        };
    }
    Ok(Some(Coalescing {
        rx_usecs: data.rx_coalesce_usecs,
        rx_frames: data.rx_max_coalesced_frames,
        tx_usecs: data.tx_coalesce_usecs,
        adaptive_rx: data.use_adaptive_rx_coalesce != 0,
        adaptive_tx: data.use_adaptive_tx_coalesce != 0,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_map_below_the_root() {
        let v = SystemView::new("/fixture", Box::new(HostProbe));
        assert_eq!(
            v.path("/proc/cmdline"),
            PathBuf::from("/fixture/proc/cmdline")
        );
        assert_eq!(v.path("sys/x"), PathBuf::from("/fixture/sys/x"));
        assert_eq!(
            SystemView::host().path("/proc/cmdline"),
            PathBuf::from("/proc/cmdline")
        );
    }

    /// The real probe answers on this machine (values are not asserted: they are the machine's).
    #[test]
    fn host_probe_answers() {
        let p = HostProbe;
        p.rlimit(Resource::RtPrio).unwrap();
        p.rlimit(Resource::MemLock).unwrap();
        let tmp = p.fs_space(&std::env::temp_dir()).unwrap();
        assert!(tmp.total_bytes >= tmp.available_bytes);
        assert!(p.metadata(Path::new("/")).unwrap().unwrap().is_dir);
        assert_eq!(p.metadata(Path::new("/no/such/path")).unwrap(), None);
        let me = p.effective_uid();
        if let Some(u) = p.user_by_uid(me).unwrap() {
            assert_eq!(p.user_by_name(&u.name).unwrap().unwrap().uid, me);
        }
        assert_eq!(p.user_by_name("no-such-user-delta-rt").unwrap(), None);
        // Loopback does not report coalescing; a missing interface is an error.
        assert!(matches!(p.coalescing("lo"), Ok(None) | Ok(Some(_))));
        assert!(p.coalescing("nosuchif0").is_err());
        assert!(p.coalescing("").is_err());
        assert!(p.coalescing("a-name-far-too-long-for-ifnamsiz").is_err());
    }
}
