// JSON forms of changes (type-tagged) and of the whole state, for the journal.
#include "raf/proto/codec.hpp"
#include "raf/referee/engine.hpp"

#include <utility>

namespace raf::referee {

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(SeenPart, id, x_mm, y_mm)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(DetectionsFrame, t_ns, parts, reprojection_error_px,
                                                camera_id, frame)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(TrialStarted, t_ns, trial_id, round, team)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(TrialStopped, t_ns)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunStarted, t_ns, trial_id, round, run, draw, team,
                                                draw_seed, rehearsal)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunStopped, t_ns, run_time_s)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RoundSet, t_ns, round)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ManualScore, t_ns, delta, reason, by)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(ResetRun, t_ns, by)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Tick, t_ns, run_time_s)

NLOHMANN_JSON_SERIALIZE_ENUM(PartStatus, {{PartStatus::Unassigned, "Unassigned"},
                                          {PartStatus::OnField, "OnField"},
                                          {PartStatus::OnProcess, "OnProcess"},
                                          {PartStatus::Done, "Done"}})

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(Part, id, slot, initial_type, type, status, x_mm,
                                                y_mm, zone, placed_zone, rest_x_mm, rest_y_mm,
                                                rest_since_ns, resting, machine, ready_at_ns,
                                                scored_stages, arrival_s, points)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(RunRecord, trial_id, team, round, run, score,
                                                delivered, time_s, started_ns, stopped_ns)
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(State, round, trial_id, trial_active,
                                                trial_started_ns, team, run, run_active,
                                                run_started_ns, run_stopped_ns, last_run_start_ns,
                                                now_ns, manual_adjustment, parts, last_run,
                                                best_runs, reprojection_error_px, last_frame,
                                                journal_seq)

namespace {

// Every change type names itself (kKind); no two may share a name, or the
// journal could not tell them apart.
template <std::size_t... I>
constexpr bool kinds_are_distinct(std::index_sequence<I...>) {
  constexpr std::string_view kinds[] = {std::variant_alternative_t<I, ChangeBody>::kKind...};
  for (std::size_t a = 0; a < sizeof...(I); ++a)
    for (std::size_t b = a + 1; b < sizeof...(I); ++b)
      if (kinds[a] == kinds[b]) return false;
  return true;
}
static_assert(kinds_are_distinct(std::make_index_sequence<std::variant_size_v<ChangeBody>>{}),
              "two change types share a kKind");

template <std::size_t I = 0>
Result<ChangeBody> body_from_json(const std::string& kind, const Json& j) {
  if constexpr (I < std::variant_size_v<ChangeBody>) {
    using Body = std::variant_alternative_t<I, ChangeBody>;
    if (kind == Body::kKind) return ChangeBody{j.get<Body>()};
    return body_from_json<I + 1>(kind, j);
  } else {
    return make_error("unknown change kind '" + kind + "'");
  }
}

}  // namespace

std::string change_kind(const Change& change) {
  return std::visit([](const auto& c) { return std::string(c.kKind); }, change.body);
}

Json change_to_json(const Change& change) {
  Json j = std::visit([](const auto& c) { return Json(c); }, change.body);
  j["kind"] = change_kind(change);
  j["origin"] = change.origin;
  return j;
}

Result<Change> change_from_json(const Json& j) {
  try {
    Change change;
    change.origin = j.value("origin", "");
    auto body = body_from_json(j.at("kind").get<std::string>(), j);
    if (!body) return body.error();
    change.body = std::move(*body);
    return change;
  } catch (const Json::exception& e) {
    return make_error(std::string("change: ") + e.what());
  }
}

Json state_to_json(const State& state) {
  return Json(state);
}

Result<State> state_from_json(const Json& j) {
  try {
    return j.get<State>();
  } catch (const Json::exception& e) {
    return make_error(std::string("state: ") + e.what());
  }
}

}  // namespace raf::referee
