// The keys folder, the allow-list with names, the auth settings, the display
// datagram signatures, and the display's filter against a spoofed datagram.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "raf/auth.hpp"
#include "raf/clock/display.hpp"
#include "raf/signing.hpp"

namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() /
           ("raf_auth_keys_" + std::to_string(::getpid()) + "_" + std::to_string(counter()++));
    fs::remove_all(path);
  }
  ~TempDir() { fs::remove_all(path); }
  static int& counter() {
    static int n = 0;
    return n;
  }
};

unsigned mode_of(const fs::path& p) {
  struct stat st {};
  ::stat(p.c_str(), &st);
  return st.st_mode & 0777;
}

TEST(KeyFolder, SetupMakesEveryKeyOnceAndKeepsThem) {
  TempDir dir;
  const raf::KeyFolder keys(dir.path);
  auto made = keys.make_missing({"operator", "web"});
  ASSERT_TRUE(made.ok()) << made.error().message;
  // referee, clock, mechatag, operator, web, and the clock's signing key.
  EXPECT_EQ(made->size(), 6u);
  for (const auto& f : *made) EXPECT_EQ(mode_of(f), 0600u) << f;
  const auto referee = raf::load_key_pair(keys.server_pair("referee"));
  ASSERT_TRUE(referee.ok());
  auto again = keys.make_missing({"operator", "web", "alice"});
  ASSERT_TRUE(again.ok());
  ASSERT_EQ(again->size(), 1u);  // only alice's
  EXPECT_EQ(again->front(), keys.client_pair("alice"));
  EXPECT_EQ(raf::load_key_pair(keys.server_pair("referee"))->secret_z85, referee->secret_z85);
}

TEST(KeyFolder, TheAllowListNamesEachKeyByItsFile) {
  TempDir dir;
  const raf::KeyFolder keys(dir.path);
  ASSERT_TRUE(keys.make_missing({"web", "operator"}).ok());
  auto allowed = keys.allowed_clients();
  ASSERT_TRUE(allowed.ok()) << allowed.error().message;
  ASSERT_EQ(allowed->size(), 2u);
  EXPECT_EQ((*allowed)[0].name, "operator");
  EXPECT_EQ((*allowed)[0].public_z85, raf::load_key_pair(keys.client_pair("operator"))->public_z85);
  EXPECT_EQ((*allowed)[1].name, "web");
  // Revoking a key is deleting its .pub.
  fs::remove(keys.client_public("web"));
  EXPECT_EQ(keys.allowed_clients()->size(), 1u);
  // A bad file is an error naming it, never a silently shorter list.
  std::ofstream(keys.client_public("broken")) << "not a key\n";
  auto bad = keys.allowed_clients();
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("broken.pub"), std::string::npos) << bad.error().message;
  EXPECT_FALSE(keys.make_missing({"../evil"}).ok());
}

TEST(AuthSettings, WrongTypesNameTheKey) {
  EXPECT_EQ(raf::AuthSettings::parse(raf::Json::object())->keys_dir, "var/keys");
  EXPECT_FALSE(raf::AuthSettings::parse(raf::Json::object())->insecure);
  auto a = raf::AuthSettings::parse({{"auth", {{"insecure", "yes"}}}});
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.error().message.find("auth.insecure"), std::string::npos);
  auto b = raf::AuthSettings::parse({{"auth", {{"keys_dir", 5}}}});
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().message.find("auth.keys_dir"), std::string::npos);
  auto c = raf::AuthSettings::parse({{"auth", {{"insecur", true}}}});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().message.find("auth.insecur"), std::string::npos);
}

