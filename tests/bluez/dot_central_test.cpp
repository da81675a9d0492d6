// The Movella DOT client (bluez/dot_central.h) against a mock BlueZ on a private D-Bus
// (mock_bluez.h, private_bus.h): scanning by name and company id, connecting several sensors one at
// a time with retries, 60 Hz Complete (Quaternion) streams into the hub, a dropped sensor
// reconnected with its gap reported, heading reset and battery; and `serve` with DOTs: /stats and
// poses (the acceptance runs).
#include "robustcap/bluez/dot_central.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <mutex>
#include <numbers>
#include <thread>

#include <nlohmann/json.hpp>

#include "bluez/mock_bluez.h"
#include "bluez/private_bus.h"
#include "live/loopback_http.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/live/sensor_hub.h"
#include "robustcap/live/server.h"

namespace robustcap::bluez {
namespace {

using testing::MockBluez;
using testing::MockDot;
using testing::PrivateBus;

// A smooth motion per sensor: a swing about a tilted axis in the earth frame, and a small free
// acceleration.
MockDot dot(int k, std::uint32_t clock_start_us = 1'000'000) {
  MockDot d;
  char address[18];
  std::snprintf(address, sizeof address, "D4:22:CD:00:00:%02X", k + 1);
  d.address = address;
  d.clock_start_us = clock_start_us;
  d.battery_percent = 70 + k;
  d.motion = [k](double t, float q[4], float a[3]) {
    const double angle = 0.6 * std::sin(2 * std::numbers::pi * 0.5 * t + k);
    const double ax = 0.3, ay = 0.4, az = 1.0, n = std::sqrt(ax * ax + ay * ay + az * az);
    q[0] = static_cast<float>(std::cos(angle / 2));
    q[1] = static_cast<float>(std::sin(angle / 2) * ax / n);
    q[2] = static_cast<float>(std::sin(angle / 2) * ay / n);
    q[3] = static_cast<float>(std::sin(angle / 2) * az / n);
    a[0] = static_cast<float>(0.3 * std::sin(t));
    a[1] = 0.0f;
    a[2] = static_cast<float>(0.2 * std::cos(t));
  };
  return d;
}

std::vector<std::string> addresses_of(const std::vector<MockDot>& dots) {
  std::vector<std::string> a;
  for (const MockDot& d : dots) a.push_back(d.address);
  return a;
}

bool wait_for(const std::function<bool()>& done, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return done();
}

#define REQUIRE_PRIVATE_BUS(bus) \
  if (!(bus).ok()) GTEST_SKIP() << "no private D-Bus: " << (bus).error()

live::DotOptions fast_retries() {
  live::DotOptions o;
  o.retry_backoff_s = 0.05;
  o.retry_backoff_max_s = 0.4;
  o.connect_timeout_s = 2.0;
  return o;
}

// A DotCentral for the mock's sensors on the private bus, started into its own hub (members in
// that order, so the central stops before the hub goes).
struct StartedCentral {
  live::SensorHub hub;
  std::mutex hub_mutex;
  DotCentral central;
  StartedCentral(const PrivateBus& bus, const std::vector<MockDot>& dots)
      : central(addresses_of(dots), fast_retries(), {bus.address(), ""}) {
    central.start(hub, hub_mutex);
  }
};

// Every one of the mock's first `count` sensors is measuring.
bool all_measuring(const MockBluez& mock, int count) {
  for (int k = 0; k < count; ++k) {
    if (!mock.measuring(k)) return false;
  }
  return true;
}

TEST(DotScan, FindsDotsByNameOrCompanyIdWithTheirSignal) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(2), dot(0), dot(1), dot(3)};
  dots[1].name = "Xsens DOT";       // firmware before 2.x
  dots[1].rssi = -71;
  dots[2].name = "";                // no name in the advertisement: the company id says it
  dots[3].name = "LE-Keyboard";     // neither
  dots[3].company_id = false;
  dots[3].is_dot = false;
  MockBluez mock(bus.address(), dots);
  const std::vector<DotAdvertisement> found = scan_dots({bus.address(), ""}, 0.3);
  ASSERT_EQ(found.size(), 3u);
  EXPECT_EQ(found[0].address, "D4:22:CD:00:00:01");  // sorted by address
  EXPECT_EQ(found[0].name, "Xsens DOT");
  EXPECT_TRUE(found[0].has_rssi);
  EXPECT_EQ(found[0].rssi_dbm, -71);
  EXPECT_EQ(found[1].address, "D4:22:CD:00:00:02");
  EXPECT_EQ(found[1].name, "");
  EXPECT_TRUE(found[1].movella_company);
  EXPECT_EQ(found[2].address, "D4:22:CD:00:00:03");
  EXPECT_EQ(found[2].name, "Movella DOT");
  EXPECT_FALSE(mock.discovering());  // the scan stopped its discovery
}

