//! `truetrack doctor`: what stands between this machine and a running
//! stack, each problem with the command that fixes it. It checks the
//! configured LCM URL (its multicast route, a publish and receive round
//! trip, the socket buffer it asks for against `net.core.rmem_max`), the
//! real-time settings of `[rt]` against what this process may do, a CAN
//! interface against the bridge's config, and the LCM tools on `PATH`.
//!
//! A *problem* means the configured stack cannot run as configured (exit
//! status 1); a *warning* is something a field engineer will trip over
//! later (the tools, Java for lcm-spy), and leaves the status 0.

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::rc::Rc;
use std::time::{Duration, Instant};

use crate::daemon::config::DaemonConfig;

/// How a check came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Fine.
    Ok,
    /// Works, but will bite later.
    Warning,
    /// The configured stack cannot run as configured.
    Problem,
}

/// One check's finding.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Pass, warning or problem.
    pub verdict: Verdict,
    /// What was checked.
    pub what: &'static str,
    /// What was found.
    pub detail: String,
    /// The command (or setting) that fixes it, for warnings and problems.
    pub fix: Option<String>,
}

impl Finding {
    fn ok(what: &'static str, detail: impl Into<String>) -> Self {
        Self {
            verdict: Verdict::Ok,
            what,
            detail: detail.into(),
            fix: None,
        }
    }
    fn warn(what: &'static str, detail: impl Into<String>, fix: impl Into<String>) -> Self {
        Self {
            verdict: Verdict::Warning,
            what,
            detail: detail.into(),
            fix: Some(fix.into()),
        }
    }
    fn problem(what: &'static str, detail: impl Into<String>, fix: impl Into<String>) -> Self {
        Self {
            verdict: Verdict::Problem,
            what,
            detail: detail.into(),
            fix: Some(fix.into()),
        }
    }
}

/// An `udpm://ADDR:PORT?opts` URL, the parts the checks need.
#[derive(Debug, Clone, PartialEq)]
pub struct UdpmUrl {
    /// Multicast group.
    pub addr: std::net::Ipv4Addr,
    /// Port.
    pub port: u16,
    /// `ttl` (0: this host only).
    pub ttl: u32,
    /// `recv_buf_size`, bytes, when asked for.
    pub recv_buf_size: Option<u64>,
}

/// Parse an LCM URL; `None` for providers other than `udpm`.
pub fn parse_udpm(url: &str) -> Result<Option<UdpmUrl>, String> {
    let Some(rest) = url.strip_prefix("udpm://") else {
        return Ok(None);
    };
    let (hostport, query) = rest.split_once('?').unwrap_or((rest, ""));
    let (host, port) = hostport.split_once(':').unwrap_or((hostport, "7667"));
    let host = if host.is_empty() {
        "239.255.76.67"
    } else {
        host
    };
    let addr: std::net::Ipv4Addr = host
        .parse()
        .map_err(|_| format!("`{host}` in `{url}` is not an IPv4 address"))?;
    if !addr.is_multicast() {
        return Err(format!("{addr} in `{url}` is not a multicast group"));
    }
    let port: u16 = port
        .parse()
        .map_err(|_| format!("`{port}` in `{url}` is not a port"))?;
    let mut out = UdpmUrl {
        addr,
        port,
        ttl: 0,
        recv_buf_size: None,
    };
    for kv in query.split('&').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
        match k {
            "ttl" => out.ttl = v.parse().map_err(|_| format!("ttl `{v}` in `{url}`"))?,
            "recv_buf_size" => {
                out.recv_buf_size = Some(
                    v.parse()
                        .map_err(|_| format!("recv_buf_size `{v}` in `{url}`"))?,
                )
            }
            _ => {}
        }
    }
    Ok(Some(out))
}

