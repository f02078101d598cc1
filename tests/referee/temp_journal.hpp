// A journal file under /tmp for an in-process referee test, removed (with
// SQLite's -wal and -shm) before and after.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace raf::referee::test {

struct TempJournal {
  explicit TempJournal(const std::string& prefix)
      : file(std::filesystem::temp_directory_path() /
             (prefix + "-" + std::to_string(::getpid()) + ".sqlite")) {
    remove();
  }
  ~TempJournal() { remove(); }
  void remove() {
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(file.string() + suffix);
  }
  std::filesystem::path file;
};

}  // namespace raf::referee::test
