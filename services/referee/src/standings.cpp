#include "raf/referee/standings.hpp"

#include <algorithm>
#include <cstdio>
#include <set>
#include <sstream>

namespace raf::referee {

namespace {

std::string fixed(double v, int decimals) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Assigns competition ranks (1, 1, 3) over entries already sorted best first.
template <class Entry, class Better>
void rank(std::vector<Entry>& entries, Better better) {
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const bool tied = i > 0 && !better(entries[i - 1], entries[i]);
    entries[i].rank = tied ? entries[i - 1].rank : static_cast<int>(i) + 1;
  }
}

// The sums of a team's best runs as one record, so that the rules' ranking
// of runs ranks the sums too.
RunRecord sums(const TeamStanding& t) {
  RunRecord r;
  r.score = t.score;
  r.delivered = t.delivered;
  r.time_s = t.time_s;
  return r;
}

// The CSV field, quoted when it holds a separator, a quote or a line break.
std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

Json run_json(const RunRecord& r) {
  return {{"trial_id", r.trial_id},
          {"run", r.run},
          {"score", r.score},
          {"delivered", r.delivered},
          {"time_s", r.time_s}};
}

}  // namespace

Standings compute_standings(const std::vector<RunRecord>& runs, const Teams& teams,
                            const Rules& rules) {
  Standings out;
  for (const auto& [round, rule] : rules.draw) out.rounds.push_back(round);
  const auto& tb = rules.tie_break;
  std::map<std::string, TeamStanding> by_team;
  for (const auto& t : teams.teams) {
    by_team[t.id].team = t.id;
    by_team[t.id].name = t.name;
  }
  std::map<std::pair<int, std::string>, RoundEntry> round_best;
  for (const auto& r : runs) {
    auto& t = by_team[r.team];
    if (t.name.empty()) {
      t.team = r.team;
      t.name = teams.display_name(r.team);
    }
    ++t.runs;
    t.mean_score += r.score;
    t.mean_time_s += r.time_s;
    t.parts_delivered += r.delivered;
    auto& entry = round_best[{r.round, r.team}];
    if (entry.runs == 0 || better_run(r, entry.best, tb)) entry.best = r;
    entry.team = r.team;
    ++entry.runs;
  }
  // Each team's best run of each round, and of the event.
  for (const auto& [key, entry] : round_best) {
    auto& t = by_team[key.second];
    t.best_per_round[key.first] = entry.best;
    t.score += entry.best.score;
    t.delivered += entry.best.delivered;
    t.time_s += entry.best.time_s;
  }
  for (auto& [id, t] : by_team) {
    if (t.runs == 0) continue;
    t.mean_score /= t.runs;
    t.mean_time_s /= t.runs;
    const RunRecord* best = nullptr;
    for (const auto& [round, r] : t.best_per_round)
      if (!best || better_run(r, *best, tb)) best = &r;
    t.best_score = best->score;
    t.best_time_s = best->time_s;
  }
  for (int round : out.rounds) {
    RoundStanding rs{round, {}};
    for (const auto& [key, entry] : round_best)
      if (key.first == round) rs.entries.push_back(entry);
    const auto better = [&](const RoundEntry& a, const RoundEntry& b) {
      return better_run(a.best, b.best, tb);
    };
    std::stable_sort(rs.entries.begin(), rs.entries.end(), better);
    rank(rs.entries, better);
    out.per_round.push_back(std::move(rs));
  }
  std::vector<TeamStanding> ranked, idle;
  for (auto& [id, t] : by_team) (t.runs > 0 ? ranked : idle).push_back(std::move(t));
  const auto better = [&](const TeamStanding& a, const TeamStanding& b) {
    return better_run(sums(a), sums(b), tb);
  };
  std::stable_sort(ranked.begin(), ranked.end(), better);
  rank(ranked, better);
  out.overall = std::move(ranked);
  out.overall.insert(out.overall.end(), idle.begin(), idle.end());
  return out;
}

