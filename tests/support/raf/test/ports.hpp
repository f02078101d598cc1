// Loopback ports for tests that start real services.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <mutex>
#include <random>
#include <set>
#include <string>

namespace raf::test {

// The first port of the kernel's ephemeral range (where connect() takes its
// source ports), 32768 when it cannot be read.
inline int ephemeral_range_start() {
  std::ifstream in("/proc/sys/net/ipv4/ip_local_port_range");
  int low = 0;
  return (in >> low) && low > 11000 ? low : 32768;
}

inline bool can_bind(std::uint16_t port, int type) {
  const int fd = ::socket(AF_INET, type, 0);
  if (fd < 0) return false;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(port);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  ::close(fd);
  return ok;
}

// A free port on 127.0.0.1 (TCP or UDP), released at once for a child to
// bind. Picked below the ephemeral range: a port the kernel hands out there
// can be taken, before the child binds it, as the source port of any
// process's outgoing connection (a service started meanwhile connecting its
// sockets), and the child then fails with "Address already in use". Never
// the same port twice in one test process.
inline std::uint16_t free_port(int type = SOCK_STREAM) {
  static std::mutex mutex;
  static std::set<std::uint16_t> handed_out;
  static std::mt19937 rng(std::random_device{}());
  std::lock_guard lock(mutex);
  static const int ephemeral_start = ephemeral_range_start();
  std::uniform_int_distribution<int> pick(10000, ephemeral_start - 1);
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const auto port = static_cast<std::uint16_t>(pick(rng));
    if (handed_out.count(port) || !can_bind(port, type)) continue;
    handed_out.insert(port);
    return port;
  }
  return 0;  // nothing free below the range: the caller's bind says so
}

inline std::string loopback(int port) {
  return "tcp://127.0.0.1:" + std::to_string(port);
}

}  // namespace raf::test
