// Every shipped configuration file, walked: each loads with the loader of
// the service that reads it, and a key nobody reads, put into any object of
// it at any depth, is refused with its name and the file's. A typo must not
// be a setting that silently does nothing.
//
// Files and sections another area owns are walked too, and what they let
// through is printed; they are marked below and do not fail this test.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <set>

#include "raf/auth.hpp"
#include "raf/camera/settings.hpp"
#include "raf/camera_profiles.hpp"
#include "raf/clock/config.hpp"
#include "raf/field.hpp"
#include "raf/json_file.hpp"
#include "raf/mechatag/config.hpp"
#include "raf/mechatag/server.hpp"
#include "raf/referee/config.hpp"
#include "raf/rules.hpp"
#include "raf/teams.hpp"
#include "raf/web/web_config.hpp"
#include "raf/zmq_util.hpp"

namespace raf {
namespace {

namespace fs = std::filesystem;
constexpr const char* kUnknown = "zz_not_a_key";

// A loader: the file's error, or "" when it loads.
using Loader = std::function<std::string(const fs::path&)>;

template <class R>
std::string error_of(const R& result) {
  return result ? std::string() : result.error().message;
}

std::string services_error(const fs::path& file) {
  auto doc = load_json_file(file);
  if (!doc) return doc.error().message;
  auto rules = load_rules(file.parent_path() / "rules.json");
  if (!rules) return rules.error().message;
  const std::string where = file.string();
  for (const std::string& e :
       {error_of(referee::parse_referee_config(*doc, where)),
        error_of(clock::parse_services(*doc, where)),
        error_of(web::parse_web_config(*doc, *rules, where)),
        error_of(ZmqSettings::parse(doc->value("zmq", Json()))),
        error_of(AuthSettings::parse(*doc)), error_of(camera::load_camera_settings(*doc, where)),
        error_of(mechatag::parse_service_section(*doc))}) {
    // The zmq and auth sections' errors name the key but not the file.
    if (!e.empty()) return e.find(where) == std::string::npos ? where + ": " + e : e;
  }
  return "";
}

struct Shipped {
  std::string name;  // relative to config/
  Loader load;
  // JSON paths (as "a.b") whose objects another area owns.
  std::set<std::string> owned_elsewhere = {};
};

const std::vector<Shipped>& shipped() {
  static const std::vector<Shipped> files = {
      {"field.json", [](const fs::path& f) { return error_of(load_field(f)); }},
      {"parts.json", [](const fs::path& f) { return error_of(load_parts(f)); }},
      {"rules.json", [](const fs::path& f) { return error_of(load_rules(f)); }},
      {"teams.json", [](const fs::path& f) { return error_of(load_teams(f)); }},
      {"services.json", services_error},
      {"mechatag.json",
       [](const fs::path& f) { return error_of(mechatag::load_mechatag_config(f)); }},
      {"cameras.json",
       [](const fs::path& f) {
         auto doc = load_json_file(f);
         if (!doc) return doc.error().message;
         const std::string e = error_of(parse_camera_profiles(*doc));
         return e.empty() ? e : f.string() + ": " + e;
       }},
  };
  return files;
}

// Files of config/ that no loader here reads: whose they are.
const std::map<std::string, std::string>& owned_files() {
  static const std::map<std::string, std::string> owned = {
      {"scenarios", "the simulator (services/sim)"}};
  return owned;
}

// Every object in the document, as (path, pointer).
void objects(const Json& j, const std::string& path, const Json::json_pointer& ptr,
             std::vector<std::pair<std::string, Json::json_pointer>>& out) {
  if (j.is_object()) {
    out.emplace_back(path, ptr);
    for (const auto& [k, v] : j.items())
      objects(v, path.empty() ? k : path + "." + k, ptr / k, out);
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i)
      objects(j[i], path + "[" + std::to_string(i) + "]", ptr / i, out);
  }
}

bool under(const std::string& path, const std::set<std::string>& owned) {
  for (const auto& o : owned)
    if (o.empty() || path == o || path.rfind(o + ".", 0) == 0 || path.rfind(o + "[", 0) == 0)
      return true;
  return false;
}

// A folder beside the shipped config holding one changed file (the others
// copied, since some loaders read a sibling: services.json the rules).
class TempConfig {
 public:
  TempConfig() {
    static int n = 0;
    dir_ = fs::temp_directory_path() /
           ("raf-config-walk-" + std::to_string(::getpid()) + "-" + std::to_string(++n));
    fs::create_directories(dir_);
    for (const char* f : {"rules.json", "field.json", "parts.json"})
      fs::copy_file(fs::path(RAF_SOURCE_DIR) / "config" / f, dir_ / f);
  }
  ~TempConfig() { fs::remove_all(dir_); }
  fs::path write(const std::string& name, const Json& doc) {
    std::ofstream(dir_ / name, std::ios::trunc) << doc.dump(1);
    return dir_ / name;
  }

