#include "raf/referee/history.hpp"

#include <cstdio>
#include <sstream>

namespace raf::referee {

namespace {

std::string seconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", s);
  return buf;
}

Json run_json(const RunRecord& r) {
  return {{"trial_id", r.trial_id},   {"run", r.run},      {"team", r.team}, {"score", r.score},
          {"delivered", r.delivered}, {"time_s", r.time_s}};
}

}  // namespace

History summarize(std::vector<TrialRow> trials, const std::vector<TieBreak>& tie_break) {
  History h;
  h.trials = std::move(trials);
  for (auto& t : h.trials) {
    RunRow* best = nullptr;
    for (auto& row : t.runs) {
      row.best_of_trial = false;
      if (!best || better_run(row.run, best->run, tie_break)) best = &row;
      auto it = h.best_per_round.find(row.run.round);
      if (it == h.best_per_round.end() || better_run(row.run, it->second, tie_break))
        h.best_per_round[row.run.round] = row.run;
    }
    if (best) best->best_of_trial = true;
  }
  return h;
}

Json history_to_json(const History& h) {
  Json out = {{"trials", Json::array()}, {"best_per_round", Json::array()}};
  for (const auto& t : h.trials) {
    Json runs = Json::array();
    for (const auto& r : t.runs) {
      runs.push_back({{"round", r.run.round},
                      {"run", r.run.run},
                      {"score", r.run.score},
                      {"delivered", r.run.delivered},
                      {"time_s", r.run.time_s},
                      {"best", r.best_of_trial}});
    }
    out["trials"].push_back(
        {{"trial_id", t.trial_id}, {"team", t.team}, {"round", t.round}, {"runs", runs}});
  }
  for (const auto& [round, r] : h.best_per_round) {
    Json best = run_json(r);
    best["round"] = round;
    out["best_per_round"].push_back(best);
  }
  out["manual_changes"] = Json::array();
  for (const auto& a : h.manual_changes) {
    out["manual_changes"].push_back({{"journal_seq", a.journal_seq},
                                     {"type", a.type},
                                     {"points", a.points},
                                     {"by", a.by},
                                     {"reason", a.reason},
                                     {"trial_id", a.trial_id},
                                     {"run", a.run}});
  }
  return out;
}

std::string history_to_text(const History& h) {
  std::ostringstream out;
  for (const auto& t : h.trials) {
    out << "trial " << t.trial_id << " (round " << t.round
        << (t.team.empty() ? "" : ", team " + t.team) << ")"
        << (t.stopped_ns == 0 ? " running or interrupted" : "") << "\n";
    if (t.runs.empty()) out << "  no finished run\n";
    for (const auto& r : t.runs) {
      out << "  run " << r.run.run << " round " << r.run.round << ": score " << r.run.score
          << ", delivered " << r.run.delivered << ", " << seconds(r.run.time_s) << " s"
          << (r.best_of_trial ? "  <- best" : "") << "\n";
    }
  }
  out << "best run per round:\n";
  if (h.best_per_round.empty()) out << "  none yet\n";
  for (const auto& [round, r] : h.best_per_round) {
    out << "  round " << round << ": trial " << r.trial_id
        << (r.team.empty() ? "" : " (" + r.team + ")") << " run " << r.run << ", score " << r.score
        << ", delivered " << r.delivered << ", " << seconds(r.time_s) << " s\n";
  }
  out << "manual changes:\n";
  if (h.manual_changes.empty()) out << "  none\n";
  for (const auto& a : h.manual_changes) {
    out << "  journal " << a.journal_seq << ": trial " << a.trial_id << " run " << a.run << " "
        << a.type;
    if (a.type == "manual_score") out << " " << (a.points > 0 ? "+" : "") << a.points;
    out << " by " << (a.by.empty() ? "(unknown)" : a.by);
    if (!a.reason.empty()) out << ": \"" << a.reason << "\"";
    out << "\n";
  }
  return out.str();
}

}  // namespace raf::referee