TEST(AuthSettings, WithoutKeysTheErrorSaysHowToMakeThem) {
  TempDir dir;
  raf::AuthSettings auth;
  auth.keys_dir = dir.path;
  auto curve = raf::server_curve(auth, "referee");
  ASSERT_FALSE(curve.ok());
  EXPECT_NE(curve.error().message.find("raf-ctl keygen --setup"), std::string::npos);
  EXPECT_NE(curve.error().message.find("--insecure"), std::string::npos);
  auth.insecure = true;
  auto open = raf::server_curve(auth, "referee");
  ASSERT_TRUE(open.ok());
  EXPECT_FALSE(open->has_value());
}

TEST(AuthSettings, ServerOptionsCarryTheNames) {
  TempDir dir;
  ASSERT_TRUE(raf::KeyFolder(dir.path).make_missing({"operator", "web"}).ok());
  raf::AuthSettings auth;
  auth.keys_dir = dir.path;
  auto curve = raf::server_curve(auth, "clock");
  ASSERT_TRUE(curve.ok()) << curve.error().message;
  ASSERT_TRUE(curve->has_value());
  ASSERT_EQ((*curve)->allowed_clients.size(), 2u);
  const auto web = raf::load_key_pair(raf::KeyFolder(dir.path).client_pair("web"));
  EXPECT_EQ(raf::client_name(**curve, web->public_z85), "web");
  EXPECT_EQ(raf::client_name(**curve, std::string(40, 'a')), "key:aaaaaaaa");
  auto client = raf::client_curve(auth, "clock", "web");
  ASSERT_TRUE(client.ok());
  EXPECT_EQ((*client)->server_public_z85, (*curve)->server_keys.public_z85);
}

TEST(Signing, OnlyTheKeysSignatureOverTheseBytesVerifies) {
  auto key = raf::make_signing_key();
  auto other = raf::make_signing_key();
  ASSERT_TRUE(key.ok() && other.ok());
  const std::string payload = R"({"schema":"raf.clock.state/1","score":3})";
  const auto signed_bytes = raf::sign_datagram(raf::kClockDisplayDomain, payload, *key);
  EXPECT_EQ(signed_bytes.size(), payload.size() + raf::kSignatureTrailerBytes);
  auto ok = raf::verify_datagram(raf::kClockDisplayDomain, signed_bytes, key->public_key);
  EXPECT_EQ(ok.signature, raf::Signature::Valid);
  EXPECT_EQ(ok.payload, payload);
  EXPECT_EQ(raf::verify_datagram(raf::kClockDisplayDomain, payload, key->public_key).signature,
            raf::Signature::Missing);
  EXPECT_EQ(
      raf::verify_datagram(raf::kClockDisplayDomain, signed_bytes, other->public_key).signature,
      raf::Signature::Invalid);
  EXPECT_EQ(raf::verify_datagram("another.kind/1", signed_bytes, key->public_key).signature,
            raf::Signature::Invalid);
  // One changed byte anywhere: the payload or the signature.
  for (std::size_t i = 0; i < signed_bytes.size(); i += 7) {
    std::string tampered = signed_bytes;
    tampered[i] = static_cast<char>(tampered[i] ^ 0x01);
    EXPECT_NE(raf::verify_datagram(raf::kClockDisplayDomain, tampered, key->public_key).signature,
              raf::Signature::Valid)
        << "byte " << i;
  }
}

TEST(Signing, AnyBytesAreAnAnswerNeverACrash) {
  auto key = raf::make_signing_key();
  ASSERT_TRUE(key.ok());
  std::mt19937 rng(7);
  const auto good = raf::sign_datagram(raf::kClockDisplayDomain, "{}", *key);
  for (int i = 0; i < 2000; ++i) {
    std::string bytes = i % 2 ? good.substr(0, rng() % (good.size() + 1)) : std::string();
    const std::size_t extra = rng() % 200;
    for (std::size_t k = 0; k < extra; ++k) bytes.push_back(static_cast<char>(rng()));
    if (i % 3 == 0) bytes += "\nsig:" + std::string(88, static_cast<char>('A' + i % 26));
    const auto v = raf::verify_datagram(raf::kClockDisplayDomain, bytes, key->public_key);
    if (v.signature == raf::Signature::Valid) {
      EXPECT_EQ(bytes, good);
    }
  }
}

