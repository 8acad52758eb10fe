//! Which transport carries the stack's control topics, and the datagram sockets of the socket
//! transports.
//!
//! With [`Transport::Iceoryx2Sem`] (the default) every topic is an iceoryx2 service, and each
//! process's wake-up event a semaphore in shared memory ([`crate::semaphore`]); so with
//! [`Transport::Iceoryx2`], whose wake-up events are iceoryx2's default ones. With
//! [`Transport::Udp`] or [`Transport::Unix`], every topic with a fixed receiver travels as
//! datagrams on loopback instead: each process that receives binds one datagram socket (its
//! *endpoint*), and a sender sends one datagram per receiver. Unix sockets live in a folder of
//! the namespace under the temp dir ([`socket_dir`]), one file per process, removed when the
//! process exits (and with the folder by the launcher's namespace clean-up after a SIGKILL). UDP
//! sockets bind 127.0.0.1 on ports derived from the namespace and the process ([`udp_port`]).
//!
//! Sockets are blocking with a send timeout of [`SOCKET_SEND_WAIT`]; every receive and the first
//! try of every send pass `MSG_DONTWAIT`, and waiting for data is `ppoll(2)`.

use std::fmt;
use std::io;
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use crate::bus::Wake;
use crate::service::Topic;
use crate::service::{Namespace, SOCKET_ENDPOINTS, SOCKET_SEND_WAIT, UDP_NAMESPACE_SLOTS, UDP_PORT_BASE};
use crate::wire::{Demux, MAX_DATAGRAM, Rejected};

const _: () = assert!(
    UDP_PORT_BASE as u32 + UDP_NAMESPACE_SLOTS as u32 * SOCKET_ENDPOINTS as u32 <= 32_768,
    "the UDP port range must stay below the ephemeral ports"
);

/// What carries the control topics of a stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory, each receiver woken by iceoryx2's default event (a Unix datagram
    /// per notification).
    Iceoryx2,
    /// iceoryx2 shared memory, each receiver woken by a semaphore in shared memory
    /// ([`crate::semaphore`]): the default, faster in lockstep and no slower paced (BENCHMARKS.md).
    #[default]
    #[value(name = "iceoryx2-sem")]
    Iceoryx2Sem,
    /// UDP datagrams on 127.0.0.1.
    Udp,
    /// Unix-domain datagram sockets.
    Unix,
}

impl Transport {
    /// Every transport, in the order the benchmark reports them.
    pub const ALL: [Transport; 4] = [
        Transport::Iceoryx2,
        Transport::Iceoryx2Sem,
        Transport::Udp,
        Transport::Unix,
    ];

    /// The name used on the command line and in figures.
    pub const fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Iceoryx2Sem => "iceoryx2-sem",
            Transport::Udp => "udp",
            Transport::Unix => "unix",
        }
    }

    /// True for the socket transports.
    pub const fn is_socket(self) -> bool {
        matches!(self, Transport::Udp | Transport::Unix)
    }

    /// True if the processes are woken by a shared-memory semaphore.
    pub const fn wakes_by_semaphore(self) -> bool {
        matches!(self, Transport::Iceoryx2Sem)
    }
}

impl fmt::Display for Transport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Transport {
    type Err = crate::NameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Transport::ALL
            .into_iter()
            .find(|t| t.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| crate::NameError::Unknown {
                what: "transport",
                given: s.to_string(),
                expected: Transport::ALL.map(Transport::name).join(" "),
            })
    }
}

