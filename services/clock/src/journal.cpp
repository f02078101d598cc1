#include "raf/clock/journal.hpp"

#include <sqlite3.h>

#include <fstream>

namespace raf::clock {

namespace {

Error sql_error(sqlite3* db, const std::string& what) {
  return make_error("clock journal: " + what + ": " + (db ? sqlite3_errmsg(db) : "no database"));
}

Status exec(sqlite3* db, const char* sql) {
  char* msg = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string m = msg ? msg : "unknown error";
    sqlite3_free(msg);
    return make_error(std::string("clock journal: ") + sql + ": " + m);
  }
  return Ok{};
}

// A prepared statement that finalises itself.
struct Statement {
  sqlite3_stmt* s = nullptr;
  ~Statement() { sqlite3_finalize(s); }
};

std::string column_text(sqlite3_stmt* s, int i) {
  const auto* t = sqlite3_column_text(s, i);
  return t ? reinterpret_cast<const char*>(t) : "";
}

}  // namespace

std::string current_boot_id() {
  std::ifstream in("/proc/sys/kernel/random/boot_id");
  std::string id;
  std::getline(in, id);
  return id;
}

Result<Journal> Journal::open(const std::filesystem::path& file) {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  sqlite3* db = nullptr;
  if (sqlite3_open(file.c_str(), &db) != SQLITE_OK) {
    Error e = sql_error(db, "open " + file.string());
    sqlite3_close(db);
    return e;
  }
  Journal j(db);
  sqlite3_busy_timeout(db, 2000);
  for (const char* sql : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL",
                          "CREATE TABLE IF NOT EXISTS clock_changes ("
                          " seq INTEGER PRIMARY KEY AUTOINCREMENT,"
                          " wall_ns INTEGER NOT NULL, mono_ns INTEGER NOT NULL,"
                          " boot_id TEXT NOT NULL, change TEXT NOT NULL,"
                          " state_before TEXT NOT NULL, state_after TEXT NOT NULL)"}) {
    if (auto st = exec(db, sql); !st)
      return make_error(st.error().message + " (" + file.string() + ")");
  }
  return j;
}

Journal::Journal(Journal&& o) noexcept : db_(o.db_) {
  o.db_ = nullptr;
}

Journal& Journal::operator=(Journal&& o) noexcept {
  if (this != &o) {
    sqlite3_close(db_);
    db_ = o.db_;
    o.db_ = nullptr;
  }
  return *this;
}

Journal::~Journal() {
  sqlite3_close(db_);
}

Status Journal::append(const std::string& change, const ClockState& before, const ClockState& after,
                       const TimeAnchor& at) {
  Statement st;
  const char* sql =
      "INSERT INTO clock_changes (wall_ns, mono_ns, boot_id, change, state_before, state_after)"
      " VALUES (?, ?, ?, ?, ?, ?)";
  if (sqlite3_prepare_v2(db_, sql, -1, &st.s, nullptr) != SQLITE_OK)
    return sql_error(db_, "prepare insert");
  const std::string b = state_to_json(before).dump();
  const std::string a = state_to_json(after).dump();
  sqlite3_bind_int64(st.s, 1, at.wall_ns);
  sqlite3_bind_int64(st.s, 2, at.mono_ns);
  sqlite3_bind_text(st.s, 3, at.boot_id.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(st.s, 4, change.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(st.s, 5, b.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(st.s, 6, a.c_str(), -1, SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_DONE) return sql_error(db_, "insert");
  return Ok{};
}

Result<std::optional<JournalEntry>> Journal::last() const {
  Statement st;
  const char* sql =
      "SELECT seq, wall_ns, mono_ns, boot_id, change, state_before, state_after"
      " FROM clock_changes ORDER BY seq DESC LIMIT 1";
  if (sqlite3_prepare_v2(db_, sql, -1, &st.s, nullptr) != SQLITE_OK)
    return sql_error(db_, "prepare select");
  const int rc = sqlite3_step(st.s);
  if (rc == SQLITE_DONE) return std::optional<JournalEntry>{};
  if (rc != SQLITE_ROW) return sql_error(db_, "select");
  JournalEntry e;
  e.seq = sqlite3_column_int64(st.s, 0);
  e.at = {sqlite3_column_int64(st.s, 1), sqlite3_column_int64(st.s, 2), column_text(st.s, 3)};
  e.change = column_text(st.s, 4);
  const Json before = Json::parse(column_text(st.s, 5), nullptr, false);
  const Json after = Json::parse(column_text(st.s, 6), nullptr, false);
  auto b = state_from_json(before);
  auto a = state_from_json(after);
  if (!b)
    return make_error("clock journal row " + std::to_string(e.seq) + ": " + b.error().message);
  if (!a)
    return make_error("clock journal row " + std::to_string(e.seq) + ": " + a.error().message);
  e.before = *b;
  e.after = *a;
  return std::optional<JournalEntry>{e};
}

Result<std::int64_t> Journal::count() const {
  Statement st;
  if (sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM clock_changes", -1, &st.s, nullptr) !=
      SQLITE_OK)
    return sql_error(db_, "prepare count");
  if (sqlite3_step(st.s) != SQLITE_ROW) return sql_error(db_, "count");
  return static_cast<std::int64_t>(sqlite3_column_int64(st.s, 0));
}

}  // namespace raf::clock
