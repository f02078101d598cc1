// The one camera model of every service: a pinhole camera with OpenCV's
// distortion model, as plain numbers. raf-camera calibrates and uses it, the
// simulator renders through it, MechaTag measures through it, and the wire's
// raf.mechatag.request carries it. OpenCV's matrices of it are in
// raf/intrinsics_cv.hpp, for the code that links OpenCV.
#pragma once

#include <string>
#include <vector>

#include "raf/result.hpp"

namespace raf {

struct Intrinsics {
  int width = 0, height = 0;  // the calibrated image, px (0: not known)
  double fx = 0, fy = 0;      // focal lengths, px
  double cx = 0, cy = 0;      // principal point, px (OpenCV: pixel centres are integers)
  std::vector<double> dist;   // OpenCV's order (k1 k2 p1 p2 [k3 ...]); empty: none
  double rms = 0;             // the calibration's RMS reprojection error, px (0: not known)

  bool operator==(const Intrinsics&) const = default;

  // The same camera at another resolution of the same sensor (binning or a
  // scaled calibration): focal lengths and centre scale, distortion does not.
  Intrinsics scaled_to(int new_width, int new_height) const;

  // Whether frames of this size may use these intrinsics: the calibrated
  // size or an exact binning of it; otherwise an error naming both sizes.
  Status fits_frames(int frame_width, int frame_height) const;

  // Finite numbers, positive focal lengths: the message names what is wrong.
  Status valid() const;
};

}  // namespace raf
