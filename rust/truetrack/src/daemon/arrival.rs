//! Receive stamps checked against the sender's own clock.
//!
//! Every age the supervisor judges (a stale sensor, a drive command timed
//! out) runs from a message's receive stamp. A stamp can be later than the
//! message's true arrival: when the whole daemon is stopped (SIGSTOP, a
//! paused VM, a stall in swap), liblcm 1.3.1 can stamp a message that
//! waited in the socket with the time it read it, so a command sent before
//! the stall looks as if it had just come.
//!
//! So the reader watches itself: held up longer than it can sleep waiting
//! for a message ([`HELD_UP_NS`]), what it reads in the next
//! [`HELD_WINDOW_NS`] may have waited (liblcm's own receive thread reads
//! the backlog from the socket as it resumes, so an empty queue on this
//! side does not yet mean an empty socket). Only those messages are
//! checked. The sender's
//! own stamp (`utime`) says how far each is from the one before it on its
//! channel, whatever the receive stamps say: one stamped more than a limit
//! later than the previous message's arrival plus that interval waited,
//! and takes the arrival its sender's clock gives it; the rest of a
//! backlog follows on from it.
//!
//! The check only ever makes an arrival earlier, so it can make an input
//! look older, never fresher: at worst the daemon falls back to base speeds
//! or stops sooner. Outside a hold-up the receive stamp stands, so a sender
//! whose clock runs slower than the daemon's (a lockstep simulator slower
//! than real time, a log played at a tenth of its speed) is never taken
//! for late, however far its clock falls behind. A sender time that does
//! not move on (a repeated or earlier `utime`: a stuck sensor, a restart, a
//! zero) says nothing, and the receive stamp stands.

/// The longest the daemon's I/O thread sleeps waiting for a message, ms.
pub const POLL_MS: i32 = 100;

/// Time without a chance to read (ns) after which the reader counts as
/// held up: its longest sleep and 50 ms for scheduling.
pub const HELD_UP_NS: i64 = POLL_MS as i64 * 1_000_000 + 50_000_000;

/// How long after a hold-up what the reader reads is checked, ns: time for
/// a backlog to be read, and far inside any timeout it could refresh.
pub const HELD_WINDOW_NS: i64 = 500_000_000;

/// A reader's hold-ups, from the times it finds itself running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldUps {
    /// When it last ran, ns.
    ran_ns: i64,
    /// Until when what it reads is checked, ns.
    until_ns: i64,
}

impl HoldUps {
    /// A reader running at `now_ns`, not held up.
    pub const fn new(now_ns: i64) -> Self {
        Self {
            ran_ns: now_ns,
            until_ns: i64::MIN,
        }
    }

    /// The reader runs at `now_ns` (before and after each wait, before
    /// each read): whether what it reads now is to be checked, i.e.
    /// whether it was held up (no run for over [`HELD_UP_NS`]) in the last
    /// [`HELD_WINDOW_NS`].
    pub fn ran(&mut self, now_ns: i64) -> bool {
        if now_ns.saturating_sub(self.ran_ns) > HELD_UP_NS {
            self.until_ns = now_ns.saturating_add(HELD_WINDOW_NS);
        }
        self.ran_ns = now_ns;
        now_ns < self.until_ns
    }
}

/// The last message's arrival on one channel, for the next one's check.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArrivalCheck {
    /// Arrival (ns, the daemon's clock) and sender time (µs, the sender's
    /// clock) of the last message.
    last: Option<(i64, i64)>,
}

impl ArrivalCheck {
    /// A check with no message yet.
    pub const fn new() -> Self {
        Self { last: None }
    }

