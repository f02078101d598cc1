#include "raf/auth.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>

namespace raf {

namespace {

namespace fs = std::filesystem;

constexpr const char* kSigningName = "clock";

std::string how_to_make_keys(const AuthSettings& auth) {
  return "make the keys with `raf-ctl keygen --setup` (keys_dir " + auth.keys_dir.string() +
         "; scripts/demo makes its own), or run open to anyone on the network with --insecure "
         "(services.json auth.insecure: true)";
}

Status make_curve_pair(const fs::path& pair, const fs::path& pub) {
  auto keys = make_curve_keypair();
  if (!keys) return keys.error();
  if (auto st = save_key_pair(pair, *keys); !st) return st;
  std::ofstream out(pub, std::ios::trunc);
  out << keys->public_z85 << "\n";
  if (!out) return make_error(pub.string() + ": cannot write");
  return Ok{};
}

}  // namespace

Result<AuthSettings> AuthSettings::parse(const Json& root) {
  AuthSettings a;
  if (!root.is_object() || !root.contains("auth")) return a;
  const Json& auth = root["auth"];
  if (!auth.is_object()) return make_error("auth: expected an object");
  for (const auto& [key, value] : auth.items()) {
    if (key == "keys_dir") {
      if (!value.is_string() || value.get<std::string>().empty())
        return make_error("auth.keys_dir: expected a folder name, got " + value.dump());
      a.keys_dir = value.get<std::string>();
    } else if (key == "insecure") {
      if (!value.is_boolean())
        return make_error(std::string("auth.insecure: expected a boolean, got ") +
                          value.type_name());
      a.insecure = value.get<bool>();
    } else {
      return make_error("auth." + key + ": unknown key (known: keys_dir, insecure)");
    }
  }
  return a;
}

fs::path KeyFolder::server_pair(const std::string& name) const {
  return dir_ / "servers" / (name + ".key");
}
fs::path KeyFolder::server_public(const std::string& name) const {
  return dir_ / "servers" / (name + ".pub");
}
fs::path KeyFolder::client_pair(const std::string& name) const {
  return dir_ / "clients" / (name + ".key");
}
fs::path KeyFolder::client_public(const std::string& name) const {
  return dir_ / "clients" / (name + ".pub");
}
fs::path KeyFolder::signing_pair(const std::string& name) const {
  return dir_ / "servers" / (name + ".sign");
}
fs::path KeyFolder::signing_public(const std::string& name) const {
  return dir_ / "servers" / (name + ".sign.pub");
}

bool is_key_name(const std::string& name) {
  if (name.empty() || name.size() > 32) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

Result<std::vector<KeyFolder::NamedKey>> KeyFolder::allowed_clients() const {
  std::vector<NamedKey> out;
  const fs::path dir = dir_ / "clients";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return make_error(dir.string() + ": no such folder");
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().extension() != ".pub") continue;
    const std::string name = entry.path().stem().string();
    if (!is_key_name(name))
      return make_error(entry.path().string() +
                        ": the file name is the key's name: letters, digits, '.', '_', '-'");
    auto keys = load_public_keys(entry.path());
    if (!keys) return keys.error();
    if (keys->size() != 1)
      return make_error(entry.path().string() + ": want exactly one public key");
    out.push_back({name, keys->front()});
  }
  if (ec) return make_error(dir.string() + ": " + ec.message());
  std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.name < b.name; });
  return out;
}

Result<std::vector<fs::path>> KeyFolder::make_missing(
    const std::vector<std::string>& clients) const {
  std::vector<fs::path> made;
  std::error_code ec;
  for (const char* sub : {"servers", "clients"}) {
    fs::create_directories(dir_ / sub, ec);
    if (ec) return make_error((dir_ / sub).string() + ": " + ec.message());
  }
  fs::permissions(dir_ / "servers", fs::perms::owner_all, ec);
  auto curve = [&](const fs::path& pair, const fs::path& pub) -> Status {
    if (fs::exists(pair)) return Ok{};
    if (auto st = make_curve_pair(pair, pub); !st) return st;
    made.push_back(pair);
    return Ok{};
  };
  for (const auto& s : kServerKeyNames)
    if (auto st = curve(server_pair(s), server_public(s)); !st) return st.error();
  for (const auto& c : clients) {
    if (!is_key_name(c))
      return make_error("client name '" + c + "': letters, digits, '.', '_', '-' (at most 32)");
    if (auto st = curve(client_pair(c), client_public(c)); !st) return st.error();
  }
  if (!fs::exists(signing_pair(kSigningName))) {
    auto key = make_signing_key();
    if (!key) return key.error();
    if (auto st = save_signing_key(signing_pair(kSigningName), signing_public(kSigningName), *key);
        !st)
      return st.error();
    made.push_back(signing_pair(kSigningName));
  }
  return made;
}

