// The clock's journal: one SQLite row per applied change (WAL mode, synchronous
// FULL), holding the change, the state before and after, and when it was
// written in both clocks. The last row is what a restart resumes from (see
// recovery.hpp for how its time is carried over).
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "raf/clock/clock.hpp"
#include "raf/clock/recovery.hpp"
#include "raf/sqlite.hpp"

namespace raf::clock {

struct JournalEntry {
  std::int64_t seq = 0;
  TimeAnchor at;
  std::string change;
  ClockState before;
  ClockState after;
};

class Journal {
 public:
  // Creates the file (and its folder) when missing.
  static Result<Journal> open(const std::filesystem::path& file);

  // Written and synced before the change is published; an error means the
  // change must not be published (the caller refuses it).
  Status append(const std::string& change, const ClockState& before, const ClockState& after,
                const TimeAnchor& at);
  Result<std::optional<JournalEntry>> last() const;
  Result<std::int64_t> count() const;

 private:
  explicit Journal(sqlite::Database db) : db_(std::move(db)) {}
  sqlite::Database db_;
};

// This boot's id (/proc/sys/kernel/random/boot_id), "" when unreadable.
std::string current_boot_id();

}  // namespace raf::clock
