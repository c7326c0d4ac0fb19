//! Where the launcher puts its processes: each one pinned to one CPU, round-robin over the CPUs
//! the launcher itself may use, or left to the kernel.
//!
//! Why pin: a DDS sample crosses threads inside each process (the writer's caller rings its
//! RustDDS event loop; the reader's event loop wakes the reader), and a wake-up of a thread
//! parked on another CPU costs an inter-processor interrupt, on a VM a halted vCPU's exit and
//! re-entry. With a process's threads on one CPU those hand-offs stay local. Measured on the
//! 2-core VM of docs/benchmarks.md: the paper lockstep run ~1.3x faster.

use clap::ValueEnum;

/// How `formation launch` and `formation bench` place their processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Affinity {
    /// Each process (every one of its threads) pinned to one CPU, round-robin over the CPUs
    /// this launcher may run on, the world on the first: a process's threads hand samples to
    /// each other without a cross-CPU wake-up.
    Spread,
    /// The kernel places the processes and moves them.
    None,
}

/// The CPU of each process slot (0: the world, i: the i-th agent of the scenario).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    /// The CPUs to go round; empty: no pinning.
    cpus: Vec<usize>,
}

impl Placement {
    /// `a` over the CPUs this process may run on (its affinity mask). One CPU, or a mask that
    /// cannot be read, means no pinning: there is nothing to choose.
    pub fn new(a: Affinity) -> Placement {
        let cpus = match a {
            Affinity::Spread => allowed_cpus(),
            Affinity::None => Vec::new(),
        };
        Placement::over(cpus)
    }

    /// Round-robin over `cpus` (fewer than two: no pinning).
    pub fn over(cpus: Vec<usize>) -> Placement {
        Placement {
            cpus: if cpus.len() < 2 { Vec::new() } else { cpus },
        }
    }

    /// The CPU of process slot `slot`, if pinned.
    pub fn cpu(&self, slot: usize) -> Option<usize> {
        (!self.cpus.is_empty()).then(|| self.cpus[slot % self.cpus.len()])
    }

    /// What the placement does, for the launch and bench headers.
    pub fn describe(&self) -> String {
        if self.cpus.is_empty() {
            "processes placed by the kernel".to_string()
        } else {
            let list: Vec<String> = self.cpus.iter().map(|c| c.to_string()).collect();
            format!("each process pinned to one of CPUs {}", list.join(","))
        }
    }
}

/// The CPUs in this process's affinity mask, ascending (empty if it cannot be read).
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Pins the calling thread, and every thread it starts from now on, to `cpu`. Called in a
/// child between fork and exec (async-signal-safe: one system call), and by the bench for its
/// own DDS reference thread. A failure leaves the thread where it was: pinning changes how
/// fast a run goes, never what it computes.
pub fn pin_current_thread(cpu: usize) {
    // SAFETY: as above; sched_setaffinity only reads the set.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_robin_starts_with_the_world_on_the_first_cpu() {
        let p = Placement::over(vec![2, 5]);
        let got: Vec<Option<usize>> = (0..5).map(|k| p.cpu(k)).collect();
        assert_eq!(got, [Some(2), Some(5), Some(2), Some(5), Some(2)]);
        assert_eq!(p.describe(), "each process pinned to one of CPUs 2,5");
    }

    #[test]
    fn one_cpu_or_none_pins_nothing() {
        for p in [
            Placement::over(vec![3]),
            Placement::over(vec![]),
            Placement::new(Affinity::None),
        ] {
            assert_eq!(p.cpu(0), None);
            assert_eq!(p.cpu(7), None);
            assert_eq!(p.describe(), "processes placed by the kernel");
        }
    }

    #[test]
    fn spread_goes_round_the_cpus_this_process_may_use() {
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty(), "sched_getaffinity failed");
        let p = Placement::new(Affinity::Spread);
        for k in 0..2 * allowed.len() {
            match p.cpu(k) {
                Some(c) => assert_eq!(c, allowed[k % allowed.len()]),
                None => assert_eq!(allowed.len(), 1),
            }
        }
    }
}
