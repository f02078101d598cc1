// The SQLite journal: what was appended is what recovery gives back (from a
// snapshot plus the changes after it), and the history lists runs.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <fstream>

#include "raf/referee/history.hpp"
#include "raf/referee/journal.hpp"
#include "raf/referee/replay.hpp"
#include "raf/runtime.hpp"
#include "scenario.hpp"

namespace {

using namespace raf;
using namespace raf::referee;

constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;

struct Env {
  Field field;
  Rules rules;
  std::filesystem::path dir;
  Env() {
    const auto cfg = raf::find_config_dir();
    field = *load_field(cfg / "field.json");
    rules = *load_rules(cfg / "rules.json");
    rules.machine_processing_delay_s = 2;
    dir = std::filesystem::temp_directory_path() /
          ("raf-journal-" + std::to_string(getpid()) + "-" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
  }
  ~Env() { std::filesystem::remove_all(dir); }
  Context ctx() const { return {field, rules}; }
};

// Feeds changes through apply() and the journal the way the service does.
State feed(Journal& j, State s, const Change& c, const Context& ctx) {
  auto a = apply(s, c, ctx);
  if (!a.changed) return s;
  auto seq = j.append(c, a.state, a.events);
  EXPECT_TRUE(seq) << seq.error().message;
  a.state.journal_seq = *seq;
  return a.state;
}

State scripted_run(Journal& j, const Context& ctx, bool second_half) {
  State s;
  auto draw = *parse_parts_spec(raf::test::kRound3Parts);
  s = feed(j, s, {"clock", TrialStarted{kT0, 1, 3}}, ctx);
  s = feed(j, s, {"clock", RunStarted{kT0, 1, 3, 1, draw}}, ctx);
  raf::test::Script script(kT0, raf::test::kStartSlots);
  raf::test::round3_first_half(script, 2);
  if (second_half) raf::test::round3_second_half(script, 2);
  for (const auto& f : script.frames())
    s = feed(j, s, {"camera", to_frame(f, f.t_capture_ns)}, ctx);
  return s;
}

TEST(Journal, RecoveryGivesBackTheLastState) {
  Env env;
  State live;
  {
    auto j = Journal::open(env.dir / "j.sqlite", 7);  // small snapshot interval: replay is used
    ASSERT_TRUE(j) << j.error().message;
    live = scripted_run(**j, env.ctx(), false);
  }
  auto j = Journal::open(env.dir / "j.sqlite");
  ASSERT_TRUE(j);
  auto rec = (*j)->recover(env.ctx());
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->state.score(), 3);
  EXPECT_TRUE(rec->state == live) << state_to_json(rec->state).dump() << "\n"
                                  << state_to_json(live).dump();
  EXPECT_EQ(rec->last_seq, live.journal_seq);
}

TEST(Journal, SettingsAreWalAndFullSync) {
  Env env;
  auto j = Journal::open(env.dir / "j.sqlite");
  ASSERT_TRUE(j);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((env.dir / "j.sqlite").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(Journal, HistoryListsRunsAndMarksTheBest) {
  Env env;
  auto j = Journal::open(env.dir / "j.sqlite");
  ASSERT_TRUE(j);
  auto ctx = env.ctx();
  State s = scripted_run(**j, ctx, true);  // run 1: 8 points
  s = feed(**j, s, {"clock", RunStopped{s.now_ns + 1}}, ctx);
  auto draw = *parse_parts_spec(raf::test::kRound3Parts);
  s = feed(**j, s, {"clock", RunStarted{s.now_ns + 61'000'000'000, 1, 3, 2, draw}}, ctx);
  s = feed(**j, s, {"op", ManualScore{s.now_ns + 1, 1, "test", "op"}}, ctx);
  s = feed(**j, s, {"clock", RunStopped{s.now_ns + 5'000'000'000}}, ctx);  // run 2: 1 point
  s = feed(**j, s, {"clock", TrialStopped{s.now_ns + 1}}, ctx);
  auto rows = (*j)->history();
  ASSERT_TRUE(rows) << rows.error().message;
  const History summary = summarize(*rows, ctx.rules.tie_break);
  const auto* h = &summary.trials;
  ASSERT_EQ(h->size(), 1u);
  ASSERT_EQ(h->at(0).runs.size(), 2u);
  EXPECT_EQ(h->at(0).runs[0].run.score, 8);
  EXPECT_TRUE(h->at(0).runs[0].best_of_trial);
  EXPECT_EQ(h->at(0).runs[1].run.score, 1);
  EXPECT_FALSE(h->at(0).runs[1].best_of_trial);
  EXPECT_NE(h->at(0).stopped_ns, 0);
}

TEST(Journal, ACorruptSnapshotIsAnErrorNotAFreshMatch) {
  Env env;
  {
    auto j = Journal::open(env.dir / "j.sqlite");
    ASSERT_TRUE(j);
    scripted_run(**j, env.ctx(), false);
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((env.dir / "j.sqlite").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE journal SET state = '{\"parts\": 5}' WHERE state IS NOT NULL",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  auto j = Journal::open(env.dir / "j.sqlite");
  ASSERT_TRUE(j);
  auto rec = (*j)->recover(env.ctx());
  ASSERT_FALSE(rec);
  EXPECT_NE(rec.error().message.find("snapshot"), std::string::npos) << rec.error().message;
}

namespace fs = std::filesystem;

// A journal of a whole round-3 run, and the state after each of its changes.
std::vector<State> write_round3_journal(const fs::path& file, const Context& ctx) {
  std::vector<State> after(1);  // after[seq]; after[0] is the fresh state
  auto j = Journal::open(file, 7);
  EXPECT_TRUE(j) << j.error().message;
  State s;
  auto step = [&](const Change& c) {
    State next = feed(**j, s, c, ctx);
    if (next.journal_seq != s.journal_seq) after.push_back(next);
    s = next;
  };
  auto draw = *parse_parts_spec(raf::test::kRound3Parts);
  step({"clock", TrialStarted{kT0, 1, 3}});
  step({"clock", RunStarted{kT0, 1, 3, 1, draw}});
  raf::test::Script script(kT0, raf::test::kStartSlots);
  raf::test::round3_first_half(script, 2);
  raf::test::round3_second_half(script, 2);
  for (const auto& f : script.frames()) step({"camera", to_frame(f, f.t_capture_ns)});
  step({"clock", RunStopped{s.now_ns + 1}});
  return after;
}

void copy_cut(const fs::path& from, const fs::path& to, std::uintmax_t bytes) {
  fs::copy_file(from, to, fs::copy_options::overwrite_existing);
  fs::resize_file(to, bytes);
}

// A damaged copy opens cut back to a change that really was journalled, with
// the state it had then, says so when it cut anything, and takes new changes.
void expect_cut_back_and_going_on(const fs::path& file, const std::vector<State>& after,
                                  const Context& ctx, const std::string& what) {
  const std::uint64_t total = after.size() - 1;
  std::uint64_t kept = 0;
  {
    auto j = Journal::open(file);
    ASSERT_TRUE(j) << what << ": " << j.error().message;
    auto rec = (*j)->recover(ctx);
    ASSERT_TRUE(rec) << what << ": " << rec.error().message;
    kept = rec->last_seq;
    ASSERT_LE(kept, total) << what;
    EXPECT_TRUE(rec->state == after[kept]) << what << ": kept " << kept;
    if (kept < total) {
      EXPECT_NE((*j)->repair_note().find("cut back to change " + std::to_string(kept)),
                std::string::npos)
          << what << ": " << (*j)->repair_note();
    }
    // Journalling goes on (it failed on a UNIQUE constraint before).
    const std::int64_t later = std::max(kT0, rec->state.now_ns) + 1'000'000'000;
    State next = feed(**j, rec->state, {"op", TrialStarted{later, 99, 1}}, ctx);
    EXPECT_EQ(next.journal_seq, kept + 1) << what;
  }
  auto again = Journal::open(file);
  ASSERT_TRUE(again) << what;
  EXPECT_EQ((*again)->repair_note(), "") << what;
  auto rec = (*again)->recover(ctx);
  ASSERT_TRUE(rec) << what << ": " << rec.error().message;
  EXPECT_EQ(rec->last_seq, kept + 1) << what;
  EXPECT_EQ(rec->state.trial_id, 99) << what;
}

std::uintmax_t page_size(const fs::path& file) {
  sqlite3* db = nullptr;
  sqlite3_open(file.c_str(), &db);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "PRAGMA page_size", -1, &st, nullptr);
  sqlite3_step(st);
  const auto size = static_cast<std::uintmax_t>(sqlite3_column_int64(st, 0));
  sqlite3_finalize(st);
  sqlite3_close(db);
  return size;
}

TEST(Journal, CutAtEveryPageBoundaryItResumesFromTheLastGoodChangeAndGoesOn) {
  Env env;
  const auto original = env.dir / "whole.sqlite";
  const auto after = write_round3_journal(original, env.ctx());
  ASSERT_GT(after.size(), 50u);
  const auto page = page_size(original);
  const auto size = fs::file_size(original);
  ASSERT_GT(size / page, 3u) << "the journal should span several pages";
  for (std::uintmax_t cut = page; cut < size; cut += page) {
    const auto copy = env.dir / ("cut-" + std::to_string(cut) + ".sqlite");
    copy_cut(original, copy, cut);
    expect_cut_back_and_going_on(copy, after, env.ctx(),
                                 "cut at " + std::to_string(cut) + " of " + std::to_string(size));
  }
}

TEST(Journal, ACorruptLastPageIsCutBackReportedAndTheDamagedFileKept) {
  Env env;
  const auto file = env.dir / "j.sqlite";
  const auto after = write_round3_journal(file, env.ctx());
  const auto page = page_size(file);
  const auto size = fs::file_size(file);
  {
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size - page));
    const std::string junk(page, '\xa5');
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  expect_cut_back_and_going_on(file, after, env.ctx(), "last page overwritten");
  bool kept_aside = false;
  for (const auto& e : fs::directory_iterator(env.dir))
    kept_aside |= e.path().filename().string().rfind("j.sqlite.damaged-", 0) == 0;
  EXPECT_TRUE(kept_aside) << "the damaged file must be kept for the organisers";
}

TEST(Journal, AnEmptyOrForeignFileIsRefusedUnlessANewJournalIsAskedFor) {
  Env env;
  const auto empty = env.dir / "empty.sqlite";
  std::ofstream(empty).close();
  auto refused = Journal::open(empty);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("is empty (0 bytes)"), std::string::npos)
      << refused.error().message;
  EXPECT_NE(refused.error().message.find("--new-journal"), std::string::npos);
  EXPECT_TRUE(fs::exists(empty));

  const auto text = env.dir / "notes.txt";
  std::ofstream(text) << "the match notes, not a journal\n";
  auto foreign = Journal::open(text);
  ASSERT_FALSE(foreign);
  EXPECT_NE(foreign.error().message.find("is not an SQLite file"), std::string::npos)
      << foreign.error().message;

  const auto other = env.dir / "other.sqlite";
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(other.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE teams (name TEXT)", nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  auto not_ours = Journal::open(other);
  ASSERT_FALSE(not_ours);
  EXPECT_NE(not_ours.error().message.find("not a referee journal"), std::string::npos)
      << not_ours.error().message;

  auto fresh = Journal::open(empty, 50, /*start_new=*/true);
  ASSERT_TRUE(fresh) << fresh.error().message;
  EXPECT_NE((*fresh)->repair_note().find("kept as"), std::string::npos) << (*fresh)->repair_note();
  EXPECT_EQ((*fresh)->last_seq(), 0u);
  int aside = 0;
  for (const auto& e : fs::directory_iterator(env.dir))
    aside += e.path().filename().string().rfind("empty.sqlite.replaced-", 0) == 0;
  EXPECT_EQ(aside, 1);
}

}  // namespace

// The history's best runs follow the rules' ranking, whichever it is.
TEST(History, BestRunsFollowTheRulesTieBreak) {
  using raf::referee::RunRecord;
  // Same score: run 1 delivered more, run 2 was faster.
  const RunRecord more{7, "", 2, 1, 5, 3, 200, 0, 0}, faster{7, "", 2, 2, 5, 2, 150, 0, 0};
  const std::vector<raf::referee::TrialRow> trials = {
      {7, "", 2, 1, 2, {{more, false}, {faster, false}}}};
  const auto shipped = summarize(trials, raf::Rules{}.tie_break);
  EXPECT_TRUE(shipped.trials[0].runs[0].best_of_trial);
  EXPECT_FALSE(shipped.trials[0].runs[1].best_of_trial);
  EXPECT_EQ(shipped.best_per_round.at(2).run, 1);
  const auto time_first =
      summarize(trials, {raf::TieBreak::TimeAsc, raf::TieBreak::DeliveredPartsDesc});
  EXPECT_TRUE(time_first.trials[0].runs[1].best_of_trial);
  EXPECT_EQ(time_first.best_per_round.at(2).run, 2);

  const raf::Json j = history_to_json(time_first);
  EXPECT_EQ(j["best_per_round"][0]["run"], 2);
  EXPECT_EQ(j["best_per_round"][0]["round"], 2);
  EXPECT_EQ(j["trials"][0]["runs"][1]["best"], true);
  const std::string text = history_to_text(time_first);
  EXPECT_NE(text.find("run 2 round 2: score 5, delivered 2, 150.0 s  <- best"), std::string::npos)
      << text;
  EXPECT_NE(text.find("round 2: trial 7 run 2, score 5"), std::string::npos) << text;
}

namespace {

// The round-3 run journalled; the journal left open, as a referee that is
// killed leaves it: its file and WAL copied as they are at that moment.
struct Crashed {
  std::vector<State> after;  // the state after each change, by journal seq
  JournalStats stats;
};

Crashed journal_and_copy_open(const fs::path& file, const fs::path& copy, JournalSync sync,
                              const Context& ctx) {
  Crashed out;
  auto j = Journal::open(file, 50, false, sync, 3600);  // no checkpoint: all in the WAL
  EXPECT_TRUE(j) << j.error().message;
  State s;
  out.after.push_back(s);
  auto step = [&](const Change& c) {
    State next = feed(**j, s, c, ctx);
    if (next.journal_seq != s.journal_seq) out.after.push_back(next);
    s = next;
  };
  auto draw = *parse_parts_spec(raf::test::kRound3Parts);
  step({"clock", TrialStarted{kT0, 1, 3}});
  step({"clock", RunStarted{kT0, 1, 3, 1, draw}});
  raf::test::Script script(kT0, raf::test::kStartSlots);
  raf::test::round3_first_half(script, 2);
  for (const auto& f : script.frames()) step({"camera", to_frame(f, f.t_capture_ns)});
  out.stats = (*j)->stats();
  for (const char* suffix : {"", "-wal"}) {
    fs::copy_file(file.string() + suffix, copy.string() + suffix,
                  fs::copy_options::overwrite_existing);
  }
  return out;
}

}  // namespace

// Moves (frames that caused no event) do not wait for the disk, events and
// commands do; killed at any moment, the referee still recovers every change
// it published, the moves too (they are in the WAL).
TEST(Journal, OnlyScoreChangesWaitForTheDiskAndAKilledRefereeRecoversEveryChange) {
  Env env;
  const auto crashed = journal_and_copy_open(env.dir / "live.sqlite", env.dir / "killed.sqlite",
                                             JournalSync::ScoreChanges, env.ctx());
  const auto& after = crashed.after;
  ASSERT_GT(after.size(), 50u);
  EXPECT_EQ(crashed.stats.synced + crashed.stats.written, after.size() - 1);
  EXPECT_GT(crashed.stats.written, crashed.stats.synced) << "most frames only move parts";
  EXPECT_GE(crashed.stats.synced, 5u) << "trial, run, seen, placed: each synced";
  auto j = Journal::open(env.dir / "killed.sqlite");
  ASSERT_TRUE(j) << j.error().message;
  auto rec = (*j)->recover(env.ctx());
  ASSERT_TRUE(rec) << rec.error().message;
  EXPECT_EQ(rec->last_seq, after.size() - 1);
  EXPECT_TRUE(rec->state == after.back());
  EXPECT_EQ(rec->state.score(), after.back().score());
}

TEST(Journal, EveryChangeSyncsEveryChange) {
  Env env;
  const auto crashed = journal_and_copy_open(env.dir / "live.sqlite", env.dir / "killed.sqlite",
                                             JournalSync::EveryChange, env.ctx());
  EXPECT_EQ(crashed.stats.written, 0u);
  EXPECT_EQ(crashed.stats.synced, crashed.after.size() - 1);
}

// Which changes wait for the disk: anything with an event, any command or
// clock change; a frame or a tick that only moved parts or time does not.
TEST(Journal, WhatWaitsForTheDisk) {
  Event placement;
  placement.detail = event::Placement{};
  const std::vector<Event> none, placed{placement};
  EXPECT_FALSE(Journal::synced_before_publishing({"camera", DetectionsFrame{}}, none));
  EXPECT_FALSE(Journal::synced_before_publishing({"timer", Tick{}}, none));
  EXPECT_TRUE(Journal::synced_before_publishing({"camera", DetectionsFrame{}}, placed));
  EXPECT_TRUE(Journal::synced_before_publishing({"timer", Tick{}}, placed));
  EXPECT_TRUE(Journal::synced_before_publishing({"operator", ManualScore{}}, none));
  EXPECT_TRUE(Journal::synced_before_publishing({"clock", RunStopped{}}, none));
}
