#include "lcm_node.hpp"

#include <poll.h>

#include <stdexcept>

namespace tt {

LcmNode::LcmNode(const std::string& url) : lcm_(std::make_unique<lcm::LCM>(url)) {
  if (!lcm_->good())
    throw std::runtime_error("LCM failed to start (URL \"" + url +
                             "\"): is there a multicast route (ip route add 224.0.0.0/4 dev lo)?");
}

void LcmNode::subscribe(const std::string& channel, int queue, Handler h) {
  sinks_.push_back(std::make_unique<Sink>(Sink{std::move(h)}));
  lcm::Subscription* s = lcm_->subscribe(channel, &Sink::on, sinks_.back().get());
  if (s == nullptr) throw std::runtime_error("LCM subscribe to " + channel + " failed");
  s->setQueueCapacity(queue);
}

void LcmNode::drain() {
  pollfd p{lcm_->getFileno(), POLLIN, 0};
  while (::poll(&p, 1, 0) > 0 && (p.revents & POLLIN)) {
    if (lcm_->handle() != 0) break;
  }
}

}  // namespace tt