TEST(DotScan, NoBlueZOnTheBusIsAClearError) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  try {
    (void)scan_dots({bus.address(), ""}, 0.1);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kIo);
    EXPECT_NE(std::string(e.what()).find("BlueZ (org.bluez) does not answer"), std::string::npos) << e.what();
  }
}

TEST(DotScan, AnAdapterSwitchedOffIsAClearError) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  MockBluez mock(bus.address(), {dot(0)}, false, false);
  for (int k = 0; k < 2; ++k) {
    try {
      if (k == 0) (void)scan_dots({bus.address(), ""}, 0.1);
      else {
        live::SensorHub hub;
        std::mutex hub_mutex;
        DotCentral central({"D4:22:CD:00:00:01"}, {}, {bus.address(), ""});
        central.start(hub, hub_mutex);
      }
      ADD_FAILURE() << "expected an error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::kIo);
      EXPECT_NE(std::string(e.what()).find("adapter /org/bluez/hci0 is off: bluetoothctl power on"), std::string::npos) << e.what();
    }
  }
  try {
    (void)scan_dots({bus.address(), "hci1"}, 0.1);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("BlueZ has no adapter hci1"), std::string::npos) << e.what();
  }
}

TEST(DotCentral, ConnectsEverySensorWithRetriesAndStreams60Hz) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0, 0xFFFFFFFFu - 1'500'000u), dot(1), dot(2)};  // sensor 0's clock wraps after 1.5 s
  dots[1].fail_connects = 2;  // BlueZ's le-connection-abort-by-local, twice
  dots[2].fail_rate_writes = 1;  // and a set-up write that fails once, inside its own reply
  MockBluez mock(bus.address(), dots);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 3); }, 10.0));
  const auto t0 = std::chrono::steady_clock::now();
  std::uint64_t sent0[3];
  for (int k = 0; k < 3; ++k) sent0[k] = mock.sent(k);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  nlohmann::json stats;
  std::vector<live::SensorHealth> health;
  {
    std::lock_guard lock(hub_mutex);
    stats = central.stats_json();
    health = hub.health(std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // A battery notification reaches the hub.
  mock.set_battery(2, 15);
  EXPECT_TRUE(wait_for([&] {
    std::lock_guard lock(hub_mutex);
    return hub.health(0)[2].battery_fraction == 0.15f;
  }, 2.0));
  central.stop();
  ASSERT_EQ(health.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const nlohmann::json& s = stats["sensors"][k];
    EXPECT_EQ(mock.rate_hz(k), 60) << "the output rate written";
    EXPECT_EQ(s["state"], "streaming") << s.dump();
    EXPECT_EQ(s["bad_format"], 0) << s.dump();
    EXPECT_EQ(s["gaps"], 0) << s.dump();
    const double sent = static_cast<double>(mock.sent(k) - sent0[k]);
    EXPECT_NEAR(sent / seconds, 60.0, 3.0);
    EXPECT_GE(s["readings"].get<double>(), 0.95 * static_cast<double>(mock.sent(k))) << s.dump();
    EXPECT_EQ(health[k].source, live::SensorSource::kDot);
    EXPECT_NEAR(health[k].rate_hz, 60.0, 3.0);
    EXPECT_EQ(health[k].state, live::SensorState::kLive);
    EXPECT_TRUE(health[k].has_battery);
    EXPECT_FLOAT_EQ(health[k].battery_fraction, (70 + k) / 100.0f);
  }
  EXPECT_EQ(stats["sensors"][1]["connect_failures"], 2);
  EXPECT_EQ(stats["sensors"][1]["connects"], 1);
  EXPECT_EQ(mock.connects(1), 1);
  EXPECT_EQ(stats["sensors"][2]["connect_failures"], 1) << "the failed set-up, retried";
  EXPECT_EQ(stats["sensors"][2]["connects"], 1);
  EXPECT_FALSE(mock.measuring(0)) << "stop() stops the measurement";
}

TEST(DotCentral, ADroppedSensorReconnectsAndItsGapIsCounted) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0), dot(1)};
  dots[1].keeps_measuring = true;  // the reconnection finds its measurement running
  MockBluez mock(bus.address(), dots, true);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 2); }, 10.0));
  EXPECT_EQ(mock.stops(1), 0) << "nothing to stop at the first connection";
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto dropped_at = std::chrono::steady_clock::now();
  mock.drop(1, 1.0);  // out of reach for a second: the reconnection is retried until it is back
  ASSERT_TRUE(wait_for([&] { return mock.connects(1) == 2 && mock.measuring(1) && mock.stops(1) == 1; }, 10.0))
      << "reconnected, and the measurement it found running stopped before the set-up (stops " << mock.stops(1) << ")";
  const double reconnect_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - dropped_at).count();
  const std::uint64_t on_socket_at_reconnect = mock.sent_on_socket(1);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_GT(mock.sent_on_socket(1), on_socket_at_reconnect + 20) << "the reconnection acquired a new notify socket";
  nlohmann::json stats;
  {
    std::lock_guard lock(hub_mutex);
    stats = central.stats_json();
  }
  central.stop();
  const nlohmann::json& s = stats["sensors"][1];
  EXPECT_EQ(s["state"], "streaming") << s.dump();
  EXPECT_EQ(s["disconnects"], 1);
  EXPECT_EQ(s["connects"], 2);
  EXPECT_EQ(s["gaps"], 1) << s.dump();
  EXPECT_GE(s["connect_failures"].get<int>(), 1) << s.dump();
  // Away 1 s: about 60 readings the sensor never sent; the gap from the sensor's own clock.
  EXPECT_GE(s["readings_lost"].get<int>(), 55) << s.dump();
  EXPECT_GE(s["last_gap_ms"].get<double>(), 1000.0) << s.dump();
  EXPECT_LT(s["last_gap_ms"].get<double>(), 1000.0 * reconnect_s + 50) << s.dump();
  EXPECT_EQ(stats["sensors"][0]["gaps"], 0) << "the other sensor streamed on";
  EXPECT_EQ(stats["sensors"][0]["disconnects"], 0);
  std::printf("dropped sensor back streaming after %.3f s; gap %.1f ms, %d readings lost\n", reconnect_s, s["last_gap_ms"].get<double>(),
              s["readings_lost"].get<int>());
}