fn route(u: &UdpmUrl) -> Finding {
    let what = "multicast route";
    let fix = "sudo ip route add 224.0.0.0/4 dev lo   (a stack on this host; on the rover's network: dev \
               <its interface>, or persist it in /etc/network/interfaces or systemd-networkd)";
    match Command::new("ip")
        .args(["-4", "route", "get", &u.addr.to_string()])
        .output()
    {
        Err(e) => Finding::warn(
            what,
            format!("cannot run `ip` ({e})"),
            "sudo apt install iproute2",
        ),
        Ok(o) if !o.status.success() => Finding::problem(
            what,
            format!(
                "no route to {}: {}",
                u.addr,
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            fix,
        ),
        Ok(o) => {
            let text = String::from_utf8_lossy(&o.stdout);
            let dev = text
                .split_whitespace()
                .skip_while(|w| *w != "dev")
                .nth(1)
                .unwrap_or("?")
                .to_string();
            Finding::ok(what, format!("{} via dev {dev}", u.addr))
        }
    }
}

fn round_trip(url: &str) -> Finding {
    let what = "LCM round trip";
    let fix =
        "check the multicast route and the firewall (UDP to the group's port); with ttl=0 the \
               stack must be on this host";
    let mut lcm = match lcm::Lcm::new(Some(url)) {
        Ok(l) => l,
        Err(e) => {
            return Finding::problem(what, format!("liblcm cannot open {url}: {e}"), fix);
        }
    };
    let channel = format!("TRUETRACK_DOCTOR_{}", std::process::id());
    let got = Rc::new(Cell::new(false));
    let seen = got.clone();
    if let Err(e) = lcm.subscribe_raw(&channel, 4, move |_| seen.set(true)) {
        return Finding::problem(what, format!("cannot subscribe: {e}"), fix);
    }
    let Ok(ch) = lcm::Channel::new(&channel) else {
        return Finding::problem(what, "bad channel name", fix);
    };
    let start = Instant::now();
    for _ in 0..5 {
        if let Err(e) = lcm.publish(&ch, b"truetrack doctor") {
            return Finding::problem(what, format!("publishing on {url} fails: {e}"), fix);
        }
        let until = Instant::now() + Duration::from_millis(200);
        while !got.get() && Instant::now() < until {
            if lcm.handle_timeout(Duration::from_millis(50)).is_err() {
                break;
            }
        }
        if got.get() {
            return Finding::ok(
                what,
                format!(
                    "published and received on {url} in {:.0} µs",
                    start.elapsed().as_secs_f64() * 1e6
                ),
            );
        }
    }
    Finding::problem(
        what,
        format!("a message published on {url} did not come back within 1 s"),
        fix,
    )
}

fn read_u64(path: &str) -> Option<u64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn socket_buffer(u: &UdpmUrl) -> Finding {
    let what = "socket buffer";
    let max = read_u64("/proc/sys/net/core/rmem_max");
    match (u.recv_buf_size, max) {
        (Some(want), Some(max)) if want > max => Finding::problem(
            what,
            format!(
                "the URL asks recv_buf_size={want}, but net.core.rmem_max is {max}: the kernel caps \
                 it and a burst (a replay at full speed) is dropped"
            ),
            format!(
                "sudo sysctl -w net.core.rmem_max={want}; to keep it: echo net.core.rmem_max={want} | \
                 sudo tee /etc/sysctl.d/60-truetrack.conf"
            ),
        ),
        (Some(want), Some(max)) => Finding::ok(
            what,
            format!("recv_buf_size={want} within net.core.rmem_max={max}"),
        ),
        (None, _) => Finding::ok(
            what,
            format!(
                "the kernel's default ({} bytes); add &recv_buf_size=4194304 to the URL for lossless \
                 bursts",
                read_u64("/proc/sys/net/core/rmem_default").unwrap_or(0)
            ),
        ),
        (Some(_), None) => Finding::warn(
            what,
            "cannot read /proc/sys/net/core/rmem_max",
            "run on Linux with /proc mounted",
        ),
    }
}

/// Whether this process may run a thread at SCHED_FIFO `priority`: tried
/// on a short-lived thread of its own, then dropped.
fn may_sched_fifo(priority: i32) -> Result<(), std::io::Error> {
    std::thread::spawn(move || {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is valid; 0 is the calling thread, which ends
        // right after.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    })
    .join()
    .unwrap_or_else(|_| Err(std::io::Error::other("the probe thread panicked")))
}

fn rlimit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `r` is a valid out-parameter.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
        return None;
    }
    Some(r.rlim_cur)
}

fn realtime(cfg: &DaemonConfig) -> Vec<Finding> {
    let rt = &cfg.rt;
    let mut out = Vec::new();
    if rt.priority > 0 {
        let what = "real-time priority";
        match may_sched_fifo(rt.priority) {
            Ok(()) => out.push(Finding::ok(
                what,
                format!("SCHED_FIFO {} permitted", rt.priority),
            )),
            Err(e) => out.push(Finding::problem(
                what,
                format!(
                    "rt.priority = {} but SCHED_FIFO is not permitted ({e}; RLIMIT_RTPRIO {})",
                    rt.priority,
                    rlimit(libc::RLIMIT_RTPRIO).map_or("?".into(), |v| v.to_string())
                ),
                "LimitRTPRIO=99 in the unit (the packaged truetrack.service has it), or \
                 `@truetrack - rtprio 99` in /etc/security/limits.d/truetrack.conf",
            )),
        }
    } else {
        out.push(Finding::ok(
            "real-time priority",
            "rt.priority = 0: normal scheduling",
        ));
    }
    if rt.mlockall {
        let what = "memory lock";
        // SAFETY: plain syscalls with constant flags; the lock is dropped
        // again at once.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT) };
        if rc == 0 {
            // SAFETY: as above.
            unsafe { libc::munlockall() };
            out.push(Finding::ok(what, "mlockall permitted"));
        } else {
            out.push(Finding::problem(
                what,
                format!(
                    "rt.mlockall = true but mlockall fails ({}; RLIMIT_MEMLOCK {} bytes)",
                    std::io::Error::last_os_error(),
                    rlimit(libc::RLIMIT_MEMLOCK).map_or("?".into(), |v| v.to_string())
                ),
                "LimitMEMLOCK=infinity in the unit (the packaged truetrack.service has it), or \
                 `@truetrack - memlock unlimited` in /etc/security/limits.d/truetrack.conf",
            ));
        }
    }
    // Not a fault either way: which of the step's two copies this CPU runs
    // (truetrack_core::instruction_set), for a timing that differs.
    out.push(Finding::ok(
        "controller step",
        match truetrack_core::InstructionSet::detect() {
            truetrack_core::InstructionSet::Avx => {
                "runs its AVX copy (this CPU has AVX)".to_string()
            }
            truetrack_core::InstructionSet::Baseline => {
                "runs its baseline copy: this CPU has no AVX (about 13 % more \
                 instructions a step; docs/benchmarks.md)"
                    .to_string()
            }
        },
    ));
    if let Some(cpu) = rt.cpu {
        let n = std::thread::available_parallelism().map_or(1, usize::from);
        if cpu >= n {
            out.push(Finding::problem(
                "RT CPU",
                format!("rt.cpu = {cpu}, but this process may use {n} CPUs"),
                format!("set rt.cpu below {n}, or drop it"),
            ));
        } else {
            out.push(Finding::ok("RT CPU", format!("rt.cpu = {cpu} of {n}")));
        }
    }
    out
}

/// A CAN interface's state from `ip -details -json link show`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CanLink {
    /// The interface is administratively up.
    pub up: bool,
    /// `can` or `vcan` (or another kind).
    pub kind: String,
    /// CAN controller state (`ERROR-ACTIVE`, `BUS-OFF`, ...), for `can`.
    pub state: Option<String>,
    /// Bit rate, bit/s, for `can`.
    pub bitrate: Option<u64>,
    /// Automatic restart after bus-off, ms (0: none).
    pub restart_ms: Option<u64>,
}

