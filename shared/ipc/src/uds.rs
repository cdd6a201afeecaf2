//! The Unix-socket transport: the baseline iceoryx2 is measured against
//! (`chair-bench chain`), behind the same bus API, carrying the same
//! fixed-size samples.
//!
//! - A topic is a folder, `$TMPDIR/chair-uds/PREFIX/TOPIC/`. Each subscriber
//!   listens on its own stream socket there; each publisher connects to every
//!   socket it finds and writes each sample to every connection: one copy per
//!   subscriber through the kernel, where iceoryx2 writes once into shared
//!   memory. A new subscriber bumps a counter in the topic's `generation`
//!   file, mapped by every publisher, which looks for new sockets when it
//!   changes (a memory load per send, no system call).
//! - A connection starts with the publisher's node name ([`NAME_LEN`] bytes),
//!   so a subscriber can check the origin of what it receives.
//! - At most `max_publishers` publishers: each holds an exclusive `flock` on
//!   one of the topic's `publisher.N.lock` files (released by the kernel when
//!   the process dies).
//! - Lockstep: writes block while a subscriber's socket buffer is full (like
//!   iceoryx2's retry-until-delivered). Real time: a sample that does not fit
//!   is dropped for that subscriber (a partly written one is finished first,
//!   so the stream stays framed).
//! - A sample arriving is its own wake-up: a subscriber sleeps in poll(2) on
//!   its sockets.

use std::cell::{Cell, RefCell};
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Bytes of the node name a publisher sends first on each connection.
pub const NAME_LEN: usize = 64;
/// Publishers a subscriber waits on at once (a topic has at most 8).
const MAX_CONNS: usize = 8;
/// How often a subscriber looks for new publishers at most (between waits,
/// which also wake on a new connection).
pub const RESCAN: Duration = Duration::from_millis(2);

/// The topic's subscriber counter, shared by mapping its `generation` file.
struct Generation {
    ptr: *mut std::sync::atomic::AtomicU64,
}

impl Generation {
    fn open(dir: &Path) -> Result<Self, String> {
        let path = dir.join("generation");
        let f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| io_err("opening", &path, e))?;
        // Grows to 8 bytes once (zero-filled); never shrinks.
        if f.metadata().map_err(|e| io_err("reading", &path, e))?.len() < 8 {
            f.set_len(8).map_err(|e| io_err("sizing", &path, e))?;
        }
        // SAFETY: a shared mapping of 8 bytes of a file at least that long;
        // the mapping outlives the file handle; page alignment suits AtomicU64.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                8,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                f.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(io_err("mapping", &path, std::io::Error::last_os_error()));
        }
        Ok(Self { ptr: ptr.cast() })
    }

    fn get(&self) -> u64 {
        // SAFETY: ptr is a live mapping of an AtomicU64 (see open).
        unsafe { (*self.ptr).load(std::sync::atomic::Ordering::Acquire) }
    }

    fn bump(&self) {
        // SAFETY: as in get.
        unsafe { (*self.ptr).fetch_add(1, std::sync::atomic::Ordering::AcqRel) };
    }
}

impl Drop for Generation {
    fn drop(&mut self) {
        // SAFETY: the mapping made in open, unmapped once.
        unsafe { libc::munmap(self.ptr.cast(), 8) };
    }
}

/// Folder of the topic `full_name` (`PREFIX/TOPIC`).
pub fn topic_dir(full_name: &str) -> PathBuf {
    std::env::temp_dir().join("chair-uds").join(full_name)
}

fn io_err(what: &str, path: &Path, e: std::io::Error) -> String {
    format!("{what} {}: {e}", path.display())
}

/// An exclusive, non-blocking flock on `path` (created if missing).
fn try_lock(path: &Path) -> Result<Option<std::fs::File>, String> {
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(path)
        .map_err(|e| io_err("opening", path, e))?;
    // SAFETY: a valid open fd; flock has no memory effects.
    let r = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r == 0 {
        Ok(Some(f))
    } else {
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
            Ok(None)
        } else {
            Err(io_err("locking", path, e))
        }
    }
}

struct OutConn {
    path: PathBuf,
    stream: UnixStream,
    /// The unwritten tail of a sample (real time), written before anything else.
    pending: Vec<u8>,
}

pub struct Publisher {
    dir: PathBuf,
    hello: [u8; NAME_LEN],
    blocking: bool,
    conns: RefCell<Vec<OutConn>>,
    generation: Generation,
    /// The generation the connections were made at.
    seen: Cell<Option<u64>>,
    _lock: std::fs::File,
}

