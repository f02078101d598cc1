// Loading reports a bad file with its path and the offending key; every
// shipped configuration file parses.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "raf/field.hpp"
#include "raf/json_file.hpp"
#include "raf/runtime.hpp"

using namespace raf;
namespace fs = std::filesystem;

namespace {

fs::path write_temp(const std::string& name, const std::string& text) {
  fs::path p = fs::temp_directory_path() / ("raf_test_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(p) << text;
  return p;
}

Json shipped_field() {
  return load_json_file(std::string(RAF_SOURCE_DIR) + "/config/field.json").value();
}

}  // namespace

TEST(ConfigFiles, EveryShippedFileIsValidJsonWithASchemaTag) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(std::string(RAF_SOURCE_DIR) + "/config")) {
    if (e.path().extension() != ".json") continue;
    auto j = load_json_file(e.path());
    ASSERT_TRUE(j) << j.error().message;
    EXPECT_TRUE(j->contains("schema")) << e.path();
    ++n;
  }
  EXPECT_GE(n, 6);
}

TEST(ConfigFiles, MalformedJsonNamesTheFile) {
  auto p = write_temp("bad.json", "{\"schema\": \"raf.field/1\", ");
  auto f = load_field(p);
  ASSERT_FALSE(f);
  EXPECT_NE(f.error().message.find(p.string()), std::string::npos) << f.error().message;
  EXPECT_NE(f.error().message.find("not valid JSON"), std::string::npos);
  fs::remove(p);
}

TEST(ConfigFiles, MissingFileNamesTheFile) {
  auto f = load_field("/nonexistent/field.json");
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().message, "/nonexistent/field.json: cannot open file");
}

TEST(ConfigFiles, AMissingKeyIsNamedWithItsPath) {
  Json j = shipped_field();
  j["markers"][3].erase("size_mm");
  auto p = write_temp("missing.json", j.dump());
  auto f = load_field(p);
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().message, p.string() + ": markers[3].size_mm: missing");
  fs::remove(p);
}

TEST(ConfigFiles, AMistypedKeyIsNamedWithItsPath) {
  Json j = shipped_field();
  j["zones"][0]["min_mm"][1] = "low";
  auto p = write_temp("mistyped.json", j.dump());
  auto f = load_field(p);
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().message, p.string() + ": zones[0].min_mm[1]: expected a number, got string");
  fs::remove(p);
}

TEST(ConfigFiles, ADuplicateMarkerIdIsRefused) {
  Json j = shipped_field();
  j["markers"][1]["id"] = j["markers"][0]["id"];
  auto p = write_temp("dup.json", j.dump());
  auto f = load_field(p);
  ASSERT_FALSE(f);
  EXPECT_NE(f.error().message.find("markers[1]: duplicate marker id"), std::string::npos)
      << f.error().message;
  fs::remove(p);
}

TEST(ConfigFiles, AnUnknownZoneInTheSlotOrderIsRefused) {
  Json j = shipped_field();
  j["machine_slot_order"]["A"][2] = "A9_in";
  auto p = write_temp("slot.json", j.dump());
  auto f = load_field(p);
  ASSERT_FALSE(f);
  EXPECT_NE(f.error().message.find("machine_slot_order.A[2]: unknown zone 'A9_in'"),
            std::string::npos)
      << f.error().message;
  fs::remove(p);
}

TEST(ConfigDir, ExplicitBeatsEnvironment) {
  EXPECT_EQ(find_config_dir("/some/where"), fs::path("/some/where"));
  ::setenv("RAF_CONFIG_DIR", "/from/env", 1);
  EXPECT_EQ(find_config_dir(), fs::path("/from/env"));
  ::unsetenv("RAF_CONFIG_DIR");
  EXPECT_TRUE(fs::exists(find_config_dir() / "field.json"));
}