std::string insecure_warning(const std::string& what) {
  return "INSECURE: " + what +
         " open to anyone on the network, without keys (--insecure or services.json "
         "auth.insecure); never so at a venue";
}

Result<std::optional<CurveServerOptions>> server_curve(const AuthSettings& auth,
                                                       const std::string& server) {
  if (auth.insecure) return std::optional<CurveServerOptions>{};
  const KeyFolder keys(auth.keys_dir);
  auto pair = load_key_pair(keys.server_pair(server));
  if (!pair) return make_error(pair.error().message + ": " + how_to_make_keys(auth));
  auto clients = keys.allowed_clients();
  if (!clients) return make_error(clients.error().message + ": " + how_to_make_keys(auth));
  CurveServerOptions curve{*pair, {}, {}};
  for (const auto& c : *clients) {
    curve.allowed_clients.push_back(c.public_z85);
    curve.client_names[c.public_z85] = c.name;
  }
  if (curve.allowed_clients.empty())
    spdlog::warn("{}: no client key in {}: every command will be refused", server,
                 (keys.dir() / "clients").string());
  return std::optional<CurveServerOptions>{curve};
}

Result<std::optional<CurveClientOptions>> client_curve(const AuthSettings& auth,
                                                       const std::string& server,
                                                       const std::string& client) {
  if (auth.insecure) return std::optional<CurveClientOptions>{};
  const KeyFolder keys(auth.keys_dir);
  auto mine = load_key_pair(keys.client_pair(client));
  if (!mine) return make_error(mine.error().message + ": " + how_to_make_keys(auth));
  auto theirs = load_public_keys(keys.server_public(server));
  if (!theirs) return make_error(theirs.error().message + ": " + how_to_make_keys(auth));
  if (theirs->size() != 1)
    return make_error(keys.server_public(server).string() + ": want exactly one public key");
  return std::optional<CurveClientOptions>{CurveClientOptions{*mine, theirs->front()}};
}

Result<AuthSettings> auth_settings(const Json& services_root, bool insecure_flag,
                                   const std::string& what) {
  auto auth = AuthSettings::parse(services_root);
  if (!auth) return make_error("services.json: " + auth.error().message);
  if (insecure_flag) auth->insecure = true;
  if (auth->insecure) spdlog::warn("{}", insecure_warning(what));
  return auth;
}

Result<std::optional<CurveServerOptions>> command_auth(const Json& services_root,
                                                       const std::string& server,
                                                       bool insecure_flag) {
  auto auth = auth_settings(services_root, insecure_flag, server + " commands are");
  if (!auth) return auth.error();
  auto curve = server_curve(*auth, server);
  if (curve && *curve)
    spdlog::info("{}: commands need a key: {} client key(s) allowed from {}", server,
                 (*curve)->allowed_clients.size(), (auth->keys_dir / "clients").string());
  return curve;
}

Result<std::optional<SigningKey>> clock_signing_key(const AuthSettings& auth) {
  if (auth.insecure) return std::optional<SigningKey>{};
  auto key = load_signing_key(KeyFolder(auth.keys_dir).signing_pair(kSigningName));
  if (!key) return make_error(key.error().message + ": " + how_to_make_keys(auth));
  return std::optional<SigningKey>{*key};
}

Result<std::optional<VerifyKey>> clock_verify_key(const AuthSettings& auth) {
  if (auth.insecure) return std::optional<VerifyKey>{};
  auto key = load_verify_key(KeyFolder(auth.keys_dir).signing_public(kSigningName));
  if (!key) return make_error(key.error().message + ": " + how_to_make_keys(auth));
  return std::optional<VerifyKey>{*key};
}

}  // namespace raf