TEST(DotCentral, HeadingResetIsWrittenToStreamingSensorsAndAcknowledged) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0), dot(1)};
  MockBluez mock(bus.address(), dots, true);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 2); }, 10.0));
  {
    std::lock_guard lock(hub_mutex);
    EXPECT_EQ(central.request_heading_reset(), 2);
  }
  ASSERT_TRUE(wait_for([&] { return mock.heading_resets(0) == 1 && mock.heading_resets(1) == 1; }, 3.0));
  // A second reset: the client reverts first (XD0506P 3.6), so the sensor takes it.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  {
    std::lock_guard lock(hub_mutex);
    central.request_heading_reset();
  }
  ASSERT_TRUE(wait_for([&] { return mock.heading_resets(0) == 2 && mock.heading_resets(1) == 2; }, 3.0));
  ASSERT_TRUE(wait_for([&] {
    std::lock_guard lock(hub_mutex);
    return central.link()->counters(0).heading_resets == 2 && central.link()->counters(1).heading_resets == 2;
  }, 3.0));
  central.stop();
}

TEST(DotCentral, ASensorSwitchedOffSaysSoAndTheOthersStreamOn) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0), dot(1)};
  MockBluez mock(bus.address(), dots, true);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 2); }, 10.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  mock.power_off(1);
  ASSERT_TRUE(wait_for([&] {
    std::lock_guard lock(hub_mutex);
    return central.link()->counters(1).power_offs == 1 && central.link()->counters(1).connect_failures >= 2;
  }, 5.0));
  const std::uint64_t sent0 = mock.sent(0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  nlohmann::json stats;
  {
    std::lock_guard lock(hub_mutex);
    stats = central.stats_json();
  }
  central.stop();
  EXPECT_NE(stats["sensors"][1]["state"], "streaming") << stats.dump(1);
  EXPECT_EQ(stats["sensors"][1]["power_offs"], 1);
  EXPECT_EQ(stats["sensors"][1]["disconnects"], 1);
  EXPECT_EQ(stats["sensors"][0]["state"], "streaming");
  EXPECT_GT(mock.sent(0), sent0 + 20) << "sensor 0 streamed on while sensor 1 was retried";
}