/// What went wrong with a socket. Messages name the socket's address.
#[derive(Debug, thiserror::Error)]
pub enum SocketError {
    #[error(
        "cannot bind {address} for {process}: {source} (is another stack on ports of the same \
         namespace? choose another --ns)"
    )]
    BindUdp {
        address: String,
        process: String,
        source: io::Error,
    },
    #[error("cannot bind {path} for {process}: {source}")]
    BindUnix {
        path: String,
        process: String,
        source: io::Error,
    },
    #[error("socket {path} is in use by a running process: is {process} already running in this namespace?")]
    InUse { path: String, process: String },
    #[error(
        "socket path {path} is longer than the {max} bytes a Unix socket address holds: set TMPDIR to a shorter folder"
    )]
    PathTooLong { path: String, max: usize },
    #[error("cannot create a {transport} socket: {source}")]
    Create { transport: Transport, source: io::Error },
    #[error("{transport} is not a socket transport")]
    NotSocket { transport: Transport },
}

impl Wake {
    /// Every process that receives over a socket transport.
    pub fn all() -> impl Iterator<Item = Wake> {
        [Wake::BodySim, Wake::MainProc]
            .into_iter()
            .chain(crate::names::Leg::ALL.iter().map(|l| Wake::Leg(*l)))
    }

    /// The process's index among the socket endpoints (0..[`SOCKET_ENDPOINTS`]).
    pub fn endpoint_index(self) -> usize {
        match self {
            Wake::BodySim => 0,
            Wake::MainProc => 1,
            Wake::Leg(leg) => 2 + leg.index(),
        }
    }
}

/// The folder of a namespace's Unix sockets. Its name starts with the namespace's file prefix.
pub fn socket_dir(ns: &Namespace) -> PathBuf {
    std::env::temp_dir().join(format!("{}sockets", ns.file_prefix()))
}

/// The Unix socket of one process of a namespace.
pub fn socket_path(ns: &Namespace, endpoint: Wake) -> PathBuf {
    socket_dir(ns).join(format!("{}.sock", endpoint.process_name()))
}

/// Removes the namespace's socket folder and every socket in it (call only when no process of
/// the namespace runs). Returns true if nothing is left.
pub fn remove_socket_dir(ns: &Namespace) -> bool {
    let dir = socket_dir(ns);
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            let _ = std::fs::remove_file(e.path());
        }
    }
    let _ = std::fs::remove_dir(&dir);
    !dir.exists()
}

/// 64-bit FNV-1a: a hash that is the same in every build, so every process of a namespace
/// derives the same ports.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The UDP port of one process of a namespace.
pub fn udp_port(ns: &Namespace, endpoint: Wake) -> u16 {
    let slot = (fnv1a(ns.as_str().as_bytes()) % UDP_NAMESPACE_SLOTS as u64) as u16;
    UDP_PORT_BASE + slot * SOCKET_ENDPOINTS as u16 + endpoint.endpoint_index() as u16
}

/// A socket address to send to, built once.
#[derive(Clone)]
enum Address {
    Udp(libc::sockaddr_in),
    Unix(libc::sockaddr_un, libc::socklen_t),
}

/// Where one receiving process of a namespace listens.
#[derive(Clone)]
pub struct PeerAddress {
    address: Address,
    endpoint: Wake,
    shown: String,
}

impl fmt::Debug for PeerAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.shown, self.endpoint.process_name())
    }
}

impl PeerAddress {
    /// The address of `endpoint` in namespace `ns` over `transport`.
    pub fn of(transport: Transport, ns: &Namespace, endpoint: Wake) -> Result<Self, SocketError> {
        match transport {
            Transport::Iceoryx2 | Transport::Iceoryx2Sem => Err(SocketError::NotSocket { transport }),
            Transport::Udp => {
                let port = udp_port(ns, endpoint);
                // SAFETY: sockaddr_in is plain data; all zeroes is a valid value.
                let mut a: libc::sockaddr_in = unsafe { std::mem::zeroed() };
                a.sin_family = libc::AF_INET as libc::sa_family_t;
                a.sin_port = port.to_be();
                a.sin_addr = libc::in_addr {
                    s_addr: u32::from(Ipv4Addr::LOCALHOST).to_be(),
                };
                Ok(PeerAddress {
                    address: Address::Udp(a),
                    endpoint,
                    shown: format!("udp 127.0.0.1:{port}"),
                })
            }
            Transport::Unix => {
                let path = socket_path(ns, endpoint);
                let (a, len) = unix_address(&path)?;
                Ok(PeerAddress {
                    address: Address::Unix(a, len),
                    endpoint,
                    shown: path.display().to_string(),
                })
            }
        }
    }

