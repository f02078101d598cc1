// Images on the wire: every encoding decodes to the declared size, and a
// header that claims another size is refused before anything is decoded
// (a 24-byte PNG header may claim 30000 x 30000 pixels).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "raf/mechatag/codec.hpp"

namespace {

using raf::mechatag::base64_decode;
using raf::mechatag::base64_encode;
using raf::mechatag::decode_image;
using raf::mechatag::encode_image;

constexpr std::size_t kMaxPixels = 1920 * 1200;

cv::Mat gradient(int w, int h) {
  cv::Mat m(h, w, CV_8U);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) m.at<uchar>(r, c) = static_cast<uchar>(r * 7 + c * 3);
  return m;
}

// Rewrites the width and height in a PNG's IHDR (bytes 16..23, big-endian).
std::string png_claiming(int w, int h) {
  auto bytes = *base64_decode(encode_image(gradient(16, 12), "png").data_b64);
  for (int k = 0; k < 4; ++k) {
    bytes[16 + k] = static_cast<char>((w >> (24 - 8 * k)) & 255);
    bytes[20 + k] = static_cast<char>((h >> (24 - 8 * k)) & 255);
  }
  return base64_encode(bytes);
}

TEST(ImageCodec, EveryEncodingDecodesToTheDeclaredSize) {
  const auto img = gradient(40, 30);
  for (const char* encoding : {"png", "jpeg", "gray8"}) {
    const auto decoded = decode_image(encode_image(img, encoding), kMaxPixels);
    ASSERT_TRUE(decoded) << encoding << ": " << decoded.error().message;
    EXPECT_EQ(decoded->size(), img.size()) << encoding;
    EXPECT_EQ(decoded->type(), CV_8UC1) << encoding;
    if (std::string(encoding) != "jpeg") {
      EXPECT_EQ(cv::norm(*decoded, img, cv::NORM_INF), 0) << encoding;
    }
  }
}

TEST(ImageCodec, AHeaderClaimingAHugeImageIsRefusedBeforeDecoding) {
  raf::proto::ImagePayload p{"png", 16, 12, png_claiming(30000, 30000)};
  const auto decoded = decode_image(p, kMaxPixels);
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().message, "image: declared 16x12, the png header says 30000x30000");
}

TEST(ImageCodec, AJpegOfAnotherSizeThanDeclaredIsRefused) {
  auto p = encode_image(gradient(40, 30), "jpeg");
  p.width = 80;
  const auto decoded = decode_image(p, kMaxPixels);
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().message, "image: declared 80x30, the jpeg header says 40x30");
}

TEST(ImageCodec, BadPayloadsSayWhatIsWrong) {
  auto check = [](raf::proto::ImagePayload p, const std::string& expected) {
    const auto decoded = decode_image(p, kMaxPixels);
    ASSERT_FALSE(decoded) << expected;
    EXPECT_EQ(decoded.error().message, expected);
  };
  check({"png", 4000, 4000, ""}, "image: 4000x4000 is larger than the service accepts");
  check({"png", 0, 10, ""}, "image: width and height must be > 0");
  check({"png", 16, 12, "abc"}, "image.data_b64: length is not a multiple of 4");
  check({"png", 16, 12, base64_encode("not an image at all")},
        "image: not a decodable png (no image header)");
  check({"gray8", 4, 4, base64_encode("12345")}, "image: gray8 4x4 needs 16 bytes, got 5");
  check({"tiff", 4, 4, base64_encode("1234")}, "image.encoding: 'tiff' is not png, jpeg or gray8");
}

}  // namespace
