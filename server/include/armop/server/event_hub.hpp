#pragma once
// Fan-out of server events (state, samples, run, plan, path) to the live-stream clients. Publishers
// are the server's service threads (never the control loop's); a slow client never slows a
// publisher: its queue is bounded and the oldest events are dropped (counted) when it is full.
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace armop {

class EventHub {
 public:
  struct Event {
    std::uint64_t seq = 0;
    std::string name;  ///< SSE event name: hello, state, samples, run, plan, path
    std::string data;  ///< one line of JSON
  };
  class Subscription {
   public:
    virtual ~Subscription() = default;  ///< unsubscribes
    /// Waits up to `timeout` for the next event; false on timeout or when the hub closed.
    virtual bool next(Event& out, std::chrono::milliseconds timeout) = 0;
    virtual bool closed() const = 0;
    virtual std::uint64_t dropped() const = 0;
  };

  /// At most `max_subscribers` clients, each with a queue of `queue_capacity` events.
  explicit EventHub(std::size_t max_subscribers = 32, std::size_t queue_capacity = 1024);
  ~EventHub();
  EventHub(const EventHub&) = delete;
  EventHub& operator=(const EventHub&) = delete;

  /// nullptr when max_subscribers are connected. The subscription must not outlive the hub.
  std::unique_ptr<Subscription> subscribe();
  /// Thread-safe; never blocks on a subscriber.
  void publish(std::string_view name, std::string data);
  /// Wakes every subscription; later next() calls return false at once.
  void close();
  std::size_t subscribers() const;

 private:
  struct Queues;
  std::unique_ptr<Queues> impl_;
};

}  // namespace armop
