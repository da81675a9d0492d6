// Fuzz target: SlimeVR tracker datagrams (slimevr.h) as they arrive on `serve --slimevr-port`, and
// the link and hub behind them (slimevr_link.h, sensor_hub.h). Properties: parse_datagram never
// crashes or throws; a rejection has a message; an accepted datagram has 1..kMaxMessages messages
// whose rotations are unit quaternions and whose numbers are finite; the link takes the same bytes
// (after a handshake from the same address, so they reach the tracker's state) without crashing,
// and the hub's steps stay finite.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>

#include "robustcap/live/sensor_hub.h"
#include "robustcap/live/slimevr.h"
#include "robustcap/live/slimevr_link.h"

namespace {

using namespace robustcap;
using namespace robustcap::live;

[[noreturn]] void fail(const char* what) {
  std::fprintf(stderr, "slimevr_fuzz: %s\n", what);
  std::abort();
}

bool discard(void*, const UdpPeer&, std::span<const std::uint8_t>) noexcept { return true; }

// A handshake of protocol 8 (its sensor 0 exists without sensor info).
constexpr std::uint8_t kHandshake[] = {0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0, 10, 0, 0, 0, 2,
                                       0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 8, 1, 'x', 1, 2, 3, 4, 5, 6};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static slimevr::Datagram datagram;
  const Status st = slimevr::parse_datagram({data, size}, datagram);
  if (!st) {
    if (st.message().empty()) fail("a rejection without a message");
  } else {
    if (datagram.count < 1 || datagram.count > slimevr::kMaxMessages) fail("accepted a datagram with no or too many messages");
    for (int k = 0; k < datagram.count; ++k) {
      const slimevr::Message& m = datagram.messages[k];
      if (m.kind == slimevr::MessageKind::kRotation && std::abs(m.inertial_q_sensor.norm() - 1.0f) > 1e-4f)
        fail("accepted a rotation that is not a unit quaternion");
      if (!m.acc_sensor.allFinite() || !std::isfinite(m.battery_fraction) || !std::isfinite(m.battery_volts))
        fail("accepted a non-finite number");
    }
  }
  SensorHubOptions o;
  SensorHub hub(o);
  SlimeVrLink link(hub, {}, &discard, nullptr);
  const UdpPeer peer{0x7f000001, 6969};
  link.receive(peer, {kHandshake, sizeof kHandshake}, 0);
  link.receive(peer, {data, size}, 1'000'000);
  link.receive(peer, {data, size}, 2'000'000);  // twice: the second is out of order unless numbered 0
  link.keep_alive(600'000'000);
  Packet p;
  bool expire = false;
  for (std::int64_t now = 0; now < 50'000'000; now += 1'000'000)
    while (hub.step(now, p, expire) != StepResult::kNotDue) {
      for (int i = 0; i < 6; ++i)
        if (!p.imu.raw.inertial_q_sensor[i].allFinite() || !p.imu.raw.acc_inertial[i].allFinite()) fail("a step with a non-finite value");
    }
  (void)link.counters();
  return 0;
}
