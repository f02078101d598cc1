// Where the tests find the OpenCV sample images: ../shared beside the
// repository (CI and the workstation), else the copy committed here.
#pragma once

#include <filesystem>

namespace raf::camera::test {

inline std::filesystem::path opencv_samples() {
  const std::filesystem::path shared =
      std::filesystem::path(RAF_SOURCE_DIR) / ".." / "shared" / "data" / "opencv-samples";
  if (std::filesystem::exists(shared / "chessboard" / "left01.jpg")) return shared;
  return std::filesystem::path(RAF_SOURCE_DIR) / "tests" / "camera" / "data" / "opencv-samples";
}

inline std::filesystem::path binary(const char* name) {
  return std::filesystem::path(RAF_BINARY_DIR) / "services" / "camera" / name;
}

}  // namespace raf::camera::test
