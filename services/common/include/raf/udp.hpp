// A small RAII UDP socket (IPv4): bind, send to an address, receive with a timeout.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "raf/result.hpp"

namespace raf {

struct UdpPeer {
  std::string address;  // dotted quad
  std::uint16_t port = 0;
};

struct UdpDatagram {
  std::string data;
  UdpPeer from;
  bool truncated = false;  // larger than the receive buffer
};

class UdpSocket {
 public:
  UdpSocket() = default;
  ~UdpSocket();
  UdpSocket(UdpSocket&& other) noexcept;
  UdpSocket& operator=(UdpSocket&& other) noexcept;
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;

  // Binds to address:port (port 0 picks a free one); reuse_address lets
  // several listeners share a broadcast port.
  static Result<UdpSocket> bind(const std::string& address, std::uint16_t port,
                                bool reuse_address = false);
  Status enable_broadcast();
  Status join_multicast(const std::string& group);
  // SO_RCVBUF: how many bytes may wait unread (the kernel may cap it).
  Status set_receive_buffer(int bytes);

  Status send_to(const UdpPeer& to, const std::string& data);
  // Waits up to `timeout`; nullopt on timeout.
  std::optional<UdpDatagram> receive(std::chrono::milliseconds timeout,
                                     std::size_t max_bytes = 2048);

  std::uint16_t local_port() const;
  int fd() const { return fd_; }

 private:
  explicit UdpSocket(int fd) : fd_(fd) {}
  int fd_ = -1;
};

}  // namespace raf
