#include "raf/signing.hpp"

#include <sodium.h>
#include <sys/stat.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "raf/text_file.hpp"

namespace raf {

namespace {

constexpr std::string_view kTrailerTag = "\nsig:";
constexpr std::size_t kSignatureBase64 = 88;

bool sodium_ready() {
  static const bool ready = sodium_init() >= 0;
  return ready;
}

std::string base64_of(const std::uint8_t* data, std::size_t size) {
  std::string out(sodium_base64_ENCODED_LEN(size, sodium_base64_VARIANT_ORIGINAL), '\0');
  sodium_bin2base64(out.data(), out.size(), data, size, sodium_base64_VARIANT_ORIGINAL);
  out.resize(out.size() - 1);  // the terminating NUL
  return out;
}

// Exactly `N` bytes from base64 text, or false.
template <std::size_t N>
bool from_base64(std::string_view text, std::array<std::uint8_t, N>& out) {
  std::size_t len = 0;
  const char* end = nullptr;
  if (sodium_base642bin(out.data(), out.size(), text.data(), text.size(), nullptr, &len, &end,
                        sodium_base64_VARIANT_ORIGINAL) != 0)
    return false;
  return len == N && end == text.data() + text.size();
}

std::vector<std::uint8_t> signed_bytes(std::string_view domain, std::string_view payload) {
  std::vector<std::uint8_t> m;
  m.reserve(domain.size() + 1 + payload.size());
  m.insert(m.end(), domain.begin(), domain.end());
  m.push_back('\n');
  m.insert(m.end(), payload.begin(), payload.end());
  return m;
}

}  // namespace

Result<SigningKey> make_signing_key() {
  if (!sodium_ready()) return make_error("libsodium: initialisation failed");
  SigningKey key;
  crypto_sign_keypair(key.public_key.bytes.data(), key.secret.data());
  return key;
}

std::string to_base64(const VerifyKey& key) {
  return base64_of(key.bytes.data(), key.bytes.size());
}

Status save_signing_key(const std::filesystem::path& pair_file,
                        const std::filesystem::path& public_file, const SigningKey& key) {
  {
    // Created private: the secret is never readable by others, not even briefly.
    const auto old_mask = ::umask(077);
    std::ofstream out(pair_file, std::ios::trunc);
    ::umask(old_mask);
    if (!out) return make_error(pair_file.string() + ": cannot write");
    out << nlohmann::json{{"public", to_base64(key.public_key)},
                          {"secret", base64_of(key.secret.data(), key.secret.size())}}
               .dump(2)
        << "\n";
    if (!out) return make_error(pair_file.string() + ": write failed");
  }
  ::chmod(pair_file.c_str(), S_IRUSR | S_IWUSR);
  std::ofstream pub(public_file, std::ios::trunc);
  pub << to_base64(key.public_key) << "\n";
  if (!pub) return make_error(public_file.string() + ": cannot write");
  return Ok{};
}

Result<SigningKey> load_signing_key(const std::filesystem::path& pair_file) {
  if (!sodium_ready()) return make_error("libsodium: initialisation failed");
  auto text = read_text_file(pair_file);
  if (!text) return text.error();
  auto doc = nlohmann::json::parse(*text, nullptr, false);
  if (!doc.is_object() || !doc.contains("secret") || !doc["secret"].is_string())
    return make_error(pair_file.string() +
                      ": not a signing key (want JSON {\"public\", \"secret\"} in base64)");
  SigningKey key;
  if (!from_base64(doc["secret"].get<std::string>(), key.secret))
    return make_error(pair_file.string() + ": secret: not 64 bytes of base64");
  crypto_sign_ed25519_sk_to_pk(key.public_key.bytes.data(), key.secret.data());
  if (doc.contains("public") && doc["public"] != to_base64(key.public_key))
    return make_error(pair_file.string() + ": public: does not match the secret key");
  return key;
}

Result<VerifyKey> load_verify_key(const std::filesystem::path& file) {
  auto text = read_text_file(file);
  if (!text) return text.error();
  auto doc = nlohmann::json::parse(*text, nullptr, false);
  if (doc.is_object()) {
    auto pair = load_signing_key(file);
    if (!pair) return pair.error();
    return pair->public_key;
  }
  VerifyKey key;
  if (!from_base64(trim(*text), key.bytes))
    return make_error(file.string() + ": not a public signing key (32 bytes of base64)");
  return key;
}

std::string sign_datagram(std::string_view domain, std::string_view payload,
                          const SigningKey& key) {
  (void)sodium_ready();
  const auto m = signed_bytes(domain, payload);
  std::array<std::uint8_t, crypto_sign_BYTES> sig{};
  crypto_sign_detached(sig.data(), nullptr, m.data(), m.size(), key.secret.data());
  std::string out(payload);
  out += kTrailerTag;
  out += base64_of(sig.data(), sig.size());
  return out;
}

Verified verify_datagram(std::string_view domain, std::string_view datagram, const VerifyKey& key) {
  Verified v;
  const std::size_t trailer = kTrailerTag.size() + kSignatureBase64;
  static_assert(kSignatureTrailerBytes == kTrailerTag.size() + kSignatureBase64);
  if (datagram.size() < trailer ||
      datagram.substr(datagram.size() - trailer, kTrailerTag.size()) != kTrailerTag)
    return v;  // Missing
  v.signature = Signature::Invalid;
  std::array<std::uint8_t, crypto_sign_BYTES> sig{};
  if (!sodium_ready() || !from_base64(datagram.substr(datagram.size() - kSignatureBase64), sig))
    return v;
  const auto payload = datagram.substr(0, datagram.size() - trailer);
  const auto m = signed_bytes(domain, payload);
  if (crypto_sign_verify_detached(sig.data(), m.data(), m.size(), key.bytes.data()) != 0) return v;
  v.signature = Signature::Valid;
  v.payload = payload;
  return v;
}

const char* to_string(Signature s) {
  switch (s) {
    case Signature::Valid:
      return "valid";
    case Signature::Missing:
      return "unsigned";
    case Signature::Invalid:
      return "bad signature";
  }
  return "?";
}

}  // namespace raf
