// The one codec of the wire contract, fed arbitrary bytes as each message.
// Properties: nothing crashes or throws; whatever decodes re-encodes to a
// message that decodes again and encodes to the same bytes (so a relay or a
// journal never changes a message it passes on).
#include <cstdint>
#include <string>

#include "fuzz_input.hpp"
#include "raf/proto/all.hpp"

namespace {

template <class T>
void round_trip(std::string_view bytes) {
  const auto first = raf::proto::decode<T>(bytes);
  if (!first) {
    if (first.error().message.empty()) raf::fuzz::broken("a refused message says nothing");
    return;
  }
  const std::string encoded = raf::proto::encode(*first);
  const auto second = raf::proto::decode<T>(encoded);
  if (!second) raf::fuzz::broken("an encoded message does not decode");
  if (raf::proto::encode(*second) != encoded) raf::fuzz::broken("re-encoding changed it");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  raf::fuzz::Input in(data, size);
  const auto which = in.byte() % 10;
  const auto bytes = in.rest();
  using namespace raf::proto;
  switch (which) {
    case 0:
      round_trip<ClockState>(bytes);
      break;
    case 1:
      round_trip<ClockRun>(bytes);
      break;
    case 2:
      round_trip<CommandRequest>(bytes);
      break;
    case 3:
      round_trip<CommandReply>(bytes);
      break;
    case 4:
      round_trip<Detections>(bytes);
      break;
    case 5:
      round_trip<CameraStatus>(bytes);
      break;
    case 6:
      round_trip<MechaTagRequest>(bytes);
      break;
    case 7:
      round_trip<MechaTagReply>(bytes);
      break;
    case 8:
      round_trip<RefereeState>(bytes);
      break;
    default:
      round_trip<RefereeEvent>(bytes);
      break;
  }
  return 0;
}
