//! The few Linux calls the daemon needs, each wrapped once: eventfd
//! wake-ups between the threads, absolute-deadline sleeps, the monotonic
//! clock, and the real-time settings.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// Microseconds since the epoch on CLOCK_REALTIME (liblcm's receive
/// times are on this clock).
pub fn realtime_us() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    ts.tv_sec * 1_000_000 + ts.tv_nsec / 1000
}

/// A receive time on CLOCK_REALTIME (µs, as liblcm stamps messages) on
/// CLOCK_MONOTONIC (ns): how long ago it was, by the realtime clock, taken
/// from now on the monotonic clock. Never later than now; a receive time
/// in the future (the realtime clock stepped back) counts as now.
pub fn arrival_ns(recv_utime: i64) -> i64 {
    let mono = monotonic_ns();
    let age_us = (realtime_us() - recv_utime).max(0);
    mono - age_us.saturating_mul(1000)
}

/// Nanoseconds on CLOCK_MONOTONIC.
pub fn monotonic_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// Sleep until `deadline_ns` on CLOCK_MONOTONIC (absolute, so periods do
/// not drift), retrying on signals.
pub fn sleep_until(deadline_ns: i64) {
    let ts = libc::timespec {
        tv_sec: deadline_ns / 1_000_000_000,
        tv_nsec: deadline_ns % 1_000_000_000,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be
        // NULL for TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// A counting wake-up between threads: `notify` never blocks or allocates;
/// `wait` blocks in the kernel (no userspace lock) until notified.
#[derive(Debug)]
pub struct Wake(OwnedFd);

impl Wake {
    /// A new eventfd.
    pub fn new() -> io::Result<Self> {
        // SAFETY: plain syscall; the fd is checked and then owned.
        let fd = unsafe { libc::eventfd(0, libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `fd` is a fresh descriptor that nothing else owns.
        Ok(Self(unsafe { OwnedFd::from_raw_fd(fd) }))
    }

    /// Wake the waiter (adds one to the counter).
    pub fn notify(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to our eventfd.
        unsafe { libc::write(self.0.as_raw_fd(), (&one as *const u64).cast(), 8) };
    }

    /// Block until notified; returns and clears the count.
    pub fn wait(&self) -> u64 {
        let mut n: u64 = 0;
        loop {
            // SAFETY: reads 8 bytes into a valid u64 from our eventfd.
            let rc = unsafe { libc::read(self.0.as_raw_fd(), (&mut n as *mut u64).cast(), 8) };
            if rc == 8 {
                return n;
            }
            if io::Error::last_os_error().kind() != io::ErrorKind::Interrupted {
                return 0;
            }
        }
    }

    /// Block until notified or `timeout_ms` passes (0: do not block);
    /// returns and clears the count (0 on a timeout).
    pub fn wait_timeout(&self, timeout_ms: i32) -> u64 {
        let [ready] = poll_readable([self.0.as_raw_fd()], timeout_ms);
        if ready {
            self.wait()
        } else {
            0
        }
    }

    /// Block until notified or `timeout_ns` passes, to the nanosecond
    /// (ppoll); returns and clears the count (0 on timeout).
    pub fn wait_timeout_ns(&self, timeout_ns: i64) -> u64 {
        let t = timeout_ns.max(0);
        let ts = libc::timespec {
            tv_sec: t / 1_000_000_000,
            tv_nsec: t % 1_000_000_000,
        };
        let mut p = libc::pollfd {
            fd: self.0.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd and a valid timespec; no signal mask.
        let rc = unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
        if rc > 0 && p.revents & libc::POLLIN != 0 {
            self.wait()
        } else {
            0
        }
    }

    /// The fd, for poll.
    pub fn fd(&self) -> RawFd {
        self.0.as_raw_fd()
    }
}

/// Wait until any of `fds` is readable, or `timeout_ms` passes. Returns the
/// readable flags.
pub fn poll_readable<const N: usize>(fds: [RawFd; N], timeout_ms: i32) -> [bool; N] {
    poll_readable_ns(fds, i64::from(timeout_ms) * 1_000_000)
}

/// [`poll_readable`] with a timeout to the nanosecond (`ppoll`; 0: do not
/// block, negative: no timeout).
pub fn poll_readable_ns<const N: usize>(fds: [RawFd; N], timeout_ns: i64) -> [bool; N] {
    let mut p = fds.map(|fd| libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    });
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    let timeout: *const libc::timespec = if timeout_ns < 0 {
        std::ptr::null()
    } else {
        &ts
    };
    // SAFETY: `p` is an array of N valid pollfd structures; `timeout` is
    // null or points to `ts`, a valid timespec that ppoll only reads; a
    // null signal mask leaves the thread's own unchanged.
    let rc = unsafe { libc::ppoll(p.as_mut_ptr(), N as libc::nfds_t, timeout, std::ptr::null()) };
    if rc <= 0 {
        return [false; N];
    }
    p.map(|x| x.revents & (libc::POLLIN | libc::POLLERR | libc::POLLHUP) != 0)
}

/// Block SIGINT, SIGTERM and SIGHUP on the calling thread, so that the process's
/// signals go to another thread (the I/O thread handles them) and never
/// interrupt this one.
pub fn block_stop_signals() {
    // SAFETY: a zeroed sigset_t is valid to initialise with sigemptyset;
    // pthread_sigmask reads the set and changes only this thread's mask.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::sigaddset(&mut set, libc::SIGHUP);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
    }
}

/// Pin the calling thread to `cpu` (the config's validation refuses one
/// beyond `CPU_SETSIZE`; here it is an error too).
pub fn pin_to(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPU {cpu} is beyond the kernel's CPU set"),
        ));
    }
    set_cpus(0, &one_cpu(cpu))
}

