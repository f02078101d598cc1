// config/cameras.json through the one parser that raf-camera (--camera) and
// the simulator's scenarios use: the shipped file, and what it refuses.
#include <gtest/gtest.h>

#include "raf/camera_profiles.hpp"

namespace raf {
namespace {

Json shipped() {
  return load_json_file(std::filesystem::path(RAF_SOURCE_DIR) / "config" / "cameras.json").value();
}

TEST(CameraProfiles, TheShippedFileParsesAndEachProfileIsWhole) {
  auto all = parse_camera_profiles(shipped());
  ASSERT_TRUE(all.ok()) << all.error().message;
  ASSERT_TRUE(all->count("pi-v2-binned"));
  const auto& binned = all->at("pi-v2-binned");
  EXPECT_EQ(binned.source_kind, "libcamera");
  ASSERT_TRUE(binned.intrinsics);
  EXPECT_EQ(binned.intrinsics->width, 1640);
  EXPECT_DOUBLE_EQ(binned.intrinsics->fx, 1357.1);
  EXPECT_EQ(binned.intrinsics->dist.size(), 5u);
  EXPECT_DOUBLE_EQ(binned.fps, 30);
  // The binned profile is the full one at half the size, as the sensor is.
  const auto& full = all->at("pi-v2-full");
  ASSERT_TRUE(full.intrinsics);
  const Intrinsics half = full.intrinsics->scaled_to(1640, 1232);
  EXPECT_NEAR(half.fx, binned.intrinsics->fx, 0.1);
  EXPECT_NEAR(half.cx, binned.intrinsics->cx, 0.6);
  EXPECT_FALSE(all->at("files").intrinsics);
}

TEST(CameraProfiles, AnUnknownNameListsTheKnownOnes) {
  auto p = camera_profile(shipped(), "pi-v3");
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.error().code, ErrorCode::Config);
  EXPECT_NE(p.error().message.find("'pi-v3'"), std::string::npos) << p.error().message;
  EXPECT_NE(p.error().message.find("pi-v2-binned"), std::string::npos) << p.error().message;
}

TEST(CameraProfiles, WhatIsWrongIsNamedByItsKey) {
  const struct {
    const char* what;
    std::function<void(Json&)> change;
    const char* message;
  } cases[] = {
      {"a misspelt key", [](Json& j) { j["profiles"]["sim"]["fsp"] = 30; }, "fsp: unknown key"},
      {"half the intrinsics", [](Json& j) { j["profiles"]["pi-v2-full"].erase("fy"); },
       "fy: missing"},
      {"six distortion numbers",
       [](Json& j) { j["profiles"]["pi-v2-full"]["dist"] = {0, 0, 0, 0, 0, 0}; },
       "dist: expected 4, 5, 8, 12 or 14"},
      {"a negative focal length", [](Json& j) { j["profiles"]["gige-1920"]["fx"] = -1; },
       "fx, fy <= 0"},
      {"an unknown source kind", [](Json& j) { j["profiles"]["files"]["source_kind"] = "webcam"; },
       "unknown source kind 'webcam'"},
      {"no frame rate", [](Json& j) { j["profiles"]["files"].erase("fps"); }, "fps: missing"},
      {"another schema", [](Json& j) { j["schema"] = "raf.cameras/2"; }, "schema"},
  };
  for (const auto& c : cases) {
    Json j = shipped();
    c.change(j);
    auto all = parse_camera_profiles(j);
    ASSERT_FALSE(all.ok()) << c.what;
    EXPECT_NE(all.error().message.find(c.message), std::string::npos)
        << c.what << ": " << all.error().message;
  }
}

}  // namespace
}  // namespace raf
