// Images on the wire (proto::ImagePayload: png, jpeg or raw gray8, base64)
// and base64 itself. Pure.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <string_view>

#include "raf/proto/mechatag.hpp"
#include "raf/result.hpp"

namespace raf::mechatag {

std::string base64_encode(std::string_view bytes);
Result<std::string> base64_decode(std::string_view text);

// Decodes and checks the declared size; errors say what is wrong
// ("image: not a png", "image: declared 640x480, decoded 320x240").
Result<cv::Mat> decode_image(const proto::ImagePayload& payload, std::size_t max_pixels);
proto::ImagePayload encode_image(const cv::Mat& gray, const std::string& encoding);

}  // namespace raf::mechatag
