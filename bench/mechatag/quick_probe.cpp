#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include "raf/mechatag/detector.hpp"
#include "raf/sim/plate.hpp"
using namespace raf;
int main(int argc, char** argv) {
  auto cfgj = *load_json_file("/work/main/config/mechatag.json");
  auto cfg = *mechatag::parse_mechatag_config(cfgj, "x");
  if (getenv("SIGMA")) cfg.detector.edge_sigma = atof(getenv("SIGMA"));
  if (getenv("RESTART")) cfg.detector.wall_restart_deg = atof(getenv("RESTART"));
  if (getenv("WP")) cfg.detector.wall_passes = atoi(getenv("WP"));
  if (getenv("GATE")) cfg.detector.wall_rms_gate_px = atof(getenv("GATE"));
  if (getenv("BAND")) cfg.detector.wall_min_band_px = atof(getenv("BAND"));
  mechatag::Detector det(cfg);
  auto geo = *sim::PlateGeometry::from_config(cfgj);
  sim::PlateCamera cam;
  double noise = argc > 2 ? atof(argv[2]) : 0;
  for (const auto& c : sim::PlateCase::all()) {
    if (argc > 1 && std::string(argv[1]) != "all" && c.name() != argv[1]) continue;
    for (const auto& sp : sim::paper_sweep(150)) {
      sim::RenderOptions o{8, noise, noise > 0 ? 0.02 : 0, 7};
      auto img = sim::render_plate(geo, c, cam, sp.pose, o);
      mechatag::CameraIntrinsics k;
      k.K = cam.K();
      auto r = det.detect(img.image, k);
      printf("%s %s %+4.0f found=%d it=%d thr=%d lc=%d t=%.1fms ", c.name().c_str(),
             sp.sweep.c_str(), sp.value, r.found, r.iterations, r.threshold, r.local_contrast,
             r.times.total_ms);
      if (r.found) {
        for (int h = 0; h < 2; ++h) {
          auto& t = img.truth.holes[h];
          auto& d = r.holes[h];
          if (getenv("ELL"))
            printf(
                "\n  det c=(%.2f %.2f) a=%.2f b=%.2f ang=%.1f | truth c=(%.2f %.2f) a=%.2f b=%.2f "
                "ang=%.1f\n",
                d.ellipse.center.x, d.ellipse.center.y, d.ellipse.a, d.ellipse.b,
                d.ellipse.angle_deg, t.rim.center.x, t.rim.center.y, t.rim.a, t.rim.b,
                t.rim.angle_deg);
          printf("%s err=%.3f (ell %.3f) n=%zu rms=%.3f ", d.role.c_str(),
                 cv::norm(d.center_px - t.center_px), cv::norm(d.ellipse_center_px - t.center_px),
                 d.rim_points.size(), d.fit_rms_px);
        }
        if (getenv("DUMP") && sp.sweep == getenv("DUMP") && sp.value == atof(getenv("DUMPV"))) {
          auto& d = r.holes[0];
          cv::Rect roi(d.ellipse.center.x - 70, d.ellipse.center.y - 70, 140, 140);
          cv::Mat c;
          cv::cvtColor(img.image(roi), c, cv::COLOR_GRAY2BGR);
          cv::resize(c, c, {}, 5, 5, cv::INTER_NEAREST);
          for (auto& q : d.rim_points)
            cv::circle(c, cv::Point((q.x - roi.x) * 5 + 2, (q.y - roi.y) * 5 + 2), 1, {0, 0, 255},
                       -1);
          cv::imwrite("/tmp/dump.png", c);
        }
        if (r.pose) {
          for (int h = 0; h < 2; ++h) {
            cv::Vec3d X = r.pose->R() * cv::Vec3d(h ? 7.5 : -7.5, 0, 0) + r.pose->tvec_mm;
            cv::Vec3d u = cam.K() * X;
            printf("perr%d=%.3f ", h,
                   cv::norm(cv::Point2d(u[0] / u[2], u[1] / u[2]) - img.truth.holes[h].center_px));
          }
        }
        if (r.pose) printf("dt=%.3fmm ", cv::norm(r.pose->tvec_mm - sp.pose.t_mm));
        if (r.pose) {
          cv::Matx33d dR = r.pose->R().t() * sp.pose.R;
          cv::Vec3d rv;
          cv::Rodrigues(dR, rv);
          printf("dR=%.3fdeg ", cv::norm(rv) * 180 / CV_PI);
        }
        printf("[pre %.1f loop %.1f sub %.1f pose %.1f] ", r.times.preprocess_ms, r.times.loop_ms,
               r.times.subpixel_ms, r.times.pose_ms);
      } else
        printf("%s", r.failure.c_str());
      printf("\n");
    }
  }
}