// Where BlueZ refuses AcquireNotify (org.bluez.Error.NotSupported), the sensor streams through
// StartNotify and PropertiesChanged signals instead, next to one on a socket; /stats says which.
TEST(DotCentral, WhereAcquireNotifyIsRefusedNotificationsComeAsSignals) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0), dot(1)};
  dots[1].acquire_notify = false;
  MockBluez mock(bus.address(), dots, true);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 2); }, 10.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  std::uint64_t sent0[2];
  for (int k = 0; k < 2; ++k) sent0[k] = mock.sent(k);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  nlohmann::json stats;
  {
    std::lock_guard lock(hub_mutex);
    stats = central.stats_json();
  }
  std::uint64_t sent[2];
  for (int k = 0; k < 2; ++k) sent[k] = mock.sent(k);
  const std::uint64_t on_socket[2] = {mock.sent_on_socket(0), mock.sent_on_socket(1)};
  central.stop();
  EXPECT_EQ(stats["sensors"][0]["notify"], "AcquireNotify") << stats.dump(1);
  EXPECT_EQ(stats["sensors"][1]["notify"], "StartNotify") << stats.dump(1);
  EXPECT_EQ(on_socket[0], sent[0]);
  EXPECT_EQ(on_socket[1], 0u) << "no socket for sensor 1";
  for (int k = 0; k < 2; ++k) {
    const nlohmann::json& s = stats["sensors"][k];
    EXPECT_EQ(s["state"], "streaming") << s.dump();
    EXPECT_EQ(s["connect_failures"], 0) << s.dump();
    EXPECT_EQ(s["gaps"], 0) << s.dump();
    EXPECT_EQ(s["bad_format"], 0) << s.dump();
    EXPECT_GT(sent[k] - sent0[k], 110u) << "60 Hz for 2 s";
    EXPECT_GE(s["readings"].get<double>(), 0.95 * static_cast<double>(sent[k])) << s.dump();
  }
}

// BlueZ closing the notify socket with the link still up (a hang-up without a disconnection) ends
// the stream as a drop does: the client sets the sensor up again and acquires a new socket.
TEST(DotCentral, ANotifySocketThatHangsUpIsAcquiredAgain) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots = {dot(0), dot(1)};
  dots[0].keeps_measuring = true;
  MockBluez mock(bus.address(), dots, true);
  StartedCentral started(bus, dots);
  auto& [hub, hub_mutex, central] = started;
  ASSERT_TRUE(wait_for([&] { return all_measuring(mock, 2); }, 10.0));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  mock.hang_up_notify(0);
  ASSERT_TRUE(wait_for([&] {
    std::lock_guard lock(hub_mutex);
    return central.link()->counters(0).disconnects == 1 && central.link()->counters(0).connects == 2;
  }, 5.0));
  const std::uint64_t on_socket = mock.sent_on_socket(0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  nlohmann::json stats;
  {
    std::lock_guard lock(hub_mutex);
    stats = central.stats_json();
  }
  central.stop();
  EXPECT_GT(mock.sent_on_socket(0), on_socket + 20) << "streaming on a new socket";
  EXPECT_EQ(mock.connects(0), 1) << "the link never went";
  EXPECT_EQ(stats["sensors"][0]["state"], "streaming") << stats.dump(1);
  EXPECT_EQ(stats["sensors"][0]["notify"], "AcquireNotify");
  EXPECT_EQ(stats["sensors"][1]["disconnects"], 0) << "the other sensor streamed on";
}

TEST(DotCentral, BadAddressesAndOptionsAreRefusedAtOnce) {
  EXPECT_THROW(DotCentral({"D4:22:CD:00:00"}, {}, {}), Error);
  EXPECT_THROW(DotCentral({}, {}, {}), Error);
  live::DotOptions o;
  o.connect_attempts = 0;
  EXPECT_THROW(DotCentral({"D4:22:CD:00:00:01"}, o, {}), Error);
}