    /// The arrival to use (ns) for a message received at `at_ns` whose
    /// sender stamped it `utime_us`: `at_ns`, or, when the reader was
    /// `held_up` and `at_ns` is more than `limit_ns` after the previous
    /// message's arrival plus the sender's interval between the two, that
    /// prediction. Never later than `at_ns`.
    pub fn arrival(&mut self, at_ns: i64, utime_us: i64, limit_ns: i64, held_up: bool) -> i64 {
        let arrival = match self.last {
            Some((prev_at, prev_utime)) if held_up && utime_us > prev_utime => {
                let expected = prev_at
                    .saturating_add(utime_us.saturating_sub(prev_utime).saturating_mul(1000));
                if at_ns.saturating_sub(expected) > limit_ns {
                    expected
                } else {
                    at_ns
                }
            }
            _ => at_ns,
        };
        self.last = Some((arrival, utime_us));
        arrival
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;
    const LIMIT: i64 = 200 * MS;
    /// Read after the reader was held up.
    const HELD: bool = true;

    /// A channel at 20 Hz, received 0.1 ms after each sample.
    fn steady(c: &mut ArrivalCheck, n: i64) -> (i64, i64) {
        let (mut at, mut u) = (0, 0);
        for k in 0..n {
            u = 1_000_000 + k * 50_000;
            at = 5_000 * MS + k * 50 * MS + MS / 10;
            assert_eq!(c.arrival(at, u, LIMIT, false), at);
        }
        (at, u)
    }

    #[test]
    fn a_message_read_late_takes_its_senders_interval() {
        let mut c = ArrivalCheck::new();
        let (at, u) = steady(&mut c, 10);
        // Sent 50 ms after the last, stamped 2 s after it (read after a
        // stall): its arrival is the last one's plus 50 ms.
        assert_eq!(
            c.arrival(at + 2_000 * MS, u + 50_000, LIMIT, HELD),
            at + 50 * MS
        );
        // The rest of the backlog, read in the same burst, follows on.
        assert_eq!(
            c.arrival(at + 2_000 * MS + 10_000, u + 100_000, LIMIT, HELD),
            at + 100 * MS
        );
        // A message sent after the stall, stamped on time, stands.
        let fresh = at + 2_050 * MS;
        assert_eq!(c.arrival(fresh, u + 2_050_000, LIMIT, HELD), fresh);
    }

    #[test]
    fn jitter_within_the_limit_and_early_stamps_stand() {
        let mut c = ArrivalCheck::new();
        let (at, u) = steady(&mut c, 5);
        let late = at + 50 * MS + LIMIT;
        assert_eq!(c.arrival(late, u + 50_000, LIMIT, HELD), late);
        // Early (a burst of samples published together) is never moved.
        assert_eq!(c.arrival(late + 1, u + 100_000, LIMIT, HELD), late + 1);
    }

    #[test]
    fn a_sender_time_that_does_not_move_on_says_nothing() {
        let mut c = ArrivalCheck::new();
        let (at, u) = steady(&mut c, 5);
        // Repeated (a stuck sensor), then an hour back (a restart): the
        // receive stamps stand, and the next interval runs from them.
        assert_eq!(c.arrival(at + 2_000 * MS, u, LIMIT, HELD), at + 2_000 * MS);
        let back = u - 3_600_000_000;
        assert_eq!(
            c.arrival(at + 2_050 * MS, back, LIMIT, HELD),
            at + 2_050 * MS
        );
        assert_eq!(
            c.arrival(at + 2_100 * MS, back + 50_000, LIMIT, HELD),
            at + 2_100 * MS
        );
        // An hour forward predicts an arrival an hour away: the stamp is
        // earlier, and stands.
        assert_eq!(
            c.arrival(at + 2_150 * MS, back + 3_600_100_000, LIMIT, HELD),
            at + 2_150 * MS
        );
    }

    #[test]
    fn a_slow_sender_clock_counts_over_one_interval_only() {
        // A sender whose clock runs at half the daemon's rate: each
        // message is 25 ms later than its interval predicts, far inside
        // the limit, and that never adds up.
        let mut c = ArrivalCheck::new();
        for k in 0..1_000 {
            let at = k * 50 * MS;
            assert_eq!(c.arrival(at, k * 25_000, LIMIT, HELD), at);
        }
    }

    #[test]
    fn outside_a_hold_up_the_stamp_stands_however_slow_the_sender() {
        // A lockstep simulator twelve times slower than real time: 50 ms
        // of its clock every 600 ms, far past the limit at every message.
        // The reader is never held up (it sleeps at most `POLL_MS`), so
        // every stamp stands.
        let mut c = ArrivalCheck::new();
        for k in 0..100 {
            let at = k * 600 * MS;
            assert_eq!(c.arrival(at, k * 50_000, LIMIT, false), at);
        }
        // Held up once, its next message is moved; once the reader has
        // caught up, the stamps stand again: the moved arrival is not
        // carried forward.
        let at = 100 * 600 * MS;
        assert_eq!(
            c.arrival(at, 100 * 50_000, LIMIT, HELD),
            99 * 600 * MS + 50 * MS
        );
        let next = at + 600 * MS;
        assert_eq!(c.arrival(next, 101 * 50_000, LIMIT, false), next);
        assert_eq!(
            c.arrival(next + 600 * MS, 102 * 50_000, LIMIT, false),
            next + 600 * MS
        );
    }

    #[test]
    fn a_hold_up_opens_a_window_of_checks() {
        let mut h = HoldUps::new(0);
        // Waking from a full poll, and reading, is no hold-up.
        assert!(!h.ran(100 * MS));
        assert!(!h.ran(100 * MS + 10));
        assert!(!h.ran(100 * MS + HELD_UP_NS));
        // Stopped for 2 s: the next half second is checked, then not
        // (running every 50 ms since).
        let t = 2_200 * MS;
        assert!(h.ran(t));
        let mut k = 1;
        while k * 50 * MS < HELD_WINDOW_NS {
            assert!(h.ran(t + k * 50 * MS), "{k}");
            k += 1;
        }
        assert!(!h.ran(t + k * 50 * MS));
        // Another hold-up opens a new window.
        let t = t + k * 50 * MS + HELD_UP_NS + 1;
        assert!(h.ran(t));
        assert!(h.ran(t + 50 * MS));
    }

    #[test]
    fn extreme_times_saturate_and_are_never_moved_later() {
        let mut c = ArrivalCheck::new();
        let times = [i64::MIN, -1, 0, 1, i64::MAX];
        for &at in &times {
            for &u in &times {
                assert!(c.arrival(at, u, LIMIT, HELD) <= at);
            }
        }
        let mut c = ArrivalCheck::new();
        assert_eq!(c.arrival(0, 0, LIMIT, HELD), 0);
        assert_eq!(c.arrival(i64::MAX, 1, LIMIT, HELD), 1_000);
    }
}