/// The calling thread's kernel id.
pub fn gettid() -> libc::pid_t {
    // SAFETY: gettid has no preconditions.
    unsafe { libc::syscall(libc::SYS_gettid) as libc::pid_t }
}

/// The CPUs the calling thread may run on.
pub fn allowed_cpus() -> io::Result<libc::cpu_set_t> {
    thread_cpus(0)
}

/// The CPUs thread `tid` (0: the calling thread) may run on.
pub fn thread_cpus(tid: libc::pid_t) -> io::Result<libc::cpu_set_t> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set, which
    // sched_getaffinity fills in (its size given).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0 {
            Ok(set)
        } else {
            Err(io::Error::last_os_error())
        }
    }
}

/// The CPUs of `set`, highest first.
pub fn cpus_of(set: &libc::cpu_set_t) -> impl Iterator<Item = usize> + '_ {
    // SAFETY: CPU_ISSET reads within the set for any CPU below CPU_SETSIZE.
    (0..libc::CPU_SETSIZE as usize)
        .rev()
        .filter(move |&c| unsafe { libc::CPU_ISSET(c, set) })
}

/// A set of one CPU (below `CPU_SETSIZE`).
pub fn one_cpu(cpu: usize) -> libc::cpu_set_t {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes
    // within it for a CPU below CPU_SETSIZE, which the callers pass.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        set
    }
}

/// Let thread `tid` (0: the calling thread) run on the CPUs of `set`
/// only. A system call, no allocation.
pub fn set_cpus(tid: libc::pid_t, set: &libc::cpu_set_t) -> io::Result<()> {
    // SAFETY: sched_setaffinity only reads the set, of the size given.
    let rc = unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Make the calling thread's timed waits end on time: a timer slack of
/// 1 ns (the least Linux allows; 0 would restore the inherited default).
/// A normal thread inherits its parent's slack, 50 µs by default and more
/// under some service managers, by which the kernel may delay each timed
/// wake-up to merge it with others. SCHED_FIFO threads have none already.
pub fn set_least_timer_slack() -> io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and touches no
    // memory of ours.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Apply the real-time settings to the calling thread, once, at start.
/// Returns one warning per setting that could not be applied.
pub fn apply_rt(priority: i32, cpu: Option<usize>, lock_memory: bool) -> Vec<String> {
    let mut warnings = Vec::new();
    if lock_memory {
        // SAFETY: plain syscall with constant flags.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(format!(
                "mlockall failed ({}): memory may be paged out; run as root or raise RLIMIT_MEMLOCK",
                io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = cpu {
        if let Err(e) = pin_to(cpu) {
            warnings.push(format!("cannot pin the RT thread to CPU {cpu} ({e})"));
        }
    }
    if priority > 0 {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is valid; 0 means the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            warnings.push(format!(
                "cannot set SCHED_FIFO priority {priority} ({}): running with normal scheduling; \
                 run as root or grant CAP_SYS_NICE / an rtprio limit",
                io::Error::last_os_error()
            ));
        }
    }
    warnings
}