// ---- serve with DOTs: the acceptance runs ----

const fusion::MethodWeights& weights() {
  static const fusion::MethodWeights w =
      fusion::MethodWeights::load(std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "reference" / "w64" / "weights.pt");
  return w;
}
const body::BodyModel& model() {
  static const body::BodyModel b = body::BodyModel::default_body();
  return b;
}

struct DotServe {
  std::shared_ptr<DotCentral> central;
  std::unique_ptr<live::Server> server;
};

DotServe serve_dots(const PrivateBus& bus, const std::vector<MockDot>& dots, bool assign) {
  live::ServerOptions o;
  o.udp_port = -1;
  o.unity_port = -1;
  o.http_port = 0;
  o.quiet = true;
  if (assign)
    for (std::size_t i = 0; i < dots.size(); ++i) o.sensors.push_back({live::SensorSource::kDot, dots[i].address, static_cast<int>(i)});
  DotServe s;
  s.central = std::make_shared<DotCentral>(addresses_of(dots), fast_retries(), BluezOptions{bus.address(), ""});
  o.sensor_feeds.push_back(s.central);
  s.server = std::make_unique<live::Server>(weights(), model(), live::Calibration{}, live::EngineOptions{}, o);
  s.server->start();
  return s;
}

nlohmann::json stats_of(const live::Server& server) {
  const live::testing::HttpReply reply = live::testing::http(server.http_port(), "GET", "/stats");  // what /stats serves
  EXPECT_EQ(reply.code, 200);
  return reply.body;
}

// 3 DOTs, 10 s at 60 Hz: /stats lists them as "dot" sensors, each with >= 95% of the readings the
// sensors sent and a measured rate within 5% of 60 Hz.
TEST(DotServer, ThreeDotsStreamTenSecondsAt60Hz) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  const std::vector<MockDot> dots = {dot(0), dot(1, 0xFFFFFFFFu - 4'000'000u), dot(2)};  // sensor 1's clock wraps mid-run
  MockBluez mock(bus.address(), dots);
  DotServe s = serve_dots(bus, dots, false);
  ASSERT_TRUE(wait_for([&] { return mock.measuring(0) && mock.measuring(1) && mock.measuring(2); }, 10.0));
  std::this_thread::sleep_for(std::chrono::seconds(10));
  const nlohmann::json stats = stats_of(*s.server);
  std::uint64_t sent[3], sent_on_socket[3];
  for (int k = 0; k < 3; ++k) sent[k] = mock.sent(k), sent_on_socket[k] = mock.sent_on_socket(k);
  const std::string line = s.server->stats_line();
  s.server->stop();
  EXPECT_NE(line.find(", sensors 3 (3 live, 0 held, 0 missing, 0 waiting; 0 on sites), dot 3/3 streaming"), std::string::npos) << line;
  ASSERT_TRUE(stats.contains("sensors")) << stats.dump();
  ASSERT_EQ(stats["sensors"].size(), 3u) << stats.dump(1);
  std::printf("three DOTs, 10 s: readings/sent per sensor:");
  for (int k = 0; k < 3; ++k) {
    const nlohmann::json& h = stats["sensors"][k];
    EXPECT_EQ(h["source"], "dot");
    EXPECT_EQ(h["id"], dots[k].address);
    EXPECT_GE(h["readings"].get<double>(), 0.95 * static_cast<double>(sent[k])) << h.dump();
    EXPECT_NEAR(h["rate_hz"].get<double>(), 60.0, 3.0) << h.dump();
    EXPECT_EQ(h["state"], "live") << h.dump();
    EXPECT_NEAR(h["battery"].get<double>(), (70 + k) / 100.0, 1e-6);
    const nlohmann::json& d = stats["dot"]["sensors"][k];
    EXPECT_EQ(d["state"], "streaming") << d.dump();
    EXPECT_EQ(d["notify"], "AcquireNotify") << d.dump();
    EXPECT_EQ(sent_on_socket[k], sent[k]) << "every notification went as a datagram on the acquired socket";
    EXPECT_EQ(d["gaps"], 0) << d.dump();
    EXPECT_EQ(d["bad_format"], 0) << d.dump();
    std::printf(" %lld/%llu (%.2f Hz)", h["readings"].get<long long>(), static_cast<unsigned long long>(sent[k]), h["rate_hz"].get<double>());
  }
  std::printf("\n");
}

