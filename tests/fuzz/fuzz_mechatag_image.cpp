// Images as a robot controller sends them to raf-mechatag (png, jpeg or
// gray8 in base64), with any declared size. Properties: no crash, no
// allocation beyond the service's pixel limit (ASan's allocator limit makes
// a decompression bomb fail loudly), and a decoded image is exactly the
// declared size, 8-bit gray.
#include <cstdint>
#include <string>

#include "fuzz_input.hpp"
#include "raf/mechatag/codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  raf::fuzz::Input in(data, size);
  raf::proto::ImagePayload p;
  const auto mode = in.byte();
  static const char* kEncodings[] = {"png", "jpeg", "gray8", "tiff"};
  p.encoding = kEncodings[mode % 4];
  p.width = in.in_range(-2, 4000);
  p.height = in.in_range(-2, 4000);
  // Half the inputs are base64 text as sent, half raw bytes encoded here.
  const auto body = in.rest();
  p.data_b64 = (mode & 4) ? std::string(body) : raf::mechatag::base64_encode(body);
  constexpr std::size_t kMaxPixels = 1920 * 1200 * 2;
  const auto img = raf::mechatag::decode_image(p, kMaxPixels);
  if (!img) {
    if (img.error().message.empty()) raf::fuzz::broken("an error without a message");
    return 0;
  }
  if (img->cols != p.width || img->rows != p.height) raf::fuzz::broken("not the declared size");
  if (img->type() != CV_8UC1) raf::fuzz::broken("not 8-bit gray");
  return 0;
}
