// EventHub: each subscription owns a bounded queue. A publisher holds the hub's lock only long
// enough to append one shared event to each queue, so a slow stream client costs it a queue
// append, never a wait: when a queue is full its oldest event is dropped and counted, and the
// client sees a gap in the `id:` sequence.
#include "armop/server/event_hub.hpp"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <vector>

namespace armop {

namespace {

// One event is fanned out to every queue; sharing it (immutable) avoids copying a samples batch
// once per client under the hub's lock. This is the reason for shared_ptr here.
using SharedEvent = std::shared_ptr<const EventHub::Event>;

}  // namespace

struct EventHub::Queues {
  class Queue;

  const std::size_t max_subscribers;
  const std::size_t queue_capacity;
  mutable std::mutex mutex;  // guards queues, seq, closed
  std::vector<Queue*> queues;
  std::uint64_t seq = 0;
  bool closed = false;

  Queues(std::size_t max_subs, std::size_t capacity)
      : max_subscribers(max_subs), queue_capacity(std::max<std::size_t>(capacity, 1)) {}
};

class EventHub::Queues::Queue final : public EventHub::Subscription {
 public:
  explicit Queue(Queues& hub) : hub_(hub) {}

  ~Queue() override {
    std::lock_guard lock(hub_.mutex);
    auto& qs = hub_.queues;
    qs.erase(std::remove(qs.begin(), qs.end(), this), qs.end());
  }

  bool next(Event& out, std::chrono::milliseconds timeout) override {
    std::unique_lock lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return closed_ || !events_.empty(); })) return false;
    if (closed_) return false;
    out = *events_.front();
    events_.pop_front();
    return true;
  }

  bool closed() const override {
    std::lock_guard lock(mutex_);
    return closed_;
  }

  std::uint64_t dropped() const override {
    std::lock_guard lock(mutex_);
    return dropped_;
  }

  // Called with the hub's lock held.
  void push(const SharedEvent& event, std::size_t capacity) {
    {
      std::lock_guard lock(mutex_);
      if (events_.size() >= capacity) {
        events_.pop_front();
        ++dropped_;
      }
      events_.push_back(event);
    }
    cv_.notify_one();
  }

  void close() {
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
      events_.clear();
    }
    cv_.notify_all();
  }

 private:
  Queues& hub_;
  mutable std::mutex mutex_;  // guards events_, dropped_, closed_
  std::condition_variable cv_;
  std::deque<SharedEvent> events_;
  std::uint64_t dropped_ = 0;
  bool closed_ = false;
};

EventHub::EventHub(std::size_t max_subscribers, std::size_t queue_capacity)
    : impl_(std::make_unique<Queues>(max_subscribers, queue_capacity)) {}

EventHub::~EventHub() { close(); }

std::unique_ptr<EventHub::Subscription> EventHub::subscribe() {
  std::lock_guard lock(impl_->mutex);
  // A closed hub is shutting down: refusing keeps a late client from waiting on nothing.
  if (impl_->closed || impl_->queues.size() >= impl_->max_subscribers) return nullptr;
  auto queue = std::make_unique<Queues::Queue>(*impl_);
  impl_->queues.push_back(queue.get());
  return queue;
}

void EventHub::publish(std::string_view name, std::string data) {
  std::lock_guard lock(impl_->mutex);
  if (impl_->closed) return;
  auto event =
      std::make_shared<const Event>(Event{++impl_->seq, std::string(name), std::move(data)});
  for (auto* q : impl_->queues) q->push(event, impl_->queue_capacity);
}

void EventHub::close() {
  std::lock_guard lock(impl_->mutex);
  impl_->closed = true;
  for (auto* q : impl_->queues) q->close();
}

std::size_t EventHub::subscribers() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->queues.size();
}

}  // namespace armop
