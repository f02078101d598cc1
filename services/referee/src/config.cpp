#include "raf/referee/config.hpp"

#include "raf/json_range.hpp"
#include "raf/referee/fusion.hpp"

namespace raf::referee {

Result<RefereeConfig> parse_referee_config(const Json& services, const std::string& where) {
  return parse_json<RefereeConfig>(services, where, [](const JsonReader& root) {
    // Every service reads its own section of the one file; a section nobody
    // reads (a misspelt one) is refused here, by the referee, which reads the
    // whole file's sections of the workstation.
    root.only_keys({"schema", "camera", "referee", "clock", "mechatag", "web", "auth", "zmq"});
    RefereeConfig c;
    if (!root.has("referee")) return c;
    const JsonReader r = root.at("referee");
    r.only_keys({"detections_connect", "clock_connect", "pub_bind", "cmd_bind", "journal",
                 "state_republish_s", "max_frame_age_s", "curve_server_key", "curve_allow",
                 "cameras", "tracking"});
    c.detections_connect = r.string_or("detections_connect", c.detections_connect);
    c.clock_connect = r.string_or("clock_connect", c.clock_connect);
    c.pub_bind = r.string_or("pub_bind", c.pub_bind);
    c.cmd_bind = r.string_or("cmd_bind", c.cmd_bind);
    c.journal = r.string_or("journal", c.journal);
    if (c.journal.empty()) r.at("journal").fail("expected a file name");
    if (r.has("state_republish_s"))
      c.state_republish_s = bounded_number(r, "state_republish_s", 0.1, 1);
    if (r.has("max_frame_age_s"))
      c.max_frame_age_s = bounded_number(r, "max_frame_age_s", 0.001, 60);
    if (r.has("cameras")) {
      const JsonReader list = r.at("cameras");
      if (!list.json().is_array() || list.size() > 8)
        list.fail("expected a list of at most 8 endpoints");
      for (std::size_t i = 0; i < list.size(); ++i) {
        c.cameras.push_back(list.at(i).as_string());
        if (c.cameras.back().empty()) list.at(i).fail("expected an endpoint");
      }
    }
    c.tracking = r.string_or("tracking", c.tracking);
    if (c.tracking != "auto" && !tracking_from_string(c.tracking))
      r.at("tracking").fail("expected auto, kalman or camera, got " + c.tracking);
    c.curve_server_key = r.string_or("curve_server_key", "");
    c.curve_allow = r.string_or("curve_allow", "");
    return c;
  });
}

}  // namespace raf::referee
