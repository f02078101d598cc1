#include "raf/web/sse.hpp"

#include <algorithm>

namespace raf::web {

namespace {
// A field value must not contain a line break: split the payload into data lines.
void append_data_lines(std::string& out, std::string_view data) {
  std::size_t start = 0;
  while (true) {
    std::size_t end = data.find_first_of("\r\n", start);
    out += "data: ";
    out.append(data.substr(start, end == std::string_view::npos ? end : end - start));
    out += '\n';
    if (end == std::string_view::npos) break;
    start = end + 1;
    if (data[end] == '\r' && start < data.size() && data[start] == '\n') ++start;
  }
}

std::string single_line(std::string_view s) {
  std::string out(s);
  std::replace_if(
      out.begin(), out.end(), [](char c) { return c == '\r' || c == '\n'; }, ' ');
  return out;
}
}  // namespace

std::string format_sse(const SseMessage& message) {
  std::string out;
  out.reserve(message.data.size() + message.event.size() + 32);
  if (!message.event.empty()) out += "event: " + single_line(message.event) + "\n";
  out += "id: " + std::to_string(message.id) + "\n";
  append_data_lines(out, message.data);
  out += '\n';
  return out;
}

std::string format_sse_comment(std::string_view text) {
  return ": " + single_line(text) + "\n\n";
}

std::string format_sse_retry(std::chrono::milliseconds delay) {
  return "retry: " + std::to_string(delay.count()) + "\n\n";
}

SseBatch SseSubscription::wait(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  ready_.wait_for(lock, timeout, [&] { return closed_ || overflowed_ || !queue_.empty(); });
  SseBatch batch;
  batch.closed = closed_;
  batch.resync = overflowed_;
  overflowed_ = false;
  batch.messages.assign(std::make_move_iterator(queue_.begin()),
                        std::make_move_iterator(queue_.end()));
  queue_.clear();
  return batch;
}

void SseSubscription::push(const SseMessage& message) {
  {
    std::lock_guard lock(mutex_);
    if (queue_.size() >= queue_limit_) {
      // A stream this far behind is better served by a fresh snapshot than
      // by a growing backlog.
      queue_.clear();
      overflowed_ = true;
    } else {
      queue_.push_back(message);
    }
  }
  ready_.notify_one();
}

void SseSubscription::close() {
  {
    std::lock_guard lock(mutex_);
    closed_ = true;
  }
  ready_.notify_all();
}

std::shared_ptr<SseSubscription> SseHub::subscribe(SseMessage initial) {
  std::lock_guard lock(mutex_);
  if (closed_ || subscriptions_.size() >= max_streams_) return nullptr;
  auto sub = std::make_shared<SseSubscription>(queue_limit_);
  initial.id = next_id_ - 1;
  sub->push(initial);
  subscriptions_.push_back(sub);
  return sub;
}

void SseHub::unsubscribe(const std::shared_ptr<SseSubscription>& subscription) {
  std::lock_guard lock(mutex_);
  std::erase(subscriptions_, subscription);
}

std::uint64_t SseHub::publish(SseMessage message) {
  std::lock_guard lock(mutex_);
  message.id = next_id_++;
  for (auto& sub : subscriptions_) sub->push(message);
  return message.id;
}

void SseHub::close() {
  std::lock_guard lock(mutex_);
  closed_ = true;
  for (auto& sub : subscriptions_) sub->close();
}

std::size_t SseHub::streams() const {
  std::lock_guard lock(mutex_);
  return subscriptions_.size();
}

std::uint64_t SseHub::last_id() const {
  std::lock_guard lock(mutex_);
  return next_id_ - 1;
}

}  // namespace raf::web
