// Operator commands from the browser: the token check and the validation of
// POST /api/command bodies, before anything is forwarded to the referee's or
// the clock's command socket. Pure: the caller forwards the request it gets.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "raf/proto/command.hpp"
#include "raf/result.hpp"

namespace raf::web {

enum class CommandTarget { Referee, Clock };
const char* to_string(CommandTarget target);

// A validated command and where it goes (id, seq and stamp are the caller's).
struct RoutedCommand {
  CommandTarget target = CommandTarget::Referee;
  proto::CommandRequest request;
};

// The HTTP status of a refused request: the error's code says which
// (Invalid 400, Refused 403, NotFound 404, TooLarge 413, Unavailable 503,
// anything else 500); its message is what the page shows.
int http_status(ErrorCode code);

// The header the page sends the operator token in.
inline constexpr const char* kTokenHeader = "X-Raf-Token";

// True only for a configured (non-empty) token that equals `given`; the
// comparison takes the same time wherever the first difference is.
bool token_matches(std::string_view expected, std::string_view given);

// The token from a token file's text: surrounding whitespace removed; an
// error when nothing is left.
Result<std::string> token_from_file_text(std::string_view text);

// Parses and validates a body {"command": NAME, "args": {...}, "target"?}.
// Known commands: start_trial, stop_trial, start_run, stop_run, next_round,
// set_round {round} (clock); score {delta, reason} (referee); status (needs
// "target" since both answer it).
Result<RoutedCommand> parse_command_body(std::string_view body);

// The command names the page may send, for /api/commands and error messages.
std::vector<std::string> known_commands();

}  // namespace raf::web
