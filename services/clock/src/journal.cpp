#include "raf/clock/journal.hpp"

#include <sqlite3.h>

#include <fstream>

namespace raf::clock {

using sqlite::Statement;

std::string current_boot_id() {
  std::ifstream in("/proc/sys/kernel/random/boot_id");
  std::string id;
  std::getline(in, id);
  return id;
}

Result<Journal> Journal::open(const std::filesystem::path& file) {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  auto db = sqlite::Database::open(file, "clock journal");
  if (!db) return db.error();
  const char* schema =
      "CREATE TABLE IF NOT EXISTS clock_changes ("
      " seq INTEGER PRIMARY KEY AUTOINCREMENT,"
      " wall_ns INTEGER NOT NULL, mono_ns INTEGER NOT NULL,"
      " boot_id TEXT NOT NULL, change TEXT NOT NULL,"
      " state_before TEXT NOT NULL, state_after TEXT NOT NULL)";
  if (auto st = db->exec(schema); !st)
    return make_error(st.error().message + " (" + file.string() + ")");
  return Journal(std::move(*db));
}

Status Journal::append(const std::string& change, const ClockState& before, const ClockState& after,
                       const TimeAnchor& at) {
  Statement st(db_,
               "INSERT INTO clock_changes (wall_ns, mono_ns, boot_id, change, state_before, "
               "state_after) VALUES (?, ?, ?, ?, ?, ?)");
  if (!st.ok()) return db_.error("prepare insert");
  st.bind(1, at.wall_ns);
  st.bind(2, at.mono_ns);
  st.bind(3, at.boot_id);
  st.bind(4, change);
  st.bind(5, state_to_json(before).dump());
  st.bind(6, state_to_json(after).dump());
  if (st.step() != SQLITE_DONE) return db_.error("insert");
  return Ok{};
}

Result<std::optional<JournalEntry>> Journal::last() const {
  Statement st(db_,
               "SELECT seq, wall_ns, mono_ns, boot_id, change, state_before, state_after"
               " FROM clock_changes ORDER BY seq DESC LIMIT 1");
  if (!st.ok()) return db_.error("prepare select");
  const int rc = st.step();
  if (rc == SQLITE_DONE) return std::optional<JournalEntry>{};
  if (rc != SQLITE_ROW) return db_.error("select");
  JournalEntry e;
  e.seq = st.int64(0);
  e.at = {st.int64(1), st.int64(2), st.text(3)};
  e.change = st.text(4);
  auto b = state_from_json(Json::parse(st.text(5), nullptr, false));
  auto a = state_from_json(Json::parse(st.text(6), nullptr, false));
  if (!b)
    return make_error("clock journal row " + std::to_string(e.seq) + ": " + b.error().message);
  if (!a)
    return make_error("clock journal row " + std::to_string(e.seq) + ": " + a.error().message);
  e.before = *b;
  e.after = *a;
  return std::optional<JournalEntry>{e};
}

Result<std::int64_t> Journal::count() const {
  Statement st(db_, "SELECT COUNT(*) FROM clock_changes");
  if (!st.ok()) return db_.error("prepare count");
  if (st.step() != SQLITE_ROW) return db_.error("count");
  return st.int64(0);
}

}  // namespace raf::clock
