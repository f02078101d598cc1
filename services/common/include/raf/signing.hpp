// Ed25519 signatures for datagrams anyone on the network could forge (the
// clock's display broadcast), with libsodium: the sender signs each datagram
// with its secret key, receivers keep only what verifies with its public key.
//
// A signed datagram is the payload, then "\nsig:" and the 64-byte signature
// in base64 (93 bytes in all). The signature covers a domain text and the
// payload, so a signature made for one kind of message is worth nothing for
// another.
//
// Key files: the pair is JSON {"public": BASE64, "secret": BASE64} (mode
// 0600); the public key file is the public key in base64 on one line (a pair
// file is accepted there too: only its public key is read).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "raf/result.hpp"

namespace raf {

struct VerifyKey {
  std::array<std::uint8_t, 32> bytes{};
  bool operator==(const VerifyKey&) const = default;
};

struct SigningKey {
  std::array<std::uint8_t, 64> secret{};
  VerifyKey public_key;
};

// What the signature trailer adds to a payload.
inline constexpr std::size_t kSignatureTrailerBytes = 5 + 88;

Result<SigningKey> make_signing_key();
Status save_signing_key(const std::filesystem::path& pair_file,
                        const std::filesystem::path& public_file, const SigningKey& key);
Result<SigningKey> load_signing_key(const std::filesystem::path& pair_file);
Result<VerifyKey> load_verify_key(const std::filesystem::path& file);
std::string to_base64(const VerifyKey& key);

// payload + "\nsig:" + base64(signature over domain and payload).
std::string sign_datagram(std::string_view domain, std::string_view payload, const SigningKey& key);

enum class Signature { Valid, Missing, Invalid };

struct Verified {
  Signature signature = Signature::Missing;
  std::string_view payload;  // set only when Valid (a view into the datagram)
};

// Never throws, whatever the bytes.
Verified verify_datagram(std::string_view domain, std::string_view datagram, const VerifyKey& key);

const char* to_string(Signature s);

// The domain of the clock's display datagrams (raf.clock.state/1).
inline constexpr std::string_view kClockDisplayDomain = "raf.clock.state/1";

}  // namespace raf
