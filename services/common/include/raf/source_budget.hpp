// A request budget per source (a token bucket per peer address), so that one
// noisy or hostile peer cannot take the whole of a service's time from the
// others: each source may send `rate_per_s` requests a second on average and
// `burst` at once; past that its requests are dropped unanswered, which costs
// the service one read. Pure: no sockets, the caller passes the time.
//
// The table of sources is bounded (`max_sources`): a new source when it is
// full replaces the one heard from least recently, so a flood of spoofed
// addresses costs memory that stays bounded and cannot lock out a robot that
// keeps asking (it is heard from recently).
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <unordered_map>

namespace raf {

class SourceBudget {
 public:
  SourceBudget(double rate_per_s, double burst, std::size_t max_sources = 1024)
      : rate_per_ns_(rate_per_s / 1e9), burst_(burst), max_sources_(max_sources) {}

  // True when `source` may be answered at `now_ns` (monotonic); spends one
  // request of its budget.
  bool allow(const std::string& source, std::int64_t now_ns) {
    auto it = buckets_.find(source);
    if (it == buckets_.end()) {
      if (buckets_.size() >= max_sources_) evict_least_recent();
      it = buckets_.emplace(source, Bucket{burst_, now_ns}).first;
    }
    Bucket& b = it->second;
    const auto elapsed = static_cast<double>(std::max<std::int64_t>(0, now_ns - b.last_ns));
    b.tokens = std::min(burst_, b.tokens + elapsed * rate_per_ns_);
    b.last_ns = now_ns;
    if (b.tokens < 1.0) {
      ++refused_;
      return false;
    }
    b.tokens -= 1.0;
    return true;
  }

  std::uint64_t refused() const { return refused_; }
  std::size_t sources() const { return buckets_.size(); }

 private:
  struct Bucket {
    double tokens;
    std::int64_t last_ns;
  };

  void evict_least_recent() {
    auto oldest = std::min_element(
        buckets_.begin(), buckets_.end(),
        [](const auto& a, const auto& b) { return a.second.last_ns < b.second.last_ns; });
    if (oldest != buckets_.end()) buckets_.erase(oldest);
  }

  double rate_per_ns_;
  double burst_;
  std::size_t max_sources_;
  std::unordered_map<std::string, Bucket> buckets_;
  std::uint64_t refused_ = 0;
};

}  // namespace raf
