//! The segment on a raw `AF_PACKET` socket bound to one interface (needs CAP_NET_RAW): every
//! EtherCAT frame that arrives is processed and its reply sent back out of the same interface.

use crate::segment::{ETHERTYPE, Outcome, Segment};
use std::collections::VecDeque;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant, SystemTime};
use thiserror::Error;

/// `SO_TIMESTAMPNS` and `SIOCGSTAMPNS` (asm-generic, x86-64 and arm64; not in the libc crate for
/// Linux): the kernel stamps every received frame, read back after `recvfrom`.
const SO_TIMESTAMPNS: libc::c_int = 35;
const SIOCGSTAMPNS: libc::c_ulong = 0x8907;

#[derive(Debug, Error)]
pub enum RawError {
    #[error("interface name {0:?} is not valid")]
    Name(String),
    #[error("no interface {0:?}: {1}")]
    NoInterface(String, std::io::Error),
    #[error("cannot open a raw socket (needs root or CAP_NET_RAW): {0}")]
    Socket(std::io::Error),
    #[error("cannot bind the raw socket to {0:?}: {1}")]
    Bind(String, std::io::Error),
    #[error("raw socket on {0:?}: {1}")]
    Io(String, std::io::Error),
}

/// An `AF_PACKET` socket receiving and sending EtherCAT frames on one interface.
pub struct RawSocket {
    fd: OwnedFd,
    ifindex: i32,
    interface: String,
}

impl RawSocket {
    pub fn open(interface: &str) -> Result<Self, RawError> {
        let name =
            std::ffi::CString::new(interface).map_err(|_| RawError::Name(interface.into()))?;
        // SAFETY: `name` is a valid NUL-terminated string for the duration of the call.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            return Err(RawError::NoInterface(
                interface.into(),
                std::io::Error::last_os_error(),
            ));
        }
        let proto = (ETHERTYPE).to_be() as i32;
        // SAFETY: plain socket(2) call; the result is checked before use.
        let fd = unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW, proto) };
        if fd < 0 {
            return Err(RawError::Socket(std::io::Error::last_os_error()));
        }
        // SAFETY: `fd` is a freshly created descriptor owned by nobody else.
        let fd = unsafe { OwnedFd::from_raw_fd(fd) };
        // SAFETY: sockaddr_ll is plain old data; all-zero is a valid value.
        let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = ETHERTYPE.to_be();
        addr.sll_ifindex = ifindex as i32;
        // SAFETY: `addr` is a valid sockaddr_ll and its size is passed with it.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&addr as *const libc::sockaddr_ll).cast(),
                std::mem::size_of::<libc::sockaddr_ll>() as u32,
            )
        };
        if rc < 0 {
            return Err(RawError::Bind(
                interface.into(),
                std::io::Error::last_os_error(),
            ));
        }
        // Frames are stamped on arrival, so that the emulated drives' timing (the sync-manager
        // watchdog) follows the wire, not this process's scheduling.
        let on: libc::c_int = 1;
        // SAFETY: `on` is a valid c_int and its size is passed with it; failure is tolerated
        // (frames are then timed when read).
        unsafe {
            libc::setsockopt(
                fd.as_raw_fd(),
                libc::SOL_SOCKET,
                SO_TIMESTAMPNS,
                (&on as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as u32,
            )
        };
        Ok(Self {
            fd,
            ifindex: ifindex as i32,
            interface: interface.into(),
        })
    }

    /// When the kernel received the last frame read, as an `Instant` (now when unknown).
    fn arrival(&self) -> Instant {
        let (now, wall) = (Instant::now(), SystemTime::now());
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: SIOCGSTAMPNS writes one timespec to the valid pointer passed.
        let rc = unsafe { libc::ioctl(self.fd.as_raw_fd(), SIOCGSTAMPNS, &mut ts) };
        if rc != 0 || ts.tv_sec < 0 {
            return now;
        }
        let stamped = SystemTime::UNIX_EPOCH
            + Duration::new(ts.tv_sec as u64, ts.tv_nsec.clamp(0, 999_999_999) as u32);
        let age = wall.duration_since(stamped).unwrap_or(Duration::ZERO);
        now.checked_sub(age).unwrap_or(now)
    }

    fn io_err(&self) -> RawError {
        RawError::Io(self.interface.clone(), std::io::Error::last_os_error())
    }

    /// Waits up to `timeout` for a frame that arrived on the interface (frames this host sent
    /// are skipped): its length and when it arrived. `Ok(None)`: nothing arrived.
    pub fn receive(
        &self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<Option<(usize, Instant)>, RawError> {
        let mut pfd = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // Rounded up: a deadline less than a millisecond away is not polled for in a loop.
        let ms = timeout.as_micros().div_ceil(1000).min(i32::MAX as u128) as i32;
        // SAFETY: one valid pollfd is passed.
        let rc = unsafe { libc::poll(&mut pfd, 1, ms) };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(None);
            }
            return Err(RawError::Io(self.interface.clone(), e));
        }
        if rc == 0 {
            return Ok(None);
        }
        // SAFETY: sockaddr_ll is plain old data; all-zero is a valid value.
        let mut from: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        let mut from_len = std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t;
        // SAFETY: `buf` is valid for `buf.len()` bytes; `from`/`from_len` describe a valid
        // sockaddr_ll buffer.
        let n = unsafe {
            libc::recvfrom(
                self.fd.as_raw_fd(),
                buf.as_mut_ptr().cast(),
                buf.len(),
                libc::MSG_DONTWAIT,
                (&mut from as *mut libc::sockaddr_ll).cast(),
                &mut from_len,
            )
        };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::WouldBlock
                || e.kind() == std::io::ErrorKind::Interrupted
            {
                return Ok(None);
            }
            return Err(RawError::Io(self.interface.clone(), e));
        }
        if from.sll_pkttype == libc::PACKET_OUTGOING {
            return Ok(None);
        }
        Ok(Some((n as usize, self.arrival())))
    }

    pub fn send(&self, frame: &[u8]) -> Result<(), RawError> {
        // SAFETY: sockaddr_ll is plain old data; all-zero is a valid value.
        let mut to: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        to.sll_family = libc::AF_PACKET as u16;
        to.sll_protocol = ETHERTYPE.to_be();
        to.sll_ifindex = self.ifindex;
        to.sll_halen = 6;
        to.sll_addr[..6].copy_from_slice(&frame[..6]);
        // SAFETY: `frame` is valid for its length; `to` is a valid sockaddr_ll with its size.
        let n = unsafe {
            libc::sendto(
                self.fd.as_raw_fd(),
                frame.as_ptr().cast(),
                frame.len(),
                0,
                (&to as *const libc::sockaddr_ll).cast(),
                std::mem::size_of::<libc::sockaddr_ll>() as u32,
            )
        };
        if n < 0 {
            return Err(self.io_err());
        }
        Ok(())
    }
}

