// The wire contract: every example round-trips through its typed struct, and
// each kind of bad input is rejected with an error naming the field.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include "raf/proto/all.hpp"

using namespace raf::proto;
namespace fs = std::filesystem;

namespace {

std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

using raf::ErrorCode;

// The field a decode error names: its message is "field: reason".
std::string field_of(const raf::Error& e) {
  return e.message.substr(0, e.message.find(": "));
}

fs::path examples_dir() {
  return fs::path(RAF_SOURCE_DIR) / "proto" / "examples";
}

// Decode with the typed struct, re-encode, and return the re-encoded document.
template <class T>
Json round_trip(const std::string& text) {
  auto d = decode<T>(text);
  if (!d) throw std::runtime_error(d.error().message);
  return to_json_doc(*d);
}

const std::map<std::string, std::function<Json(const std::string&)>>& typed() {
  static const std::map<std::string, std::function<Json(const std::string&)>> m = {
      {"raf.detections/2", round_trip<Detections>},
      {"raf.camera.status/1", round_trip<CameraStatus>},
      {"raf.referee.state/1", round_trip<RefereeState>},
      {"raf.referee.event/1", round_trip<RefereeEvent>},
      {"raf.clock.state/1", round_trip<ClockState>},
      {"raf.clock.run/1", round_trip<ClockRun>},
      {"raf.command.request/1", round_trip<CommandRequest>},
      {"raf.command.reply/1", round_trip<CommandReply>},
      {"raf.mechatag.request/1", round_trip<MechaTagRequest>},
      {"raf.mechatag.reply/1", round_trip<MechaTagReply>},
  };
  return m;
}

// Superseded majors that are still read, each with its own example (the
// message of that version before the change), upgraded on decode.
const std::map<std::string, std::string>& superseded() {
  static const std::map<std::string, std::string> m = {{"raf.detections/1", "detections.v1"}};
  return m;
}

std::string example(const std::string& name) {
  return read_file(examples_dir() / (name + ".json"));
}

}  // namespace

TEST(Codec, EverySchemaHasATypedStructAndAnExample) {
  auto names = schema_names();
  EXPECT_EQ(names.size(), typed().size() + superseded().size());
  for (const auto& id : names) {
    if (auto old = superseded().find(id); old != superseded().end()) {
      EXPECT_TRUE(fs::exists(examples_dir() / (old->second + ".json"))) << "no example for " << id;
      continue;
    }
    EXPECT_TRUE(typed().count(id)) << "no typed struct for " << id;
    std::string base = id.substr(4, id.find('/') - 4);  // "raf.detections/1" -> "detections"
    EXPECT_TRUE(fs::exists(examples_dir() / (base + ".json"))) << "no example for " << id;
  }
}

TEST(Codec, EveryExampleRoundTripsExactly) {
  int checked = 0;
  for (const auto& entry : fs::directory_iterator(examples_dir())) {
    const std::string text = read_file(entry.path());
    Json original = Json::parse(text);
    auto id = peek_schema(original);
    ASSERT_TRUE(id) << entry.path();
    if (superseded().count(id->str())) continue;  // read and upgraded: tested below
    auto it = typed().find(id->str());
    ASSERT_NE(it, typed().end()) << entry.path();
    Json again = it->second(text);
    EXPECT_EQ(again, original) << entry.path() << "\n" << again.dump(2);
    ++checked;
  }
  EXPECT_EQ(checked, 10);
}

TEST(Codec, ReadsTheOlderDetectionsAndUpgradesThem) {
  auto old = decode<Detections>(example("detections.v1"));
  ASSERT_TRUE(old) << old.error().message;
  ASSERT_EQ(old->parts.size(), 1u);
  EXPECT_EQ(old->parts[0].x_mm, -388.2);
  EXPECT_EQ(old->parts[0].z_mm, 65.0);
  EXPECT_EQ(old->parts[0].smoothing, "stationary");
  EXPECT_EQ(old->parts[0].raw_y_mm, -148.8);
  // The old example says what the current one says, in the old words.
  auto current = decode<Detections>(example("detections"));
  ASSERT_TRUE(current) << current.error().message;
  EXPECT_EQ(to_json_doc(*old), to_json_doc(*current));
  EXPECT_EQ(to_json_doc(*old)["schema"], "raf.detections/2");
}

TEST(Codec, ChecksAnOlderDetectionsAgainstItsOwnSchema) {
  Json j = Json::parse(example("detections.v1"));
  j["parts"][0]["x"] = "left";
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(field_of(d.error()), "parts[0].x") << d.error().message;  // the old message's words
  // New keys in an old message are not the old schema: refused, not half-read.
  Json mixed = Json::parse(example("detections"));
  mixed["schema"] = "raf.detections/1";
  auto m = decode<Detections>(mixed.dump());
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, ErrorCode::Invalid);
}

TEST(Codec, RejectsNotJson) {
  auto d = decode<Detections>("{\"schema\": \"raf.detections/2\", ");
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_EQ(d.error().message, "(message): not valid JSON");
}

