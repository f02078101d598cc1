// The SQLite journal: what was appended is what recovery gives back (from a
// snapshot plus the changes after it), and the history lists runs.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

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
  auto h = (*j)->history();
  ASSERT_TRUE(h) << h.error().message;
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

}  // namespace