    /// The process listening there.
    pub fn endpoint(&self) -> Wake {
        self.endpoint
    }

    fn raw(&self) -> (*const libc::sockaddr, libc::socklen_t) {
        match &self.address {
            Address::Udp(a) => (
                (a as *const libc::sockaddr_in).cast(),
                size_of::<libc::sockaddr_in>() as libc::socklen_t,
            ),
            Address::Unix(a, len) => ((a as *const libc::sockaddr_un).cast(), *len),
        }
    }
}

impl fmt::Display for PeerAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.shown)
    }
}

fn unix_address(path: &Path) -> Result<(libc::sockaddr_un, libc::socklen_t), SocketError> {
    // SAFETY: sockaddr_un is plain data; all zeroes is a valid value.
    let mut a: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    let bytes = path.as_os_str().as_bytes();
    let max = a.sun_path.len() - 1;
    if bytes.len() > max {
        return Err(SocketError::PathTooLong {
            path: path.display().to_string(),
            max,
        });
    }
    a.sun_family = libc::AF_UNIX as libc::sa_family_t;
    for (d, s) in a.sun_path.iter_mut().zip(bytes) {
        *d = *s as libc::c_char;
    }
    let len = std::mem::offset_of!(libc::sockaddr_un, sun_path) + bytes.len() + 1;
    Ok((a, len as libc::socklen_t))
}

/// What became of a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    /// It is in the receiver's socket queue.
    Delivered,
    /// Nothing listens at the address (the receiver is not running): dropped.
    NoReceiver,
    /// The receiver's socket queue is full: dropped.
    Full,
}

/// Why [`DatagramSocket::wait_readable`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readiness {
    Readable,
    TimedOut,
    Interrupted,
}

enum Socket {
    Udp(UdpSocket),
    Unix(UnixDatagram),
}

/// One datagram socket: bound at a process's endpoint (it receives), or unbound (it only sends).
pub struct DatagramSocket {
    socket: Socket,
    /// The Unix socket file this socket created (removed on drop).
    bound_path: Option<PathBuf>,
    shown: String,
}

impl fmt::Debug for DatagramSocket {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.shown)
    }
}

impl DatagramSocket {
    /// Binds the endpoint of `endpoint` in namespace `ns`. A Unix socket file left by a process
    /// that died is replaced; one that a live process is bound to is an error.
    pub fn bind(transport: Transport, ns: &Namespace, endpoint: Wake) -> Result<Self, SocketError> {
        let process = endpoint.process_name();
        let (socket, bound_path, shown) = match transport {
            Transport::Iceoryx2 | Transport::Iceoryx2Sem => return Err(SocketError::NotSocket { transport }),
            Transport::Udp => {
                let port = udp_port(ns, endpoint);
                let address = SocketAddrV4::new(Ipv4Addr::LOCALHOST, port);
                let s = UdpSocket::bind(address).map_err(|source| SocketError::BindUdp {
                    address: format!("udp {address}"),
                    process: process.clone(),
                    source,
                })?;
                (Socket::Udp(s), None, format!("udp {address}"))
            }
            Transport::Unix => {
                let path = socket_path(ns, endpoint);
                unix_address(&path)?;
                let s = bind_unix(&path, &process)?;
                let shown = path.display().to_string();
                (Socket::Unix(s), Some(path), shown)
            }
        };
        Self::finish(socket, bound_path, shown, transport)
    }