impl Publisher {
    /// A publisher of `full_name`; `None` when `max_publishers` already hold
    /// the topic's publisher locks.
    pub fn new(
        full_name: &str,
        node_name: &str,
        max_publishers: usize,
        blocking: bool,
    ) -> Result<Option<Self>, String> {
        let dir = topic_dir(full_name);
        std::fs::create_dir_all(&dir).map_err(|e| io_err("creating", &dir, e))?;
        let mut lock = None;
        for i in 0..max_publishers {
            if let Some(f) = try_lock(&dir.join(format!("publisher.{i}.lock")))? {
                lock = Some(f);
                break;
            }
        }
        let Some(lock) = lock else {
            return Ok(None);
        };
        let mut hello = [0u8; NAME_LEN];
        let n = node_name.len().min(NAME_LEN);
        hello[..n].copy_from_slice(&node_name.as_bytes()[..n]);
        let p = Self {
            hello,
            blocking,
            conns: RefCell::new(Vec::new()),
            generation: Generation::open(&dir)?,
            seen: Cell::new(None),
            _lock: lock,
            dir,
        };
        p.scan();
        Ok(Some(p))
    }

    /// Connect to subscribers that appeared since the last look.
    fn scan(&self) {
        let now = self.generation.get();
        if self.seen.get() == Some(now) {
            return;
        }
        self.seen.set(Some(now));
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return;
        };
        let mut conns = self.conns.borrow_mut();
        for e in entries.flatten() {
            let path = e.path();
            if path.extension().is_none_or(|x| x != "sock") || conns.iter().any(|c| c.path == path)
            {
                continue;
            }
            match UnixStream::connect(&path) {
                Ok(mut stream) => {
                    // The name first, blocking: the buffer of a new connection is empty.
                    if stream.write_all(&self.hello).is_err()
                        || stream.set_nonblocking(!self.blocking).is_err()
                    {
                        continue;
                    }
                    conns.push(OutConn {
                        path,
                        stream,
                        pending: Vec::new(),
                    });
                }
                // A subscriber that died without removing its socket.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
                    let _ = std::fs::remove_file(&path);
                }
                Err(_) => {}
            }
        }
    }

    /// Write `bytes` to every subscriber; how many got it (a full one in
    /// real time does not, like a DiscardData publisher of iceoryx2).
    pub fn send(&self, bytes: &[u8]) -> usize {
        self.scan();
        let mut delivered = 0;
        let mut conns = self.conns.borrow_mut();
        // A subscriber that went away is forgotten.
        conns.retain_mut(|c| {
            let written = self.write(c, bytes);
            delivered += usize::from(matches!(written, Ok(true)));
            written.is_ok()
        });
        delivered
    }

    /// Ok(false): dropped because the subscriber's buffer is full (real time).
    fn write(&self, c: &mut OutConn, bytes: &[u8]) -> std::io::Result<bool> {
        if self.blocking {
            c.stream.write_all(bytes)?;
            return Ok(true);
        }
        if !c.pending.is_empty() {
            let n = write_some(&mut c.stream, &c.pending)?;
            c.pending.drain(..n);
            if !c.pending.is_empty() {
                return Ok(false);
            }
        }
        let n = write_some(&mut c.stream, bytes)?;
        if n == 0 {
            return Ok(false);
        }
        c.pending.extend_from_slice(&bytes[n..]);
        Ok(true)
    }
}

