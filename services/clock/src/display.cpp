#include "raf/clock/display.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

namespace raf::clock {

namespace {

std::string fixed1(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

// ASCII on purpose: it survives every terminal, locale and tmux capture.
const std::map<char, std::array<const char*, 5>>& font() {
  static const std::map<char, std::array<const char*, 5>> f = {
      {'0', {" ### ", "#   #", "#   #", "#   #", " ### "}},
      {'1', {"  #  ", " ##  ", "  #  ", "  #  ", " ### "}},
      {'2', {" ### ", "#   #", "  ## ", " #   ", "#####"}},
      {'3', {"#### ", "    #", " ### ", "    #", "#### "}},
      {'4', {"#   #", "#   #", "#####", "    #", "    #"}},
      {'5', {"#####", "#    ", "#### ", "    #", "#### "}},
      {'6', {" ### ", "#    ", "#### ", "#   #", " ### "}},
      {'7', {"#####", "    #", "   # ", "  #  ", "  #  "}},
      {'8', {" ### ", "#   #", " ### ", "#   #", " ### "}},
      {'9', {" ### ", "#   #", " ####", "    #", " ### "}},
      {':', {"     ", "  #  ", "     ", "  #  ", "     "}},
      {'.', {"     ", "     ", "     ", "     ", "  #  "}},
      {'-', {"     ", "     ", "#####", "     ", "     "}},
  };
  return f;
}

const char* ansi_of(const std::string& color) {
  if (color == "Red") return "\x1b[41;97m";
  if (color == "Green") return "\x1b[42;30m";
  if (color == "Blue") return "\x1b[44;97m";
  if (color == "White") return "\x1b[47;30m";
  return "\x1b[0m";
}

std::string part_cell(const proto::DisplayPart& p, bool color) {
  char buf[64];
  std::string arrival = p.arrival_s ? fixed1(*p.arrival_s) + " s" : "-";
  std::snprintf(buf, sizeof buf, " %2d %-5s %-10s %8s ", p.id, p.color.c_str(), p.state.c_str(),
                arrival.c_str());
  if (!color) return buf;
  return std::string(ansi_of(p.color)) + buf + "\x1b[0m";
}

std::string center(const std::string& s, int width) {
  int pad = std::max(0, (width - static_cast<int>(s.size())) / 2);
  return std::string(static_cast<std::size_t>(pad), ' ') + s;
}

}  // namespace

bool DatagramFilter::offer(const proto::ClockState& d, std::int64_t now_ns) {
  if (latest_) {
    const bool newer_seq = d.seq > latest_->seq;
    const bool restarted = d.seq < latest_->seq && d.stamp_ns > latest_->stamp_ns;
    if (!newer_seq && !restarted) {
      if (!stale_since_ns_) stale_since_ns_ = now_ns;
      if (now_ns - *stale_since_ns_ < resync_ns_) {
        ++stale_;
        return false;
      }
      ++resyncs_;  // what is held is not being confirmed: the sender moved on
    } else if (newer_seq) {
      missing_ += d.seq - latest_->seq - 1;
    }
  }
  stale_since_ns_.reset();
  latest_ = d;
  ++accepted_;
  return true;
}

Result<proto::ClockState> read_display_datagram(std::string_view bytes,
                                                const std::optional<VerifyKey>& key) {
  std::string_view payload = bytes;
  if (key) {
    const auto v = verify_datagram(kClockDisplayDomain, bytes, *key);
    if (v.signature != Signature::Valid) return make_error(std::string(to_string(v.signature)));
    payload = v.payload;
  }
  auto d = proto::decode<proto::ClockState>(std::string(payload), proto::kClockDatagramMaxBytes);
  if (!d) return make_error(d.error().message);
  return std::move(*d);
}

DisplayView make_view(const std::optional<proto::ClockState>& latest, double age_s,
                      double silence_s) {
  DisplayView v;
  v.state = latest;
  if (!latest) return v;
  v.signal = age_s <= silence_s;
  const double moved = std::clamp(age_s, 0.0, silence_s);  // never run away on silence
  v.trial_left_s =
      latest->trial_active ? std::max(0.0, latest->trial_left_s - moved) : latest->trial_left_s;
  v.run_time_s = latest->run_active ? latest->run_time_s + moved : latest->run_time_s;
  return v;
}

std::string mm_ss(double seconds) {
  const long s = std::clamp(static_cast<long>(std::ceil(seconds - 1e-6)), 0L, 99L * 60 + 59);
  char buf[48];
  std::snprintf(buf, sizeof buf, "%02ld:%02ld", s / 60, s % 60);
  return buf;
}

std::vector<std::string> render_plain(const DisplayView& v) {
  std::vector<std::string> out;
  out.push_back(std::string("signal: ") + (v.signal ? "ok" : "no signal"));
  if (!v.state) return out;
  const auto& s = *v.state;
  out.push_back("seq: " + std::to_string(s.seq));
  out.push_back("round: " + std::to_string(s.round));
  out.push_back("run: " + std::to_string(s.run));
  out.push_back(std::string("trial_active: ") + (s.trial_active ? "yes" : "no"));
  out.push_back(std::string("run_active: ") + (s.run_active ? "yes" : "no"));
  out.push_back("time_left_s: " + fixed1(v.trial_left_s));
  out.push_back("time_left: " + mm_ss(v.trial_left_s));
  out.push_back("run_time_s: " + fixed1(v.run_time_s));
  out.push_back("score: " + std::to_string(s.score));
  out.push_back("best_score: " + std::to_string(s.best_score));
  out.push_back("incoming: " + (s.incoming.empty() ? std::string("-") : s.incoming));
  for (const auto& p : s.parts)
    out.push_back("part " + std::to_string(p.id) + ": " + p.color + " " + p.state + " " +
                  (p.arrival_s ? fixed1(*p.arrival_s) : std::string("-")));
  if (!s.team.empty()) out.push_back("team: " + s.team);
  if (s.rehearsal) out.push_back("rehearsal: fixed draw, not an official trial");
  return out;
}

std::vector<std::string> big_text(const std::string& text) {
  std::vector<std::string> rows(5);
  for (char c : text) {
    auto it = font().find(c);
    if (it == font().end()) continue;
    for (std::size_t r = 0; r < 5; ++r) rows[r] += std::string(it->second[r]) + "  ";
  }
  return rows;
}

std::string render_terminal(const DisplayView& v, bool color, int width) {
  std::ostringstream o;
  const char* bold = color ? "\x1b[1m" : "";
  const char* reset = color ? "\x1b[0m" : "";
  const char* alert = color ? "\x1b[1;31m" : "";
  o << (color ? "\x1b[H\x1b[2J" : "");
  o << center("RaF 4.0  -  CLOCK", width) << "\n\n";
  if (!v.state) {
    o << alert << center("NO SIGNAL (waiting for the clock)", width) << reset << "\n";
    return o.str();
  }
  const auto& s = *v.state;
  if (s.rehearsal)
    o << alert << center("REHEARSAL - FIXED DRAW, NOT AN OFFICIAL TRIAL", width) << reset << "\n";
  if (!s.team.empty()) o << bold << center("TEAM " + s.team, width) << reset << "\n";
  for (const auto& row : big_text(mm_ss(v.trial_left_s))) o << center(row, width) << "\n";
  o << "\n";
  std::string status = s.run_active ? "RUN ACTIVE" : (s.trial_active ? "REPAIR / WAIT" : "STOPPED");
  o << bold
    << center("ROUND " + std::to_string(s.round) + "   RUN " + std::to_string(s.run) +
                  "   RUN TIME " + fixed1(v.run_time_s) + " s   " + status,
              width)
    << reset << "\n";
  o << bold
    << center("SCORE " + std::to_string(s.score) + "   BEST " + std::to_string(s.best_score) +
                  "   INCOMING " + (s.incoming.empty() ? std::string("----") : s.incoming),
              width)
    << reset << "\n\n";
  o << "  part colour state         arrival\n";
  for (std::size_t i = 0; i < s.parts.size(); ++i) {
    o << " " << part_cell(s.parts[i], color);
    o << ((i % 2 == 1 || i + 1 == s.parts.size()) ? "\n" : "");
  }
  if (!v.signal) o << "\n" << alert << center("*** NO SIGNAL ***", width) << reset << "\n";
  return o.str();
}

}  // namespace raf::clock
