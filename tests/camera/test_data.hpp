// Shared by the camera tests: where the OpenCV sample images and the
// binaries are, the shipped field and parts.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>

#include "raf/field.hpp"
#include "raf/test/process.hpp"
#include "raf/test/temp_dir.hpp"

namespace raf::camera::test {

// ../shared beside the repository (CI and the workstation), else the copy committed here.
inline std::filesystem::path opencv_samples() {
  const std::filesystem::path shared =
      std::filesystem::path(RAF_SOURCE_DIR) / ".." / "shared" / "data" / "opencv-samples";
  if (std::filesystem::exists(shared / "chessboard" / "left01.jpg")) return shared;
  return std::filesystem::path(RAF_SOURCE_DIR) / "tests" / "camera" / "data" / "opencv-samples";
}

inline std::filesystem::path binary(const char* name) {
  return std::filesystem::path(RAF_BINARY_DIR) / "services" / "camera" / name;
}

inline std::filesystem::path config_dir() {
  return std::filesystem::path(RAF_SOURCE_DIR) / "config";
}

inline Field shipped_field() {
  return load_field(config_dir() / "field.json").value();
}
inline PartsConfig shipped_parts() {
  return load_parts(config_dir() / "parts.json").value();
}

// An OpenCV YAML intrinsics file of an ideal pinhole camera (no distortion,
// the centre in the middle), as raf-camera --intrinsics reads it.
inline void write_pinhole_yaml(const std::filesystem::path& file, int width, int height, double f) {
  std::ofstream(file) << "%YAML:1.0\n---\nimage_width: " << width << "\nimage_height: " << height
                      << "\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                      << "   data: [ " << f << ", 0., " << (width - 1) / 2.0 << ", 0., " << f
                      << ", " << (height - 1) / 2.0 << ", 0., 0., 1. ]\n"
                      << "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n"
                      << "   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n";
}

// The tests' shared helpers, under the names the camera tests use.
using raf::test::Process;
using raf::test::TempDir;

}  // namespace raf::camera::test
