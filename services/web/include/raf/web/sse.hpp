// Server-Sent Events: the wire framing (WHATWG HTML, "text/event-stream") and
// a fan-out hub that hands every published message to every open stream.
// No sockets here: the HTTP server owns the connections and drains a
// subscription per stream.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace raf::web {

struct SseMessage {
  std::string event;  // the EventSource listener name, e.g. "referee"
  std::uint64_t id = 0;
  std::string data;  // usually one line of JSON
};

// "event: x\nid: n\ndata: ...\n\n"; a multi-line payload becomes several
// data lines (the browser joins them with '\n').
std::string format_sse(const SseMessage& message);
// ": text\n\n": ignored by EventSource, keeps proxies and idle timers happy.
std::string format_sse_comment(std::string_view text);
// "retry: ms\n\n": the browser's reconnect delay.
std::string format_sse_retry(std::chrono::milliseconds delay);

// What one stream gets from a wait.
struct SseBatch {
  std::vector<SseMessage> messages;
  bool resync = false;  // the queue overflowed: messages were dropped, send a fresh snapshot
  bool closed = false;  // the hub is shutting down
};

class SseSubscription {
 public:
  explicit SseSubscription(std::size_t queue_limit) : queue_limit_(queue_limit) {}
  // Everything queued, waiting up to `timeout` for the first message.
  SseBatch wait(std::chrono::milliseconds timeout);

 private:
  friend class SseHub;
  void push(const SseMessage& message);
  void close();

  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<SseMessage> queue_;
  std::size_t queue_limit_;
  bool overflowed_ = false;
  bool closed_ = false;
};

class SseHub {
 public:
  // queue_limit: messages kept per slow stream before it is resynchronised.
  explicit SseHub(std::size_t max_streams, std::size_t queue_limit = 512)
      : max_streams_(max_streams), queue_limit_(queue_limit) {}

  // A new stream whose first message is `initial` (its id becomes the
  // current one); nullptr when max_streams are already open or the hub is closed.
  std::shared_ptr<SseSubscription> subscribe(SseMessage initial);
  void unsubscribe(const std::shared_ptr<SseSubscription>& subscription);

  // Numbers the message and queues it for every stream; returns its id.
  std::uint64_t publish(SseMessage message);
  // Wakes every stream with closed = true; later subscribes fail.
  void close();

  std::size_t streams() const;
  std::uint64_t last_id() const;

 private:
  mutable std::mutex mutex_;
  std::vector<std::shared_ptr<SseSubscription>> subscriptions_;
  std::size_t max_streams_;
  std::size_t queue_limit_;
  std::uint64_t next_id_ = 1;
  bool closed_ = false;
};

}  // namespace raf::web
