//! Run a test inside its own network namespace, so that LCM's UDP
//! multicast never leaves the machine and parallel tests never hear each
//! other: `lo` up, with `224.0.0.0/4` routed to it, and nothing else.
//!
//! ```no_run
//! #[test]
//! fn talks_over_udpm() {
//!     if testnet::isolate("talks_over_udpm") {
//!         return; // the body ran in the child, inside the namespace
//!     }
//!     // ... the test proper, inside the namespace ...
//! }
//! ```
#![warn(missing_docs)]

use std::process::Command;

const MARK: &str = "TESTNET_INSIDE";

/// The LCM URL to use inside the namespace: TTL 0 (loopback only) and a
/// 4 MiB socket receive buffer (the host's `net.core.rmem_max` on Debian's
/// defaults here; a child namespace cannot raise it). With the kernel's
/// 208 KiB default, a full-speed `lcm-logplayer -s 0` overflows the socket
/// and drops datagrams before liblcm ever sees them.
pub const LCM_URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";

/// True when this process already runs inside the namespace.
pub fn inside() -> bool {
    std::env::var_os(MARK).is_some()
}

/// If not inside the namespace yet, run this test binary again, filtered to
/// `test` (its full path, e.g. `module::name` or just `name`), inside a new
/// network namespace made with `unshare -n`, wait for it and panic unless
/// it ran exactly one test and that test passed (a stale name runs none,
/// which must not pass); then return true, and the caller returns. Inside,
/// return false and the caller runs the test body. Needs root (or
/// CAP_SYS_ADMIN).
pub fn isolate(test: &str) -> bool {
    if inside() {
        return false;
    }
    let exe = std::env::current_exe().expect("test binary path");
    let script = "set -e; ip link set lo up; ip link set lo multicast on; \
                  ip route add 224.0.0.0/4 dev lo; exec \"$0\" \"$@\"";
    let out = Command::new("unshare")
        .args(["--net", "--", "sh", "-c", script])
        .arg(&exe)
        .args([test, "--exact", "--nocapture", "--test-threads", "1"])
        .env(MARK, "1")
        .stderr(std::process::Stdio::inherit())
        .output()
        .expect("run unshare (util-linux) as root to make a network namespace");
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    assert!(
        out.status.success(),
        "{test} failed inside its network namespace ({})",
        out.status
    );
    assert!(
        one_passed(&stdout),
        "{test}: the run inside the namespace did not report exactly one test passed \
         (is the name passed to isolate() the test's own?)"
    );
    true
}

/// Whether libtest's summary says exactly one test ran and passed.
fn one_passed(stdout: &str) -> bool {
    stdout
        .lines()
        .any(|l| l.starts_with("test result: ok. 1 passed; 0 failed;"))
}

/// Run a shell command line inside the current namespace (for starting
/// peers such as lcm-logger); returns the child.
pub fn spawn(cmd: &str) -> std::process::Child {
    Command::new("sh")
        .args(["-c", cmd])
        .spawn()
        .unwrap_or_else(|e| panic!("{cmd}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::one_passed;

    #[test]
    fn only_one_test_passed_counts() {
        let ok = "running 1 test\ntest x ... ok\n\ntest result: ok. 1 passed; 0 failed; 0 ignored; 0 measured; 9 filtered out; finished in 0.1s\n";
        assert!(one_passed(ok));
        let none = "running 0 tests\n\ntest result: ok. 0 passed; 0 failed; 0 ignored; 0 measured; 10 filtered out; finished in 0.0s\n";
        assert!(!one_passed(none));
        assert!(!one_passed(&ok.replace("1 passed", "2 passed")));
    }
}
