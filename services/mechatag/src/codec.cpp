#include "raf/mechatag/codec.hpp"

#include <array>
#include <cstdint>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

namespace raf::mechatag {

namespace {
constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

// Width and height from a PNG's IHDR or a JPEG's frame header, read before
// decoding: cv::imdecode allocates what the header says (up to 2^30 pixels),
// so a few bytes claiming 30000 x 30000 would cost a gigabyte per request.
std::optional<cv::Size> png_size(std::string_view b) {
  static constexpr std::string_view kSignature("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", 16);
  if (b.size() < 24 || b.substr(0, 16) != kSignature) return std::nullopt;
  auto be32 = [&](std::size_t i) {
    return (std::uint32_t(std::uint8_t(b[i])) << 24) |
           (std::uint32_t(std::uint8_t(b[i + 1])) << 16) |
           (std::uint32_t(std::uint8_t(b[i + 2])) << 8) | std::uint32_t(std::uint8_t(b[i + 3]));
  };
  const auto w = be32(16), h = be32(20);
  if (w == 0 || h == 0 || w > 1u << 30 || h > 1u << 30) return std::nullopt;
  return cv::Size(static_cast<int>(w), static_cast<int>(h));
}

std::optional<cv::Size> jpeg_size(std::string_view b) {
  auto u8 = [&](std::size_t i) { return static_cast<std::uint8_t>(b[i]); };
  if (b.size() < 4 || u8(0) != 0xFF || u8(1) != 0xD8) return std::nullopt;
  std::size_t i = 2;
  while (i + 9 < b.size()) {
    if (u8(i) != 0xFF) return std::nullopt;
    const auto marker = u8(i + 1);
    if (marker == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD9)) {  // markers without a length
      i += 2;
      continue;
    }
    const std::size_t length = (std::size_t(u8(i + 2)) << 8) | u8(i + 3);
    const bool frame_header =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (frame_header) return cv::Size((u8(i + 7) << 8) | u8(i + 8), (u8(i + 5) << 8) | u8(i + 6));
    if (length < 2) return std::nullopt;
    i += 2 + length;
  }
  return std::nullopt;
}

std::array<int, 256> decode_table() {
  std::array<int, 256> t{};
  t.fill(-1);
  for (int i = 0; i < 64; ++i) t[static_cast<unsigned char>(kAlphabet[i])] = i;
  return t;
}
}  // namespace

std::string base64_encode(std::string_view in) {
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(in[i]) << 16) |
                       (static_cast<unsigned char>(in[i + 1]) << 8) |
                       static_cast<unsigned char>(in[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < in.size()) {
    unsigned v = static_cast<unsigned char>(in[i]) << 16;
    if (i + 1 < in.size()) v |= static_cast<unsigned char>(in[i + 1]) << 8;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < in.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

Result<std::string> base64_decode(std::string_view in) {
  static const auto table = decode_table();
  if (in.size() % 4 != 0) return make_error("data_b64: length is not a multiple of 4");
  std::string out;
  out.reserve(in.size() / 4 * 3);
  for (std::size_t i = 0; i < in.size(); i += 4) {
    int v[4];
    int pad = 0;
    for (int k = 0; k < 4; ++k) {
      const char c = in[i + k];
      if (c == '=' && i + 4 == in.size() && k >= 2) {
        v[k] = 0, ++pad;
      } else {
        v[k] = table[static_cast<unsigned char>(c)];
        if (v[k] < 0 || pad) return make_error("data_b64: not base64");
      }
    }
    const unsigned n = (v[0] << 18) | (v[1] << 12) | (v[2] << 6) | v[3];
    out += static_cast<char>((n >> 16) & 255);
    if (pad < 2) out += static_cast<char>((n >> 8) & 255);
    if (pad < 1) out += static_cast<char>(n & 255);
  }
  return out;
}

Result<cv::Mat> decode_image(const proto::ImagePayload& p, std::size_t max_pixels) {
  if (p.width <= 0 || p.height <= 0) return make_error("image: width and height must be > 0");
  if (static_cast<std::size_t>(p.width) * static_cast<std::size_t>(p.height) > max_pixels)
    return make_error("image: " + std::to_string(p.width) + "x" + std::to_string(p.height) +
                      " is larger than the service accepts");
  auto bytes = base64_decode(p.data_b64);
  if (!bytes) return make_error("image." + bytes.error().message);
  cv::Mat img;
  if (p.encoding == "gray8") {
    const std::size_t expected = static_cast<std::size_t>(p.width) * p.height;
    if (bytes->size() != expected)
      return make_error("image: gray8 " + std::to_string(p.width) + "x" + std::to_string(p.height) +
                        " needs " + std::to_string(expected) + " bytes, got " +
                        std::to_string(bytes->size()));
    img = cv::Mat(p.height, p.width, CV_8U, bytes->data()).clone();
  } else if (p.encoding == "png" || p.encoding == "jpeg") {
    const auto header = p.encoding == "png" ? png_size(*bytes) : jpeg_size(*bytes);
    if (!header) return make_error("image: not a decodable " + p.encoding + " (no image header)");
    if (header->width != p.width || header->height != p.height)
      return make_error("image: declared " + std::to_string(p.width) + "x" +
                        std::to_string(p.height) + ", the " + p.encoding + " header says " +
                        std::to_string(header->width) + "x" + std::to_string(header->height));
    const cv::Mat buf(1, static_cast<int>(bytes->size()), CV_8U, bytes->data());
    img = cv::imdecode(buf, cv::IMREAD_GRAYSCALE);
    if (img.empty()) return make_error("image: not a decodable " + p.encoding);
    if (img.cols != p.width || img.rows != p.height)
      return make_error("image: declared " + std::to_string(p.width) + "x" +
                        std::to_string(p.height) + ", decoded " + std::to_string(img.cols) + "x" +
                        std::to_string(img.rows));
  } else {
    return make_error("image.encoding: '" + p.encoding + "' is not png, jpeg or gray8");
  }
  return img;
}

proto::ImagePayload encode_image(const cv::Mat& image, const std::string& encoding) {
  cv::Mat gray = image;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  proto::ImagePayload p;
  p.encoding = encoding;
  p.width = gray.cols;
  p.height = gray.rows;
  if (encoding == "gray8") {
    const cv::Mat c = gray.isContinuous() ? gray : gray.clone();
    p.data_b64 = base64_encode(std::string_view(reinterpret_cast<const char*>(c.data), c.total()));
  } else {
    std::vector<uchar> buf;
    cv::imencode(encoding == "png" ? ".png" : ".jpg", gray, buf);
    p.data_b64 =
        base64_encode(std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()));
  }
  return p;
}

}  // namespace raf::mechatag