TEST(Signing, KeyFilesRoundTrip) {
  TempDir dir;
  fs::create_directories(dir.path);
  auto key = raf::make_signing_key();
  ASSERT_TRUE(raf::save_signing_key(dir.path / "k.sign", dir.path / "k.sign.pub", *key).ok());
  EXPECT_EQ(mode_of(dir.path / "k.sign"), 0600u);
  auto loaded = raf::load_signing_key(dir.path / "k.sign");
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  EXPECT_EQ(loaded->secret, key->secret);
  EXPECT_EQ(*raf::load_verify_key(dir.path / "k.sign.pub"), key->public_key);
  EXPECT_EQ(*raf::load_verify_key(dir.path / "k.sign"), key->public_key);
  std::ofstream(dir.path / "bad.pub") << "AAAA\n";
  EXPECT_FALSE(raf::load_verify_key(dir.path / "bad.pub").ok());
}

raf::proto::ClockState state(std::uint64_t seq, std::int64_t stamp, int score) {
  raf::proto::ClockState s;
  s.seq = seq;
  s.stamp_ns = stamp;
  s.score = score;
  return s;
}

// Finding 4: one datagram with seq and stamp INT64_MAX made every real one
// look stale until the display restarted.
TEST(DatagramFilter, AForgedDatagramFromTheFutureCannotPinTheDisplay) {
  constexpr std::int64_t kSecond = 1'000'000'000;
  raf::clock::DatagramFilter filter(kSecond);
  std::int64_t now = 0;
  std::uint64_t seq = 1;
  ASSERT_TRUE(filter.offer(state(seq++, 1000, 1), now));
  constexpr auto kMax = std::numeric_limits<std::int64_t>::max();
  EXPECT_TRUE(filter.offer(state(static_cast<std::uint64_t>(kMax), kMax, 99), now += 1));
  // The clock goes on at 10 Hz: held off for at most the resync time.
  int refused = 0;
  bool back = false;
  for (int i = 0; i < 30 && !back; ++i) {
    now += kSecond / 10;
    back = filter.offer(state(seq++, 2000 + i, 1), now);
    if (!back) ++refused;
  }
  EXPECT_TRUE(back);
  EXPECT_LE(refused, 10);
  EXPECT_EQ(filter.latest()->score, 1);
  EXPECT_EQ(filter.resyncs(), 1u);
  // And from then on it follows the clock again, datagram by datagram.
  EXPECT_TRUE(filter.offer(state(seq++, 3000, 2), now += kSecond / 10));
  EXPECT_FALSE(filter.offer(state(seq - 2, 2999, 7), now += kSecond / 10));  // a late one
}

TEST(DatagramFilter, UnsignedAndForgedDatagramsNeverReachIt) {
  auto key = raf::make_signing_key();
  auto other = raf::make_signing_key();
  const std::string json = raf::proto::encode(state(5, 10, 3));
  EXPECT_TRUE(raf::clock::read_display_datagram(
                  raf::sign_datagram(raf::kClockDisplayDomain, json, *key), key->public_key)
                  .ok());
  auto unsigned_one = raf::clock::read_display_datagram(json, key->public_key);
  ASSERT_FALSE(unsigned_one.ok());
  EXPECT_EQ(unsigned_one.error().message, "unsigned");
  auto forged = raf::clock::read_display_datagram(
      raf::sign_datagram(raf::kClockDisplayDomain, json, *other), key->public_key);
  ASSERT_FALSE(forged.ok());
  EXPECT_EQ(forged.error().message, "bad signature");
  // Insecure: the JSON alone.
  EXPECT_TRUE(raf::clock::read_display_datagram(json, std::nullopt).ok());
}

}  // namespace
