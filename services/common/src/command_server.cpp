#include "raf/command_server.hpp"

#include <pthread.h>
#include <sys/stat.h>

#include <zmq.h>
#include <csignal>

#include <array>
#include <fstream>
#include <sstream>

#include "raf/text_file.hpp"
#include "raf/time_source.hpp"

namespace raf {

namespace {

constexpr const char* kZapEndpoint = "inproc://zeromq.zap.01";
constexpr std::size_t kZ85KeyChars = 40;
constexpr std::size_t kBinaryKeyBytes = 32;

std::optional<std::string> z85_to_binary(const std::string& z85) {
  if (!is_z85_key(z85)) return std::nullopt;
  std::array<std::uint8_t, kBinaryKeyBytes> out{};
  if (zmq_z85_decode(out.data(), z85.c_str()) == nullptr) return std::nullopt;
  return std::string(reinterpret_cast<const char*>(out.data()), out.size());
}

// The id of a request that did not decode, when it has one, so the client
// can still match the error reply.
std::string salvage_id(const std::string& body) {
  auto doc = proto::Json::parse(body, nullptr, false);
  if (!doc.is_object() || !doc.contains("id") || !doc["id"].is_string()) return "";
  auto id = doc["id"].get<std::string>();
  return id.size() > 128 ? id.substr(0, 128) : id;
}

// One ZAP reply (RFC 27): version, request id, status code and text, user
// id, metadata.
// The user id is the key's name: libzmq gives it to every message of the
// connection as its "User-Id" property.
void send_zap_reply(zmq::socket_t& zap, const std::string& request_id, const std::string* user_id) {
  const auto more = zmq::send_flags::sndmore;
  zap.send(zmq::buffer(std::string("1.0")), more);
  zap.send(zmq::buffer(request_id), more);
  zap.send(zmq::buffer(std::string(user_id ? "200" : "400")), more);
  zap.send(zmq::buffer(std::string(user_id ? "OK" : "client key not allowed")), more);
  zap.send(zmq::buffer(user_id ? *user_id : std::string()), more);
  zap.send(zmq::const_buffer("", 0), zmq::send_flags::none);
}

}  // namespace

std::string client_name(const CurveServerOptions& curve, const std::string& public_z85) {
  auto it = curve.client_names.find(public_z85);
  if (it != curve.client_names.end() && !it->second.empty()) return it->second;
  return "key:" + public_z85.substr(0, 8);
}

bool is_z85_key(const std::string& text) {
  static const std::string alphabet =
      "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";
  return text.size() == kZ85KeyChars && text.find_first_not_of(alphabet) == std::string::npos;
}

Result<CurveKeyPair> make_curve_keypair() {
  if (!zmq_has("curve")) return make_error("libzmq was built without CURVE support");
  std::array<char, kZ85KeyChars + 1> pub{}, sec{};
  if (zmq_curve_keypair(pub.data(), sec.data()) != 0) {
    return make_error(std::string("zmq_curve_keypair: ") + zmq_strerror(zmq_errno()));
  }
  return CurveKeyPair{pub.data(), sec.data()};
}

Result<std::string> curve_public_from_secret(const std::string& secret_z85) {
  if (!is_z85_key(secret_z85)) return make_error("not a 40-character Z85 key");
  std::array<char, kZ85KeyChars + 1> pub{};
  if (zmq_curve_public(pub.data(), secret_z85.c_str()) != 0) {
    return make_error(std::string("zmq_curve_public: ") + zmq_strerror(zmq_errno()));
  }
  return std::string(pub.data());
}

Status save_key_pair(const std::filesystem::path& file, const CurveKeyPair& keys) {
  {
    std::ofstream out(file, std::ios::trunc);
    if (!out) return make_error(file.string() + ": cannot write");
    out << proto::Json{{"public", keys.public_z85}, {"secret", keys.secret_z85}}.dump(2) << "\n";
    if (!out) return make_error(file.string() + ": write failed");
  }
  ::chmod(file.c_str(), S_IRUSR | S_IWUSR);
  return Ok{};
}

Result<CurveKeyPair> load_key_pair(const std::filesystem::path& file) {
  auto text = read_text_file(file);
  if (!text) return text.error();
  auto doc = proto::Json::parse(*text, nullptr, false);
  if (!doc.is_object() || !doc.contains("secret") || !doc["secret"].is_string()) {
    return make_error(file.string() + ": not a key pair (want JSON {\"public\", \"secret\"})");
  }
  CurveKeyPair keys;
  keys.secret_z85 = doc["secret"].get<std::string>();
  auto pub = curve_public_from_secret(keys.secret_z85);
  if (!pub) return make_error(file.string() + ": secret: " + pub.error().message);
  keys.public_z85 = *pub;
  if (doc.contains("public") && doc["public"] != keys.public_z85) {
    return make_error(file.string() + ": public: does not match the secret key");
  }
  return keys;
}

Result<std::vector<std::string>> load_public_keys(const std::filesystem::path& file) {
  auto text = read_text_file(file);
  if (!text) return text.error();
  auto doc = proto::Json::parse(*text, nullptr, false);
  if (doc.is_object()) {
    auto pair = load_key_pair(file);
    if (!pair) return pair.error();
    return std::vector<std::string>{pair->public_z85};
  }
  std::vector<std::string> keys;
  std::istringstream lines(*text);
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    // Only whole-line comments: '#' is a Z85 character.
    line = trim(line);
    if (line.empty() || line.front() == '#') continue;
    if (!is_z85_key(line)) {
      return make_error(file.string() + ":" + std::to_string(number) +
                        ": not a 40-character Z85 public key");
    }
    keys.push_back(line);
  }
  return keys;
}