/// Read `ip -details -json link show IFACE`'s output.
pub fn parse_ip_link(json: &str) -> Result<CanLink, String> {
    let v: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let link = v.get(0).ok_or("no interface in the output")?;
    let flags = link["flags"].as_array().cloned().unwrap_or_default();
    let info = &link["linkinfo"];
    let data = &info["info_data"];
    Ok(CanLink {
        up: flags.iter().any(|f| f == "UP"),
        kind: info["info_kind"].as_str().unwrap_or("").to_string(),
        state: data["state"].as_str().map(str::to_string),
        bitrate: data["bittiming"]["bitrate"].as_u64(),
        restart_ms: data["restart_ms"].as_u64(),
    })
}

/// The bridge config's bit rate.
fn bridge_bitrate(path: &Path) -> Result<u64, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let t: toml::Table = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    t.get("bus")
        .and_then(|b| b.get("bitrate"))
        .and_then(toml::Value::as_integer)
        .map(|b| b as u64)
        .ok_or_else(|| format!("{}: no bus.bitrate", path.display()))
}

fn can(iface: &str, bridge_config: Option<&Path>) -> Vec<Finding> {
    let what = "CAN interface";
    let bitrate = bridge_config.map(bridge_bitrate);
    let want = match &bitrate {
        Some(Ok(b)) => *b,
        _ => 1_000_000,
    };
    let bring_up = format!(
        "sudo ip link set {iface} down; sudo ip link set {iface} up type can bitrate {want} restart-ms 100 \
         (or the packaged systemd-networkd snippet, docs/packaging.md)"
    );
    let mut out = Vec::new();
    if let Some(Err(e)) = &bitrate {
        out.push(Finding::problem(
            "bridge config",
            e.clone(),
            "give --bridge-config FILE (the packaged /etc/truetrack/can-bridge.toml)",
        ));
    }
    let o = match Command::new("ip")
        .args(["-details", "-json", "link", "show", iface])
        .output()
    {
        Err(e) => {
            out.push(Finding::warn(
                what,
                format!("cannot run `ip` ({e})"),
                "sudo apt install iproute2",
            ));
            return out;
        }
        Ok(o) => o,
    };
    if !o.status.success() {
        let kernel = Path::new("/proc/sys/net/can").exists()
            || std::fs::read_to_string("/proc/net/protocols")
                .map(|p| p.contains("CAN"))
                .unwrap_or(false);
        out.push(Finding::problem(
            what,
            format!(
                "{iface}: {}{}",
                String::from_utf8_lossy(&o.stderr).trim(),
                if kernel {
                    ""
                } else {
                    " (and this kernel has no CAN support loaded)"
                }
            ),
            format!("sudo modprobe can_raw; check the adapter's driver, then: {bring_up}"),
        ));
        return out;
    }
    let link = match parse_ip_link(&String::from_utf8_lossy(&o.stdout)) {
        Ok(l) => l,
        Err(e) => {
            out.push(Finding::warn(
                what,
                format!("cannot read `ip -details -json link show {iface}`: {e}"),
                "check iproute2's version (bookworm's 6.1 works)",
            ));
            return out;
        }
    };
    if !link.up {
        out.push(Finding::problem(what, format!("{iface} is down"), bring_up));
        return out;
    }
    if link.kind != "can" && link.kind != "vcan" {
        out.push(Finding::problem(
            what,
            format!(
                "{iface} is not a CAN interface (its kind: {})",
                if link.kind.is_empty() {
                    "none"
                } else {
                    &link.kind
                }
            ),
            "give the CAN adapter's interface (ip -details link show type can)",
        ));
        return out;
    }
    if link.kind == "vcan" {
        out.push(Finding::ok(
            what,
            format!("{iface} is a virtual CAN bus, up"),
        ));
        return out;
    }
    if let Some(state) = &link.state {
        if state == "BUS-OFF" || state == "STOPPED" {
            out.push(Finding::problem(
                what,
                format!("{iface} is {state}"),
                bring_up.clone(),
            ));
        }
    }
    match link.bitrate {
        Some(b) if b != want => out.push(Finding::problem(
            what,
            format!("{iface} runs at {b} bit/s, the bridge's config says {want}"),
            bring_up.clone(),
        )),
        Some(b) => out.push(Finding::ok(
            what,
            format!(
                "{iface} up at {b} bit/s, {}",
                link.state.as_deref().unwrap_or("state unknown")
            ),
        )),
        None => out.push(Finding::warn(
            what,
            format!("{iface} reports no bit rate"),
            bring_up.clone(),
        )),
    }
    if link.kind == "can" && link.restart_ms.unwrap_or(0) == 0 {
        out.push(Finding::problem(
            "CAN restart",
            format!("{iface} has no restart-ms: after a bus-off it stays off"),
            bring_up,
        ));
    }
    out
}

