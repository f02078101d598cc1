// The referee's journal in SQLite (WAL): every change that changed the state
// is appended, with its events, in one transaction, BEFORE the resulting
// state is published. A snapshot of the whole state is stored with every
// change that caused events and every `snapshot_every` changes, so recovery
// loads the last snapshot and replays the few changes after it.
//
// Durability, by what a change can cost (JournalSync::ScoreChanges): a change
// that caused events (a part seen, placed, processed, delivered, the score,
// a run or trial started or stopped) and every operator's or clock's change
// is on the disk (fsync) when append() returns. A camera frame or a tick
// that caused no event (parts moved, time passed) is written to the WAL
// (so it survives the referee's own crash, kill -9) without waiting for the
// disk; it reaches the disk with the next synced change or the background
// checkpoint (every checkpoint_every_s). A power cut can lose at most those
// last moves, never an event, and what is on the disk is always a prefix
// of what was appended (the WAL's checksums): a restarted referee resumes
// from the last change that reached the disk. WAL checkpoints run on their
// own connection and thread, never inside a commit on the publishing path.
// JournalSync::EveryChange syncs every change (the old way; for comparison).
//
// What is opened must be a journal: a 0-byte file or a file that is not this
// referee's SQLite journal is refused (it may be the wrong path; a fresh
// match would silently replace the real one) unless the operator asks for a
// new journal, and then the old file is kept beside it. A journal whose
// last pages are damaged (a disk or power fault) is cut back to its last
// good change: the good changes are copied into a new file, the damaged one
// is kept beside it, and the cut is reported (repair_note()).
#pragma once

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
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

enum class JournalSync {
  ScoreChanges,  // events and commands synced before publishing; moves written, synced soon after
  EveryChange,   // every change synced before publishing
};

struct JournalStats {
  std::uint64_t synced = 0;       // commits that waited for the disk
  std::uint64_t written = 0;      // commits written to the WAL only
  std::uint64_t checkpoints = 0;  // background checkpoints done
  double checkpoint_max_ms = 0;   // the longest (off the publishing path)
};

class Journal {
 public:
  // `start_new`: an empty or foreign file is moved aside (to
  // FILE.replaced-STAMP) and a new journal is made in its place.
  static Result<std::unique_ptr<Journal>> open(const std::filesystem::path& file,
                                               int snapshot_every = 50, bool start_new = false,
                                               JournalSync sync = JournalSync::ScoreChanges,
                                               double checkpoint_every_s = 1.0);
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  ~Journal();

  // Whether a change (with the events it caused) is on the disk before it
  // is published, under ScoreChanges: anything but a camera frame or a tick
  // that caused no event.
  static bool synced_before_publishing(const Change& change, const std::vector<Event>& events);
  // Whether this journal syncs it (EveryChange: always).
  bool syncs(const Change& change, const std::vector<Event>& events) const {
    return sync_ == JournalSync::EveryChange || synced_before_publishing(change, events);
  }

  // Appends the change, the state after it and its events; returns the
  // change's journal sequence number. Durable when it returns as the
  // header says: on the disk when it is synced, in the WAL otherwise.
  Result<std::uint64_t> append(const Change& change, const State& after,
                               const std::vector<Event>& events);
  JournalStats stats() const;
  Json stats_json() const;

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
  Status set_synchronous(bool sync);
  void checkpoint_loop(sqlite::Database db, double every_s);

  sqlite::Database db_;
  int snapshot_every_ = 50;
  std::uint64_t last_seq_ = 0;
  int since_snapshot_ = 0;
  std::string repair_note_;
  JournalSync sync_ = JournalSync::ScoreChanges;
  int synchronous_ = -1;  // the connection's setting now: 1 FULL, 0 NORMAL, -1 not known
  std::uint64_t synced_ = 0, written_ = 0;
  // The background checkpointer (its own connection).
  std::thread checkpointer_;
  std::mutex checkpoint_mu_;
  std::condition_variable checkpoint_cv_;
  bool stopping_ = false;
  std::atomic<std::uint64_t> checkpoints_{0};
  std::atomic<double> checkpoint_max_ms_{0};
};

}  // namespace raf::referee
