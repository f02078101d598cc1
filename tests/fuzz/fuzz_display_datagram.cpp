// What a display and raf-web do with any datagram on the display port: the
// signature check, the decode, the newest-datagram filter and the drawing.
// Properties: nothing the fuzzer makes verifies with the clock's key (it
// cannot sign); the same bytes signed with the key verify and give back the
// payload exactly; one changed byte of a signed datagram never verifies; and
// whatever decodes goes through the filter and the renderers.
#include <cstdint>
#include <string>

#include "fuzz_input.hpp"
#include "raf/clock/display.hpp"
#include "raf/signing.hpp"

namespace {

const raf::SigningKey& clock_key() {
  static const raf::SigningKey key = raf::make_signing_key().value();
  return key;
}

void show(const raf::proto::ClockState& d, raf::clock::DatagramFilter& filter, std::int64_t now) {
  filter.offer(d, now);
  const auto view = raf::clock::make_view(filter.latest(), 0.5);
  (void)raf::clock::render_plain(view);
  (void)raf::clock::render_terminal(view, true, 80);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const auto& key = clock_key();
  raf::clock::DatagramFilter filter;
  if (raf::clock::read_display_datagram(bytes, key.public_key).ok())
    raf::fuzz::broken("a datagram nobody signed verified");
  const auto signed_bytes = raf::sign_datagram(raf::kClockDisplayDomain, bytes, key);
  const auto v = raf::verify_datagram(raf::kClockDisplayDomain, signed_bytes, key.public_key);
  if (v.signature != raf::Signature::Valid || v.payload != bytes)
    raf::fuzz::broken("a signed datagram did not verify as itself");
  if (!signed_bytes.empty()) {
    std::string flipped = signed_bytes;
    flipped[size % flipped.size()] ^= 0x20;
    if (raf::verify_datagram(raf::kClockDisplayDomain, flipped, key.public_key).signature ==
        raf::Signature::Valid)
      raf::fuzz::broken("a changed byte verified");
  }
  if (auto d = raf::clock::read_display_datagram(signed_bytes, key.public_key); d.ok())
    show(*d, filter, 0);
  // Insecure displays take the JSON alone.
  if (auto d = raf::clock::read_display_datagram(bytes, std::nullopt); d.ok()) {
    show(*d, filter, 1);
    show(*d, filter, 2'000'000'000);
  }
  return 0;
}