proto::CommandReply make_reply(const proto::CommandRequest& request) {
  proto::CommandReply reply;
  reply.id = request.id;
  reply.ok = true;
  reply.stamp_ns = system_time().wall_ns();
  return reply;
}

proto::CommandReply make_error_reply(const std::string& id, const std::string& error) {
  proto::CommandReply reply;
  reply.id = id;
  reply.ok = false;
  reply.error = error;
  reply.stamp_ns = system_time().wall_ns();
  return reply;
}

CommandServer::CommandServer(zmq::context_t& ctx, const CommandServerOptions& options)
    : socket_(make_socket(ctx, zmq::socket_type::router, options.zmq)) {}

CommandServer::~CommandServer() = default;

Result<std::unique_ptr<CommandServer>> CommandServer::create(zmq::context_t& ctx,
                                                             const CommandServerOptions& options) {
  std::unique_ptr<CommandServer> server;
  try {
    server.reset(new CommandServer(ctx, options));
    // A peer that vanishes must not make a reply block or throw.
    server->socket_.set(zmq::sockopt::router_mandatory, false);
    if (options.curve) {
      auto zap = ZapHandler::start(ctx, *options.curve);
      if (!zap) return zap.error();
      server->zap_ = std::move(*zap);
      server->stats_.authenticated = true;
      server->stats_.allowed_clients = server->zap_->allowed();
      ZapHandler::make_curve_server(server->socket_, *options.curve);
    }
    server->socket_.bind(options.bind);
  } catch (const zmq::error_t& e) {
    return make_error("command socket " + options.bind + ": " + e.what());
  }
  return server;
}

Result<std::unique_ptr<ZapHandler>> ZapHandler::start(zmq::context_t& ctx,
                                                      const CurveServerOptions& curve) {
  std::vector<Key> keys;
  for (const auto& key : curve.allowed_clients) {
    auto binary = z85_to_binary(key);
    if (!binary) return make_error("allowed client key is not Z85: " + key);
    keys.push_back({*binary, client_name(curve, key)});
  }
  if (!zmq_has("curve")) return make_error("libzmq was built without CURVE support");
  try {
    // Bound here, before any Curve socket accepts anyone, so that no
    // connection is ever let through unauthenticated.
    zmq::socket_t zap(ctx, zmq::socket_type::rep);
    zap.set(zmq::sockopt::linger, 0);
    zap.bind(kZapEndpoint);
    return std::unique_ptr<ZapHandler>(new ZapHandler(std::move(zap), std::move(keys)));
  } catch (const zmq::error_t& e) {
    return make_error(std::string("ZAP handler ") + kZapEndpoint + ": " + e.what());
  }
}

void ZapHandler::make_curve_server(zmq::socket_t& socket, const CurveServerOptions& curve) {
  socket.set(zmq::sockopt::curve_server, true);
  socket.set(zmq::sockopt::curve_secretkey, curve.server_keys.secret_z85);
  socket.set(zmq::sockopt::zap_domain, "raf");
}

ZapHandler::ZapHandler(zmq::socket_t zap, std::vector<Key> keys)
    : zap_(std::move(zap)), keys_(std::move(keys)) {
  thread_ = std::thread(&ZapHandler::loop, this);
}

ZapHandler::~ZapHandler() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

