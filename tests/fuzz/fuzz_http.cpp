// raf-web's HTTP side fed arbitrary bytes as one client's request: httplib's
// parser, every route, the static pages, the error and exception handlers.
// Properties: nothing crashes, throws or aborts (GET /%ff used to); every
// answer is an HTTP/1.1 response with a status, and a JSON body parses.
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "fuzz_input.hpp"
#include "raf/web/gateway.hpp"
#include "raf/web/http_front.hpp"

namespace {

using raf::fuzz::broken;

// One gateway for the whole run, its peers on loopback ports nobody serves
// (a forwarded command gets "no reply" at once).
raf::web::Gateway& gateway() {
  static std::unique_ptr<raf::web::Gateway> g = [] {
    raf::web::GatewayOptions o;
    o.config.http_bind = "127.0.0.1";
    o.config.http_port = 0;
    o.config.referee_connect = o.config.clock_connect = "tcp://127.0.0.1:9";
    o.config.referee_cmd_connect = o.config.clock_cmd_connect = "tcp://127.0.0.1:9";
    o.config.command_timeout_ms = 1;
    o.www_dir = std::filesystem::path(RAF_SOURCE_DIR) / "services" / "web" / "www";
    o.token = "fuzz-token-0123456789";
    o.field = {{"zones", raf::Json::array()}};
    auto gw = std::make_unique<raf::web::Gateway>(o);
    if (!gw->start()) broken("the gateway did not start");
    return gw;
  }();
  return *g;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string request(reinterpret_cast<const char*>(data), size);
  const std::string response = gateway().http().respond_to(request);
  if (response.empty()) return 0;  // httplib closed without an answer (bad request line)
  if (response.rfind("HTTP/1.1 ", 0) != 0) broken("an answer that is not an HTTP/1.1 response");
  const int status = std::atoi(response.c_str() + 9);
  if (status < 100 || status > 599) broken("an HTTP status out of range");
  const auto body_at = response.find("\r\n\r\n");
  if (body_at == std::string::npos) broken("a response without the end of its headers");
  const std::string head = response.substr(0, body_at);
  if (head.find("Content-Type: application/json") != std::string::npos &&
      head.find("Transfer-Encoding: chunked") == std::string::npos) {
    const auto body = raf::Json::parse(response.substr(body_at + 4), nullptr, false);
    if (body.is_discarded()) broken("a JSON response body that does not parse");
  }
  return 0;
}
