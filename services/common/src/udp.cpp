#include "raf/udp.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace raf {

namespace {
Error errno_error(const std::string& what) {
  return make_error(what + ": " + std::strerror(errno));
}

std::optional<sockaddr_in> make_addr(const std::string& address, std::uint16_t port) {
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(port);
  if (address.empty() || address == "0.0.0.0" || address == "*") {
    sa.sin_addr.s_addr = htonl(INADDR_ANY);
  } else if (inet_pton(AF_INET, address.c_str(), &sa.sin_addr) != 1) {
    return std::nullopt;
  }
  return sa;
}
}  // namespace

UdpSocket::~UdpSocket() {
  if (fd_ >= 0) ::close(fd_);
}

UdpSocket::UdpSocket(UdpSocket&& other) noexcept : fd_(other.fd_) {
  other.fd_ = -1;
}

UdpSocket& UdpSocket::operator=(UdpSocket&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    other.fd_ = -1;
  }
  return *this;
}

Result<UdpSocket> UdpSocket::bind(const std::string& address, std::uint16_t port,
                                  bool reuse_address) {
  auto sa = make_addr(address, port);
  if (!sa) return make_error("not an IPv4 address: '" + address + "'");
  int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return errno_error("socket");
  UdpSocket s(fd);
  if (reuse_address) {
    int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEPORT, &one, sizeof one);
  }
  if (::bind(fd, reinterpret_cast<sockaddr*>(&*sa), sizeof *sa) != 0)
    return errno_error("bind " + address + ":" + std::to_string(port));
  return s;
}

Status UdpSocket::enable_broadcast() {
  int one = 1;
  if (::setsockopt(fd_, SOL_SOCKET, SO_BROADCAST, &one, sizeof one) != 0)
    return errno_error("SO_BROADCAST");
  return Ok{};
}

Status UdpSocket::set_receive_buffer(int bytes) {
  if (::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof bytes) != 0)
    return errno_error("SO_RCVBUF");
  return Ok{};
}

Status UdpSocket::join_multicast(const std::string& group) {
  ip_mreq req{};
  if (inet_pton(AF_INET, group.c_str(), &req.imr_multiaddr) != 1)
    return make_error("not a multicast address: '" + group + "'");
  req.imr_interface.s_addr = htonl(INADDR_ANY);
  if (::setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &req, sizeof req) != 0)
    return errno_error("IP_ADD_MEMBERSHIP " + group);
  return Ok{};
}

Status UdpSocket::send_to(const UdpPeer& to, const std::string& data) {
  auto sa = make_addr(to.address, to.port);
  if (!sa) return make_error("not an IPv4 address: '" + to.address + "'");
  ssize_t n =
      ::sendto(fd_, data.data(), data.size(), 0, reinterpret_cast<sockaddr*>(&*sa), sizeof *sa);
  if (n < 0) return errno_error("sendto " + to.address + ":" + std::to_string(to.port));
  return Ok{};
}

std::optional<UdpDatagram> UdpSocket::receive(std::chrono::milliseconds timeout,
                                              std::size_t max_bytes) {
  // No wait asked: one non-blocking read, no poll (half the system calls
  // for a service draining a flood).
  if (timeout.count() != 0) {  // < 0: wait for ever, as poll()
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
  }
  std::string buf(max_bytes + 1, '\0');
  sockaddr_in from{};
  socklen_t len = sizeof from;
  ssize_t n = ::recvfrom(fd_, buf.data(), buf.size(), MSG_TRUNC | MSG_DONTWAIT,
                         reinterpret_cast<sockaddr*>(&from), &len);
  if (n < 0) return std::nullopt;
  UdpDatagram d;
  d.truncated = static_cast<std::size_t>(n) > max_bytes;
  buf.resize(std::min<std::size_t>(static_cast<std::size_t>(n), max_bytes));
  d.data = std::move(buf);
  char addr[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &from.sin_addr, addr, sizeof addr);
  d.from = {addr, ntohs(from.sin_port)};
  return d;
}

std::uint16_t UdpSocket::local_port() const {
  sockaddr_in sa{};
  socklen_t len = sizeof sa;
  if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&sa), &len) != 0) return 0;
  return ntohs(sa.sin_port);
}

}  // namespace raf
