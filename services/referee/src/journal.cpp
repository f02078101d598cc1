#include "raf/referee/journal.hpp"

#include <sqlite3.h>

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
)SQL";

// A prepared statement that finalizes itself.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) stmt_ = nullptr;
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  bool ok() const { return stmt_ != nullptr; }
  std::string error() const { return sqlite3_errmsg(db_); }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void bind(int i, double v) { sqlite3_bind_double(stmt_, i, v); }
  void bind(int i, const std::string& v) {
    sqlite3_bind_text(stmt_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void bind_null(int i) { sqlite3_bind_null(stmt_, i); }
  int step() { return sqlite3_step(stmt_); }
  std::int64_t int64(int col) const { return sqlite3_column_int64(stmt_, col); }
  double real(int col) const { return sqlite3_column_double(stmt_, col); }
  bool is_null(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::string text(int col) const {
    const auto* p = sqlite3_column_text(stmt_, col);
    return p ? reinterpret_cast<const char*>(p) : "";
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

Error sql_error(sqlite3* db, const std::string& what) {
  return make_error("journal: " + what + ": " + sqlite3_errmsg(db));
}

}  // namespace

Result<std::unique_ptr<Journal>> Journal::open(const std::filesystem::path& file,
                                               int snapshot_every) {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  sqlite3* db = nullptr;
  if (sqlite3_open(file.c_str(), &db) != SQLITE_OK) {
    auto err = make_error("journal " + file.string() + ": " + sqlite3_errmsg(db));
    sqlite3_close(db);
    return err;
  }
  std::unique_ptr<Journal> journal(new Journal(db, std::max(1, snapshot_every)));
  sqlite3_busy_timeout(db, 2000);
  for (const char* sql : {"PRAGMA journal_mode=WAL;", "PRAGMA synchronous=FULL;", kSchemaSql}) {
    if (auto st = journal->exec(sql); !st) {
      return make_error(file.string() + ": " + st.error().message);
    }
  }
  Statement last(db, "SELECT COALESCE(MAX(seq), 0) FROM journal");
  if (!last.ok() || last.step() != SQLITE_ROW) return sql_error(db, "read last seq");
  journal->last_seq_ = static_cast<std::uint64_t>(last.int64(0));
  return journal;
}

Journal::~Journal() {
  sqlite3_close(db_);
}

Status Journal::exec(const std::string& sql) const {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string text = msg ? msg : "unknown error";
    sqlite3_free(msg);
    return make_error("journal: " + text);
  }
  return Ok{};
}

Status Journal::record_run(const RunRecord& r) {
  Statement st(db_,
               "INSERT OR REPLACE INTO runs (trial_id, round, run, score, delivered, time_s, "
               "started_ns, stopped_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
  if (!st.ok()) return sql_error(db_, "prepare run");
  st.bind(1, r.trial_id);
  st.bind(2, std::int64_t{r.round});
  st.bind(3, std::int64_t{r.run});
  st.bind(4, std::int64_t{r.score});
  st.bind(5, std::int64_t{r.delivered});
  st.bind(6, r.time_s);
  st.bind(7, r.started_ns);
  st.bind(8, r.stopped_ns);
  if (st.step() != SQLITE_DONE) return sql_error(db_, "insert run");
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
  if (!st.ok()) return sql_error(db_, "prepare trial");
  st.bind(1, after.trial_id);
  st.bind(2, stopped ? after.now_ns : after.trial_started_ns);
  if (!stopped) st.bind(3, std::int64_t{after.round});
  if (st.step() != SQLITE_DONE) return sql_error(db_, "record trial");
  return Ok{};
}

Result<std::uint64_t> Journal::append(const Change& change, const State& after,
                                      const std::vector<proto::RefereeEvent>& events) {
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
    if (!st.ok()) return rollback(sql_error(db_, "prepare append"));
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
    if (st.step() != SQLITE_DONE) return rollback(sql_error(db_, "append change"));
  }
  for (std::size_t i = 0; i < events.size(); ++i) {
    Statement st(db_, "INSERT INTO events (journal_seq, idx, type, body) VALUES (?, ?, ?, ?)");
    if (!st.ok()) return rollback(sql_error(db_, "prepare event"));
    st.bind(1, static_cast<std::int64_t>(seq));
    st.bind(2, static_cast<std::int64_t>(i));
    st.bind(3, events[i].type);
    st.bind(4, Json(events[i]).dump());
    if (st.step() != SQLITE_DONE) return rollback(sql_error(db_, "append event"));
  }
  if (auto st = record_trial(after, change); !st) return rollback(st.error());
  const bool run_record_changed = after.last_run && !after.run_active &&
                                  std::any_of(events.begin(), events.end(), [](const auto& e) {
                                    return e.type == "run_stopped" || e.type == "manual_score";
                                  });
  if (run_record_changed) {
    if (auto st = record_run(*after.last_run); !st) return rollback(st.error());
  }
  if (auto st = exec("COMMIT;"); !st) return rollback(st.error());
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
    if (!st.ok()) return sql_error(db_, "prepare snapshot");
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
  if (!st.ok()) return sql_error(db_, "prepare replay");
  st.bind(1, from_seq);
  out.last_seq = static_cast<std::uint64_t>(from_seq);
  while (st.step() == SQLITE_ROW) {
    const auto seq = st.int64(0);
    auto change = change_from_json(Json::parse(st.text(1), nullptr, false));
    if (!change)
      return make_error("journal change " + std::to_string(seq) + ": " + change.error().message);
    out.state = apply(out.state, *change, context).state;
    out.last_seq = static_cast<std::uint64_t>(seq);
    ++out.replayed;
  }
  out.state.journal_seq = out.last_seq;
  return out;
}

Result<std::vector<TrialRow>> Journal::history() const {
  std::vector<TrialRow> trials;
  {
    Statement st(db_,
                 "SELECT trial_id, round, started_ns, stopped_ns FROM trials ORDER BY trial_id");
    if (!st.ok()) return sql_error(db_, "prepare trials");
    while (st.step() == SQLITE_ROW) {
      trials.push_back({st.int64(0), static_cast<int>(st.int64(1)), st.int64(2), st.int64(3), {}});
    }
  }
  Statement st(db_,
               "SELECT trial_id, round, run, score, delivered, time_s, started_ns, stopped_ns "
               "FROM runs ORDER BY trial_id, started_ns, run");
  if (!st.ok()) return sql_error(db_, "prepare runs");
  while (st.step() == SQLITE_ROW) {
    RunRecord r{st.int64(0),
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
      trials.push_back({r.trial_id, r.round, r.started_ns, 0, {}});
      it = std::prev(trials.end());
    }
    it->runs.push_back({r, false});
  }
  for (auto& t : trials) {
    RunRow* best = nullptr;
    for (auto& row : t.runs) {
      if (!best || better_run(row.run, best->run)) best = &row;
    }
    if (best) best->best_of_trial = true;
  }
  return trials;
}

}  // namespace raf::referee