/// The first `name` on `path` (a `PATH` value).
pub fn which(name: &str, path: &str) -> Option<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    path.split(':').filter(|d| !d.is_empty()).find_map(|d| {
        let p = Path::new(d).join(name);
        let exec = std::fs::metadata(&p)
            .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
            .unwrap_or(false);
        exec.then_some(p)
    })
}

fn tools(path: &str) -> Vec<Finding> {
    let mut out = Vec::new();
    for name in ["lcm-gen", "lcm-logger", "lcm-logplayer"] {
        let debian = Path::new("/usr/bin").join(name);
        match which(name, path) {
            None => out.push(Finding::warn(
                "LCM tools",
                format!("no {name} on PATH"),
                "sudo apt install liblcm-bin",
            )),
            Some(p) if p != debian && debian.exists() => out.push(Finding::warn(
                "LCM tools",
                format!(
                    "{name} on PATH is {} (the PyPI lcm wheel's, say), which shadows Debian's {}",
                    p.display(),
                    debian.display()
                ),
                format!(
                    "call {} (truetrack's scripts do), or put /usr/bin before {} on PATH",
                    debian.display(),
                    p.parent().map_or("it".into(), |d| d.display().to_string())
                ),
            )),
            Some(p) => out.push(Finding::ok("LCM tools", format!("{name}: {}", p.display()))),
        }
    }
    let jar = Path::new("/usr/share/java/lcm.jar");
    match (which("java", path), jar.exists()) {
        (Some(_), true) => out.push(Finding::ok("lcm-spy", "java and lcm.jar for tools/lcm-spy")),
        (None, _) => out.push(Finding::warn(
            "lcm-spy",
            "no java on PATH: tools/lcm-spy will not start",
            "sudo apt install default-jre liblcm-java",
        )),
        (_, false) => out.push(Finding::warn(
            "lcm-spy",
            "no /usr/share/java/lcm.jar: tools/lcm-spy will not start",
            "sudo apt install liblcm-java",
        )),
    }
    out
}

