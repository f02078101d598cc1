// raf.mechatag.request/1 and raf.mechatag.reply/1: robot controllers (DEALER)
// to raf-mechatag (ROUTER); replies carry the request id and come when ready.
#pragma once

#include <array>
#include <vector>

#include "raf/intrinsics.hpp"
#include "raf/proto/codec.hpp"

namespace raf {

// Found by argument-dependent lookup wherever a message holds an Intrinsics.
inline void to_json(nlohmann::json& j, const Intrinsics& k) {
  j = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}, {"dist", k.dist}};
}
inline void from_json(const nlohmann::json& j, Intrinsics& k) {
  k = Intrinsics{};
  k.fx = j.value("fx", 0.0);
  k.fy = j.value("fy", 0.0);
  k.cx = j.value("cx", 0.0);
  k.cy = j.value("cy", 0.0);
  k.dist = j.value("dist", std::vector<double>{});
}

}  // namespace raf

namespace raf::proto {

struct ImagePayload {
  std::string encoding;  // "png", "jpeg" or "gray8" (raw row-major bytes)
  int width = 0;
  int height = 0;
  std::string data_b64;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(ImagePayload, encoding, width, height, data_b64)

// The camera model on the wire is the one raf::Intrinsics, as fx, fy, cx, cy
// and dist: the request's image gives the size (to_json / from_json below).
using Intrinsics = raf::Intrinsics;

struct MechaTagRequest {
  static inline const SchemaId kSchema{"raf.mechatag.request", 1};
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string request_id;
  std::string op;                           // "detect", "detect_image", "status", "configure"
  std::optional<std::int64_t> deadline_ns;  // wall clock; answered "expired" after it
  std::optional<ImagePayload> image;
  std::optional<Intrinsics> intrinsics;
  Json config = Json::object();  // for "configure": detector parameters to change
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(MechaTagRequest, seq, stamp_ns, request_id, op,
                                                deadline_ns, image, intrinsics, config)

struct HoleResult {
  std::string role;  // "small" or "large"
  std::array<double, 2> center_px{};
  double area_px = 0;
  double circularity = 0;
  double eccentricity = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(HoleResult, role, center_px, area_px, circularity, eccentricity)

struct MarkerPose {
  std::array<double, 3> rvec{};
  std::array<double, 3> tvec_mm{};
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(MarkerPose, rvec, tvec_mm)

struct MechaTagResult {
  bool found = false;
  std::vector<HoleResult> holes;
  std::optional<MarkerPose> pose;
  int iterations = 0;
  double elapsed_ms = 0;
  double confidence = 0;
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(MechaTagResult, found, holes, pose, iterations,
                                                elapsed_ms, confidence)

struct MechaTagReply {
  static inline const SchemaId kSchema{"raf.mechatag.reply", 1};
  std::uint64_t seq = 0;
  std::int64_t stamp_ns = 0;
  std::string request_id;
  std::string status;  // "ok", "error", "busy", "expired"
  std::optional<std::string> error;
  std::optional<MechaTagResult> result;
  Json info = Json::object();  // for "status" and "configure"
};
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(MechaTagReply, seq, stamp_ns, request_id, status,
                                                error, result, info)

}  // namespace raf::proto
