// The SQLite journal: rows survive a reopen, the last row is the state to
// resume from, and a damaged file is an error, not a crash.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "raf/clock/journal.hpp"
#include "raf/json_file.hpp"

using namespace raf;
using namespace raf::clock;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("raf_clock_journal_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

}  // namespace

TEST(ClockJournal, TheLastRowSurvivesAReopen) {
  TempDir dir;
  auto rules = parse_rules(*load_json_file(std::string(RAF_SOURCE_DIR) + "/config/rules.json"));
  const Clock clock(ClockConfig{*rules, 0, ""});
  const fs::path file = dir.path / "sub" / "clock.sqlite";
  ClockState s0;
  ClockState s1 = clock.apply(s0, StartTrial{}, 100).state;
  ClockState s2 = clock.apply(s1, StartRun{}, 200).state;
  {
    auto j = Journal::open(file);
    ASSERT_TRUE(j) << j.error().message;
    auto empty = j->last();
    ASSERT_TRUE(empty);
    EXPECT_FALSE(empty->has_value());
    ASSERT_TRUE(j->append("start_trial", s0, s1, {1000, 100, "boot"}));
    ASSERT_TRUE(j->append("start_run", s1, s2, {1100, 200, "boot"}));
  }
  auto j = Journal::open(file);
  ASSERT_TRUE(j) << j.error().message;
  EXPECT_EQ(*j->count(), 2);
  auto last = j->last();
  ASSERT_TRUE(last) << last.error().message;
  ASSERT_TRUE(last->has_value());
  EXPECT_EQ((*last)->change, "start_run");
  EXPECT_EQ((*last)->at.mono_ns, 200);
  EXPECT_EQ((*last)->at.boot_id, "boot");
  EXPECT_EQ(state_to_json((*last)->after), state_to_json(s2));
  EXPECT_EQ(state_to_json((*last)->before), state_to_json(s1));
  EXPECT_FALSE(current_boot_id().empty());
}

TEST(ClockJournal, ADamagedFileIsAnError) {
  TempDir dir;
  const fs::path file = dir.path / "garbage.sqlite";
  std::ofstream(file) << std::string(8192, 'x');
  auto j = Journal::open(file);
  ASSERT_FALSE(j);
  EXPECT_NE(j.error().message.find("clock journal"), std::string::npos) << j.error().message;
}