/// Every check, in order.
pub fn diagnose(
    cfg: &DaemonConfig,
    can_iface: Option<&str>,
    bridge_config: Option<&Path>,
) -> Vec<Finding> {
    let mut out = Vec::new();
    let (url, _) = cfg.url_in_use();
    match parse_udpm(&url) {
        Err(e) => out.push(Finding::problem(
            "LCM URL",
            e,
            "fix lcm_url in the config (udpm://GROUP:PORT?ttl=0)",
        )),
        Ok(None) => out.push(Finding::ok(
            "LCM URL",
            format!("{url}: not udpm, its route and buffer are not checked"),
        )),
        Ok(Some(u)) => {
            let r = route(&u);
            let routed = r.verdict != Verdict::Problem;
            out.push(r);
            if routed {
                out.push(round_trip(&url));
            }
            out.push(socket_buffer(&u));
        }
    }
    out.extend(realtime(cfg));
    if let Some(iface) = can_iface {
        out.extend(can(iface, bridge_config));
    }
    out.extend(tools(&std::env::var("PATH").unwrap_or_default()));
    out
}

/// The bridge config to check a CAN interface against when none is given:
/// the installed one, else the repository's.
pub fn default_bridge_config() -> Option<PathBuf> {
    [
        "/etc/truetrack/can-bridge.toml",
        "cpp-bridge/config/oryx2.toml",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.exists())
}

