// A temporary folder for one test, removed with everything in it.
#pragma once

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <string>

namespace raf::test {

class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    static std::atomic<int> count{0};
    path_ = std::filesystem::temp_directory_path() /
            ("raf-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(count++) + "-" +
             std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
    std::filesystem::create_directories(path_);
  }
  // Never throws: a child still closing a file in the folder must not abort
  // the whole test binary from a destructor.
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

}  // namespace raf::test