/// Serves `segment` on `socket` until `stop` is set.
pub fn serve(
    socket: &RawSocket,
    segment: &Mutex<Segment>,
    stop: &AtomicBool,
) -> Result<(), RawError> {
    let mut buf = vec![0u8; 2048];
    let mut reply = Vec::with_capacity(2048);
    let mut pending: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
    while !stop.load(Ordering::Acquire) {
        let now = Instant::now();
        while pending.front().is_some_and(|(due, _)| *due <= now) {
            if let Some((_, frame)) = pending.pop_front() {
                socket.send(&frame)?;
            }
        }
        // Woken for the next reply due, the next watchdog deadline, the next sync error fault
        // due, or a frame.
        let (watchdog_due, sync_fault_due) = {
            let seg = segment.lock().unwrap_or_else(PoisonError::into_inner);
            (seg.next_watchdog_deadline(), seg.next_sync_fault_due(now))
        };
        let timeout = pending
            .front()
            .map(|(due, _)| *due)
            .into_iter()
            .chain(watchdog_due)
            .chain(sync_fault_due)
            .min()
            .map_or(Duration::from_millis(50), |due| {
                due.saturating_duration_since(now)
            });
        let Some((n, arrived)) = socket.receive(&mut buf, timeout)? else {
            // No frame came up to `now + timeout`; a frame that came since (while this
            // process was not scheduled) is stamped later and still counts as in time.
            let quiet_until = (now + timeout).min(Instant::now());
            let mut seg = segment.lock().unwrap_or_else(PoisonError::into_inner);
            seg.check_watchdogs(Instant::now());
            seg.check_sync_errors(quiet_until);
            continue;
        };
        let mut seg = segment.lock().unwrap_or_else(PoisonError::into_inner);
        if seg.process_at(&buf[..n], &mut reply, arrived) == Outcome::Reply {
            let delay = seg.knobs.reply_delay;
            if delay.is_zero() {
                seg.answered_late(arrived, Instant::now());
            }
            drop(seg);
            if delay.is_zero() && pending.is_empty() {
                socket.send(&reply)?;
            } else {
                pending.push_back((Instant::now() + delay, reply.clone()));
            }
        }
    }
    Ok(())
}
