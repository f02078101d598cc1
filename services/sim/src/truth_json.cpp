// Ground truth of a frame as JSON (one file per frame beside the image).
#include "json_read.hpp"
#include "raf/json_file.hpp"
#include "raf/sim/field_sim.hpp"
#include "raygrid.hpp"

namespace raf::sim {

namespace {

Json corners_json(const std::array<cv::Point2d, 4>& c) {
  Json out = Json::array();
  for (const auto& p : c) out.push_back({p.x, p.y});
  return out;
}

std::array<cv::Point2d, 4> read_corners(const JsonReader& r) {
  if (r.size() != 4) r.fail("expected 4 corners");
  std::array<cv::Point2d, 4> out;
  for (std::size_t i = 0; i < 4; ++i) {
    JsonReader p = r.at(i);
    if (p.size() != 2) p.fail("expected [x, y]");
    out[i] = {p.at(0).as_number(), p.at(1).as_number()};
  }
  return out;
}

bool read_bool(const JsonReader& r, const std::string& key) {
  JsonReader v = r.at(key);
  if (!v.json().is_boolean()) v.fail("expected true or false");
  return v.json().get<bool>();
}

FrameTruth parse_truth(const JsonReader& r) {
  if (r.string("schema") != "raf.sim.truth/1") r.at("schema").fail("expected 'raf.sim.truth/1'");
  FrameTruth t;
  t.frame = r.at("frame").json().get<std::int64_t>();
  t.t_capture_ns = r.at("t_capture_ns").json().get<std::int64_t>();
  JsonReader in = r.at("intrinsics");
  t.intrinsics = read_intrinsics(in);
  t.intrinsics.dist = read_dist(in.at("dist"));  // required in the truth
  JsonReader cam = r.at("camera");
  t.camera.rvec = read_vec3(cam.at("rvec"));
  t.camera.tvec_mm = read_vec3(cam.at("tvec_mm"));
  JsonReader parts = r.at("parts");
  for (std::size_t i = 0; i < parts.size(); ++i) {
    JsonReader p = parts.at(i);
    PartTruth pt;
    pt.id = p.integer("id");
    pt.type = p.string("type");
    pt.x_mm = p.number("x_mm");
    pt.y_mm = p.number("y_mm");
    pt.z_mm = p.number("z_mm");
    pt.yaw_deg = p.number("yaw_deg");
    pt.visible = read_bool(p, "visible");
    pt.corners_px = read_corners(p.at("corners_px"));
    t.parts.push_back(pt);
  }
  JsonReader markers = r.at("markers");
  for (std::size_t i = 0; i < markers.size(); ++i) {
    JsonReader m = markers.at(i);
    MarkerTruth mt;
    mt.id = m.integer("id");
    mt.kind = m.string("kind");
    mt.visible = read_bool(m, "visible");
    mt.corners_px = read_corners(m.at("corners_px"));
    t.markers.push_back(mt);
  }
  return t;
}

}  // namespace

nlohmann::json to_json(const FrameTruth& truth) {
  const Intrinsics& in = truth.intrinsics;
  const cv::Vec3d pos = truth.camera.position_mm();
  Json j = {
      {"schema", "raf.sim.truth/1"},
      {"frame", truth.frame},
      {"t_capture_ns", truth.t_capture_ns},
      {"intrinsics",
       {{"width_px", in.width},
        {"height_px", in.height},
        {"fx", in.fx},
        {"fy", in.fy},
        {"cx", in.cx},
        {"cy", in.cy},
        {"dist", lens_of(in)}}},
      {"camera",
       {{"rvec", {truth.camera.rvec[0], truth.camera.rvec[1], truth.camera.rvec[2]}},
        {"tvec_mm", {truth.camera.tvec_mm[0], truth.camera.tvec_mm[1], truth.camera.tvec_mm[2]}},
        {"position_mm", {pos[0], pos[1], pos[2]}}}},
      {"parts", Json::array()},
      {"markers", Json::array()}};
  for (const PartTruth& p : truth.parts)
    j["parts"].push_back({{"id", p.id},
                          {"type", p.type},
                          {"x_mm", p.x_mm},
                          {"y_mm", p.y_mm},
                          {"z_mm", p.z_mm},
                          {"yaw_deg", p.yaw_deg},
                          {"visible", p.visible},
                          {"corners_px", corners_json(p.corners_px)}});
  for (const MarkerTruth& m : truth.markers)
    j["markers"].push_back({{"id", m.id},
                            {"kind", m.kind},
                            {"visible", m.visible},
                            {"corners_px", corners_json(m.corners_px)}});
  return j;
}

Result<FrameTruth> frame_truth_from_json(const nlohmann::json& j) {
  return parse_json<FrameTruth>(j, "ground truth", parse_truth);
}

}  // namespace raf::sim
