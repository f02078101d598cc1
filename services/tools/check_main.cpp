// raf-check: validates the configuration folder and wire messages (files, or
// JSON lines on stdin, raf-tap's records too) against the contract; exit 1 if
// anything is wrong. It also shows the cameras' clocks: those a referee.state
// reports, and, from raf-tap records of detections (which carry the receive
// time), each camera's offset, jitter and bad stamps as the referee sees them.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "raf/field.hpp"
#include "raf/proto/codec.hpp"
#include "raf/proto/detections.hpp"
#include "raf/proto/referee.hpp"
#ifdef RAF_CHECK_CAMERA_CLOCKS
#include "raf/referee/camera_clocks.hpp"
#endif
#include "raf/runtime.hpp"

namespace {

bool check_config(const std::filesystem::path& dir) {
  bool ok = true;
  auto field = raf::load_field(dir / "field.json");
  if (!field) {
    std::cout << "config: " << field.error().message << "\n";
    ok = false;
  } else {
    std::cout << "config: " << (dir / "field.json").string() << ": " << field->markers.size()
              << " markers, " << field->zones.size() << " zones, dictionary " << field->dictionary
              << "\n";
  }
  auto parts = raf::load_parts(dir / "parts.json");
  if (!parts) {
    std::cout << "config: " << parts.error().message << "\n";
    ok = false;
  } else {
    std::cout << "config: " << (dir / "parts.json").string() << ": " << parts->parts.size()
              << " parts\n";
  }
  return ok;
}

std::string fixed(double v, int decimals) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%+.*f", decimals, v);
  return buf;
}

void print_camera_clock(const raf::proto::CameraClock& c,
                        const std::string& against = "the referee host") {
  std::cout << "  camera " << c.camera_id << ": clock "
            << (c.offset_s ? fixed(*c.offset_s, 3) + " s" : std::string("unknown")) << " against "
            << against << ", jitter " << fixed(c.jitter_ms, 1).substr(1) << " ms, " << c.frames
            << " frames, dropped " << c.dropped_future << " from the future / " << c.dropped_stale
            << " too old, " << c.offset_jumps << " clock steps"
            << (c.warning ? "; WARNING: " + *c.warning : std::string()) << "\n";
}

#ifdef RAF_CHECK_CAMERA_CLOCKS
using CameraClocks = raf::referee::CameraClocks;
#else
// Without the referee in this build: no camera clocks from tap records.
struct CameraClocks {
  struct Admitted {
    std::vector<std::string> warnings;
  };
  Admitted admit(const raf::proto::Detections&, std::int64_t) { return {}; }
  std::vector<raf::proto::CameraClock> status(std::int64_t) const { return {}; }
};
#endif

// One message: validated against the schema it names. A raf-tap record's
// message is validated, and its detections feed the camera clocks.
bool check_message(const std::string& where, const std::string& text, CameraClocks& clocks) {
  auto doc = raf::proto::Json::parse(text, nullptr, false);
  std::optional<std::int64_t> recv_ns;
  std::string body = text;
  if (doc.is_object() && doc.contains("msg") && doc.contains("recv_ns") &&
      doc["recv_ns"].is_number_integer()) {
    recv_ns = doc["recv_ns"].get<std::int64_t>();
    doc = doc["msg"];
    body = doc.dump();
  }
  auto id = doc.is_discarded() ? std::nullopt : raf::proto::peek_schema(doc);
  if (!id) {
    std::cout << where << ": no readable \"schema\" field\n";
    return false;
  }
  auto r = raf::proto::parse_and_validate(body, *id);
  std::cout << where << ": " << id->str() << ": " << (r ? "ok" : r.error().message) << "\n";
  if (!r) return false;
  if (id->str() == raf::proto::RefereeState::kSchema.str()) {
    if (auto s = raf::proto::decode<raf::proto::RefereeState>(body))
      for (const auto& c : s->cameras) print_camera_clock(c);
  } else if (recv_ns && id->name == raf::proto::Detections::kSchema.name) {  // any version read
    if (auto d = raf::proto::decode<raf::proto::Detections>(body)) {
      for (const auto& w : clocks.admit(*d, *recv_ns).warnings)
        std::cout << where << ": WARNING: " << w << "\n";
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Validate the configuration and wire messages against the contract"};
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::vector<std::string> files;
  bool from_stdin = false;
  app.add_option("messages", files, "JSON message files to validate");
  app.add_flag("--stdin", from_stdin, "Validate JSON lines read from standard input");
  CLI11_PARSE(app, argc, argv);
  if (!raf::setup_logging(common.log_level)) {
    std::cerr << "unknown log level '" << common.log_level << "'\n";
    return 2;
  }
  bool ok = check_config(raf::find_config_dir(common.config_dir));
  CameraClocks clocks;
  for (const auto& f : files) {
    std::ifstream in(f);
    if (!in) {
      std::cout << f << ": cannot open file\n";
      ok = false;
      continue;
    }
    std::stringstream ss;
    ss << in.rdbuf();
    ok = check_message(f, ss.str(), clocks) && ok;
  }
  if (from_stdin) {
    std::string line;
    for (int n = 1; std::getline(std::cin, line); ++n)
      if (!line.empty()) ok = check_message("stdin:" + std::to_string(n), line, clocks) && ok;
  }
  // The cameras recorded with their receive times (raf-tap), against the
  // recorder's wall clock.
  const auto seen = clocks.status(0);
  if (!seen.empty()) std::cout << "camera clocks (raf-tap records, against the recorder):\n";
  for (const auto& c : seen) print_camera_clock(c, "the recorder");
  std::cout << (ok ? "all valid" : "INVALID") << "\n";
  return ok ? 0 : 1;
}
