// A second reading of the candidate quadrilaterals that cv::aruco rejected.
//
// cv::aruco::detectMarkers reads a candidate's bits by warping it to a small
// square and thresholding it with Otsu as a whole; on a small marker (cells
// of 3-4 px), blurred by motion or defocus, under glare or in a dim corner,
// that misreads cells and the candidate is rejected although a person can
// read it. MarkerRescue reads the same quad again on the full-resolution
// image: every cell is sampled at sub-pixel points around its centre through
// the quad's homography, and compared with a threshold that follows the
// light across the marker (halfway between a plane fitted to the black
// border's cells and one fitted to the white quiet zone around it).
//
// A wrong id is worse than none, so the reading is strict: every border cell
// must be dark and every quiet-zone sample light, black and white at least
// `min_contrast` apart, the inner code within `max_bit_errors` of a code word
// and only cells that read close to the threshold corrected, and the code
// word nearer than any other by the dictionary's own margin (at most half
// its minimum distance minus one, over all rotations). Pure: images in,
// markers out.
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace raf::camera {

using Quad = std::array<cv::Point2f, 4>;

struct RescueSettings {
  // Inner-code bits that may be corrected (capped at what the dictionary's
  // minimum distance allows); OpenCV's default corrects 1 on DICT_5X5_100.
  int max_bit_errors = 1;
  // A cell closer to its threshold than this fraction of the local
  // black-white contrast is uncertain; only uncertain cells are corrected.
  double uncertain_fraction = 0.2;
  // Grey levels between the border's black and the quiet zone's white.
  double min_contrast = 12;
  // Candidates smaller than this (mean side, px) are not read: below 2 px a
  // cell of a 5x5 marker is not resolved.
  double min_side_px = 12;
};

// One quad's reading, with why it was refused (for tests and the benchmark).
struct QuadReading {
  enum class Outcome {
    Read,
    TooSmall,
    NotConvex,
    OutsideImage,
    LowContrast,
    Border,
    QuietZone,
    Code
  };
  Outcome outcome = Outcome::Code;
  int id = -1;
  Quad corners{};        // the marker's corners, its own order (TL, TR, BR, BL)
  int bit_errors = -1;   // against the best code word
  int second_best = -1;  // bit errors against the best other (id, rotation)
  double contrast = 0;   // white minus black, grey levels, at the marker's centre
  bool ok() const { return outcome == Outcome::Read; }
};
std::string to_string(QuadReading::Outcome outcome);

struct RescuedMarker {
  int id = 0;
  Quad corners{};  // TL, TR, BR, BL, px of the image read
  int bit_errors = 0;
};

class MarkerRescue {
 public:
  MarkerRescue(const cv::Ptr<cv::aruco::Dictionary>& dictionary, RescueSettings settings = {});

  // Reads one quad (corners in either winding, px of `gray`, CV_8UC1).
  QuadReading read(const cv::Mat& gray, const Quad& quad) const;

  // Reads a detector's candidate: as given, with its corners refined by
  // cornerSubPix, and grown and shrunk by a sixth of a cell (a contour on a
  // blurred edge lies off the true edge); the first strict reading wins.
  QuadReading read_candidate(const cv::Mat& gray, const Quad& quad) const;

  // Reads every candidate that does not lie on a marker already found and
  // returns those read, except an id that is already found or read twice
  // (a field has each id once: one of the two would be wrong).
  std::vector<RescuedMarker> rescue(const cv::Mat& gray, const std::vector<Quad>& candidates,
                                    const std::vector<Quad>& found_corners,
                                    const std::vector<int>& found_ids) const;

  // The smallest Hamming distance between two code words of the dictionary
  // (every id in every rotation, an id's own rotations included).
  int min_distance() const { return min_distance_; }
  // Bits this reader corrects: min(max_bit_errors, (min_distance - 1) / 2).
  int correctable_bits() const { return correctable_; }

 private:
  QuadReading read_oriented(const cv::Mat& gray, const Quad& quad) const;

  int bits_ = 5;  // inner cells per side
  RescueSettings settings_;
  // codes_[4 * id + r]: the inner cells (bit i * bits_ + j, 1 = white) of
  // the marker seen with its corners shifted by r (see read_oriented).
  std::vector<std::uint64_t> codes_;
  int min_distance_ = 0;
  int correctable_ = 0;
};

}  // namespace raf::camera