    /// A socket that only sends.
    pub fn unbound(transport: Transport) -> Result<Self, SocketError> {
        let create = |source| SocketError::Create { transport, source };
        let socket = match transport {
            Transport::Iceoryx2 | Transport::Iceoryx2Sem => return Err(SocketError::NotSocket { transport }),
            Transport::Udp => Socket::Udp(UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0)).map_err(create)?),
            Transport::Unix => Socket::Unix(UnixDatagram::unbound().map_err(create)?),
        };
        Self::finish(socket, None, format!("unbound {transport} socket"), transport)
    }

    fn finish(
        socket: Socket,
        bound_path: Option<PathBuf>,
        shown: String,
        transport: Transport,
    ) -> Result<Self, SocketError> {
        let timeout = Some(SOCKET_SEND_WAIT);
        let r = match &socket {
            Socket::Udp(s) => s.set_write_timeout(timeout),
            Socket::Unix(s) => s.set_write_timeout(timeout),
        };
        // Built before the check, so that a failure still removes the socket file it bound.
        let s = DatagramSocket {
            socket,
            bound_path,
            shown,
        };
        r.map_err(|source| SocketError::Create { transport, source })?;
        Ok(s)
    }

    fn fd(&self) -> RawFd {
        match &self.socket {
            Socket::Udp(s) => s.as_raw_fd(),
            Socket::Unix(s) => s.as_raw_fd(),
        }
    }

    /// The socket's own address (for messages).
    pub fn address(&self) -> &str {
        &self.shown
    }

    /// Sends one datagram. Without `wait`, a full receiver queue drops it at once; with `wait`,
    /// the send waits up to [`SOCKET_SEND_WAIT`] for room.
    pub fn send_to(&self, to: &PeerAddress, bytes: &[u8], wait: bool) -> io::Result<Sent> {
        let (addr, len) = to.raw();
        let flags = libc::MSG_NOSIGNAL | if wait { 0 } else { libc::MSG_DONTWAIT };
        // SAFETY: a valid fd we own, a buffer of `bytes.len()` bytes, and an address of `len` bytes.
        let n = unsafe { libc::sendto(self.fd(), bytes.as_ptr().cast(), bytes.len(), flags, addr, len) };
        if n >= 0 {
            return Ok(Sent::Delivered);
        }
        let e = io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EAGAIN | libc::ENOBUFS | libc::EINTR) => Ok(Sent::Full),
            Some(libc::ECONNREFUSED | libc::ENOENT | libc::ENOTCONN) => Ok(Sent::NoReceiver),
            _ => Err(e),
        }
    }

    /// Takes every queued datagram off the socket into `demux`, telling `on` what each was: the
    /// topic it was queued under, or why it was dropped.
    pub fn receive_all(&self, demux: &mut Demux, mut on: impl FnMut(Result<Topic, Rejected>)) -> io::Result<()> {
        let mut buf = [0u8; MAX_DATAGRAM];
        while let Some(len) = self.recv(&mut buf)? {
            on(if len > buf.len() {
                Err(Rejected::TooLong { len })
            } else {
                demux.accept(&buf[..len])
            });
        }
        Ok(())
    }

    /// Receives one datagram into `buf` without blocking: its real length (which may exceed
    /// `buf`, then the rest is cut off), or `None` if nothing is queued.
    pub fn recv(&self, buf: &mut [u8]) -> io::Result<Option<usize>> {
        loop {
            // SAFETY: a valid fd we own and a writable buffer of `buf.len()` bytes.
            let n = unsafe {
                libc::recv(
                    self.fd(),
                    buf.as_mut_ptr().cast(),
                    buf.len(),
                    libc::MSG_DONTWAIT | libc::MSG_TRUNC,
                )
            };
            if n >= 0 {
                return Ok(Some(n as usize));
            }
            let e = io::Error::last_os_error();
            match e.raw_os_error() {
                Some(libc::EINTR) => continue,
                // A UDP error report of an earlier send (port unreachable) is not a datagram.
                Some(libc::ECONNREFUSED) => continue,
                _ if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                _ => return Err(e),
            }
        }
    }

    /// Blocks until a datagram is queued, `timeout` passes, or a signal arrives.
    pub fn wait_readable(&self, timeout: Duration) -> Readiness {
        wait_readable(self.fd(), timeout)
    }
}

