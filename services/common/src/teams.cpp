#include "raf/teams.hpp"

#include <algorithm>

namespace raf {

namespace {

constexpr std::size_t kMaxIdChars = 32;
constexpr std::size_t kMaxNameChars = 64;
// More than any event has; a bound so that a generated file cannot be huge.
constexpr std::size_t kMaxTeams = 256;

bool id_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '-';
}

Team parse_team(const JsonReader& r) {
  r.only_keys({"id", "name"});
  Team t;
  t.id = r.string("id");
  if (const auto why = team_id_error(t.id); !why.empty()) r.at("id").fail(why);
  t.name = r.string("name");
  if (t.name.empty() || t.name.size() > kMaxNameChars)
    r.at("name").fail("must be 1.." + std::to_string(kMaxNameChars) + " characters");
  return t;
}

Teams parse(const JsonReader& r) {
  r.only_keys({"schema", "teams"});
  if (r.string("schema") != "raf.teams/1") r.at("schema").fail("expected \"raf.teams/1\"");
  const JsonReader list = r.at("teams");
  if (!list.json().is_array()) list.fail("expected an array of {id, name}");
  if (list.size() > kMaxTeams) list.fail("at most " + std::to_string(kMaxTeams) + " teams");
  Teams out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    Team t = parse_team(list.at(i));
    if (out.find(t.id)) list.at(i).at("id").fail("team '" + t.id + "' is listed twice");
    out.teams.push_back(std::move(t));
  }
  return out;
}

}  // namespace

std::string team_id_error(const std::string& id) {
  if (id.empty() || id.size() > kMaxIdChars || !std::all_of(id.begin(), id.end(), id_char))
    return "a team id is 1.." + std::to_string(kMaxIdChars) + " of A-Z a-z 0-9 _ -";
  return "";
}

const Team* Teams::find(const std::string& id) const {
  auto it = std::find_if(teams.begin(), teams.end(), [&](const Team& t) { return t.id == id; });
  return it == teams.end() ? nullptr : &*it;
}

std::string Teams::display_name(const std::string& id) const {
  if (id.empty()) return "(no team)";
  const Team* t = find(id);
  return t ? t->name : id;
}

Result<Teams> parse_teams(const Json& document, const std::string& where) {
  return parse_json<Teams>(document, where, [](const JsonReader& r) { return parse(r); });
}

Result<Teams> load_teams(const std::filesystem::path& file) {
  return parse_json_file<Teams>(file, [](const JsonReader& r) { return parse(r); });
}

}  // namespace raf
