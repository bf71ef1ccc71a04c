// When the bridge's heartbeat is due. A heartbeat that could not be sent
// (the transmit queue full: ENOBUFS) stays due, so it is retried at once;
// its deadline never moves on as if it had been sent.
#pragma once

namespace tt {

class HeartbeatClock {
 public:
  /// `period_s`: the heartbeat period, s. The first one is due at once.
  explicit HeartbeatClock(double period_s) : period_(period_s) {}
  /// Whether a heartbeat is due at `t` (s, monotonic).
  bool due(double t) const { return t >= next_; }
  /// A heartbeat went out at `t`: the next keeps this one's phase, unless
  /// that is already past (the sender was held up), then a period from `t`.
  void sent(double t) { next_ = next_ + period_ > t ? next_ + period_ : t + period_; }
  double next() const { return next_; }

 private:
  double period_;
  double next_ = 0;
};

}  // namespace tt