/// `ppoll(2)` for input on one descriptor: until it is readable, `timeout` passes (with the
/// kernel's high-resolution timers), or a signal arrives.
pub fn wait_readable(fd: RawFd, timeout: Duration) -> Readiness {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, and no signal mask change.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    match r {
        0 => Readiness::TimedOut,
        r if r > 0 => Readiness::Readable,
        _ => Readiness::Interrupted,
    }
}

impl Drop for DatagramSocket {
    fn drop(&mut self) {
        if let Some(path) = &self.bound_path {
            let _ = std::fs::remove_file(path);
            if let Some(dir) = path.parent() {
                // Fails while other processes' sockets are still in it, as it should.
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// Binds a Unix datagram socket at `path`, creating its folder and replacing a stale file.
fn bind_unix(path: &Path, process: &str) -> Result<UnixDatagram, SocketError> {
    let err = |source| SocketError::BindUnix {
        path: path.display().to_string(),
        process: process.to_string(),
        source,
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    // Twice: a process of the namespace that exits may remove the empty folder in between.
    let mut last = None;
    for _ in 0..2 {
        std::fs::create_dir_all(dir).map_err(err)?;
        match UnixDatagram::bind(path) {
            Ok(s) => return Ok(s),
            Err(e) if e.kind() == io::ErrorKind::AddrInUse => {
                // Someone bound it: alive (connect works) or dead (refused).
                let probe = UnixDatagram::unbound().map_err(err)?;
                match probe.connect(path) {
                    Ok(()) => {
                        return Err(SocketError::InUse {
                            path: path.display().to_string(),
                            process: process.to_string(),
                        });
                    }
                    Err(_) => {
                        std::fs::remove_file(path).map_err(err)?;
                    }
                }
                last = Some(e);
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => last = Some(e),
            Err(e) => return Err(err(e)),
        }
    }
    Err(err(last.unwrap_or_else(|| io::Error::other("bind failed"))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::names::Leg;

    #[test]
    fn ports_are_deterministic_distinct_per_process_and_in_range() {
        let ns = Namespace::new("ports").unwrap();
        let ports: Vec<u16> = Wake::all().map(|w| udp_port(&ns, w)).collect();
        assert_eq!(ports.len(), SOCKET_ENDPOINTS);
        let mut sorted = ports.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), SOCKET_ENDPOINTS, "{ports:?}");
        assert!(ports.iter().all(|p| (UDP_PORT_BASE..32_768).contains(p)));
        assert_eq!(ports, Wake::all().map(|w| udp_port(&ns, w)).collect::<Vec<_>>());
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c, "the FNV-1a reference value");
    }

    #[test]
    fn transport_names_parse_and_unknown_ones_are_named() {
        for t in Transport::ALL {
            assert_eq!(t.name().parse::<Transport>().unwrap(), t);
        }
        let err = "tcp".parse::<Transport>().unwrap_err().to_string();
        assert!(
            err.contains("tcp") && err.contains("iceoryx2 iceoryx2-sem udp unix"),
            "{err}"
        );
    }

    fn exchange(transport: Transport, ns: &Namespace) {
        let receiver = DatagramSocket::bind(transport, ns, Wake::Leg(Leg::L2)).unwrap();
        let sender = DatagramSocket::unbound(transport).unwrap();
        let to = PeerAddress::of(transport, ns, Wake::Leg(Leg::L2)).unwrap();
        let mut buf = [0u8; 16];
        assert_eq!(receiver.recv(&mut buf).unwrap(), None);
        assert_eq!(receiver.wait_readable(Duration::from_micros(200)), Readiness::TimedOut);
        assert_eq!(sender.send_to(&to, b"hello", false).unwrap(), Sent::Delivered);
        assert_eq!(receiver.wait_readable(Duration::from_secs(5)), Readiness::Readable);
        assert_eq!(receiver.recv(&mut buf).unwrap(), Some(5));
        assert_eq!(&buf[..5], b"hello");
        // An oversized datagram reports its real length.
        assert_eq!(sender.send_to(&to, &[1u8; 40], false).unwrap(), Sent::Delivered);
        assert_eq!(receiver.wait_readable(Duration::from_secs(5)), Readiness::Readable);
        assert_eq!(receiver.recv(&mut buf).unwrap(), Some(40));
    }

    #[test]
    fn a_datagram_reaches_a_bound_socket_over_udp_and_unix() {
        let ns = Namespace::new(&format!("unit-sock-{}", std::process::id())).unwrap();
        exchange(Transport::Udp, &ns);
        exchange(Transport::Unix, &ns);
        assert!(!socket_dir(&ns).exists(), "the last socket removed the folder");
    }

    #[test]
    fn a_unix_socket_nobody_reads_is_no_receiver_and_a_live_one_cannot_be_bound_twice() {
        let ns = Namespace::new(&format!("unit-sock2-{}", std::process::id())).unwrap();
        let sender = DatagramSocket::unbound(Transport::Unix).unwrap();
        let to = PeerAddress::of(Transport::Unix, &ns, Wake::MainProc).unwrap();
        assert_eq!(sender.send_to(&to, b"x", false).unwrap(), Sent::NoReceiver);
        let first = DatagramSocket::bind(Transport::Unix, &ns, Wake::MainProc).unwrap();
        let err = DatagramSocket::bind(Transport::Unix, &ns, Wake::MainProc).unwrap_err();
        assert!(matches!(err, SocketError::InUse { .. }), "{err}");
        drop(first);
        assert!(remove_socket_dir(&ns));
    }

    #[test]
    fn a_stale_unix_socket_file_is_replaced() {
        let ns = Namespace::new(&format!("unit-sock3-{}", std::process::id())).unwrap();
        let path = socket_path(&ns, Wake::BodySim);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        // A socket file whose process is gone: bound, then closed without removing the file.
        drop(UnixDatagram::bind(&path).unwrap());
        assert!(path.exists());
        let s = DatagramSocket::bind(Transport::Unix, &ns, Wake::BodySim).unwrap();
        drop(s);
        assert!(!path.exists());
        assert!(remove_socket_dir(&ns));
    }

    #[test]
    fn the_namespace_clean_up_removes_the_socket_of_a_process_that_was_killed() {
        let ns = Namespace::new(&format!("unit-sock5-{}", std::process::id())).unwrap();
        // A killed process never runs its drop: its socket file stays.
        std::mem::forget(DatagramSocket::bind(Transport::Unix, &ns, Wake::Leg(Leg::R2)).unwrap());
        let kept = DatagramSocket::bind(Transport::Unix, &ns, Wake::MainProc).unwrap();
        let to = PeerAddress::of(Transport::Unix, &ns, Wake::MainProc).unwrap();
        assert_eq!(kept.send_to(&to, b"x", false).unwrap(), Sent::Delivered);
        drop(kept);
        assert!(socket_path(&ns, Wake::Leg(Leg::R2)).exists());
        assert!(remove_socket_dir(&ns));
        assert!(!socket_dir(&ns).exists());
    }

    #[test]
    fn a_taken_udp_port_is_named_in_the_error() {
        let ns = Namespace::new(&format!("unit-sock4-{}", std::process::id())).unwrap();
        let _first = DatagramSocket::bind(Transport::Udp, &ns, Wake::BodySim).unwrap();
        let err = DatagramSocket::bind(Transport::Udp, &ns, Wake::BodySim)
            .unwrap_err()
            .to_string();
        let port = udp_port(&ns, Wake::BodySim).to_string();
        assert!(err.contains(&port) && err.contains("body"), "{err}");
    }
}
