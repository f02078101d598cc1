// The referee's rules engine driven by any sequence of changes: frames with
// parts in and between zones, ticks, run and trial starts and stops, manual
// scores, resets, time that jumps or goes back. Properties: nothing crashes;
// a refused change leaves the state as it was; time never goes back; no part
// ever holds more than 3 points; and the journal's JSON forms of every state
// and change read back equal (so a resume after a crash is exact).
#include <array>
#include <cstdint>

#include "../referee/engine_env.hpp"
#include "fuzz_input.hpp"
#include "raf/referee/engine.hpp"
#include "raf/runtime.hpp"

namespace {

using namespace raf;
using namespace raf::referee;
using raf::fuzz::broken;

constexpr std::int64_t kT0 = 1'765'678'000'000'000'000;
constexpr std::int64_t kMs = 1'000'000;

const raf::test::EngineEnv& env() {
  static const raf::test::EngineEnv e(2.0);  // short, so short inputs reach the machines' outputs
  return e;
}

// A point near a zone's centre (most inputs), or anywhere on or off the field.
SeenPart seen_part(raf::fuzz::Input& in) {
  SeenPart p;
  p.id = (in.byte() & 8) ? in.in_range(0, 100) : 40 + in.byte() % 8;
  const auto& zones = env().field.zones;
  if (in.byte() % 4 != 0 && !zones.empty()) {
    const auto c = zones[in.byte() % zones.size()].center();
    p.x_mm = c.x() + in.in_range(-60, 60);
    p.y_mm = c.y() + in.in_range(-60, 60);
  } else {
    p.x_mm = in.in_range(-30000, 30000) / 10.0;
    p.y_mm = in.in_range(-30000, 30000) / 10.0;
  }
  return p;
}

std::vector<proto::DrawnPart> draw(raf::fuzz::Input& in) {
  static const std::array<const char*, 3> kTypes{"R", "G", "B"};
  std::vector<proto::DrawnPart> d;
  const int n = in.byte() % 6;
  for (int i = 0; i < n; ++i) {
    d.push_back({1 + in.byte() % 5, 40 + in.byte() % 9, kTypes[in.byte() % 3]});
  }
  return d;
}

ChangeBody next_change(raf::fuzz::Input& in, std::int64_t& t) {
  const auto op = in.byte() % 10;
  // Mostly forward by up to 2.5 s, sometimes back (a late or reordered frame).
  t += (in.byte() % 16 == 0) ? -in.in_range(0, 5000) * kMs : in.in_range(0, 2500) * kMs;
  switch (op) {
    case 0:
    case 1:
    case 2: {
      DetectionsFrame f{t, {}, std::nullopt};
      for (int n = in.byte() % 6; n > 0; --n) f.parts.push_back(seen_part(in));
      return f;
    }
    case 3:
      return Tick{t};
    case 4:
      return RunStarted{t, 0, 1 + in.byte() % 4, in.byte() % 3, draw(in)};
    case 5:
      return RunStopped{t};
    case 6:
      return TrialStarted{t, in.byte() % 3, in.in_range(0, 4)};
    case 7:
      return TrialStopped{t};
    case 8:
      return ManualScore{t, in.in_range(-3, 3), std::string(in.text(16)), "fuzz"};
    default:
      return (in.byte() & 1) ? ChangeBody{ResetRun{t, "fuzz"}} : RoundSet{t, in.byte() % 5};
  }
}

void check_journal_forms(const State& s, const Change& c) {
  const auto state_back = state_from_json(state_to_json(s));
  if (!state_back || !(*state_back == s)) broken("a state does not read back from its JSON");
  const auto change_back = change_from_json(change_to_json(c));
  if (!change_back || change_back->origin != c.origin || !(change_back->body == c.body))
    broken("a change does not read back from its JSON");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  raf::fuzz::Input in(data, size);
  const Context ctx{env().field, env().rules};
  State s;
  std::int64_t t = kT0;
  for (int steps = 0; !in.empty() && steps < 200; ++steps) {
    const Change c{"fuzz", next_change(in, t)};
    const auto applied = apply(s, c, ctx);
    if (applied.rejected && !(applied.state == s)) broken("a refused change changed the state");
    if (applied.state.now_ns < s.now_ns) broken("time went back");
    for (const auto& p : applied.state.parts)
      if (p.points < 0 || p.points > 3) broken("a part holds more than 3 points");
    check_journal_forms(applied.state, c);
    s = applied.state;
  }
  return 0;
}
