// The event's teams (config/teams.json), parsed strictly as the rules are:
// a key nobody reads is an error naming it and the file, so that a typo
// cannot be a team that silently is not there. The clock refuses a trial for
// a team that is not listed; the referee and the standings name each trial's
// team by its id.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "raf/json_file.hpp"
#include "raf/result.hpp"

namespace raf {

struct Team {
  std::string id;    // short and stable: what the operator types and the journal keeps
  std::string name;  // what the big screen shows
  bool operator==(const Team&) const = default;
};

struct Teams {
  std::vector<Team> teams;
  const Team* find(const std::string& id) const;
  // The name shown for a trial's team id: its name, the id when unlisted,
  // "(no team)" for a trial started without one.
  std::string display_name(const std::string& id) const;
  bool operator==(const Teams&) const = default;
};

// Why `id` cannot name a team ("" when it can): 1..32 of [A-Za-z0-9_-].
std::string team_id_error(const std::string& id);

// Parses a teams document; errors are "<where>: <key path>: <reason>".
Result<Teams> parse_teams(const Json& document, const std::string& where = "teams.json");
Result<Teams> load_teams(const std::filesystem::path& file);

}  // namespace raf
