// The operator command socket shared by raf-referee and raf-clock, and the
// client side that raf-ctl and the tests use.
//
// Server: a ROUTER socket that receives raf.command.request/1 (JSON) and
// answers raf.command.reply/1 with the same id. The service supplies the
// handler; a request that does not decode gets an error reply and never
// reaches the handler (so it can change no state), and a handler that throws
// gets an error reply too. The server never crashes on what a peer sends.
//
// CurveZMQ (raf/auth.hpp makes the options from the keys folder): the server
// has a key pair and an allow-list of client public keys (Z85), each with a
// name. A ZAP handler thread (inproc://zeromq.zap.01, RFC 27) answers
// libzmq's authentication requests: 200 and the key's name as the user id
// for a listed key, 400 otherwise, so an unknown client's connection is
// dropped before any of its messages is delivered. The handler learns who
// sent the request it answers from caller(): the name of the key, never
// anything the request says about itself. Only one ZAP handler can exist per ZeroMQ context:
// give each Curve server its own context (the services have one each).
//
// Key files: a key pair is JSON {"public": Z85, "secret": Z85} (what
// `raf-ctl keygen` writes); a public key file or an allow-list is text with
// one Z85 key per line (a line starting with '#' is a comment; a key pair file is accepted as
// an allow-list entry too, its public key is used).
#pragma once

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "raf/proto/command.hpp"
#include "raf/result.hpp"
#include "raf/zmq_util.hpp"

namespace raf {

// A CurveZMQ key pair, both keys as 40-character Z85 text.
struct CurveKeyPair {
  std::string public_z85;
  std::string secret_z85;
};

// A fresh key pair from libzmq (zmq_curve_keypair); fails when libzmq was
// built without CURVE support.
Result<CurveKeyPair> make_curve_keypair();
// The Z85 public key that belongs to a secret key.
Result<std::string> curve_public_from_secret(const std::string& secret_z85);
bool is_z85_key(const std::string& text);

// Writes {"public", "secret"} JSON with mode 0600.
Status save_key_pair(const std::filesystem::path& file, const CurveKeyPair& keys);
Result<CurveKeyPair> load_key_pair(const std::filesystem::path& file);
// Public keys from a file (see above for the formats accepted).
Result<std::vector<std::string>> load_public_keys(const std::filesystem::path& file);

struct CurveServerOptions {
  CurveKeyPair server_keys;
  std::vector<std::string> allowed_clients;  // Z85 public keys
  // Z85 public key -> the name the service records (journals) for it; a key
  // without one is named "key:" and its first 8 characters.
  std::map<std::string, std::string> client_names;
};

// The name of a listed client key (see client_names).
std::string client_name(const CurveServerOptions& curve, const std::string& public_z85);

// Who sent the request being answered.
struct Caller {
  std::string name = "unauthenticated";  // the key's name when authenticated
  bool authenticated = false;
};

// libzmq's authentication (ZAP, RFC 27) for a context's Curve sockets: a
// thread on inproc://zeromq.zap.01 that admits the listed client keys, with
// their names as the connections' user id, and refuses every other one. A
// socket uses it when it sets zap_domain and curve_server before binding.
// One per context; it must exist before the socket binds.
class ZapHandler {
 public:
  static Result<std::unique_ptr<ZapHandler>> start(zmq::context_t& ctx,
                                                   const CurveServerOptions& curve);
  ~ZapHandler();
  ZapHandler(const ZapHandler&) = delete;
  ZapHandler& operator=(const ZapHandler&) = delete;
  std::uint64_t denied() const { return denied_.load(); }
  std::size_t allowed() const { return keys_.size(); }
  // Turns Curve on for `socket`'s next bind, with the server's secret key.
  static void make_curve_server(zmq::socket_t& socket, const CurveServerOptions& curve);

 private:
  struct Key {
    std::string binary;  // the 32-byte key, as ZAP gives it
    std::string name;
  };
  ZapHandler(zmq::socket_t zap, std::vector<Key> keys);
  void loop();

  zmq::socket_t zap_;
  std::vector<Key> keys_;
  std::atomic<std::uint64_t> denied_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

struct CommandServerOptions {
  std::string bind;  // e.g. "tcp://*:5553"; port 0 ("tcp://127.0.0.1:0") picks a free one
  ZmqSettings zmq;
  std::optional<CurveServerOptions> curve;  // nullopt: no authentication (--insecure)
};

struct CommandServerStats {
  std::uint64_t requests = 0;   // decoded and handed to the handler
  std::uint64_t malformed = 0;  // answered with an error without calling the handler
  std::uint64_t failed_replies = 0;
  std::uint64_t denied = 0;    // connections refused by the ZAP handler
  bool authenticated = false;  // Curve is on
  std::size_t allowed_clients = 0;
};

class CommandServer {
 public:
  using Handler = std::function<proto::CommandReply(const proto::CommandRequest&)>;

  // Binds the socket (and starts the ZAP thread when Curve is on).
  static Result<std::unique_ptr<CommandServer>> create(zmq::context_t& ctx,
                                                       const CommandServerOptions& options);
  ~CommandServer();
  CommandServer(const CommandServer&) = delete;
  CommandServer& operator=(const CommandServer&) = delete;

  // Waits up to `timeout` for requests and answers those that are ready, at
  // most `max_batch` of them, so that a flood of commands cannot starve the
  // service's other sockets and timers (the rest wait for the next call);
  // returns how many were answered.
  static constexpr int kDefaultBatch = 16;
  int serve(std::chrono::milliseconds timeout, const Handler& handler,
            int max_batch = kDefaultBatch);
  // The socket, for a service that polls it together with others; after it
  // is readable call serve(0ms, handler).
  zmq::socket_t& socket() { return socket_; }
  // The bound endpoint with the real port, e.g. "tcp://127.0.0.1:40123".
  std::string endpoint() const;
  CommandServerStats stats() const;
  // The sender of the request being handled (valid inside the handler).
  const Caller& caller() const { return caller_; }

  // Turns one request body into its reply body (the decode/dispatch step,
  // exposed for tests and for services that bring their own socket). A
  // status reply gets "auth": whether Curve is on, the caller's name, how
  // many client keys are allowed (an insecure service says so there).
  std::string answer(const std::string& body, const Handler& handler,
                     const std::string& user_id = "");

 private:
  CommandServer(zmq::context_t& ctx, const CommandServerOptions& options);

  zmq::socket_t socket_;
  std::uint64_t reply_seq_ = 0;
  CommandServerStats stats_;
  Caller caller_;
  std::unique_ptr<ZapHandler> zap_;
};

// A reply to a request, filled with the id and a fresh stamp; ok unless an
// error is given.
proto::CommandReply make_reply(const proto::CommandRequest& request);
proto::CommandReply make_error_reply(const std::string& id, const std::string& error);

struct CurveClientOptions {
  CurveKeyPair client_keys;
  std::string server_public_z85;
};

// Sends one request (a fresh DEALER socket) and waits up to `timeout` for the
// reply with the same id. An error when nothing came back in time: the
// server is down, or refused the connection (unknown Curve key).
Result<proto::CommandReply> send_command(const std::string& endpoint,
                                         const proto::CommandRequest& request,
                                         std::chrono::milliseconds timeout,
                                         const std::optional<CurveClientOptions>& curve = {});

}  // namespace raf