/// Bytes written without blocking (0 when the buffer is full).
fn write_some(s: &mut UnixStream, bytes: &[u8]) -> std::io::Result<usize> {
    let mut done = 0;
    while done < bytes.len() {
        match s.write(&bytes[done..]) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => done += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(done)
}

struct InConn {
    stream: UnixStream,
    /// Received bytes not yet handed out (whole samples and a partial one).
    buf: Vec<u8>,
    /// The publisher's node name, once its first bytes are in.
    origin: Option<String>,
    closed: bool,
}

pub struct Subscriber {
    path: PathBuf,
    listener: UnixListener,
    size: usize,
    conns: RefCell<Vec<InConn>>,
    last_accept: Cell<Option<Instant>>,
    /// Accept only samples from publishers of this node.
    only_from: Option<String>,
    rejected: Cell<u64>,
}

impl Subscriber {
    pub fn new(full_name: &str, node_name: &str, size: usize) -> Result<Self, String> {
        static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let dir = topic_dir(full_name);
        std::fs::create_dir_all(&dir).map_err(|e| io_err("creating", &dir, e))?;
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tag: String = node_name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .take(24)
            .collect();
        let path = dir.join(format!("{tag}-{}-{n}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).map_err(|e| io_err("binding", &path, e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| io_err("configuring", &path, e))?;
        // Tell the publishers there is a new socket to connect to.
        Generation::open(&dir)?.bump();
        Ok(Self {
            path,
            listener,
            size,
            conns: RefCell::new(Vec::new()),
            last_accept: Cell::new(None),
            only_from: None,
            rejected: Cell::new(0),
        })
    }

    /// From now on drop (and count) samples from publishers of other nodes.
    pub fn only_from_node(&mut self, node_name: &str) {
        self.only_from = Some(node_name.to_string());
    }

    pub fn rejected(&self) -> u64 {
        self.rejected.get()
    }

    fn accept(&self, force: bool) {
        let now = Instant::now();
        if !force && self.last_accept.get().is_some_and(|t| now - t < RESCAN) {
            return;
        }
        self.last_accept.set(Some(now));
        while let Ok((stream, _)) = self.listener.accept() {
            if stream.set_nonblocking(true).is_ok() {
                self.conns.borrow_mut().push(InConn {
                    stream,
                    buf: Vec::with_capacity(4 * (NAME_LEN + self.size)),
                    origin: None,
                    closed: false,
                });
            }
        }
    }

    /// The next sample's bytes into `out`, if one is waiting (never blocks).
    pub fn try_recv(&self, out: &mut [u8]) -> Result<bool, String> {
        self.accept(false);
        let mut conns = self.conns.borrow_mut();
        for c in conns.iter_mut() {
            loop {
                let got = match take(c, self.size, out) {
                    Some(ok) => Some(ok),
                    // Nothing buffered: read what the socket has (one read for many samples).
                    None if !c.closed => {
                        fill(c).map_err(|e| format!("reading {}: {e}", self.path.display()))?;
                        take(c, self.size, out)
                    }
                    None => None,
                };
                let Some(()) = got else { break };
                if self.trusted(c) {
                    return Ok(true);
                }
                self.rejected.set(self.rejected.get() + 1);
            }
        }
        conns.retain(|c| !(c.closed && c.buf.len() < self.size));
        Ok(false)
    }

    fn trusted(&self, c: &InConn) -> bool {
        match &self.only_from {
            None => true,
            Some(want) => c.origin.as_deref() == Some(want.as_str()),
        }
    }

    /// Whether a whole sample is waiting: what the publishers' sockets hold
    /// is read into their buffers (a read per publisher: a Unix socket has
    /// no cheaper look). A publisher connecting, or its name, is not a
    /// sample.
    pub fn ready(&self) -> Result<bool, String> {
        self.accept(false);
        let mut conns = self.conns.borrow_mut();
        for c in conns.iter_mut().filter(|c| !c.closed) {
            fill(c).map_err(|e| format!("reading {}: {e}", self.path.display()))?;
        }
        Ok(conns.iter().any(|c| {
            let header = if c.origin.is_none() { NAME_LEN } else { 0 };
            c.buf.len() >= header + self.size
        }))
    }

    /// Sleep until a sample or a publisher arrives or `timeout` passes;
    /// false on timeout. Interrupted by a signal: true (the caller looks).
    pub fn wait(&self, timeout: Duration) -> Result<bool, String> {
        // The listener and up to MAX_CONNS publishers: no allocation per wait.
        let idle = libc::pollfd {
            fd: -1,
            events: 0,
            revents: 0,
        };
        let mut fds = [idle; 1 + MAX_CONNS];
        fds[0] = libc::pollfd {
            fd: self.listener.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let mut n = 1;
        for c in self
            .conns
            .borrow()
            .iter()
            .filter(|c| !c.closed)
            .take(MAX_CONNS)
        {
            fds[n] = libc::pollfd {
                fd: c.stream.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            n += 1;
        }
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: fds are valid for the call; a null mask keeps the signal mask.
        let r = unsafe { libc::ppoll(fds.as_mut_ptr(), n as _, &ts, std::ptr::null()) };
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == ErrorKind::Interrupted {
                return Ok(true);
            }
            return Err(format!("poll {}: {e}", self.path.display()));
        }
        if fds[0].revents != 0 {
            self.accept(true);
        }
        Ok(r > 0)
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Read everything the socket holds now.
fn fill(c: &mut InConn) -> std::io::Result<()> {
    let mut chunk = [0u8; 8192];
    loop {
        match c.stream.read(&mut chunk) {
            Ok(0) => {
                c.closed = true;
                return Ok(());
            }
            Ok(n) => {
                c.buf.extend_from_slice(&chunk[..n]);
                if n < chunk.len() {
                    return Ok(());
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if e.kind() == ErrorKind::ConnectionReset => {
                c.closed = true;
                return Ok(());
            }
            Err(e) => return Err(e),
        }
    }
}

/// One whole sample from the connection's buffer into `out`, if there is one.
fn take(c: &mut InConn, size: usize, out: &mut [u8]) -> Option<()> {
    if c.origin.is_none() {
        if c.buf.len() < NAME_LEN {
            return None;
        }
        let name = &c.buf[..NAME_LEN];
        let end = name.iter().position(|b| *b == 0).unwrap_or(NAME_LEN);
        c.origin = Some(String::from_utf8_lossy(&name[..end]).into_owned());
        c.buf.drain(..NAME_LEN);
    }
    if c.buf.len() < size {
        return None;
    }
    out.copy_from_slice(&c.buf[..size]);
    c.buf.drain(..size);
    Some(())
}
