// The journal's history of trials and runs, summarised for people
// (`raf-referee history`) and for tools (`--json`): each trial's runs, the
// best of each trial and the best run of each round by the rules' ranking.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "raf/referee/journal.hpp"

namespace raf::referee {

struct History {
  std::vector<TrialRow> trials;
  std::map<int, RunRecord> best_per_round;
  std::vector<AuditRow> manual_changes;  // who changed what by hand, and why
};

// Marks each trial's best run and finds each round's, with the rules' tie-break.
History summarize(std::vector<TrialRow> trials, const std::vector<TieBreak>& tie_break);
Json history_to_json(const History& history);
std::string history_to_text(const History& history);

}  // namespace raf::referee
