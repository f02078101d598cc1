#include "raf/web/commands.hpp"

#include <algorithm>
#include <functional>
#include <optional>
#include <set>

#include "raf/teams.hpp"

namespace raf::web {

namespace {

using Json = nlohmann::json;
using ArgsCheck = std::function<std::optional<std::string>(const Json& args)>;

struct CommandSpec {
  std::string name;
  CommandTarget target;
  std::set<std::string> allowed_args;
  ArgsCheck check;  // nullopt when the args are fine, else "args.key: reason"
};

constexpr std::size_t kMaxReasonChars = 200;
constexpr int kMaxScoreDelta = 10;
constexpr int kRounds = 3;

std::optional<std::string> check_score(const Json& args) {
  auto delta = args.find("delta");
  if (delta == args.end()) return "args.delta: missing (an integer, e.g. 1 or -1)";
  if (!delta->is_number_integer()) return "args.delta: must be an integer";
  auto d = delta->get<long long>();
  if (d == 0 || d > kMaxScoreDelta || d < -kMaxScoreDelta)
    return "args.delta: must be a non-zero integer within +-" + std::to_string(kMaxScoreDelta);
  auto reason = args.find("reason");
  if (reason == args.end() || !reason->is_string())
    return "args.reason: missing (every manual score change needs a reason)";
  auto text = reason->get<std::string>();
  if (text.find_first_not_of(" \t\r\n") == std::string::npos)
    return "args.reason: must not be empty";
  if (text.size() > kMaxReasonChars)
    return "args.reason: longer than " + std::to_string(kMaxReasonChars) + " characters";
  return std::nullopt;
}

// The clock checks the team against teams.json; here only its form.
std::optional<std::string> check_team(const Json& args) {
  auto team = args.find("team");
  if (team == args.end()) return std::nullopt;
  if (!team->is_string()) return "args.team: must be a string (a teams.json id)";
  if (auto why = team_id_error(team->get<std::string>()); !why.empty()) return "args.team: " + why;
  return std::nullopt;
}

std::optional<std::string> check_round(const Json& args) {
  auto round = args.find("round");
  if (round == args.end() || !round->is_number_integer()) return "args.round: missing integer";
  auto r = round->get<long long>();
  if (r < 1 || r > kRounds) return "args.round: must be 1.." + std::to_string(kRounds);
  return std::nullopt;
}

const std::vector<CommandSpec>& specs() {
  static const std::vector<CommandSpec> table = {
      {"start_trial", CommandTarget::Clock, {"team"}, check_team},
      {"stop_trial", CommandTarget::Clock, {}, nullptr},
      {"start_run", CommandTarget::Clock, {}, nullptr},
      {"stop_run", CommandTarget::Clock, {}, nullptr},
      {"next_round", CommandTarget::Clock, {}, nullptr},
      {"set_round", CommandTarget::Clock, {"round"}, check_round},
      {"score", CommandTarget::Referee, {"delta", "reason"}, check_score},
      {"status", CommandTarget::Referee, {}, nullptr},
      {"status", CommandTarget::Clock, {}, nullptr},
  };
  return table;
}

std::optional<CommandTarget> target_from_name(const std::string& name) {
  if (name == "referee") return CommandTarget::Referee;
  if (name == "clock") return CommandTarget::Clock;
  return std::nullopt;
}

Error bad_request(std::string message) {
  return Error{std::move(message), ErrorCode::Invalid};
}

// The spec for a name (and target when given); ambiguous names need a target.
Result<const CommandSpec*> find_spec(const std::string& name, std::optional<CommandTarget> target) {
  std::vector<const CommandSpec*> matches;
  for (const auto& s : specs())
    if (s.name == name && (!target || s.target == *target)) matches.push_back(&s);
  if (matches.empty()) {
    std::string known;
    for (const auto& k : known_commands()) known += (known.empty() ? "" : ", ") + k;
    return bad_request("command: unknown command '" + name + "' (known: " + known + ")");
  }
  if (matches.size() > 1)
    return bad_request("target: '" + name + "' needs a target, \"referee\" or \"clock\"");
  return matches.front();
}

std::optional<std::string> check_args(const CommandSpec& spec, const Json& args) {
  for (const auto& [key, value] : args.items())
    if (!spec.allowed_args.count(key))
      return "args." + key + ": unknown argument for '" + spec.name + "'";
  return spec.check ? spec.check(args) : std::nullopt;
}

}  // namespace

const char* to_string(CommandTarget target) {
  return target == CommandTarget::Referee ? "referee" : "clock";
}

bool token_matches(std::string_view expected, std::string_view given) {
  if (expected.empty()) return false;
  // Fold the length difference into the result so that every byte of the
  // expected token is compared whatever was given.
  unsigned char diff = expected.size() == given.size() ? 0 : 1;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    unsigned char g = i < given.size() ? static_cast<unsigned char>(given[i]) : 0;
    diff |= static_cast<unsigned char>(expected[i]) ^ g;
  }
  return diff == 0;
}

int http_status(ErrorCode code) {
  switch (code) {
    case ErrorCode::Invalid:
      return 400;
    case ErrorCode::Refused:
      return 403;
    case ErrorCode::NotFound:
      return 404;
    case ErrorCode::TooLarge:
      return 413;
    case ErrorCode::Unavailable:
      return 503;
    case ErrorCode::Failed:
    case ErrorCode::Config:
      return 500;
  }
  return 500;
}

Result<std::string> token_from_file_text(std::string_view text) {
  const char* ws = " \t\r\n";
  auto first = text.find_first_not_of(ws);
  if (first == std::string_view::npos)
    return make_error("the token file is empty", ErrorCode::Config);
  auto last = text.find_last_not_of(ws);
  return std::string(text.substr(first, last - first + 1));
}

std::vector<std::string> known_commands() {
  std::vector<std::string> names;
  for (const auto& s : specs())
    if (std::find(names.begin(), names.end(), s.name) == names.end()) names.push_back(s.name);
  return names;
}

Result<RoutedCommand> parse_command_body(std::string_view body) {
  Json doc = Json::parse(body, nullptr, false);
  if (doc.is_discarded()) return bad_request("body: not valid JSON");
  if (!doc.is_object()) return bad_request("body: expected a JSON object");
  for (const auto& [key, value] : doc.items())
    if (key != "command" && key != "args" && key != "target")
      return bad_request(key + ": unknown field (expected command, args, target)");
  auto command = doc.find("command");
  if (command == doc.end() || !command->is_string())
    return bad_request("command: missing (a string, e.g. \"start_run\")");
  std::optional<CommandTarget> target;
  if (auto t = doc.find("target"); t != doc.end()) {
    if (!t->is_string() || !(target = target_from_name(t->get<std::string>())))
      return bad_request("target: must be \"referee\" or \"clock\"");
  }
  Json args = Json::object();
  if (auto a = doc.find("args"); a != doc.end()) {
    if (!a->is_object()) return bad_request("args: expected a JSON object");
    args = *a;
  }
  auto spec = find_spec(command->get<std::string>(), target);
  if (!spec) return spec.error();
  const CommandSpec& s = **spec;
  if (auto problem = check_args(s, args)) return bad_request(*problem);
  RoutedCommand out;
  out.target = s.target;
  out.request.command = s.name;
  out.request.args = args;
  return out;
}

}  // namespace raf::web
