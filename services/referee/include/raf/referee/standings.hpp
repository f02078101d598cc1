// An event's standings from its finished runs: per round, each team's best
// run (higher score, then the rules' tie-break); overall, the sum over the
// rounds of each team's best run, ranked the same way on the sums (the
// rules: ties go to the parts in the outgoing warehouse, then the shortest
// time, each summed over the rounds' best runs). Teams that tie on every
// criterion share a rank. Pure: the runs come from the journal's history.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "raf/referee/engine.hpp"
#include "raf/teams.hpp"

namespace raf::referee {

struct RoundEntry {
  int rank = 0;
  std::string team;
  RunRecord best;
  int runs = 0;  // runs of the team in this round
};

struct RoundStanding {
  int round = 1;
  std::vector<RoundEntry> entries;  // by rank
};

struct TeamStanding {
  int rank = 0;  // 0: no finished run yet (listed last)
  std::string team;
  std::string name;
  // Over the rounds' best runs: what the ranking compares.
  int score = 0;
  int delivered = 0;
  double time_s = 0;
  std::map<int, RunRecord> best_per_round;
  // Over every finished run of the team.
  int runs = 0;
  int best_score = 0;
  double mean_score = 0;
  int parts_delivered = 0;
  double mean_time_s = 0;
  double best_time_s = 0;  // the time of its best run overall
};

struct Standings {
  std::vector<int> rounds;  // the rules' rounds
  std::vector<RoundStanding> per_round;
  std::vector<TeamStanding> overall;  // by rank
};

// Every listed team appears overall, with or without runs; runs of a team
// that is not listed (or of no team) are ranked under their id as given.
Standings compute_standings(const std::vector<RunRecord>& runs, const Teams& teams,
                            const Rules& rules);

Json standings_to_json(const Standings& standings);
std::string standings_to_text(const Standings& standings);
// One row per team and round ("overall" for the sums), with a header.
std::string standings_to_csv(const Standings& standings);

}  // namespace raf::referee
