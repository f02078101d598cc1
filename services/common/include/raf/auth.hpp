// Who may command the services, and with which keys.
//
// services.json "auth": {"keys_dir": "var/keys", "insecure": false}. A
// relative keys_dir is found from the working directory, like the journals.
// The keys folder is made by `raf-ctl keygen --setup` and never committed:
//   servers/NAME.key, NAME.pub    CurveZMQ key pair and public key of the
//                                 referee, the clock and MechaTag
//   servers/clock.sign, .sign.pub the clock's Ed25519 key for the display
//                                 datagrams (raf/signing.hpp)
//   clients/NAME.key, NAME.pub    an operator client's key pair (operator,
//                                 web, ...) and its public key
// The allow-list is every clients/NAME.pub, and NAME is what the services
// journal as the operator (`by`): delete the file to revoke the key. An
// operator's machine needs only its clients/NAME.key and servers/*.pub.
//
// Without keys a service refuses to start, unless it is told to run open to
// anyone on the network (--insecure, or "insecure": true), which it then
// warns about at start and in its status.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "raf/command_server.hpp"
#include "raf/json_file.hpp"
#include "raf/signing.hpp"

namespace raf {

struct AuthSettings {
  std::filesystem::path keys_dir = "var/keys";
  bool insecure = false;
  // The "auth" object of services.json (missing: the defaults); an error
  // names the key ("auth.insecure: expected a boolean, got string").
  static Result<AuthSettings> parse(const Json& services_root);
};

// The files of a keys folder (see above).
class KeyFolder {
 public:
  explicit KeyFolder(std::filesystem::path dir) : dir_(std::move(dir)) {}
  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path server_pair(const std::string& name) const;
  std::filesystem::path server_public(const std::string& name) const;
  std::filesystem::path client_pair(const std::string& name) const;
  std::filesystem::path client_public(const std::string& name) const;
  std::filesystem::path signing_pair(const std::string& name) const;
  std::filesystem::path signing_public(const std::string& name) const;

  struct NamedKey {
    std::string name;
    std::string public_z85;
  };
  // Every clients/NAME.pub, sorted by name; an unreadable or malformed one
  // is an error naming the file.
  Result<std::vector<NamedKey>> allowed_clients() const;

  // Makes what is missing: the servers' key pairs (referee, clock,
  // mechatag), the clock's signing key and the given clients' key pairs;
  // keeps what exists. Returns the files written.
  Result<std::vector<std::filesystem::path>> make_missing(
      const std::vector<std::string>& clients) const;

 private:
  std::filesystem::path dir_;
};

inline const std::vector<std::string> kServerKeyNames = {"referee", "clock", "mechatag"};
inline const std::vector<std::string> kDefaultClientNames = {"operator", "web"};

// A client name: letters, digits, '.', '_', '-', at most 32.
bool is_key_name(const std::string& name);

// The loud line an insecure service logs at start.
std::string insecure_warning(const std::string& what);

// A server's Curve options from the keys folder: its key pair and every
// allowed client with its name. nullopt when insecure (warned about).
Result<std::optional<CurveServerOptions>> server_curve(const AuthSettings& auth,
                                                       const std::string& server);

// A client's Curve options to reach `server`: its key pair and the server's
// public key. nullopt when insecure.
Result<std::optional<CurveClientOptions>> client_curve(const AuthSettings& auth,
                                                       const std::string& server,
                                                       const std::string& client);

// services.json's auth settings with a command line's --insecure on top; an
// insecure result is logged as a warning naming `what` is open.
Result<AuthSettings> auth_settings(const Json& services_root, bool insecure_flag,
                                   const std::string& what);

// A service's command socket options in one call: auth_settings, then
// server_curve. The error says how to make the keys.
Result<std::optional<CurveServerOptions>> command_auth(const Json& services_root,
                                                       const std::string& server,
                                                       bool insecure_flag);

// The clock's display-datagram keys; nullopt when insecure.
Result<std::optional<SigningKey>> clock_signing_key(const AuthSettings& auth);
Result<std::optional<VerifyKey>> clock_verify_key(const AuthSettings& auth);

}  // namespace raf
