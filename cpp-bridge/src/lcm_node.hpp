// A move-only owner of the LCM handle. Failure happens at construction.
// Subscriptions are raw so that a message that does not decode (wrong
// fingerprint, truncated) is reported clearly instead of by liblcm's
// generic message.
#pragma once

#include <functional>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <vector>

namespace tt {

class LcmNode {
 public:
  /// `url` empty: LCM's default (or $LCM_DEFAULT_URL). Throws
  /// std::runtime_error when liblcm cannot start.
  explicit LcmNode(const std::string& url);
  LcmNode(LcmNode&&) noexcept = default;
  LcmNode& operator=(LcmNode&&) noexcept = default;
  LcmNode(const LcmNode&) = delete;
  LcmNode& operator=(const LcmNode&) = delete;

  using Handler = std::function<void(const void* data, uint32_t size, int64_t recv_utime)>;
  /// Subscribe to `channel` with a receive queue of `queue` messages.
  void subscribe(const std::string& channel, int queue, Handler h);
  int fd() const { return lcm_->getFileno(); }
  /// Handle every message that is waiting, without blocking.
  void drain();

  template <class Msg>
  void publish(const std::string& channel, const Msg& m) {
    lcm_->publish(channel, &m);
  }

 private:
  struct Sink {
    Handler h;
    void on(const lcm::ReceiveBuffer* rb, const std::string&) {
      h(rb->data, rb->data_size, rb->recv_utime);
    }
  };
  std::unique_ptr<lcm::LCM> lcm_;
  std::vector<std::unique_ptr<Sink>> sinks_;
};

}  // namespace tt
