//! Private network hosts for the fault and multi-host tests: network namespaces that this test
//! process creates and owns, joined by a Linux bridge that lives in a namespace of its own, so
//! that nothing is created in (or sent through) the root namespace's network.
//!
//! * [`Host`]: one network namespace, held open by a tiny holder process
//!   (`unshare -n sh -c 'read -r x'` with a pipe on its stdin). Dropping the [`Host`] closes
//!   the pipe and kills the holder; if the test process dies instead (panic, SIGKILL), the pipe
//!   closes all the same and the holder exits by itself. A namespace disappears, with every
//!   interface in it, once its last process has gone: nothing is left behind in `/run/netns`.
//! * [`Lan`]: N hosts, each with an `eth0` (one end of a veth pair) on `10.213.0.<i+1>/24` and a
//!   route for multicast (224.0.0.0/4) through it, the other ends (`vh<i>`) enslaved to a bridge
//!   `br0` (multicast on, IGMP snooping off, so DDS discovery multicast floods to every port)
//!   in a separate bridge namespace. [`Lan::set_link`] takes one host's cable out and puts it
//!   back (`ip link set vh<i> down|up` on the bridge side: the host sees its carrier go).
//!
//! Interface names only need to be unique inside their namespace, and every namespace here is
//! private to one test: two concurrent runs cannot collide, whatever names they use.
//!
//! Everything runs `ip` through `nsenter --net=/proc/<holder>/ns/net`, so this needs root
//! (as the other DDS tests do), `unshare`, `nsenter` and `ip`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The private address of host `i` (0-based) on a [`Lan`] or an emulated wire.
pub fn address(i: usize) -> String {
    format!("10.213.0.{}", i + 1)
}

/// One network namespace of this test process.
pub struct Host {
    /// A label for messages and logs (`world`, `agents-1-2`).
    pub name: String,
    holder: Child,
    stdin: Option<ChildStdin>,
    ns: PathBuf,
}

fn ns_id(path: &Path) -> Option<PathBuf> {
    std::fs::read_link(path).ok()
}

impl Host {
    /// A new, empty network namespace (only `lo`, brought up with multicast on).
    pub fn new(name: &str) -> Host {
        let tag = format!("formation-netns-{name}-{}", std::process::id());
        let mut holder = Command::new("unshare")
            .args(["-n", "sh", "-c", "read -r x; exit 0"])
            .arg(&tag)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start `unshare -n` for host {name}: {e}"));
        let stdin = holder.stdin.take();
        let ns = PathBuf::from(format!("/proc/{}/ns/net", holder.id()));
        let ours = ns_id(Path::new("/proc/self/ns/net"));
        let t0 = Instant::now();
        loop {
            let id = ns_id(&ns);
            if id.is_some() && id != ours {
                break;
            }
            if let Ok(Some(st)) = holder.try_wait() {
                panic!("`unshare -n` for host {name} exited with {st} (needs root)");
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "the namespace of host {name} did not appear"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        let h = Host {
            name: name.to_string(),
            holder,
            stdin,
            ns,
        };
        h.ip("link set lo up");
        h.ip("link set lo multicast on");
        h
    }

    /// `/proc/<holder>/ns/net`: give it to `nsenter --net=` or `setns(2)`.
    pub fn ns_path(&self) -> &Path {
        &self.ns
    }

    /// The namespace's identity (`net:[inode]`), to find the processes still inside it.
    pub fn ns_id(&self) -> Option<PathBuf> {
        ns_id(&self.ns)
    }

    /// PID of the holder process.
    pub fn pid(&self) -> u32 {
        self.holder.id()
    }

    /// `program` run inside this namespace (`nsenter` execs it: the child's PID is the
    /// program's).
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("nsenter");
        c.arg(format!("--net={}", self.ns.display()))
            .arg("--")
            .arg(program);
        c
    }

    /// Runs `ip ARGS` in this namespace; panics with its stderr if it fails.
    pub fn ip(&self, args: &str) {
        let o = self
            .command("ip")
            .args(args.split_whitespace())
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("cannot run ip on host {}: {e}", self.name));
        assert!(
            o.status.success(),
            "host {}: `ip {args}` failed: {}",
            self.name,
            String::from_utf8_lossy(&o.stderr)
        );
    }

