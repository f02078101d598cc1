// Without libFuzzer (the normal gcc build): runs the target once on every
// file of the folders and files given, so a committed corpus (every input
// that ever broke something) is a plain test; then, with --mutate-ms N, for N
// milliseconds on inputs mutated from that corpus (bit flips, byte runs cut,
// doubled and overwritten, splices of two inputs, integers at their limits),
// from a fixed seed, as a short fuzzing run in CI. A failing input is written
// to ./fuzz-crash-TARGET before the process dies, to be committed once fixed.
// Real coverage-guided runs are scripts/fuzz's (clang, libFuzzer).
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

// The input being run, for the crash handler (written with write(2) only).
const std::string* g_current = nullptr;
char g_crash_file[256] = "fuzz-crash";

extern "C" void save_crash(int sig) {
  if (g_current) {
    const int fd = ::open(g_crash_file, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      (void)!::write(fd, g_current->data(), g_current->size());
      ::close(fd);
    }
    const char msg[] = "replay: the failing input is in ";
    (void)!::write(2, msg, sizeof msg - 1);
    (void)!::write(2, g_crash_file, std::strlen(g_crash_file));
    (void)!::write(2, "\n", 1);
  }
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

int run(const std::string& bytes) {
  g_current = &bytes;
  const int r =
      LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
  g_current = nullptr;
  return r;
}

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Values that broke parsers before: integer limits as text and as bytes.
const char* const kInteresting[] = {"0",
                                    "-1",
                                    "4294967297",
                                    "2147483648",
                                    "1e308",
                                    "-1e308",
                                    "NaN",
                                    "\xff",
                                    "9223372036854775807",
                                    "18446744073709551616",
                                    "\"\"",
                                    "{}",
                                    "[]",
                                    "null",
                                    "\\u0000",
                                    "%ff"};

std::string mutate(const std::vector<std::string>& corpus, std::mt19937_64& rng) {
  std::string s = corpus[rng() % corpus.size()];
  const int steps = 1 + static_cast<int>(rng() % 4);
  for (int k = 0; k < steps; ++k) {
    const std::size_t at = s.empty() ? 0 : rng() % s.size();
    switch (rng() % 7) {
      case 0:  // flip a bit
        if (!s.empty()) s[at] = static_cast<char>(s[at] ^ (1 << (rng() % 8)));
        break;
      case 1:  // a random byte in
        s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), static_cast<char>(rng()));
        break;
      case 2:  // a run cut out
        if (!s.empty()) s.erase(at, 1 + rng() % std::min<std::size_t>(s.size() - at, 64));
        break;
      case 3:  // a run doubled
        if (!s.empty()) s.insert(at, s.substr(at, 1 + rng() % 64));
        break;
      case 4: {  // an interesting value over a run
        const std::string v = kInteresting[rng() % std::size(kInteresting)];
        s.replace(at, std::min<std::size_t>(rng() % 8, s.size() - at), v);
        break;
      }
      case 5: {  // spliced with another input
        const auto& other = corpus[rng() % corpus.size()];
        s = s.substr(0, at) + other.substr(other.empty() ? 0 : rng() % other.size());
        break;
      }
      default:  // cut short
        s.resize(at);
        break;
    }
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::filesystem::path> files;
  long mutate_ms = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--mutate-ms" && i + 1 < argc) {
      mutate_ms = std::stol(argv[++i]);
      continue;
    }
    if (std::filesystem::is_directory(arg)) {
      for (const auto& e : std::filesystem::directory_iterator(arg))
        if (e.is_regular_file()) files.push_back(e.path());
    } else if (std::filesystem::is_regular_file(arg)) {
      files.push_back(arg);
    } else {
      std::fprintf(stderr, "replay: %s: no such file or folder\n", argv[i]);
      return 2;
    }
  }
  if (files.empty()) {
    std::fprintf(stderr, "replay: no inputs (usage: %s [--mutate-ms N] DIR|FILE...)\n", argv[0]);
    return 2;
  }
  std::snprintf(g_crash_file, sizeof g_crash_file, "fuzz-crash-%s",
                std::filesystem::path(argv[0]).filename().c_str());
  for (int sig : {SIGABRT, SIGSEGV, SIGFPE, SIGBUS, SIGILL}) std::signal(sig, save_crash);
  std::sort(files.begin(), files.end());
  std::vector<std::string> corpus;
  for (const auto& f : files) {
    corpus.push_back(read_file(f));
    run(corpus.back());
  }
  std::printf("replay: %zu inputs, no property broken\n", files.size());
  if (mutate_ms <= 0) return 0;
  std::mt19937_64 rng(20261221);
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(mutate_ms);
  long runs = 0;
  while (std::chrono::steady_clock::now() < until) {
    for (int i = 0; i < 16; ++i, ++runs) run(mutate(corpus, rng));
  }
  std::printf("replay: %ld mutated inputs in %ld ms, no property broken\n", runs, mutate_ms);
  return 0;
}
