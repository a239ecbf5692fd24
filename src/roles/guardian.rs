//! The bridge's guardian (DESIGN.md §5: no robot drives unsupervised). `pushswarm bridge`
//! runs as two processes: this guardian, which holds no socket and runs no async
//! runtime, and the link process it starts (the same command line: the bridge proper,
//! with Zenoh, the NatNet client and the robot links). The link process beats a
//! heartbeat down a pipe every [`HEARTBEAT`]. When it dies (the pipe closes: kill -9, a
//! crash, an exit) or stops beating for [`SILENCE`] (SIGSTOP, a wedged process), the
//! guardian kills it, so that the kernel closes its robot links (an e-puck2 serves one
//! client at a time), and sends zero speeds to every robot of the lab over links of its
//! own ([`super::direct::stop_all`]). Ctrl-C, SIGTERM and SIGHUP to the guardian are
//! passed on to the link process, which stops its robots itself; the guardian stops them
//! once more when it has gone. The link process is started with a parent-death signal
//! (SIGTERM), so a guardian that dies first still has its robots stopped. The exit code
//! is the link process's, or 3 when it died by a signal or had to be killed.
//!
//! What no process here can stop: a robot that has lost its WiFi keeps its last speeds
//! (that is its firmware); docs/lab.md says what to do.

use bridge::Lab;
use std::process::ExitCode;
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// The link process finds its end of the heartbeat pipe in this variable (a file
/// descriptor); without it, `pushswarm bridge` is the guardian.
pub const ENV: &str = "PUSHSWARM_BRIDGE_HEARTBEAT_FD";
/// How often the link process beats.
pub const HEARTBEAT: Duration = Duration::from_millis(20);
/// Silence after which the link process counts as stopped: well above a beat's
/// scheduling delay on a loaded host, and with the stop's own time within 300 ms.
pub const SILENCE: Duration = Duration::from_millis(150);
/// How long the guardian tries to reach each robot.
pub const STOP_PATIENCE: Duration = Duration::from_secs(2);

static PENDING: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    PENDING.store(sig, Ordering::SeqCst);
}

/// In the link process: beats the heartbeat until the guardian goes. Does nothing when
/// the process was not started by a guardian.
pub fn beat_if_guarded() {
    let Some(fd) = std::env::var(ENV).ok().and_then(|v| v.parse::<libc::c_int>().ok()) else { return };
    std::thread::Builder::new()
        .name("heartbeat".into())
        .spawn(move || loop {
            // SAFETY: `fd` is the pipe's write end, inherited from the guardian and
            // owned by this thread alone; the buffer is one valid byte.
            let n = unsafe { libc::write(fd, b".".as_ptr().cast(), 1) };
            if n < 0 {
                // The guardian is gone (EPIPE): the parent-death signal stops this process.
                return;
            }
            std::thread::sleep(HEARTBEAT);
        })
        .ok();
}

/// Why the guardian stepped in.
enum End {
    Exited(std::process::ExitStatus),
    Silent,
}

/// Runs the bridge's link process under guard; returns its exit code.
pub fn guard(lab: &Lab) -> ExitCode {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: `fds` has room for the two descriptors pipe(2) writes.
    if unsafe { libc::pipe(fds.as_mut_ptr()) } != 0 {
        return crate::exit::internal(format!("bridge guardian: pipe: {}", std::io::Error::last_os_error()));
    }
    let (rd, wr) = (fds[0], fds[1]);
    // SAFETY: `rd` is a descriptor this process just made; the flags are fcntl's own.
    unsafe {
        libc::fcntl(rd, libc::F_SETFD, libc::FD_CLOEXEC);
        libc::fcntl(rd, libc::F_SETFL, libc::O_NONBLOCK);
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return crate::exit::internal(format!("bridge guardian: this executable: {e}")),
    };
    let mut cmd = std::process::Command::new(exe);
    cmd.args(std::env::args_os().skip(1)).env(ENV, wr.to_string());
    // SAFETY: prctl is async-signal-safe; it runs in the child between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return crate::exit::internal(format!("bridge guardian: starting the link process: {e}")),
    };
    // SAFETY: the write end now lives in the child; this process closes its copy so
    // that the pipe reads end-of-file when the child dies.
    unsafe { libc::close(wr) };
    let pid = child.id() as libc::pid_t;
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: the handler only stores to an atomic (async-signal-safe).
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
    tracing::info!("bridge: guardian {} watching link process {pid}", std::process::id());
    let mut last_beat = Instant::now();
    let mut buf = [0u8; 64];
    let end = loop {
        let mut p = libc::pollfd { fd: rd, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        unsafe { libc::poll(&mut p, 1, HEARTBEAT.as_millis() as libc::c_int) };
        let sig = PENDING.swap(0, Ordering::SeqCst);
        if sig != 0 {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(pid, sig) };
        }
        // SAFETY: reading into a buffer of the length given.
        let n = unsafe { libc::read(rd, buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            last_beat = Instant::now();
        } else if n == 0 {
            // End of file: the link process is gone.
            match child.wait() {
                Ok(s) => break End::Exited(s),
                Err(_) => break End::Silent,
            }
        }
        if let Ok(Some(s)) = child.try_wait() {
            break End::Exited(s);
        }
        if last_beat.elapsed() >= SILENCE {
            break End::Silent;
        }
    };
    let t0 = Instant::now();
    if matches!(end, End::Silent) {
        // SAFETY: killing our own child (a stopped process dies of SIGKILL too).
        unsafe { libc::kill(pid, libc::SIGKILL) };
        let _ = child.wait();
    }
    let stopped = super::direct::stop_all(lab, STOP_PATIENCE);
    let took = t0.elapsed();
    let failed: Vec<String> =
        stopped.iter().filter_map(|(r, res)| res.as_ref().err().map(|e| format!("robot {r}: {e}"))).collect();
    let (why, code) = match &end {
        End::Silent => (
            format!("the link process stopped answering for {SILENCE:?}; killed"),
            ExitCode::from(crate::exit::INTERNAL),
        ),
        End::Exited(s) => match s.code() {
            Some(c) => (format!("the link process ended ({s})"), ExitCode::from(c.clamp(0, 255) as u8)),
            None => (format!("the link process died ({s})"), ExitCode::from(crate::exit::INTERNAL)),
        },
    };
    let clean = matches!(&end, End::Exited(s) if s.code().is_some());
    if !clean || !failed.is_empty() {
        eprintln!(
            "bridge guardian: {why}; zero speeds sent to {} of {} robots in {:.0} ms{}",
            stopped.len() - failed.len(),
            stopped.len(),
            took.as_secs_f64() * 1e3,
            if failed.is_empty() { String::new() } else { format!("; NOT STOPPED: {}", failed.join("; ")) }
        );
    }
    code
}
