// raf-mechatag-client: one request to raf-mechatag, the reply as JSON.
//   raf-mechatag-client [--as NAME] status | detect | detect-image FILE | configure JSON
// With --as, the request goes with the operator key clients/NAME.key of the
// keys folder (services.json auth.keys_dir) to the operators' endpoint,
// where configure is accepted.
#include <CLI/CLI.hpp>
#include <iostream>
#include <opencv2/imgcodecs.hpp>

#include "raf/auth.hpp"
#include "raf/json_file.hpp"
#include "raf/mechatag/client.hpp"
#include "raf/mechatag/codec.hpp"
#include "raf/runtime.hpp"

int main(int argc, char** argv) {
  CLI::App app("raf-mechatag-client: sends one request to raf-mechatag and prints the reply");
  raf::CommonOptions common;
  raf::add_common_options(app, common);
  std::string endpoint, op, arg, encoding = "png", as;
  int timeout_ms = 5000, deadline_ms = 0;
  app.add_option("--endpoint", endpoint,
                 "raf-mechatag's endpoint (default: tcp://127.0.0.1:5571, or :5572 with --as)");
  app.add_option("--as", as, "Send with the operator key clients/NAME.key (configure needs it)");
  app.add_option("--timeout-ms", timeout_ms, "How long to wait for the reply")
      ->capture_default_str();
  app.add_option("--deadline-ms", deadline_ms, "Deadline for the service (0: none)");
  app.add_option("--encoding", encoding, "detect-image: png, jpeg or gray8")->capture_default_str();
  app.add_option("OP", op, "status, detect, detect-image or configure")->required();
  app.add_option("ARG", arg, "detect-image: the image file; configure: a JSON object");
  CLI11_PARSE(app, argc, argv);
  raf::setup_logging(common.log_level);
  raf::install_shutdown_handlers();
  raf::proto::MechaTagRequest req;
  req.op = op == "detect-image" ? "detect_image" : op;
  if (deadline_ms > 0) req.deadline_ns = raf::wall_ns() + std::int64_t{deadline_ms} * 1000000;
  if (op == "detect-image") {
    const cv::Mat img = cv::imread(arg, cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      std::cerr << arg << ": cannot read the image\n";
      return 2;
    }
    req.image = raf::mechatag::encode_image(img, encoding);
  } else if (op == "configure") {
    const auto j = raf::Json::parse(arg, nullptr, false);
    if (!j.is_object()) {
      std::cerr << "configure: ARG must be a JSON object\n";
      return 2;
    }
    req.config = j;
  }
  std::optional<raf::CurveClientOptions> curve;
  if (!as.empty()) {
    const auto dir = raf::find_config_dir(common.config_dir);
    auto services = raf::load_json_file(dir / "services.json");
    auto auth = services ? raf::AuthSettings::parse(*services) : services.error();
    auto key = auth ? raf::client_curve(*auth, "mechatag", as)
                    : raf::Result<std::optional<raf::CurveClientOptions>>(auth.error());
    if (!key) {
      std::cerr << "--as " << as << ": " << key.error().message << "\n";
      return 2;
    }
    curve = *key;
  }
  if (endpoint.empty()) endpoint = as.empty() ? "tcp://127.0.0.1:5571" : "tcp://127.0.0.1:5572";
  raf::mechatag::MechaTagClient client(endpoint, "cli", curve);
  auto reply = client.call(req, std::chrono::milliseconds(timeout_ms));
  if (!reply) {
    std::cerr << reply.error().message << "\n";
    return 1;
  }
  std::cout << raf::proto::encode(*reply) << std::endl;
  return reply->status == "ok" ? 0 : 1;
}