void ZapHandler::loop() {
  // Stop signals belong to the service's main loop, not to this thread.
  sigset_t all;
  sigfillset(&all);
  pthread_sigmask(SIG_BLOCK, &all, nullptr);
  while (!stop_.load()) {
    zmq::pollitem_t item{zap_.handle(), 0, ZMQ_POLLIN, 0};
    try {
      if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) <= 0) continue;
      std::vector<std::string> frames;
      do {
        zmq::message_t msg;
        if (!zap_.recv(msg, zmq::recv_flags::dontwait)) break;
        frames.emplace_back(msg.to_string());
      } while (zap_.get(zmq::sockopt::rcvmore));
      // version, request id, domain, address, identity, mechanism, credentials...
      const std::string request_id = frames.size() > 1 ? frames[1] : "";
      const std::string* name = nullptr;
      if (frames.size() >= 7 && frames[0] == "1.0" && frames[5] == "CURVE") {
        for (const auto& key : keys_)
          if (key.binary == frames[6]) name = &key.name;
      }
      if (!name) denied_.fetch_add(1);
      send_zap_reply(zap_, request_id, name);
    } catch (const zmq::error_t&) {
      continue;
    }
  }
}

std::string CommandServer::endpoint() const {
  return socket_.get(zmq::sockopt::last_endpoint);
}

CommandServerStats CommandServer::stats() const {
  auto s = stats_;
  s.denied = zap_ ? zap_->denied() : 0;
  return s;
}

std::string CommandServer::answer(const std::string& body, const Handler& handler,
                                  const std::string& user_id) {
  // Only the ZAP handler names a peer: with Curve off nobody is anybody.
  caller_ = user_id.empty() || !stats_.authenticated ? Caller{} : Caller{user_id, true};
  proto::CommandReply reply;
  auto decoded = proto::decode<proto::CommandRequest>(body);
  if (!decoded) {
    ++stats_.malformed;
    reply = make_error_reply(salvage_id(body), "malformed request: " + decoded.error().message);
  } else {
    ++stats_.requests;
    try {
      reply = handler(*decoded);
    } catch (const std::exception& e) {
      reply = make_error_reply(decoded->id, std::string("command failed: ") + e.what());
    }
    reply.id = decoded->id;
    if (decoded->command == "status" && reply.ok && reply.result.is_object())
      reply.result["auth"] = {{"mode", stats_.authenticated ? "curve" : "insecure"},
                              {"caller", caller_.name},
                              {"allowed_clients", stats_.allowed_clients}};
  }
  reply.seq = ++reply_seq_;
  if (reply.stamp_ns <= 0) reply.stamp_ns = system_time().wall_ns();
  if (reply.ok) reply.error.reset();
  return proto::encode(reply);
}

int CommandServer::serve(std::chrono::milliseconds timeout, const Handler& handler, int max_batch) {
  int answered = 0;
  auto wait = timeout;
  try {
    while (answered < max_batch) {
      auto request = recv_router_request(socket_, wait);
      if (!request) break;
      const auto reply = answer(request->body, handler, request->user_id);
      if (!send_router_reply(socket_, *request, reply)) ++stats_.failed_replies;
      ++answered;
      wait = std::chrono::milliseconds(0);
    }
  } catch (const zmq::error_t&) {
    // EINTR from a stop signal; the caller's loop decides whether to go on.
  }
  return answered;
}

Result<proto::CommandReply> send_command(const std::string& endpoint,
                                         const proto::CommandRequest& request,
                                         std::chrono::milliseconds timeout,
                                         const std::optional<CurveClientOptions>& curve) {
  try {
    zmq::context_t ctx(1);
    auto socket = make_socket(ctx, zmq::socket_type::dealer, ZmqSettings{});
    if (curve) {
      socket.set(zmq::sockopt::curve_serverkey, curve->server_public_z85);
      socket.set(zmq::sockopt::curve_publickey, curve->client_keys.public_z85);
      socket.set(zmq::sockopt::curve_secretkey, curve->client_keys.secret_z85);
    }
    socket.connect(endpoint);
    auto req = request;
    if (req.seq == 0) req.seq = 1;
    if (req.stamp_ns <= 0) req.stamp_ns = system_time().wall_ns();
    const auto body = proto::encode(req);
    if (!socket.send(zmq::buffer(body), zmq::send_flags::none)) {
      return make_error(endpoint + ": could not send");
    }
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
      if (zmq::poll(&item, 1, std::max(left, std::chrono::milliseconds(1))) <= 0) continue;
      zmq::message_t msg;
      if (!socket.recv(msg, zmq::recv_flags::dontwait)) continue;
      auto reply = proto::decode<proto::CommandReply>(msg.to_string());
      if (!reply) return make_error(endpoint + ": bad reply: " + reply.error().message);
      if (reply->id == req.id) return *reply;
    }
    return make_error(endpoint + ": no reply within " + std::to_string(timeout.count()) +
                      " ms (server down, or the connection was refused: unknown Curve key?)");
  } catch (const zmq::error_t& e) {
    return make_error(endpoint + ": " + e.what());
  }
}

}  // namespace raf
