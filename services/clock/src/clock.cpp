#include "raf/clock/clock.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

namespace raf::clock {

namespace {

constexpr double kNsPerS = 1e9;

std::int64_t seconds_to_ns(double s) {
  return static_cast<std::int64_t>(std::llround(s * kNsPerS));
}

double ns_to_seconds(std::int64_t ns) {
  return static_cast<double>(ns) / kNsPerS;
}

std::string one_decimal(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", s);
  return buf;
}

Outcome refuse(const ClockState& s, std::string why) {
  return Outcome{s, {}, std::move(why)};
}

// splitmix64: spreads (seed, trial, round, run) into a well-mixed RNG seed,
// so that each run's draw depends only on those four numbers.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Uniform index below n from the 64-bit generator (the modulo bias of n <= 4
// against 2^64 is far below anything observable).
std::size_t pick(std::mt19937_64& rng, std::size_t n) {
  return static_cast<std::size_t>(rng() % n);
}

}  // namespace

std::string change_name(const Change& change) {
  struct Namer {
    std::string operator()(const StartTrial&) const { return "start_trial"; }
    std::string operator()(const StopTrial&) const { return "stop_trial"; }
    std::string operator()(const StartRun&) const { return "start_run"; }
    std::string operator()(const StopRun&) const { return "stop_run"; }
    std::string operator()(const SetRound&) const { return "set_round"; }
    std::string operator()(const NextRound&) const { return "next_round"; }
    std::string operator()(const Tick&) const { return "tick"; }
  };
  return std::visit(Namer{}, change);
}

const char* to_string(EventKind kind) {
  switch (kind) {
    case EventKind::TrialStarted:
      return "trial_started";
    case EventKind::TrialStopped:
      return "trial_stopped";
    case EventKind::RunStarted:
      return "run_started";
    case EventKind::RunStopped:
      return "run_stopped";
    case EventKind::RoundSet:
      return "round_set";
  }
  return "?";
}

Outcome Clock::apply(const ClockState& state, const Change& change, std::int64_t now_ns) const {
  struct Dispatch {
    const Clock& c;
    const ClockState& s;
    std::int64_t now;
    Outcome operator()(const StartTrial& t) const { return c.start_trial(s, t, now); }
    Outcome operator()(const StopTrial&) const { return c.stop_trial(s, now, "operator"); }
    Outcome operator()(const StartRun& r) const { return c.start_run(s, r, now); }
    Outcome operator()(const StopRun&) const { return c.stop_run(s, now); }
    Outcome operator()(const SetRound& r) const { return c.set_round(s, r.round, now); }
    Outcome operator()(const NextRound&) const { return c.set_round(s, s.round + 1, now); }
    Outcome operator()(const Tick&) const { return c.tick(s, now); }
  };
  return std::visit(Dispatch{*this, state, now_ns}, change);
}

std::int64_t Clock::trial_duration_ns() const {
  return seconds_to_ns(config_.rules.trial_duration_s);
}

std::int64_t Clock::trial_elapsed_ns(const ClockState& s, std::int64_t now_ns) const {
  std::int64_t e = s.trial_active ? now_ns - s.trial_started_ns : s.trial_elapsed_end_ns;
  return std::clamp<std::int64_t>(e, 0, trial_duration_ns());
}

double Clock::trial_elapsed_s(const ClockState& s, std::int64_t now_ns) const {
  return ns_to_seconds(trial_elapsed_ns(s, now_ns));
}

double Clock::trial_left_s(const ClockState& s, std::int64_t now_ns) const {
  if (s.trial_id == 0) return config_.rules.trial_duration_s;  // nothing started yet: a full slot
  return ns_to_seconds(trial_duration_ns() - trial_elapsed_ns(s, now_ns));
}

double Clock::run_time_s(const ClockState& s, std::int64_t now_ns) const {
  if (!s.run_active) return ns_to_seconds(s.run_time_end_ns);
  // A run never outlasts its trial, even before the Tick that ends both.
  std::int64_t end = std::min(now_ns, s.trial_started_ns + trial_duration_ns());
  return ns_to_seconds(std::max<std::int64_t>(0, end - s.run_started_ns));
}

std::string Clock::incoming_letters(const ClockState& s) {
  std::string out;
  for (const auto& p : s.draw) out += p.type;
  return out;
}

std::vector<DrawnPart> Clock::draw(std::int64_t trial_id, int round, int run) const {
  return draw(config_.draw_seed, trial_id, round, run);
}

std::vector<DrawnPart> Clock::draw(std::uint64_t trial_seed, std::int64_t trial_id, int round,
                                   int run) const {
  if (!config_.fixed_draw.empty()) {
    std::vector<DrawnPart> out;
    const auto& ids = config_.rules.incoming_part_ids;
    for (std::size_t i = 0; i < ids.size() && i < config_.fixed_draw.size(); ++i)
      out.push_back({static_cast<int>(i) + 1, ids[i], std::string(1, config_.fixed_draw[i])});
    return out;
  }
  const auto& rules = config_.rules;
  auto rule_it = rules.draw.find(round);
  DrawRule rule = rule_it != rules.draw.end() ? rule_it->second : DrawRule{{"B"}, {}};
  if (rule.allowed.empty()) rule.allowed = {"B"};
  const std::size_t n = rules.incoming_part_ids.size();
  std::uint64_t seed = mix(trial_seed);
  seed = mix(seed ^ static_cast<std::uint64_t>(trial_id));
  seed = mix(seed ^ static_cast<std::uint64_t>(round));
  seed = mix(seed ^ static_cast<std::uint64_t>(run));
  std::mt19937_64 rng(seed);

  std::vector<std::string> types(n);
  for (auto& t : types) t = rule.allowed[pick(rng, rule.allowed.size())];
  // Every required type goes into its own randomly chosen slot.
  std::vector<std::size_t> slots(n);
  std::iota(slots.begin(), slots.end(), 0);
  for (std::size_t i = n; i > 1; --i) std::swap(slots[i - 1], slots[pick(rng, i)]);
  for (std::size_t i = 0; i < rule.required.size() && i < n; ++i)
    types[slots[i]] = rule.required[i];

  std::vector<DrawnPart> out;
  for (std::size_t i = 0; i < n; ++i)
    out.push_back({static_cast<int>(i) + 1, rules.incoming_part_ids[i], types[i]});
  return out;
}

std::optional<std::string> Clock::round_error(int round) const {
  const int last = config_.rules.last_round();
  const int first = config_.rules.draw.empty() ? 1 : config_.rules.draw.begin()->first;
  if (round >= first && round <= last) return std::nullopt;
  return "round " + std::to_string(round) + " does not exist (rounds " + std::to_string(first) +
         ".." + std::to_string(last) + ")";
}

Outcome Clock::start_trial(const ClockState& s, const StartTrial& c, std::int64_t now) const {
  if (s.trial_active)
    return refuse(s, "trial " + std::to_string(s.trial_id) + " is running: stop_trial first");
  if (c.round)
    if (auto why = round_error(*c.round)) return refuse(s, *why);
  if (c.trial_id && *c.trial_id <= s.trial_id)
    return refuse(s, "trial_id " + std::to_string(*c.trial_id) + " is not after the last trial (" +
                         std::to_string(s.trial_id) + ")");
  if (!c.team.empty() && !config_.teams.find(c.team)) {
    std::string known;
    for (const auto& t : config_.teams.teams) known += (known.empty() ? "" : ", ") + t.id;
    return refuse(s, "unknown team '" + c.team +
                         "' (teams.json: " + (known.empty() ? "no teams" : known) + ")");
  }
  if (!config_.fixed_seed && !c.seed)
    return refuse(s, "start_trial needs a seed from the OS's random source");
  ClockState n;
  n.trial_id = c.trial_id.value_or(s.trial_id + 1);
  n.team = c.team;
  n.trial_seed = config_.fixed_seed ? config_.draw_seed : *c.seed;
  n.rehearsal = config_.fixed_seed || !config_.fixed_draw.empty();
  n.round = c.round.value_or(s.round);
  n.trial_active = true;
  n.trial_started_ns = now;
  return {n, {{EventKind::TrialStarted, now, "operator"}}, std::nullopt};
}

Outcome Clock::stop_trial(const ClockState& s, std::int64_t now, const std::string& reason) const {
  if (!s.trial_active) return refuse(s, "no trial is running");
  // A trial whose time is up ends at its exact end, whenever this is applied.
  std::int64_t end = std::min(now, s.trial_started_ns + trial_duration_ns());
  Outcome out{s, {}, std::nullopt};
  if (s.run_active) {
    out.state.run_active = false;
    out.state.run_time_end_ns = std::max<std::int64_t>(0, end - s.run_started_ns);
    out.events.push_back({EventKind::RunStopped, end, reason});
  }
  out.state.trial_active = false;
  out.state.trial_elapsed_end_ns = end - s.trial_started_ns;
  out.state.trial_expired = reason == "time_up";
  out.events.push_back({EventKind::TrialStopped, end, reason});
  return out;
}

Outcome Clock::start_run(const ClockState& s, const StartRun& c, std::int64_t now) const {
  if (!s.trial_active) return refuse(s, "no trial is running: start_trial first");
  if (c.round && *c.round != s.round)
    return refuse(s, "trial " + std::to_string(s.trial_id) + " is in round " +
                         std::to_string(s.round) + ", not " + std::to_string(*c.round) +
                         ": stop_trial, then start_trial in round " + std::to_string(*c.round));
  if (s.run_active)
    return refuse(s, "run " + std::to_string(s.run) + " is running: stop_run first");
  if (trial_elapsed_ns(s, now) >= trial_duration_ns()) return refuse(s, "the trial's time is up");
  const double spacing = config_.rules.spacing_s(s.round);
  if (spacing > 0 && s.last_run_start_ns) {
    const double since = ns_to_seconds(now - *s.last_run_start_ns);
    if (since < spacing)
      return refuse(s, "start_run refused: round " + std::to_string(s.round) + " needs " +
                           one_decimal(spacing) + " s between run starts; the last run started " +
                           one_decimal(since) + " s ago (wait " + one_decimal(spacing - since) +
                           " s)");
  }
  Outcome out{s, {{EventKind::RunStarted, now, "operator"}}, std::nullopt};
  out.state.run = s.run + 1;
  out.state.run_active = true;
  out.state.run_started_ns = now;
  out.state.run_time_end_ns = 0;
  out.state.last_run_start_ns = now;
  out.state.draw = draw(s.trial_seed, s.trial_id, s.round, out.state.run);
  return out;
}

Outcome Clock::stop_run(const ClockState& s, std::int64_t now) const {
  if (!s.run_active) return refuse(s, "no run is running");
  std::int64_t end = std::min(now, s.trial_started_ns + trial_duration_ns());
  Outcome out{s, {{EventKind::RunStopped, end, "operator"}}, std::nullopt};
  out.state.run_active = false;
  out.state.run_time_end_ns = std::max<std::int64_t>(0, end - s.run_started_ns);
  return out;
}

Outcome Clock::set_round(const ClockState& s, int round, std::int64_t now) const {
  if (s.trial_active)
    return refuse(s, "cannot change the round while trial " + std::to_string(s.trial_id) +
                         " is running: stop_trial first");
  if (auto why = round_error(round)) return refuse(s, *why);
  Outcome out{s, {{EventKind::RoundSet, now, "operator"}}, std::nullopt};
  out.state.round = round;
  return out;
}

Outcome Clock::tick(const ClockState& s, std::int64_t now) const {
  if (!s.trial_active || now - s.trial_started_ns < trial_duration_ns()) return {s, {}, {}};
  return stop_trial(s, now, "time_up");
}

ClockState rebase(const ClockState& s, std::int64_t delta_ns) {
  ClockState r = s;
  r.trial_started_ns += delta_ns;
  r.run_started_ns += delta_ns;
  if (r.last_run_start_ns) *r.last_run_start_ns += delta_ns;
  return r;
}

Json state_to_json(const ClockState& s) {
  Json draw = Json::array();
  for (const auto& p : s.draw) draw.push_back(p);
  return {{"trial_id", s.trial_id},
          {"round", s.round},
          {"trial_active", s.trial_active},
          {"trial_started_ns", s.trial_started_ns},
          {"trial_elapsed_end_ns", s.trial_elapsed_end_ns},
          {"trial_expired", s.trial_expired},
          {"run", s.run},
          {"run_active", s.run_active},
          {"run_started_ns", s.run_started_ns},
          {"run_time_end_ns", s.run_time_end_ns},
          {"last_run_start_ns", s.last_run_start_ns ? Json(*s.last_run_start_ns) : Json(nullptr)},
          {"draw", draw},
          {"team", s.team},
          // A string: a 64-bit seed is not exact as a JSON double.
          {"trial_seed", std::to_string(s.trial_seed)},
          {"rehearsal", s.rehearsal}};
}

Result<ClockState> state_from_json(const Json& j) {
  try {
    JsonReader r(j, "");
    ClockState s;
    s.trial_id = static_cast<std::int64_t>(j.at("trial_id").get<std::int64_t>());
    s.round = r.integer("round");
    s.trial_active = j.at("trial_active").get<bool>();
    s.trial_started_ns = j.at("trial_started_ns").get<std::int64_t>();
    s.trial_elapsed_end_ns = j.at("trial_elapsed_end_ns").get<std::int64_t>();
    s.trial_expired = j.value("trial_expired", false);
    s.run = r.integer("run");
    s.run_active = j.at("run_active").get<bool>();
    s.run_started_ns = j.at("run_started_ns").get<std::int64_t>();
    s.run_time_end_ns = j.at("run_time_end_ns").get<std::int64_t>();
    if (j.contains("last_run_start_ns") && !j["last_run_start_ns"].is_null())
      s.last_run_start_ns = j["last_run_start_ns"].get<std::int64_t>();
    s.team = j.value("team", "");
    s.rehearsal = j.value("rehearsal", false);
    if (j.contains("trial_seed")) {
      const std::string seed = j["trial_seed"].get<std::string>();
      const auto [ptr, ec] = std::from_chars(seed.data(), seed.data() + seed.size(), s.trial_seed);
      if (ec != std::errc() || ptr != seed.data() + seed.size() || seed.empty())
        return make_error("clock state: trial_seed: not a decimal integer");
    }
    for (const auto& p : j.at("draw")) {
      std::string t = p.at("type").get<std::string>();
      if (t.size() != 1) return make_error("draw[].type: expected one letter");
      s.draw.push_back({p.at("slot").get<int>(), p.at("id").get<int>(), t});
    }
    return s;
  } catch (const KeyError& e) {
    return make_error("clock state: " + e.key + ": " + e.reason);
  } catch (const Json::exception& e) {
    return make_error(std::string("clock state: ") + e.what());
  }
}

}  // namespace raf::clock