 private:
  fs::path dir_;
};

fs::path config_dir() {
  return fs::path(RAF_SOURCE_DIR) / "config";
}

TEST(ConfigWalk, EveryShippedFileHasALoaderOrAnOwner) {
  std::set<std::string> known;
  for (const auto& s : shipped()) known.insert(s.name);
  for (const auto& [name, owner] : owned_files()) known.insert(name);
  for (const auto& e : fs::directory_iterator(config_dir())) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(known.count(name)) << "config/" << name << ": no loader walks it";
  }
}

TEST(ConfigWalk, EveryShippedFileLoads) {
  for (const auto& s : shipped()) {
    EXPECT_EQ(s.load(config_dir() / s.name), "") << s.name;
  }
}

TEST(ConfigWalk, AnUnknownKeyAnywhereIsRefusedWithItsNameAndTheFile) {
  int refused = 0, owned_let_through = 0;
  for (const auto& s : shipped()) {
    const auto original = load_json_file(config_dir() / s.name);
    ASSERT_TRUE(original) << original.error().message;
    std::vector<std::pair<std::string, Json::json_pointer>> found;
    objects(*original, "", Json::json_pointer(), found);
    for (const auto& [path, ptr] : found) {
      TempConfig dir;
      Json doc = *original;
      doc[ptr][kUnknown] = 1;
      const fs::path file = dir.write(s.name, doc);
      const std::string error = s.load(file);
      const std::string where = path.empty() ? std::string("(top level)") : path;
      const bool named = error.find(kUnknown) != std::string::npos &&
                         error.find(file.string()) != std::string::npos;
      if (under(path, s.owned_elsewhere)) {
        if (!named) {
          ++owned_let_through;
          std::printf("  owned elsewhere, not refused: %s %s\n", s.name.c_str(), where.c_str());
        }
        continue;
      }
      EXPECT_TRUE(named) << s.name << ": an unknown key in " << where
                         << " is not refused by name: '" << error << "'";
      refused += named ? 1 : 0;
    }
  }
  std::printf("  %d unknown keys refused by name; %d in sections owned elsewhere let through\n",
              refused, owned_let_through);
  EXPECT_GT(refused, 100);
}

TEST(Teams, ABadTeamListIsRefusedNamingTheKey) {
  const auto doc = [](Json teams) { return Json{{"schema", "raf.teams/1"}, {"teams", teams}}; };
  struct Case {
    Json document;
    std::string says;
  };
  for (const Case& c : std::vector<Case>{
           {doc({{{"id", "a"}, {"name", "A"}}, {{"id", "a"}, {"name", "B"}}}),
            "teams.json: teams[1].id: team 'a' is listed twice"},
           {doc({{{"id", "no spaces"}, {"name", "A"}}}), "teams.json: teams[0].id: a team id is"},
           {doc({{{"id", "a"}, {"name", ""}}}), "teams.json: teams[0].name: must be 1..64"},
           {doc({{{"id", "a"}}}), "teams.json: teams[0].name: missing"},
           {doc({{{"id", "a"}, {"name", "A"}, {"colour", "red"}}}),
            "teams.json: teams[0].colour: unknown key"},
           {Json{{"schema", "raf.teams/2"}, {"teams", Json::array()}},
            "teams.json: schema: expected \"raf.teams/1\""},
       }) {
    auto teams = parse_teams(c.document);
    ASSERT_FALSE(teams) << c.document.dump();
    EXPECT_NE(teams.error().message.find(c.says), std::string::npos) << teams.error().message;
  }
  auto shipped = load_teams(config_dir() / "teams.json");
  ASSERT_TRUE(shipped) << shipped.error().message;
  EXPECT_EQ(shipped->teams.size(), 3u);
  EXPECT_EQ(shipped->display_name("alpha"), "Team Alpha");
  EXPECT_EQ(shipped->display_name("delta"), "delta");
  EXPECT_EQ(shipped->display_name(""), "(no team)");
}

}  // namespace
}  // namespace raf
