// EventHub: fan-out order, the subscriber bound, drop-oldest per queue, close() wakes waiters.
#include "armop/server/event_hub.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>
#include <vector>

namespace armop {
namespace {

using std::chrono::milliseconds;

TEST(EventHub, EverySubscriberGetsEveryEventInOrder) {
  EventHub hub(4, 16);
  auto a = hub.subscribe();
  auto b = hub.subscribe();
  ASSERT_TRUE(a && b);
  hub.publish("state", R"({"k":1})");
  hub.publish("run", R"({"k":2})");
  for (auto* s : {a.get(), b.get()}) {
    EventHub::Event e;
    ASSERT_TRUE(s->next(e, milliseconds(0)));
    EXPECT_EQ(e.name, "state");
    EXPECT_EQ(e.data, R"({"k":1})");
    const auto first = e.seq;
    ASSERT_TRUE(s->next(e, milliseconds(0)));
    EXPECT_EQ(e.name, "run");
    EXPECT_EQ(e.seq, first + 1);
    EXPECT_FALSE(s->next(e, milliseconds(0)));
    EXPECT_EQ(s->dropped(), 0u);
  }
}

TEST(EventHub, RefusesSubscribersBeyondTheBoundAndFreesASlotOnUnsubscribe) {
  EventHub hub(2, 4);
  auto a = hub.subscribe();
  auto b = hub.subscribe();
  ASSERT_TRUE(a && b);
  EXPECT_EQ(hub.subscribers(), 2u);
  EXPECT_EQ(hub.subscribe(), nullptr);
  a.reset();
  EXPECT_EQ(hub.subscribers(), 1u);
  EXPECT_NE(hub.subscribe(), nullptr);
}

TEST(EventHub, AFullQueueDropsItsOldestEventsAndCountsThem) {
  EventHub hub(2, 3);
  auto slow = hub.subscribe();
  for (int i = 0; i < 10; ++i) hub.publish("state", std::to_string(i));
  auto late = hub.subscribe();  // subscribed after: sees nothing of the past
  EXPECT_EQ(slow->dropped(), 7u);
  std::vector<std::string> got;
  EventHub::Event e;
  while (slow->next(e, milliseconds(0))) got.push_back(e.data);
  EXPECT_EQ(got, (std::vector<std::string>{"7", "8", "9"}));
  EXPECT_FALSE(late->next(e, milliseconds(0)));
}

TEST(EventHub, NextWakesForAnEventPublishedFromAnotherThread) {
  EventHub hub;
  auto s = hub.subscribe();
  std::thread publisher([&] { hub.publish("plan", "{}"); });
  EventHub::Event e;
  // Generous timeout: the assertion is that the event arrives, not how fast.
  EXPECT_TRUE(s->next(e, milliseconds(30000)));
  EXPECT_EQ(e.name, "plan");
  publisher.join();
}

TEST(EventHub, CloseWakesAWaiterAndRefusesLaterSubscribers) {
  EventHub hub;
  auto s = hub.subscribe();
  bool result = true;
  std::thread waiter([&] {
    EventHub::Event e;
    result = s->next(e, milliseconds(60000));
  });
  hub.close();
  waiter.join();
  EXPECT_FALSE(result);
  EXPECT_TRUE(s->closed());
  hub.publish("state", "{}");
  EventHub::Event e;
  EXPECT_FALSE(s->next(e, milliseconds(0)));
  EXPECT_EQ(hub.subscribe(), nullptr);
}

}  // namespace
}  // namespace armop