Json standings_to_json(const Standings& s) {
  Json out = {{"rounds", s.rounds}, {"per_round", Json::array()}, {"overall", Json::array()}};
  for (const auto& rs : s.per_round) {
    Json entries = Json::array();
    for (const auto& e : rs.entries) {
      Json j = run_json(e.best);
      j["rank"] = e.rank;
      j["team"] = e.team;
      j["runs"] = e.runs;
      entries.push_back(j);
    }
    out["per_round"].push_back({{"round", rs.round}, {"entries", entries}});
  }
  for (const auto& t : s.overall) {
    Json best = Json::object();
    for (const auto& [round, r] : t.best_per_round) best[std::to_string(round)] = run_json(r);
    out["overall"].push_back({{"rank", t.rank == 0 ? Json(nullptr) : Json(t.rank)},
                              {"team", t.team},
                              {"name", t.name},
                              {"score", t.score},
                              {"delivered", t.delivered},
                              {"time_s", t.time_s},
                              {"best_per_round", best},
                              {"runs", t.runs},
                              {"best_score", t.best_score},
                              {"mean_score", t.mean_score},
                              {"parts_delivered", t.parts_delivered},
                              {"mean_time_s", t.mean_time_s},
                              {"best_time_s", t.best_time_s}});
  }
  return out;
}

std::string standings_to_text(const Standings& s) {
  std::ostringstream o;
  char line[256];
  o << "overall (sum of each round's best run)\n";
  std::snprintf(line, sizeof line, "%-4s %-24s %5s %9s %8s %4s %5s %6s %5s", "rank", "team",
                "score", "delivered", "time_s", "runs", "best", "mean", "parts");
  o << line;
  for (int round : s.rounds) o << "  r" << round;
  o << "\n";
  for (const auto& t : s.overall) {
    const std::string rank = t.rank == 0 ? "-" : std::to_string(t.rank);
    std::snprintf(line, sizeof line, "%-4s %-24s %5d %9d %8.1f %4d %5d %6.2f %5d", rank.c_str(),
                  t.name.substr(0, 24).c_str(), t.score, t.delivered, t.time_s, t.runs,
                  t.best_score, t.mean_score, t.parts_delivered);
    o << line;
    for (int round : s.rounds) {
      auto it = t.best_per_round.find(round);
      std::snprintf(line, sizeof line, " %3s",
                    it == t.best_per_round.end() ? "-" : std::to_string(it->second.score).c_str());
      o << line;
    }
    o << "\n";
  }
  for (const auto& rs : s.per_round) {
    o << "round " << rs.round << " (best run of each team)\n";
    if (rs.entries.empty()) o << "  no finished run\n";
    for (const auto& e : rs.entries) {
      std::snprintf(line, sizeof line,
                    "  %-3d %-24s score %d, delivered %d, %.1f s (trial %lld run %d; %d runs)\n",
                    e.rank, e.team.empty() ? "(no team)" : e.team.c_str(), e.best.score,
                    e.best.delivered, e.best.time_s, static_cast<long long>(e.best.trial_id),
                    e.best.run, e.runs);
      o << line;
    }
  }
  return o.str();
}

std::string standings_to_csv(const Standings& s) {
  std::ostringstream o;
  o << "scope,rank,team,name,score,delivered,time_s,runs,best_score,mean_score,parts_delivered,"
       "mean_time_s,trial_id,run\n";
  for (const auto& t : s.overall) {
    o << "overall," << (t.rank == 0 ? "" : std::to_string(t.rank)) << "," << csv_field(t.team)
      << "," << csv_field(t.name) << "," << t.score << "," << t.delivered << ","
      << fixed(t.time_s, 3) << "," << t.runs << "," << t.best_score << "," << fixed(t.mean_score, 3)
      << "," << t.parts_delivered << "," << fixed(t.mean_time_s, 3) << ",,\n";
  }
  for (const auto& rs : s.per_round) {
    for (const auto& e : rs.entries) {
      o << "round " << rs.round << "," << e.rank << "," << csv_field(e.team) << ","
        << csv_field(e.team) << "," << e.best.score << "," << e.best.delivered << ","
        << fixed(e.best.time_s, 3) << "," << e.runs << ",,,,," << e.best.trial_id << ","
        << e.best.run << "\n";
    }
  }
  return o.str();
}

}  // namespace raf::referee