/// Print the findings; the number of problems.
pub fn report(findings: &[Finding]) -> usize {
    for f in findings {
        let tag = match f.verdict {
            Verdict::Ok => "ok     ",
            Verdict::Warning => "warning",
            Verdict::Problem => "PROBLEM",
        };
        println!("  {tag}  {}: {}", f.what, f.detail);
        if let Some(fix) = &f.fix {
            println!("           fix: {fix}");
        }
    }
    let problems = findings
        .iter()
        .filter(|f| f.verdict == Verdict::Problem)
        .count();
    let warnings = findings
        .iter()
        .filter(|f| f.verdict == Verdict::Warning)
        .count();
    if problems == 0 {
        println!("truetrack doctor: the configured stack can run ({warnings} warnings)");
    } else {
        println!(
            "truetrack doctor: {problems} problems, {warnings} warnings: the configured stack cannot run as configured"
        );
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        let u = parse_udpm("udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304")
            .unwrap()
            .unwrap();
        assert_eq!(u.port, 7667);
        assert_eq!(u.ttl, 0);
        assert_eq!(u.recv_buf_size, Some(4_194_304));
        assert_eq!(parse_udpm("file:///tmp/x.lcmlog").unwrap(), None);
        assert!(parse_udpm("udpm://10.0.0.1:7667")
            .unwrap_err()
            .contains("not a multicast group"));
        assert!(parse_udpm("udpm://239.255.76.67:port")
            .unwrap_err()
            .contains("not a port"));
    }

    /// The fields iproute2 6.1 (bookworm) prints for a CAN interface.
    #[test]
    fn ip_link_json() {
        let can = r#"[{"ifindex":3,"ifname":"can0","flags":["NOARP","UP","LOWER_UP","ECHO"],"mtu":16,
            "operstate":"UP","link_type":"can","linkinfo":{"info_kind":"can","info_data":{
            "ctrlmode":[],"state":"ERROR-ACTIVE","berr_counter":{"tx":0,"rx":0},"restart_ms":100,
            "bittiming":{"bitrate":500000,"sample_point":"0.875","tq":125,"prop_seg":6,
            "phase_seg1":7,"phase_seg2":2,"sjw":1}}}}]"#;
        let l = parse_ip_link(can).unwrap();
        assert!(l.up);
        assert_eq!(l.kind, "can");
        assert_eq!(l.state.as_deref(), Some("ERROR-ACTIVE"));
        assert_eq!(l.bitrate, Some(500_000));
        assert_eq!(l.restart_ms, Some(100));
        let down = r#"[{"ifname":"vcan0","flags":["NOARP"],"linkinfo":{"info_kind":"vcan"}}]"#;
        let l = parse_ip_link(down).unwrap();
        assert!(!l.up);
        assert_eq!(l.kind, "vcan");
        assert_eq!(l.bitrate, None);
    }

    #[test]
    fn which_finds_the_first() {
        let dir = std::env::temp_dir().join(format!("tt-which-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("lcm-gen");
        std::fs::write(&f, "#!/bin/sh\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o755)).unwrap();
        let path = format!("{}:/usr/bin", dir.display());
        assert_eq!(which("lcm-gen", &path), Some(f.clone()));
        assert_eq!(which("no-such-tool-here", &path), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