// 6 DOTs on the six sites, 10 s: poses stream out at 60 Hz; sensor 2 drops after 3 s and is out
// of reach for 1 s: while it is away /stats reports it held, then missing; it reconnects, its gap is
// counted, and the poses never stop.
TEST(DotServer, SixDotsStreamPosesAndADroppedSensorReconnects) {
  PrivateBus bus;
  REQUIRE_PRIVATE_BUS(bus);
  std::vector<MockDot> dots;
  for (int k = 0; k < 6; ++k) dots.push_back(dot(k));
  MockBluez mock(bus.address(), dots);
  DotServe s = serve_dots(bus, dots, true);
  ASSERT_TRUE(wait_for([&] {
    for (int k = 0; k < 6; ++k)
      if (!mock.measuring(k)) return false;
    return true;
  }, 15.0));
  ASSERT_TRUE(wait_for([&] { return s.server->counters().poses.load() > 0; }, 3.0));
  const std::uint64_t poses_at_start = s.server->counters().poses.load();
  const auto t0 = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  mock.drop(2, 1.0);
  // While it is away: held, then missing after 0.5 s.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const nlohmann::json away = stats_of(*s.server);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const nlohmann::json later = stats_of(*s.server);
  const std::uint64_t poses_while_away = s.server->counters().poses.load();
  std::this_thread::sleep_until(t0 + std::chrono::seconds(10));
  const nlohmann::json stats = stats_of(*s.server);
  const std::uint64_t poses = s.server->counters().poses.load() - poses_at_start;
  std::uint64_t sent[6], sent_on_socket[6];
  for (int k = 0; k < 6; ++k) sent[k] = mock.sent(k), sent_on_socket[k] = mock.sent_on_socket(k);
  s.server->stop();

  EXPECT_EQ(away["sensors"][2]["state"], "held") << away["sensors"][2].dump();
  EXPECT_EQ(later["sensors"][2]["state"], "missing") << later["sensors"][2].dump();
  EXPECT_GT(poses_while_away, poses_at_start + 3 * 60 * 9 / 10) << "poses continued while sensor 2 was away";
  // Poses all along: about 60 a second for the 10 s.
  EXPECT_GT(static_cast<double>(poses), 0.9 * 600) << stats.dump(1);
  EXPECT_LT(static_cast<double>(poses), 1.05 * 620);
  ASSERT_EQ(stats["sensors"].size(), 6u);
  for (int k = 0; k < 6; ++k) {
    const nlohmann::json& h = stats["sensors"][k];
    EXPECT_EQ(h["site"], std::string(body::imu_name(k)));
    EXPECT_EQ(h["state"], "live") << h.dump();
    EXPECT_GE(h["readings"].get<double>(), 0.95 * static_cast<double>(sent[k])) << h.dump();
    EXPECT_NEAR(h["rate_hz"].get<double>(), 60.0, 3.0) << h.dump();
    EXPECT_EQ(stats["dot"]["sensors"][k]["notify"], "AcquireNotify");
    EXPECT_EQ(sent_on_socket[k], sent[k]) << "sensor " << k << ": on the socket, before and after the reconnection";
  }
  const nlohmann::json& d2 = stats["dot"]["sensors"][2];
  EXPECT_EQ(d2["state"], "streaming") << d2.dump();
  EXPECT_EQ(d2["disconnects"], 1);
  EXPECT_EQ(d2["connects"], 2);
  EXPECT_EQ(d2["gaps"], 1);
  EXPECT_GE(d2["last_gap_ms"].get<double>(), 1000.0);
  for (int k : {0, 1, 3, 4, 5}) EXPECT_EQ(stats["dot"]["sensors"][k]["gaps"], 0) << k;
  std::printf("six DOTs, 10 s: %llu poses; sensor 2 away: gap %.1f ms, %d readings lost, %d failed reconnects\n",
              static_cast<unsigned long long>(poses), d2["last_gap_ms"].get<double>(), d2["readings_lost"].get<int>(),
              d2["connect_failures"].get<int>());
}

}  // namespace
}  // namespace robustcap::bluez
