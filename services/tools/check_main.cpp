// raf-check: validates the configuration folder and wire messages (files, or
// JSON lines on stdin) against the contract; exit 1 if anything is wrong.
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <sstream>

#include "raf/field.hpp"
#include "raf/proto/codec.hpp"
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

// One message: validated against the schema it names.
bool check_message(const std::string& where, const std::string& text) {
  auto doc = raf::proto::Json::parse(text, nullptr, false);
  auto id = doc.is_discarded() ? std::nullopt : raf::proto::peek_schema(doc);
  if (!id) {
    std::cout << where << ": no readable \"schema\" field\n";
    return false;
  }
  raf::proto::DecodeError err;
  auto r = raf::proto::parse_and_validate(text, *id, raf::proto::kDefaultMaxBytes, &err);
  std::cout << where << ": " << id->str() << ": " << (r ? "ok" : err.message()) << "\n";
  return r.ok();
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
  for (const auto& f : files) {
    std::ifstream in(f);
    if (!in) {
      std::cout << f << ": cannot open file\n";
      ok = false;
      continue;
    }
    std::stringstream ss;
    ss << in.rdbuf();
    ok = check_message(f, ss.str()) && ok;
  }
  if (from_stdin) {
    std::string line;
    for (int n = 1; std::getline(std::cin, line); ++n)
      if (!line.empty()) ok = check_message("stdin:" + std::to_string(n), line) && ok;
  }
  std::cout << (ok ? "all valid" : "INVALID") << "\n";
  return ok ? 0 : 1;
}