    /// Runs `ip ARGS` in this namespace and returns its output, failing or not.
    pub fn ip_output(&self, args: &str) -> Output {
        self.command("ip")
            .args(args.split_whitespace())
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("cannot run ip on host {}: {e}", self.name))
    }

    /// Gives `dev` the address of host `index` (/24), turns multicast on, brings it up and
    /// routes multicast through it (DDS discovery: 239.255.0.1).
    pub fn configure_lan_interface(&self, dev: &str, index: usize) {
        self.ip(&format!("addr add {}/24 dev {dev}", address(index)));
        self.ip(&format!("link set {dev} multicast on"));
        self.ip(&format!("link set {dev} up"));
        self.ip(&format!("route add 224.0.0.0/4 dev {dev}"));
    }

    /// Byte counters of `dev` in this namespace (rx_packets, tx_packets), from `ip -s link`.
    pub fn packets(&self, dev: &str) -> Option<(u64, u64)> {
        let o = self.ip_output(&format!("-s -o link show dev {dev}"));
        let t = String::from_utf8_lossy(&o.stdout).to_string();
        // `... RX:  bytes packets ... \    N   M ... TX: ... \    N M ...` on one line.
        let nums = |after: &str| -> Option<u64> {
            let rest = t.split(after).nth(1)?;
            let line = rest.split('\\').nth(1)?;
            line.split_whitespace().nth(1)?.parse().ok()
        };
        Some((nums("RX:")?, nums("TX:")?))
    }

    /// PIDs of every process (other than the holder) still inside this namespace.
    pub fn processes_inside(&self) -> Vec<u32> {
        let Some(id) = self.ns_id() else {
            return Vec::new();
        };
        let mut v = Vec::new();
        if let Ok(rd) = std::fs::read_dir("/proc") {
            for e in rd.flatten() {
                let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                    continue;
                };
                if pid == self.holder.id() {
                    continue;
                }
                if ns_id(&e.path().join("ns/net")).as_ref() == Some(&id) {
                    v.push(pid);
                }
            }
        }
        v
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        if let Some(mut s) = self.stdin.take() {
            let _ = s.write_all(b"\n");
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(500) {
            if let Ok(Some(_)) = self.holder.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.holder.kill();
        let _ = self.holder.wait();
    }
}

/// Hosts on one bridged LAN (the bridge in its own namespace).
pub struct Lan {
    /// The namespace of the bridge `br0` and of the host-side ends `vh<i>`.
    pub bridge: Host,
    /// The hosts, `eth0` on `10.213.0.<i+1>/24`.
    pub hosts: Vec<Host>,
}

impl Lan {
    /// `names.len()` hosts on a bridge.
    pub fn new(names: &[&str]) -> Lan {
        let bridge = Host::new("bridge");
        bridge.ip("link add br0 type bridge stp_state 0 mcast_snooping 0");
        bridge.ip("link set br0 multicast on");
        bridge.ip("link set br0 up");
        let mut hosts = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let h = Host::new(name);
            bridge.ip(&format!(
                "link add vh{i} type veth peer name eth0 netns {}",
                h.pid()
            ));
            bridge.ip(&format!("link set vh{i} master br0"));
            bridge.ip(&format!("link set vh{i} up"));
            h.configure_lan_interface("eth0", i);
            hosts.push(h);
        }
        Lan { bridge, hosts }
    }

    /// The bridge-side interface of host `i`.
    pub fn port(&self, i: usize) -> String {
        format!("vh{i}")
    }

    /// Plugs host `i`'s cable in (`up`) or pulls it out.
    pub fn set_link(&self, i: usize, up: bool) {
        self.bridge.ip(&format!(
            "link set {} {}",
            self.port(i),
            if up { "up" } else { "down" }
        ));
    }

    /// Packets the bridge received from host `i` and sent to it.
    pub fn port_packets(&self, i: usize) -> Option<(u64, u64)> {
        self.bridge.packets(&self.port(i))
    }
}

impl Drop for Lan {
    fn drop(&mut self) {
        // The namespaces take their interfaces with them when they go; delete them explicitly
        // all the same, so that a namespace kept alive by a straggler holds no link.
        for i in 0..self.hosts.len() {
            let _ = self.bridge.ip_output(&format!("link del {}", self.port(i)));
        }
        let _ = self.bridge.ip_output("link del br0");
    }
}
