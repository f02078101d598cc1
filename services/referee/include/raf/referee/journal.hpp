// The referee's journal in SQLite (WAL, synchronous=FULL): every change that
// changed the state is appended, with its events, in one transaction, BEFORE
// the resulting state is published. A snapshot of the whole state is stored
// with every change that caused events and every `snapshot_every` changes,
// so recovery loads the last snapshot and replays the few changes after it.
//
// What is opened must be a journal: a 0-byte file or a file that is not this
// referee's SQLite journal is refused (it may be the wrong path; a fresh
// match would silently replace the real one) unless the operator asks for a
// new journal, and then the old file is kept beside it. A journal whose
// last pages are damaged (a disk or power fault) is cut back to its last
// good change: the good changes are copied into a new file, the damaged one
// is kept beside it, and the cut is reported (repair_note()).
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "raf/referee/engine.hpp"
#include "raf/sqlite.hpp"

namespace raf::referee {

struct RunRow {
  RunRecord run;
  bool best_of_trial = false;
};

struct TrialRow {
  std::int64_t trial_id = 0;
  std::string team;  // "" when the trial was started without one
  int round = 1;
  std::int64_t started_ns = 0;
  std::int64_t stopped_ns = 0;  // 0 while it runs (or if the referee died before the stop)
  std::vector<RunRow> runs;
};

// One manual change, for the audit: who (the key's name), why, and when.
struct AuditRow {
  std::uint64_t journal_seq = 0;
  std::int64_t t_ns = 0;
  std::string type;  // "manual_score", "run_reset"
  int points = 0;
  std::string by, reason;
  std::int64_t trial_id = 0;
  int run = 0;
};

class Journal {
 public:
  // `start_new`: an empty or foreign file is moved aside (to
  // FILE.replaced-STAMP) and a new journal is made in its place.
  static Result<std::unique_ptr<Journal>> open(const std::filesystem::path& file,
                                               int snapshot_every = 50, bool start_new = false);
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Appends the change, the state after it and its events; returns the
  // change's journal sequence number. Durable when it returns.
  Result<std::uint64_t> append(const Change& change, const State& after,
                               const std::vector<Event>& events);

  struct Recovered {
    State state;
    std::uint64_t last_seq = 0;
    int replayed = 0;  // changes applied on top of the snapshot
  };
  // The state after the last journalled change (a fresh State when empty).
  Result<Recovered> recover(const Context& context) const;

  Result<std::vector<TrialRow>> history() const;
  // The rules' timings the referee runs with (a flag may override
  // rules.json's: the demo plays faster), kept at each start when they
  // change, so that re-scoring the journal uses what was in force.
  Status record_timings(const Rules& rules);
  // The last timings recorded (nullopt for a journal older than them).
  Result<std::optional<std::pair<double, double>>> timings() const;  // delay, dwell (s)
  // Every manual change (score +-1, reset), in order.
  Result<std::vector<AuditRow>> audit() const;
  // Every journalled change, in order (for re-scoring the whole record).
  Result<std::vector<Change>> changes() const;
  std::uint64_t last_seq() const { return last_seq_; }
  // What open() did to a damaged or replaced file ("" when nothing).
  const std::string& repair_note() const { return repair_note_; }

 private:
  Journal(sqlite::Database db, int snapshot_every)
      : db_(std::move(db)), snapshot_every_(snapshot_every) {}
  Status exec(const std::string& sql) const;
  Status record_run(const RunRecord& run);
  Status record_trial(const State& after, const Change& change);

  sqlite::Database db_;
  int snapshot_every_ = 50;
  std::uint64_t last_seq_ = 0;
  int since_snapshot_ = 0;
  std::string repair_note_;
};

}  // namespace raf::referee
