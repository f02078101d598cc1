#include "raf/referee/journal.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <fstream>

namespace raf::referee {

namespace {

constexpr const char* kSchemaSql = R"SQL(
CREATE TABLE IF NOT EXISTS journal (
  seq INTEGER PRIMARY KEY,
  t_ns INTEGER NOT NULL,
  origin TEXT NOT NULL,
  kind TEXT NOT NULL,
  change TEXT NOT NULL,
  state TEXT
);
CREATE TABLE IF NOT EXISTS events (
  journal_seq INTEGER NOT NULL,
  idx INTEGER NOT NULL,
  type TEXT NOT NULL,
  body TEXT NOT NULL,
  PRIMARY KEY (journal_seq, idx)
);
CREATE TABLE IF NOT EXISTS trials (
  trial_id INTEGER PRIMARY KEY,
  round INTEGER NOT NULL,
  started_ns INTEGER NOT NULL,
  stopped_ns INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS runs (
  trial_id INTEGER NOT NULL,
  round INTEGER NOT NULL,
  run INTEGER NOT NULL,
  score INTEGER NOT NULL,
  delivered INTEGER NOT NULL,
  time_s REAL NOT NULL,
  started_ns INTEGER NOT NULL,
  stopped_ns INTEGER NOT NULL,
  PRIMARY KEY (trial_id, round, run)
);
CREATE TABLE IF NOT EXISTS timings (
  from_seq INTEGER PRIMARY KEY,
  machine_processing_delay_s REAL NOT NULL,
  placement_dwell_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS trial_teams (
  trial_id INTEGER PRIMARY KEY,
  team TEXT NOT NULL
);
)SQL";

using sqlite::Database;
using sqlite::Statement;

Error sql_error(sqlite3* db, const std::string& what) {
  return make_error("journal: " + what + ": " + sqlite3_errmsg(db));
}

}  // namespace

namespace {

namespace fs = std::filesystem;

std::string stamp_suffix() {
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  return std::to_string(std::chrono::duration_cast<std::chrono::seconds>(now).count());
}

// Moves the file and its WAL companions aside; the new name.
Result<fs::path> move_aside(const fs::path& file, const std::string& why) {
  const fs::path to = file.string() + "." + why + "-" + stamp_suffix();
  std::error_code ec;
  fs::rename(file, to, ec);
  if (ec) return make_error("journal " + file.string() + ": cannot move it aside: " + ec.message());
  for (const char* companion : {"-wal", "-shm"}) {
    const fs::path c = file.string() + companion;
    if (fs::exists(c, ec)) fs::rename(c, to.string() + companion, ec);
  }
  return to;
}

enum class FileKind { Missing, Empty, NotSqlite, Sqlite };

FileKind classify(const fs::path& file) {
  std::error_code ec;
  if (!fs::exists(file, ec)) return FileKind::Missing;
  if (fs::file_size(file, ec) == 0 && !ec) return FileKind::Empty;
  std::ifstream in(file, std::ios::binary);
  char header[16] = {};
  in.read(header, sizeof header);
  return in.gcount() == 16 && std::memcmp(header, "SQLite format 3", 16) == 0 ? FileKind::Sqlite
                                                                              : FileKind::NotSqlite;
}

// A file cut short (its header counts more pages than it has) is refused
// whole by SQLite as malformed; with writable_schema it reads the pages that
// are there, so the good changes can be found. Only ever read through it.
bool read_past_short_file(sqlite3* db) {
  return sqlite3_exec(db, "PRAGMA writable_schema=ON;", nullptr, nullptr, nullptr) == SQLITE_OK;
}

// Tables of an SQLite file; nullopt when even its schema cannot be read.
std::optional<std::vector<std::string>> tables(sqlite3* db) {
  Statement st(db, "SELECT name FROM sqlite_master WHERE type = 'table'");
  if (!st.ok()) return std::nullopt;
  std::vector<std::string> names;
  int rc;
  while ((rc = st.step()) == SQLITE_ROW) names.push_back(st.text(0));
  if (rc != SQLITE_DONE) return std::nullopt;
  return names;
}

// Why the file is damaged, or "" when its pages check and every change reads.
std::string damage(sqlite3* db) {
  {
    Statement check(db, "PRAGMA quick_check");
    if (!check.ok()) return std::string("quick_check: ") + sqlite3_errmsg(db);
    const int rc = check.step();
    if (rc != SQLITE_ROW) return std::string("quick_check: ") + sqlite3_errmsg(db);
    if (check.text(0) != "ok") return "quick_check: " + check.text(0);
  }
  Statement scan(db, "SELECT seq, change FROM journal ORDER BY seq");
  if (!scan.ok()) return std::string("journal table: ") + sqlite3_errmsg(db);
  std::int64_t expected = 0;
  int rc;
  while ((rc = scan.step()) == SQLITE_ROW) {
    if (scan.int64(0) != ++expected) return "change " + std::to_string(expected) + " is missing";
    if (Json::parse(scan.text(1), nullptr, false).is_discarded())
      return "change " + std::to_string(expected) + " does not read";
  }
  if (rc != SQLITE_DONE) return std::string("reading the changes: ") + sqlite3_errmsg(db);
  return "";
}

struct Salvaged {
  std::int64_t last_seq = 0;
  std::int64_t last_t_ns = 0;
};

// Copies every readable change up to the first damaged or missing one, with
// its events and the history rows before it, into `out` (a new journal).
Result<Salvaged> salvage(sqlite3* from, sqlite3* out) {
  Salvaged kept;
  auto exec = [&](const char* sql) { return sqlite3_exec(out, sql, nullptr, nullptr, nullptr); };
  if (exec(kSchemaSql) != SQLITE_OK || exec("BEGIN;") != SQLITE_OK)
    return sql_error(out, "new journal");
  {
    Statement scan(from, "SELECT seq, t_ns, origin, kind, change, state FROM journal ORDER BY seq");
    Statement put(out,
                  "INSERT INTO journal (seq, t_ns, origin, kind, change, state) "
                  "VALUES (?, ?, ?, ?, ?, ?)");
    if (!put.ok()) return sql_error(out, "prepare copy");
    while (scan.ok() && scan.step() == SQLITE_ROW) {
      if (scan.int64(0) != kept.last_seq + 1) break;
      if (Json::parse(scan.text(4), nullptr, false).is_discarded()) break;
      if (!scan.is_null(5) && Json::parse(scan.text(5), nullptr, false).is_discarded()) break;
      put.reset();
      put.bind(1, scan.int64(0));
      put.bind(2, scan.int64(1));
      put.bind(3, scan.text(2));
      put.bind(4, scan.text(3));
      put.bind(5, scan.text(4));
      if (scan.is_null(5)) {
        put.bind_null(6);
      } else {
        put.bind(6, scan.text(5));
      }
      if (put.step() != SQLITE_DONE) return sql_error(out, "copy change");
      kept.last_seq = scan.int64(0);
      kept.last_t_ns = scan.int64(1);
    }
  }
  // The derived tables: what reads and is not after the cut.
  const std::string limit = std::to_string(kept.last_seq), t = std::to_string(kept.last_t_ns);
  const std::vector<std::pair<std::string, std::string>> copies = {
      {"SELECT journal_seq, idx, type, body FROM events WHERE journal_seq <= " + limit,
       "INSERT INTO events VALUES (?, ?, ?, ?)"},
      {"SELECT trial_id, round, started_ns, CASE WHEN stopped_ns <= " + t +
           " THEN stopped_ns ELSE 0 END FROM trials WHERE started_ns <= " + t,
       "INSERT INTO trials VALUES (?, ?, ?, ?)"},
      {"SELECT * FROM runs WHERE stopped_ns <= " + t,
       "INSERT INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?)"},
      // Absent from journals older than teams: nothing to copy then.
      {"SELECT trial_id, team FROM trial_teams WHERE trial_id IN "
       "(SELECT trial_id FROM trials WHERE started_ns <= " +
           t + ")",
       "INSERT INTO trial_teams VALUES (?, ?)"},
  };
  for (const auto& [select, insert] : copies) {
    Statement scan(from, select.c_str());
    Statement put(out, insert.c_str());
    if (!put.ok()) return sql_error(out, "prepare copy");
    while (scan.ok() && scan.step() == SQLITE_ROW) {
      put.reset();
      for (int c = 0; c < scan.columns(); ++c) put.bind_value(c + 1, scan.value(c));
      if (put.step() != SQLITE_DONE) break;  // a damaged duplicate: history only
    }
  }
  if (exec("COMMIT;") != SQLITE_OK) return sql_error(out, "commit copy");
  return kept;
}

// Cuts a damaged journal back to its last good change; the note to report.
Result<std::string> repair(const fs::path& file, const std::string& why) {
  const fs::path fresh = file.string() + ".repair-" + stamp_suffix();
  Salvaged kept;
  {
    auto from = Database::open_read_only(file, "journal");
    if (!from) return from.error();
    if (!read_past_short_file(from->handle()))
      return make_error("journal " + file.string() + ": " + from->last_message());
    auto out = Database::open(fresh, "journal", sqlite::Durability::Default);
    if (!out) return out.error();
    auto copied = salvage(from->handle(), out->handle());
    if (!copied) return copied.error();
    kept = *copied;
  }
  auto aside = move_aside(file, "damaged");
  if (!aside) return aside.error();
  std::error_code ec;
  fs::rename(fresh, file, ec);
  if (ec)
    return make_error("journal " + file.string() +
                      ": cannot put the repaired copy in place: " + ec.message());
  return "journal " + file.string() + " was damaged (" + why + "): cut back to change " +
         std::to_string(kept.last_seq) + ", the last good one; the damaged file is kept as " +
         aside->string();
}

// Refuses, or (start_new) moves aside, a file that is not a journal.
Result<std::string> check_file(const fs::path& file, bool start_new) {
  const FileKind kind = classify(file);
  if (kind == FileKind::Missing) return std::string();
  std::string foreign;
  if (kind == FileKind::Empty) foreign = "is empty (0 bytes)";
  if (kind == FileKind::NotSqlite) foreign = "is not an SQLite file";
  std::string damaged;
  if (kind == FileKind::Sqlite) {
    // The file exists: open() does not create it, and sets no pragma that writes.
    auto probe_db = Database::open(file, "journal", sqlite::Durability::Default);
    sqlite3* probe = probe_db ? probe_db->handle() : nullptr;
    if (!probe_db) {
      foreign = "cannot be opened: " + probe_db.error().message;
    } else if (!read_past_short_file(probe)) {
      foreign = "cannot be read: " + probe_db->last_message();
    } else if (auto names = tables(probe); !names) {
      foreign = "has a schema that does not read (damaged at its first page)";
    } else if (std::find(names->begin(), names->end(), "journal") == names->end()) {
      foreign = names->empty() ? "is an SQLite file with no tables"
                               : "is an SQLite file but not a referee journal";
    } else {
      damaged = damage(probe);
    }
  }
  if (!foreign.empty()) {
    if (!start_new)
      return make_error("journal " + file.string() + " " + foreign +
                        ": refusing to start a new match over it (check the path, or give "
                        "--new-journal to keep it aside and start a new journal)");
    auto aside = move_aside(file, "replaced");
    if (!aside) return aside.error();
    return "journal " + file.string() + " " + foreign + ": kept as " + aside->string() +
           "; a new journal was started (--new-journal)";
  }
  if (!damaged.empty()) return repair(file, damaged);
  return std::string();
}

}  // namespace

Result<std::unique_ptr<Journal>> Journal::open(const std::filesystem::path& file,
                                               int snapshot_every, bool start_new, JournalSync sync,
                                               double checkpoint_every_s) {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  auto note = check_file(file, start_new);
  if (!note) return note.error();
  auto db = Database::open(file, "journal");
  if (!db) return db.error();
  std::unique_ptr<Journal> journal(new Journal(std::move(*db), std::max(1, snapshot_every)));
  journal->repair_note_ = *note;
  if (auto st = journal->db_.exec(kSchemaSql); !st)
    return make_error(file.string() + ": " + st.error().message);
  Statement last(journal->db_, "SELECT COALESCE(MAX(seq), 0) FROM journal");
  if (!last.ok() || last.step() != SQLITE_ROW) return journal->db_.error("read last seq");
  journal->last_seq_ = static_cast<std::uint64_t>(last.int64(0));
  journal->sync_ = sync;
  if (sync == JournalSync::ScoreChanges) {
    // Checkpoints move to their own connection and thread: one inside a
    // commit would hold a frame for two fsyncs and a few MB of writes.
    if (auto st = journal->db_.exec("PRAGMA wal_autocheckpoint=0;"); !st) return st.error();
    auto checkpoint_db = Database::open(file, "journal checkpoint");
    if (!checkpoint_db) return checkpoint_db.error();
    journal->checkpointer_ = std::thread(
        [j = journal.get(), db = std::move(*checkpoint_db), checkpoint_every_s]() mutable {
          j->checkpoint_loop(std::move(db), checkpoint_every_s);
        });
  }
  return journal;
}

Journal::~Journal() {
  {
    std::lock_guard lock(checkpoint_mu_);
    stopping_ = true;
  }
  checkpoint_cv_.notify_all();
  if (checkpointer_.joinable()) checkpointer_.join();
}

// Every every_s: the WAL synced and copied into the database (PASSIVE: never
// waits for, nor blocks, the referee's commits). Its connection is FULL, so
// a checkpoint syncs the WAL first: the moves written since the last synced
// change reach the disk here at the latest.
void Journal::checkpoint_loop(Database db, double every_s) {
  const auto period = std::chrono::duration<double>(std::max(0.05, every_s));
  std::unique_lock lock(checkpoint_mu_);
  while (!checkpoint_cv_.wait_for(lock, period, [this] { return stopping_; })) {
    lock.unlock();
    const auto t0 = std::chrono::steady_clock::now();
    const bool done = sqlite3_wal_checkpoint_v2(db.handle(), nullptr, SQLITE_CHECKPOINT_PASSIVE,
                                                nullptr, nullptr) == SQLITE_OK;
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (done) ++checkpoints_;
    if (ms > checkpoint_max_ms_.load()) checkpoint_max_ms_ = ms;
    lock.lock();
  }
  lock.unlock();
  // The last one at the end: the moves on the disk before the referee stops.
  sqlite3_wal_checkpoint_v2(db.handle(), nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
}

bool Journal::synced_before_publishing(const Change& change, const std::vector<Event>& events) {
  const bool a_move = std::holds_alternative<DetectionsFrame>(change.body) ||
                      std::holds_alternative<Tick>(change.body);
  return !a_move || !events.empty();
}

// synchronous=FULL syncs the WAL at each commit; NORMAL only at checkpoints
// (WAL mode stays consistent either way). Set only when it changes.
Status Journal::set_synchronous(bool sync) {
  const int want = sync ? 1 : 0;
  if (synchronous_ == want) return Ok{};
  if (auto st = exec(sync ? "PRAGMA synchronous=FULL;" : "PRAGMA synchronous=NORMAL;"); !st)
    return st;
  synchronous_ = want;
  return Ok{};
}

JournalStats Journal::stats() const {
  return {synced_, written_, checkpoints_.load(), checkpoint_max_ms_.load()};
}

Json Journal::stats_json() const {
  const auto s = stats();
  return {{"sync", sync_ == JournalSync::EveryChange ? "every_change" : "score_changes"},
          {"synced_commits", s.synced},
          {"written_commits", s.written},
          {"checkpoints", s.checkpoints},
          {"checkpoint_max_ms", s.checkpoint_max_ms}};
}

Status Journal::exec(const std::string& sql) const {
  return db_.exec(sql);
}

Status Journal::record_run(const RunRecord& r) {
  Statement st(db_,
               "INSERT OR REPLACE INTO runs (trial_id, round, run, score, delivered, time_s, "
               "started_ns, stopped_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
  if (!st.ok()) return db_.error("prepare run");
  st.bind(1, r.trial_id);
  st.bind(2, std::int64_t{r.round});
  st.bind(3, std::int64_t{r.run});
  st.bind(4, std::int64_t{r.score});
  st.bind(5, std::int64_t{r.delivered});
  st.bind(6, r.time_s);
  st.bind(7, r.started_ns);
  st.bind(8, r.stopped_ns);
  if (st.step() != SQLITE_DONE) return db_.error("insert run");
  return Ok{};
}

Status Journal::record_trial(const State& after, const Change& change) {
  const bool started = std::holds_alternative<TrialStarted>(change.body) ||
                       std::holds_alternative<RunStarted>(change.body);
  const bool stopped = std::holds_alternative<TrialStopped>(change.body);
  if (!started && !stopped) return Ok{};
  Statement st(db_, stopped ? "UPDATE trials SET stopped_ns = ?2 WHERE trial_id = ?1"
                            : "INSERT OR IGNORE INTO trials (trial_id, round, started_ns) "
                              "VALUES (?1, ?3, ?2)");
  if (!st.ok()) return db_.error("prepare trial");
  st.bind(1, after.trial_id);
  st.bind(2, stopped ? after.now_ns : after.trial_started_ns);
  if (!stopped) st.bind(3, std::int64_t{after.round});
  if (st.step() != SQLITE_DONE) return db_.error("record trial");
  if (stopped) return Ok{};
  Statement team(db_, "INSERT OR IGNORE INTO trial_teams (trial_id, team) VALUES (?, ?)");
  if (!team.ok()) return db_.error("prepare trial team");
  team.bind(1, after.trial_id);
  team.bind(2, after.team);
  if (team.step() != SQLITE_DONE) return db_.error("record trial team");
  return Ok{};
}

Result<std::uint64_t> Journal::append(const Change& change, const State& after,
                                      const std::vector<Event>& events) {
  const bool sync = sync_ == JournalSync::EveryChange || synced_before_publishing(change, events);
  if (auto st = set_synchronous(sync); !st) return st.error();
  if (auto st = exec("BEGIN IMMEDIATE;"); !st) return st.error();
  auto rollback = [&](Error e) -> Result<std::uint64_t> {
    (void)exec("ROLLBACK;");
    return e;
  };
  const std::uint64_t seq = last_seq_ + 1;
  const bool snapshot = !events.empty() || since_snapshot_ + 1 >= snapshot_every_;
  {
    Statement st(db_,
                 "INSERT INTO journal (seq, t_ns, origin, kind, change, state) "
                 "VALUES (?, ?, ?, ?, ?, ?)");
    if (!st.ok()) return rollback(db_.error("prepare append"));
    st.bind(1, static_cast<std::int64_t>(seq));
    st.bind(2, change_time_ns(change));
    st.bind(3, change.origin);
    st.bind(4, change_kind(change));
    st.bind(5, change_to_json(change).dump());
    if (snapshot) {
      State stamped = after;
      stamped.journal_seq = seq;
      st.bind(6, state_to_json(stamped).dump());
    } else {
      st.bind_null(6);
    }
    if (st.step() != SQLITE_DONE) return rollback(db_.error("append change"));
  }
  for (std::size_t i = 0; i < events.size(); ++i) {
    Statement st(db_, "INSERT INTO events (journal_seq, idx, type, body) VALUES (?, ?, ?, ?)");
    if (!st.ok()) return rollback(db_.error("prepare event"));
    st.bind(1, static_cast<std::int64_t>(seq));
    st.bind(2, static_cast<std::int64_t>(i));
    st.bind(3, std::string(to_string(events[i].type())));
    st.bind(4, Json(to_proto(events[i])).dump());
    if (st.step() != SQLITE_DONE) return rollback(db_.error("append event"));
  }
  if (auto st = record_trial(after, change); !st) return rollback(st.error());
  const bool run_record_changed = after.last_run && !after.run_active &&
                                  std::any_of(events.begin(), events.end(),
                                              [](const Event& e) { return settles_run(e.type()); });
  if (run_record_changed) {
    if (auto st = record_run(*after.last_run); !st) return rollback(st.error());
  }
  if (auto st = exec("COMMIT;"); !st) return rollback(st.error());
  ++(sync ? synced_ : written_);
  last_seq_ = seq;
  since_snapshot_ = snapshot ? 0 : since_snapshot_ + 1;
  return seq;
}

Result<Journal::Recovered> Journal::recover(const Context& context) const {
  Recovered out;
  std::int64_t from_seq = 0;
  {
    Statement st(
        db_, "SELECT seq, state FROM journal WHERE state IS NOT NULL ORDER BY seq DESC LIMIT 1");
    if (!st.ok()) return db_.error("prepare snapshot");
    if (st.step() == SQLITE_ROW) {
      from_seq = st.int64(0);
      auto doc = Json::parse(st.text(1), nullptr, false);
      auto state = state_from_json(doc);
      if (!state)
        return make_error("journal snapshot " + std::to_string(from_seq) + ": " +
                          state.error().message);
      out.state = std::move(*state);
    }
  }
  Statement st(db_, "SELECT seq, change FROM journal WHERE seq > ? ORDER BY seq");
  if (!st.ok()) return db_.error("prepare replay");
  st.bind(1, from_seq);
  out.last_seq = static_cast<std::uint64_t>(from_seq);
  int rc;
  while ((rc = st.step()) == SQLITE_ROW) {
    const auto seq = st.int64(0);
    auto change = change_from_json(Json::parse(st.text(1), nullptr, false));
    if (!change)
      return make_error("journal change " + std::to_string(seq) + ": " + change.error().message);
    out.state = apply(out.state, *change, context).state;
    out.last_seq = static_cast<std::uint64_t>(seq);
    ++out.replayed;
  }
  // A replay that stopped early must not pass for the whole journal.
  if (rc != SQLITE_DONE) return db_.error("replay after change " + std::to_string(out.last_seq));
  out.state.journal_seq = out.last_seq;
  return out;
}

Status Journal::record_timings(const Rules& rules) {
  auto last = timings();
  if (!last) return last.error();
  if (*last && (*last)->first == rules.machine_processing_delay_s &&
      (*last)->second == rules.placement_dwell_s)
    return Ok{};
  Statement st(db_,
               "INSERT OR REPLACE INTO timings (from_seq, machine_processing_delay_s, "
               "placement_dwell_s) VALUES (?, ?, ?)");
  if (!st.ok()) return db_.error("prepare timings");
  st.bind(1, static_cast<std::int64_t>(last_seq_ + 1));
  st.bind(2, rules.machine_processing_delay_s);
  st.bind(3, rules.placement_dwell_s);
  if (st.step() != SQLITE_DONE) return db_.error("record timings");
  return Ok{};
}

Result<std::optional<std::pair<double, double>>> Journal::timings() const {
  Statement st(db_,
               "SELECT machine_processing_delay_s, placement_dwell_s FROM timings "
               "ORDER BY from_seq DESC LIMIT 1");
  if (!st.ok()) return db_.error("prepare timings");
  std::optional<std::pair<double, double>> out;
  if (st.step() == SQLITE_ROW) out = std::make_pair(st.real(0), st.real(1));
  return out;
}

Result<std::vector<AuditRow>> Journal::audit() const {
  Statement st(db_,
               "SELECT e.journal_seq, j.t_ns, e.type, e.body, j.state FROM events e "
               "JOIN journal j ON j.seq = e.journal_seq "
               "WHERE e.type IN ('manual_score', 'run_reset') ORDER BY e.journal_seq, e.idx");
  if (!st.ok()) return db_.error("prepare audit");
  std::vector<AuditRow> out;
  while (st.step() == SQLITE_ROW) {
    AuditRow a;
    a.journal_seq = static_cast<std::uint64_t>(st.int64(0));
    a.t_ns = st.int64(1);
    a.type = st.text(2);
    const Json body = Json::parse(st.text(3), nullptr, false);
    if (body.is_object()) {
      a.points = body.value("points", 0);
      if (body.contains("reason") && body["reason"].is_string()) a.reason = body["reason"];
      const Json detail = body.value("detail", Json::object());
      if (detail.is_object()) a.by = detail.value("by", "");
    }
    // Every change with events has its state beside it: the trial and run.
    if (!st.is_null(4)) {
      const Json state = Json::parse(st.text(4), nullptr, false);
      if (state.is_object()) {
        a.trial_id = state.value("trial_id", std::int64_t{0});
        a.run = state.value("run", 0);
      }
    }
    out.push_back(std::move(a));
  }
  return out;
}

Result<std::vector<Change>> Journal::changes() const {
  Statement st(db_, "SELECT seq, change FROM journal ORDER BY seq");
  if (!st.ok()) return db_.error("prepare changes");
  std::vector<Change> out;
  int rc;
  while ((rc = st.step()) == SQLITE_ROW) {
    auto change = change_from_json(Json::parse(st.text(1), nullptr, false));
    if (!change)
      return make_error("journal change " + std::to_string(st.int64(0)) + ": " +
                        change.error().message);
    out.push_back(std::move(*change));
  }
  if (rc != SQLITE_DONE) return db_.error("read changes");
  return out;
}

Result<std::vector<TrialRow>> Journal::history() const {
  std::vector<TrialRow> trials;
  {
    Statement st(db_,
                 "SELECT t.trial_id, t.round, t.started_ns, t.stopped_ns, COALESCE(k.team, '') "
                 "FROM trials t LEFT JOIN trial_teams k ON k.trial_id = t.trial_id "
                 "ORDER BY t.trial_id");
    if (!st.ok()) return db_.error("prepare trials");
    while (st.step() == SQLITE_ROW) {
      trials.push_back(
          {st.int64(0), st.text(4), static_cast<int>(st.int64(1)), st.int64(2), st.int64(3), {}});
    }
  }
  Statement st(db_,
               "SELECT trial_id, round, run, score, delivered, time_s, started_ns, stopped_ns "
               "FROM runs ORDER BY trial_id, started_ns, run");
  if (!st.ok()) return db_.error("prepare runs");
  while (st.step() == SQLITE_ROW) {
    RunRecord r{st.int64(0),
                "",
                static_cast<int>(st.int64(1)),
                static_cast<int>(st.int64(2)),
                static_cast<int>(st.int64(3)),
                static_cast<int>(st.int64(4)),
                st.real(5),
                st.int64(6),
                st.int64(7)};
    auto it = std::find_if(trials.begin(), trials.end(),
                           [&](const TrialRow& t) { return t.trial_id == r.trial_id; });
    if (it == trials.end()) {
      trials.push_back({r.trial_id, "", r.round, r.started_ns, 0, {}});
      it = std::prev(trials.end());
    }
    r.team = it->team;
    it->runs.push_back({r, false});
  }
  return trials;  // summarize() marks each trial's best, with the rules' tie-break
}

}  // namespace raf::referee
