//! Child processes of the bench: started with `launch::spawn` (own process group,
//! `PR_SET_PDEATHSIG = SIGTERM`), reaped one by one with `wait4` so that each child's CPU time
//! and peak RSS are known, and stopped by PID (SIGTERM to its group, SIGKILL after a grace).

use crate::launch::Proc;
use std::os::unix::process::ExitStatusExt;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// What the kernel reports about a reaped child.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Usage {
    /// User + system CPU time [s].
    pub cpu_s: f64,
    /// Peak resident set size [KiB] (`ru_maxrss`).
    pub max_rss_kib: u64,
}

/// A started child and, once reaped, its resource usage.
pub struct Child {
    pub p: Proc,
    pub usage: Option<Usage>,
}

impl Child {
    pub fn new(p: Proc) -> Child {
        Child { p, usage: None }
    }

    /// Reaps the child if it has exited (`block`: waits for it); returns its status.
    pub fn reap(&mut self, block: bool) -> Option<ExitStatus> {
        if self.p.status.is_some() {
            return self.p.status;
        }
        let mut status: libc::c_int = 0;
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        let flags = if block { 0 } else { libc::WNOHANG };
        let pid = self.p.pid();
        let r = loop {
            let r = unsafe { libc::wait4(pid, &mut status, flags, &mut ru) };
            if r == -1 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                continue;
            }
            break r;
        };
        if r == pid {
            self.p.status = Some(ExitStatus::from_raw(status));
            let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
            self.usage = Some(Usage {
                cpu_s: secs(ru.ru_utime) + secs(ru.ru_stime),
                max_rss_kib: ru.ru_maxrss.max(0) as u64,
            });
        } else if r == -1 {
            // ECHILD: not our child any more (cannot happen: nothing else reaps them). Count it
            // as gone rather than waiting for it forever.
            self.p.status = Some(ExitStatus::from_raw(0x7f00));
        }
        self.p.status
    }

    pub fn running(&mut self) -> bool {
        self.reap(false).is_none()
    }
}

/// SIGTERM to the group of every child still running, SIGKILL after `grace`; reaps them all.
pub fn stop_all(children: &mut [Child], grace: Duration) {
    for c in children.iter_mut() {
        if c.running() {
            c.p.signal_group(libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline && children.iter_mut().any(Child::running) {
        std::thread::sleep(Duration::from_millis(20));
    }
    for c in children.iter_mut() {
        if c.running() {
            c.p.signal_group(libc::SIGKILL);
            c.reap(true);
        }
    }
}