TEST(Codec, RejectsAJsonValueThatIsNotAnObject) {
  auto d = decode<Detections>("[1, 2, 3]");
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_NE(d.error().message.find("object"), std::string::npos);
}

TEST(Codec, RejectsWrongSchemaName) {
  auto d = decode<Detections>(example("referee.event"));
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_EQ(field_of(d.error()), "schema");
  EXPECT_NE(d.error().message.find("expected raf.detections/2, got raf.referee.event/1"),
            std::string::npos);
}

TEST(Codec, RejectsWrongMajorVersion) {
  Json j = Json::parse(example("detections"));
  j["schema"] = "raf.detections/3";
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_NE(d.error().message.find("unsupported major version 3"), std::string::npos);
  j["schema"] = "raf.detections/0";  // older than the oldest still read
  auto z = decode<Detections>(j.dump());
  ASSERT_FALSE(z);
  EXPECT_NE(z.error().message.find("unsupported major version 0"), std::string::npos);
}

TEST(Codec, RejectsMissingSchemaField) {
  Json j = Json::parse(example("detections"));
  j.erase("schema");
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().message, "schema: missing");
}

TEST(Codec, RejectsAMissingFieldAndNamesIt) {
  Json j = Json::parse(example("detections"));
  j.erase("camera_id");
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_NE(d.error().message.find("camera_id"), std::string::npos) << d.error().message;
}

TEST(Codec, RejectsAMistypedNestedFieldAndNamesItsPath) {
  Json j = Json::parse(example("detections"));
  j["parts"][0]["x_mm"] = "left";
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(field_of(d.error()), "parts[0].x_mm") << d.error().message;
}

TEST(Codec, RejectsAnOutOfRangeEnum) {
  Json j = Json::parse(example("referee.state"));
  j["parts"][2]["state"] = "Teleported";
  auto d = decode<RefereeState>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(field_of(d.error()), "parts[2].state") << d.error().message;
}

TEST(Codec, RejectsAWrongCornerCount) {
  Json j = Json::parse(example("detections"));
  j["markers"][0]["corners_px"].erase(0);
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(field_of(d.error()), "markers[0].corners_px") << d.error().message;
}

TEST(Codec, RejectsOversizedMessagesBeforeParsing) {
  std::string big = example("detections");
  auto d = decode<Detections>(big, big.size() - 1);
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::TooLarge);
  EXPECT_NE(d.error().message.find("more than the limit"), std::string::npos);
  EXPECT_TRUE(decode<Detections>(big, big.size()));
}

TEST(Codec, RejectsHostileNestingWithoutRecursingIntoIt) {
  std::string deep(100000, '[');
  auto d = decode<Detections>(deep);
  ASSERT_FALSE(d);
  EXPECT_EQ(d.error().code, ErrorCode::Invalid);
  EXPECT_NE(d.error().message.find("nested deeper"), std::string::npos);
}

TEST(Codec, ClockExampleFitsOneDatagram) {
  auto d = decode<ClockState>(example("clock.state"));
  ASSERT_TRUE(d);
  EXPECT_LT(encode(*d).size(), kClockDatagramMaxBytes);
}

TEST(Codec, EncodedMessagesCarryTheirSchema) {
  CommandReply r;
  r.seq = 1;
  r.id = "x";
  r.ok = true;
  Json j = Json::parse(encode(r));
  EXPECT_EQ(j["schema"], "raf.command.reply/1");
  EXPECT_TRUE(decode<CommandReply>(j.dump()));
}

// nlohmann's get<int>() wraps 2^32 + 41 to 41: such a part would alias part
// 41. Every integer the struct cannot hold is an error naming its field.
TEST(Codec, RejectsIntegersTheFieldCannotHoldInsteadOfWrappingThem) {
  Json j = Json::parse(example("detections"));
  j["parts"][0]["id"] = 4294967296LL + 41;
  auto d = decode<Detections>(j.dump());
  ASSERT_FALSE(d);
  EXPECT_EQ(field_of(d.error()), "parts[0].id") << d.error().message;
  EXPECT_NE(d.error().message.find("out of range"), std::string::npos) << d.error().message;

  Json run = Json::parse(example("clock.run"));
  run["trial_id"] = std::numeric_limits<std::uint64_t>::max();  // would be -1 as int64
  auto r = decode<ClockRun>(run.dump());
  ASSERT_FALSE(r);
  EXPECT_EQ(field_of(r.error()), "trial_id") << r.error().message;

  Json state = Json::parse(example("referee.state"));
  state["score"] = 4294967297LL;  // would be +1
  auto s = decode<RefereeState>(state.dump());
  ASSERT_FALSE(s);
  EXPECT_EQ(field_of(s.error()), "score") << s.error().message;

  // The largest values that fit still decode, and floating fields take integers.
  run["trial_id"] = std::numeric_limits<std::int64_t>::max();
  run["run_time_s"] = 12;
  EXPECT_TRUE(decode<ClockRun>(run.dump())) << decode<ClockRun>(run.dump()).error().message;
}
