#include "raf/camera/image_files.hpp"

#include <algorithm>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

namespace raf::camera {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// JPEG ends with EOI (FF D9), PNG with an IEND chunk; a file cut short by a
// crashed writer or a full disk lacks them, and libjpeg would otherwise
// hand back a frame whose lower part is grey.
std::string truncation_problem(const std::vector<unsigned char>& bytes, const std::string& ext) {
  const std::size_t n = bytes.size();
  if (ext == ".jpg" || ext == ".jpeg") {
    // Some writers pad after EOI; look for it near the end.
    const std::size_t from = n > 64 ? n - 64 : 0;
    for (std::size_t i = n >= 2 ? n - 2 : 0; n >= 2 && i + 1 > from; --i)
      if (bytes[i] == 0xFF && bytes[i + 1] == 0xD9) return "";
    return "truncated JPEG (no end-of-image marker)";
  }
  if (ext == ".png") {
    static const char kIend[] = "IEND";
    if (n >= 12 && std::equal(kIend, kIend + 4, bytes.end() - 8)) return "";
    return "truncated PNG (no IEND chunk)";
  }
  return "";
}

}  // namespace

Result<std::vector<fs::path>> list_images(const fs::path& dir) {
  static const std::set<std::string> kExtensions = {".png", ".jpg",  ".jpeg", ".bmp",
                                                    ".tif", ".tiff", ".pgm",  ".ppm"};
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return make_error(dir.string() + ": not a folder");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    if (entry.is_regular_file() && kExtensions.count(lower(entry.path().extension().string())))
      files.push_back(entry.path());
  if (ec) return make_error(dir.string() + ": " + ec.message());
  std::sort(files.begin(), files.end(),
            [](const fs::path& a, const fs::path& b) { return a.filename() < b.filename(); });
  return files;
}

Result<std::map<std::string, std::int64_t>> load_timestamps(const fs::path& dir) {
  std::map<std::string, std::int64_t> stamps;
  const fs::path file = dir / "timestamps.txt";
  std::ifstream in(file);
  if (!in) return stamps;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    std::istringstream ss(line);
    std::string name;
    long long t = 0;
    if (!(ss >> name)) continue;  // blank line
    if (name[0] == '#') continue;
    if (!(ss >> t) || t < 0)
      return make_error(file.string() + ":" + std::to_string(n) + ": expected \"name t_ns\"");
    stamps[name] = t;
  }
  return stamps;
}

Result<cv::Mat> read_image(const fs::path& file, int flags) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return make_error(file.string() + ": cannot open");
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  if (bytes.empty()) return make_error(file.string() + ": empty file");
  const std::string problem = truncation_problem(bytes, lower(file.extension().string()));
  if (!problem.empty()) return make_error(file.string() + ": " + problem);
  cv::Mat image;
  try {
    image = cv::imdecode(bytes, flags);
  } catch (const cv::Exception& e) {
    return make_error(file.string() + ": cannot decode: " + e.what());
  }
  if (image.empty()) return make_error(file.string() + ": cannot decode image");
  return image;
}

}  // namespace raf::camera
