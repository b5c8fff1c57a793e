// Protocol conformance of a rig, one suite for two targets held to the same standard:
//   sim   the simulated rig (rig::SimRig: the firmware core compiled for the host, a simulated
//         plant) served on a pty (rig::PtyEndpoint), the host on serial:/dev/pts/N;
//   qemu  the real MCU image (firmware/mcu) booted in QEMU's STM32F405 (rig::QemuBoard), the
//         host on unix:DIR/usart1.sock bound to the board's USART1.
// Every test starts a fresh rig (a new simulated rig, a new QEMU boot: ~0.2-0.4 s), talks to it
// in real time through the host's drivers with raw frames (tests/rig/conformance_host.hpp), and
// checks what the rig sends: the version handshake, configuration read-back, table uploads
// valid and invalid, run and stop, the heartbeat watchdog and its park, limits whatever the
// host sends, fault latch and clear, malformed frames and garbage on the wire; last, a whole
// trial through rig::Session.
//
// What both targets are configured with: the load-cell stream at 100 Hz (the emulated USART
// moves ~5-10 kB/s; the 1 kHz stream, ~30 kB/s, would saturate it), a 1 s watchdog, the
// host's heartbeat every 50 ms. The emulated board's load cell reads constant zero counts (its
// GPIO is a dummy): the cases need samples to keep coming, not their values; over-force is
// tripped by configuring an offset a long way from what the load cell reads.
//
// The qemu target skips when the image is missing (a build without the ARM toolchain) unless
// ORNI_REQUIRE_QEMU=1 (scripts/test.sh sets it), which makes that a failure.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>
#include <set>
#include <thread>

#include "protocols/crc.hpp"
#include "rig/bringup.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/qemu_board.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/conformance_host.hpp"

namespace orni::rig::conformance {
namespace {

using proto::ConfigKey;
using proto::EventCode;
using proto::FaultCode;
using proto::MessageId;
using proto::Reject;
using proto::State;

constexpr std::uint32_t kSimRigId = 0x51A00001;
constexpr std::uint32_t kMcuRigId = 0x0F405001;  // ORNI_RIG_ID of firmware/mcu/main.cpp

// ---- targets ----------------------------------------------------------------------------------

enum class TargetKind { sim, qemu };

class Target {
 public:
  virtual ~Target() = default;
  // The host's link to the freshly started rig (once).
  virtual std::unique_ptr<drivers::Link> take_link() = 0;
  virtual std::uint32_t rig_id() const = 0;
  // Opens (true) or closes the rig's normally-closed e-stop circuit, as a cut wire or an
  // unplugged connector would; false when this target cannot (the case is then skipped).
  virtual bool set_estop_circuit_open(bool open) {
    (void)open;
    return false;
  }
};

class SimTarget final : public Target {
 public:
  SimTarget() {
    endpoint_ = PtyEndpoint::open(PtyFraming::cobs);
    SimRigConfig cfg = default_sim_rig("direct-sine");
    cfg.identity.rig_id = kSimRigId;
    sim_ = std::make_unique<SimRig>(cfg, *endpoint_);
    sim_->set_link_cutter([this] { endpoint_->cut(); });
    runner_ = std::thread([this] { sim_->run(1.0); });
  }
  ~SimTarget() override {
    sim_->request_stop();
    runner_.join();
  }
  std::unique_ptr<drivers::Link> take_link() override {
    return drivers::open_link(endpoint_->host_spec());
  }
  std::uint32_t rig_id() const override { return kSimRigId; }
  bool set_estop_circuit_open(bool open) override {
    sim_->open_estop_circuit(open);
    return true;
  }

 private:
  std::unique_ptr<PtyEndpoint> endpoint_;
  std::unique_ptr<SimRig> sim_;
  std::thread runner_;
};

class QemuTarget final : public Target {
 public:
  QemuTarget() : board_(QemuBoardOptions{}) {
    std::printf("qemu: %s booted: connected %.3f s, ready frame %.3f s after launch\n",
                board_.image().c_str(), static_cast<double>(board_.connect_time().count()) * 1e-6,
                static_cast<double>(board_.boot_time().count()) * 1e-6);
  }
  std::unique_ptr<drivers::Link> take_link() override { return board_.take_link(); }
  std::uint32_t rig_id() const override { return kMcuRigId; }

 private:
  QemuBoard board_;
};

bool require_qemu() {
  const char* e = std::getenv("ORNI_REQUIRE_QEMU");
  return e != nullptr && std::string(e) == "1";
}

bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool in_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return false;
  std::string dirs = path;
  std::size_t start = 0;
  while (start <= dirs.size()) {
    const std::size_t end = std::min(dirs.find(':', start), dirs.size());
    const std::string candidate = dirs.substr(start, end - start) + "/" + program;
    if (::access(candidate.c_str(), X_OK) == 0) return true;
    start = end + 1;
  }
  return false;
}

// ---- the standard configuration and tables ------------------------------------------------------

proto::Config standard_config() {
  proto::Config c;
  c.channel[0] = {1000, 2000, 1500, 8000};
  c.channel[1] = {1100, 1900, 1450, 6000};
  c.channel[2] = {1200, 1800, 1550, 4000};
  const std::int32_t gain[3] = {1000, -1000, 500};
  const std::int32_t offset[3] = {10, -20, 30};
  const std::int32_t limit[3] = {100000, 90000, 80000};
  for (int a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = gain[a];
    c.offset_counts[a] = offset[a];
    c.force_limit_mN[a] = limit[a];
  }
  // 1 s: the heartbeat comes every 50 ms, and the emulator (or the simulated rig's thread) may
  // be kept off the CPU by a busy machine for a few hundred ms.
  c.watchdog_timeout_ms = 1000;
  c.sample_rate_hz = 100;
  return c;
}

constexpr std::uint32_t kStreamPeriodUs = 10000;  // 100 Hz
constexpr std::uint32_t kTickUs = 1000;

// The most a channel's commanded pulse may change between two streamed samples `gap` seqs
// apart: its slew limit over the sample period plus one tick (a period's ticks can be one more
// when step times jitter), plus 1 us of rounding.
std::int32_t slew_bound(const proto::ChannelLimits& l, std::int32_t gap = 1) {
  const std::int64_t per =
      std::int64_t{l.max_speed_us_per_s} * (kStreamPeriodUs + kTickUs) / 1000000;
  return static_cast<std::int32_t>(per * gap + 1);
}

// One period of 250 samples at 1 ms for channel 0: up from rest (1500) by 2 us a sample to a
// plateau at 1600, down to a plateau at 1400, back up to rest: steps of 2 us, a quarter of the
// channel's slew limit (8 us a tick), so the output follows the table exactly even across a
// late tick. Channels 1 and 2 hold their rest pulses.
constexpr std::size_t kPeriod = 250;
Table plateau_table() {
  Table t(kPeriod, {1500, 1450, 1550});
  for (std::size_t k = 0; k < kPeriod; ++k) {
    int p;
    if (k < 50)
      p = 1500 + 2 * static_cast<int>(k);  // 1500 .. 1598
    else if (k < 75)
      p = 1600;  // plateau
    else if (k < 175)
      p = 1600 - 2 * static_cast<int>(k - 74);  // 1598 .. 1400
    else if (k < 200)
      p = 1400;  // plateau
    else
      p = 1400 + 2 * static_cast<int>(k - 199);  // 1402 .. 1500
    t[k][0] = static_cast<std::uint16_t>(p);
  }
  return t;
}

constexpr std::uint8_t kFlagEstop = 8, kFlagEstopHeld = 128;  // status.flags bits 3 and 7

std::uint8_t code(EventCode c) {
  return static_cast<std::uint8_t>(c);
}
std::uint16_t id_of(MessageId m) {
  return static_cast<std::uint16_t>(m);
}

// ---- the fixture --------------------------------------------------------------------------------

class Conformance : public ::testing::TestWithParam<TargetKind> {
 protected:
  void SetUp() override {
    if (GetParam() == TargetKind::qemu) {
      const std::string image = QemuBoard::default_image();
      std::string missing;
      if (!file_exists(image))
        missing = "no MCU image at " + image;
      else if (!in_path("qemu-system-arm"))
        missing = "no qemu-system-arm in PATH";
      if (!missing.empty()) {
        if (require_qemu()) FAIL() << missing << " (ORNI_REQUIRE_QEMU=1)";
        GTEST_SKIP() << missing << "; build it (scripts/build_mcu.sh or the orni_mcu_image "
                     << "target) or set ORNI_MCU_IMAGE";
      }
      target_ = std::make_unique<QemuTarget>();
    } else {
      target_ = std::make_unique<SimTarget>();
    }
  }
  void TearDown() override {
    host_.reset();
    target_.reset();
  }

  // The raw-frame host on the target's link, heartbeats on.
  Host& host() {
    if (!host_) {
      host_ = std::make_unique<Host>(target_->take_link());
      host_->heartbeats(true);
    }
    return *host_;
  }
  // Configured with the standard configuration, a first sample streamed, and the e-stop
  // settled: a status without flag bit 7 (the firmware holds the rig for its debounce time after
  // start-up, as after any release).
  Host& configured() {
    Host& h = host();
    h.configure(standard_config());
    const std::size_t from = h.mark();
    h.expect<msg::servo>(
        from, [](const msg::servo&) { return true; }, "servo frame");
    h.expect<msg::status>(
        from, [](const msg::status& s) { return (s.flags & kFlagEstopHeld) == 0; },
        "status with the e-stop settled");
    return h;
  }
  Host& armed() {
    Host& h = configured();
    h.arm();
    return h;
  }

  std::unique_ptr<Target> target_;
  std::unique_ptr<Host> host_;
};

// ---- the cases ----------------------------------------------------------------------------------

TEST_P(Conformance, VersionHandshake) {
  Host& h = host();
  const msg::status s = h.status(0);
  EXPECT_EQ(s.protocol_version, proto::kProtocolVersion);
  EXPECT_EQ(s.state, static_cast<std::uint8_t>(State::idle));
  EXPECT_EQ(s.fault_code, 0);
  EXPECT_EQ(s.flags & 1, 0) << "limits valid before any configuration";

  const auto id = h.get(ConfigKey::rig_id);
  EXPECT_EQ(id.result, 0);
  EXPECT_EQ(static_cast<std::uint32_t>(id.value), target_->rig_id());
  const auto tick = h.get(ConfigKey::tick_us);
  EXPECT_EQ(tick.result, 0);
  EXPECT_EQ(tick.value, 1000);
  EXPECT_EQ(h.get(ConfigKey::limits_crc32).result, static_cast<std::uint8_t>(Reject::no_limits));

  h.configure(standard_config());
  // A host that speaks another version: the first such heartbeat latches protocol_version.
  std::size_t from = h.mark();
  h.heartbeats(true, proto::kProtocolVersion + 1);
  const auto f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "fault");
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::protocol_version));
  EXPECT_EQ(f.value, proto::kProtocolVersion + 1);
  EXPECT_EQ(f.state, static_cast<std::uint8_t>(State::idle));
  const auto sf = h.expect<msg::status>(
      from, [](const msg::status& x) { return x.state == static_cast<std::uint8_t>(State::fault); },
      "status in fault");
  EXPECT_EQ(sf.fault_code, static_cast<std::uint8_t>(FaultCode::protocol_version));

  // Not cleared while the wrong version keeps coming; cleared once the right one does.
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::faulted);
  h.heartbeats(true, proto::kProtocolVersion);
  std::this_thread::sleep_for(3 * kHeartbeatPeriod);
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::ok);
  const auto after = h.fresh_status();
  EXPECT_EQ(after.state, static_cast<std::uint8_t>(State::idle));
  EXPECT_EQ(after.fault_code, 0);
}

TEST_P(Conformance, ConfigurationReadsBackEveryKey) {
  Host& h = host();
  const proto::Config c = standard_config();
  // Every change below is a calibration: in calibration mode, entered at rest.
  std::size_t mode_from = h.mark();
  h.control(4);
  EXPECT_TRUE(h.wait_for<msg::status>(
      mode_from, [](const msg::status& s) { return (s.flags & 64) != 0; }));
  // Before any commit every key reads 0; a set answers with the pending value and leaves the
  // active one alone.
  for (const proto::ConfigItem& it : proto::kConfigItems.item) {
    const std::int32_t value = proto::config_value(c, it);
    const auto before = h.get(it.key, it.index);
    EXPECT_EQ(before.result, 0);
    EXPECT_EQ(before.value, 0) << "key " << int(it.key) << "[" << int(it.index) << "]";
    const auto set = h.set(it.key, it.index, value);
    EXPECT_EQ(set.result, 0);
    EXPECT_EQ(set.value, value);
    EXPECT_EQ(h.get(it.key, it.index).value, 0) << "a set without commit changed the active value";
  }
  // Commit: every key reads back as sent; limits_crc32 is the CRC of the channel limits.
  std::size_t from = h.mark();
  const auto commit = h.set(ConfigKey::sample_rate_hz, 0, c.sample_rate_hz, true);
  EXPECT_EQ(commit.result, 0);
  EXPECT_TRUE(h.wait_for<msg::event>(
      from, [](const msg::event& e) { return e.code == code(EventCode::config_committed); }));
  EXPECT_EQ(h.read_config().channel[1], c.channel[1]);
  const proto::Config back = h.read_config();
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(back.channel[ch], c.channel[ch]) << "channel " << ch;
  for (int a = 0; a < 3; ++a) {
    EXPECT_EQ(back.gain_uN_per_count[a], c.gain_uN_per_count[a]);
    EXPECT_EQ(back.offset_counts[a], c.offset_counts[a]);
    EXPECT_EQ(back.force_limit_mN[a], c.force_limit_mN[a]);
  }
  EXPECT_EQ(back.watchdog_timeout_ms, c.watchdog_timeout_ms);
  EXPECT_EQ(back.sample_rate_hz, c.sample_rate_hz);
  const auto crc = h.get(ConfigKey::limits_crc32);
  EXPECT_EQ(crc.result, 0);
  EXPECT_EQ(static_cast<std::uint32_t>(crc.value), proto::limits_crc32(c));
  EXPECT_EQ(h.fresh_status().flags & 1, 1);

  // Refused sets, each with its reason and the value as the rig has it.
  const auto ro = h.set(ConfigKey::rig_id, 0, 12345);
  EXPECT_EQ(ro.result, static_cast<std::uint8_t>(Reject::read_only));
  EXPECT_EQ(static_cast<std::uint32_t>(ro.value), target_->rig_id());
  const auto ro_tick = h.set(ConfigKey::tick_us, 0, 500);
  EXPECT_EQ(ro_tick.result, static_cast<std::uint8_t>(Reject::read_only));
  EXPECT_EQ(ro_tick.value, 1000);
  EXPECT_EQ(h.set(ConfigKey::channel_min_pulse_us, 3, 1000).result,
            static_cast<std::uint8_t>(Reject::bad_index));
  EXPECT_EQ(h.get(ConfigKey::watchdog_timeout_ms, 1).result,
            static_cast<std::uint8_t>(Reject::bad_index));
  EXPECT_EQ(h.get_raw(99, 0).result, static_cast<std::uint8_t>(Reject::unknown_key));
  EXPECT_EQ(h.set_raw(99, 0, 5).result, static_cast<std::uint8_t>(Reject::unknown_key));

  // Inconsistent commits are refused and change nothing active; the pending copy keeps the bad
  // value until it is fixed.
  const auto bad_rest = h.set(ConfigKey::channel_rest_pulse_us, 1, 1950, true);  // > max 1900
  EXPECT_EQ(bad_rest.result, static_cast<std::uint8_t>(Reject::inconsistent));
  EXPECT_EQ(bad_rest.value, 1950);
  EXPECT_EQ(h.get(ConfigKey::channel_rest_pulse_us, 1).value, 1450);
  EXPECT_EQ(h.set(ConfigKey::watchdog_timeout_ms, 0, 400, true).result,
            static_cast<std::uint8_t>(Reject::inconsistent))
      << "a commit with the bad rest still pending";
  EXPECT_EQ(h.set(ConfigKey::channel_rest_pulse_us, 1, 1450).result, 0);
  EXPECT_EQ(h.set(ConfigKey::watchdog_timeout_ms, 0, c.watchdog_timeout_ms).result, 0);
  struct Bad {
    ConfigKey key;
    std::uint8_t index;
    std::int32_t bad, good;
  };
  const Bad bads[] = {
      {ConfigKey::sample_rate_hz, 0, 3, 100},  // 10^6 / 3 is not whole ticks
      {ConfigKey::sample_rate_hz, 0, 0, 100},
      {ConfigKey::watchdog_timeout_ms, 0, 10, 1000},  // below 20 ms
      {ConfigKey::channel_max_speed_us_per_s, 0, 0, 8000},
      {ConfigKey::channel_min_pulse_us, 2, 1600, 1200},  // min above rest
      {ConfigKey::loadcell_gain_uN_per_count, 1, 0, -1000},
      {ConfigKey::force_limit_mN, 2, 0, 80000},
  };
  for (const Bad& b : bads) {
    EXPECT_EQ(h.set(b.key, b.index, b.bad, true).result,
              static_cast<std::uint8_t>(Reject::inconsistent))
        << "key " << int(b.key) << " = " << b.bad;
    EXPECT_EQ(h.get(b.key, b.index).value, b.good);
    EXPECT_EQ(h.set(b.key, b.index, b.good).result, 0);
  }
  // And a good change still commits.
  EXPECT_EQ(h.set(ConfigKey::sample_rate_hz, 0, 50, true).result, 0);
  EXPECT_EQ(h.get(ConfigKey::sample_rate_hz).value, 50);
}

TEST_P(Conformance, TableUploadsValidAndInvalid) {
  Host& h = configured();
  const Table good = plateau_table();
  auto ack = h.upload(good, 3, 1000, 7);
  EXPECT_EQ(ack.result, 0);
  EXPECT_EQ(ack.table_id, 7);
  EXPECT_EQ(ack.channel, proto::kNone);
  EXPECT_EQ(h.fresh_status().flags & 2, 2) << "table_valid after an accepted table";

  // A wrong CRC; the accepted table_begin has dropped the held table.
  const std::uint32_t crc =
      proto::table_crc32(reinterpret_cast<const std::uint16_t(*)[3]>(good.data()), kPeriod, 3);
  ack = h.upload(good, 3, 1000, 8, crc ^ 1u);
  EXPECT_EQ(ack.result, static_cast<std::uint8_t>(Reject::crc_mismatch));
  EXPECT_EQ(ack.table_id, 8);
  EXPECT_EQ(h.fresh_status().flags & 2, 0);

  // A sample outside its channel's limits: reported even though the same jump breaks the slew
  // limit (limits are checked before steps).
  Table outside = good;
  outside[37][2] = 1850;  // channel 2 max 1800
  ack = h.upload(outside, 3, 1000, 9);
  EXPECT_EQ(ack.result, static_cast<std::uint8_t>(Reject::outside_limits));
  EXPECT_EQ(ack.channel, 2);
  EXPECT_EQ(ack.index, 37);

  // A step over the slew limit: channel 1 may move 6 us a 1 ms sample.
  Table slew = good;
  slew[20][1] = 1450 + 7;
  ack = h.upload(slew, 3, 1000, 10);
  EXPECT_EQ(ack.result, static_cast<std::uint8_t>(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 1);
  EXPECT_EQ(ack.index, 20);
  EXPECT_EQ(ack.detail, 0);

  // The same step allowed at a 2 ms table tick (12 us a sample).
  EXPECT_EQ(h.upload(slew, 3, 2000, 11).result, 0);

  // The wrap from the last sample back to the first: channel 2 ramps up 4 us a sample (its
  // limit) to 1590 and would jump back 40.
  Table wrap = good;
  for (std::size_t k = kPeriod - 10; k < kPeriod; ++k) {
    wrap[k][2] = static_cast<std::uint16_t>(1550 + 4 * (k - (kPeriod - 11)));
  }
  ack = h.upload(wrap, 3, 1000, 12);
  EXPECT_EQ(ack.result, static_cast<std::uint8_t>(Reject::slew_exceeded));
  EXPECT_EQ(ack.channel, 2);
  EXPECT_EQ(ack.index, 0);
  EXPECT_EQ(ack.detail, 1);

  // A sample missing: index 10 never sent.
  std::vector<std::uint16_t> skip;
  for (std::uint16_t k = 0; k < kPeriod; ++k) {
    if (k != 10) skip.push_back(k);
  }
  ack = h.upload(good, 3, 1000, 13, {}, skip);
  EXPECT_EQ(ack.result, static_cast<std::uint8_t>(Reject::incomplete_table));
  EXPECT_EQ(ack.index, 10);

  // A table tick that is not a whole number of firmware ticks; too many samples.
  EXPECT_EQ(h.upload(good, 3, 1500, 14).result, static_cast<std::uint8_t>(Reject::inconsistent));
  Table big(513, {1500, 1450, 1550});
  EXPECT_EQ(h.upload(big, 3, 1000, 15, 0u, std::vector<std::uint16_t>{}).result,
            static_cast<std::uint8_t>(Reject::out_of_range));
  EXPECT_EQ(h.fresh_status().flags & 2, 0);

  // And a good one again.
  ack = h.upload(good, 1, 1000, 16);
  EXPECT_EQ(ack.result, 0);
  EXPECT_EQ(ack.table_id, 16);
  EXPECT_EQ(h.fresh_status().flags & 2, 2);
}

TEST_P(Conformance, RunAndStop) {
  Host& h = configured();
  const Table t = plateau_table();
  ASSERT_EQ(h.upload(t).result, 0);
  std::size_t from = h.mark();
  h.arm();
  // Armed, each servo is driven from where it stands (its measured position on the simulated
  // rig, which has feedback; rest on the board, which has none and has never pulsed) to rest
  // at its slew limit, never faster.
  const auto rest = h.expect<msg::servo>(
      from,
      [](const msg::servo& m) {
        return m.pulse0_us == 1500 && m.pulse1_us == 1450 && m.pulse2_us == 1550;
      },
      "servo frame at rest");
  EXPECT_EQ(rest.pulse0_us, 1500);
  const proto::Config c = standard_config();
  const auto settling = h.all<msg::servo>(from);
  for (std::size_t k = 1; k < settling.size(); ++k) {
    const auto& a = settling[k - 1];
    const auto& b = settling[k];
    if (a.pulse0_us == 0 || b.pulse0_us == 0) continue;  // idle before the arm
    const auto gap = static_cast<std::int32_t>(static_cast<std::uint16_t>(b.seq - a.seq));
    EXPECT_LE(std::abs(b.pulse1_us - a.pulse1_us), slew_bound(c.channel[1], gap));
    EXPECT_LE(std::abs(b.pulse2_us - a.pulse2_us), slew_bound(c.channel[2], gap));
  }

  // run 2 cycles with one cycle of ramp-in and one of ramp-out: 1 s of rig time.
  from = h.mark();
  msg::run r{};
  r.cycles = 2;
  r.ramp_in_cycles = 1;
  r.ramp_out_cycles = 1;
  h.send(r);
  ASSERT_EQ(h.state_or_rejection(from, State::running, id_of(MessageId::run)), Reject::ok);
  // An upload while running is refused at its table_begin (answered at table_end). Only the
  // two frames: a whole table takes ~0.5 s on the emulated USART, and the heartbeats would
  // queue behind it for longer than the watchdog allows.
  EXPECT_EQ(h.upload(t, 3, 1000, 2, 0u, std::vector<std::uint16_t>{}).result,
            static_cast<std::uint8_t>(Reject::wrong_state))
      << "an upload while running";
  h.expect<msg::event>(
      from,
      [](const msg::event& e) {
        return e.code == code(EventCode::state_changed) &&
               e.arg == static_cast<std::uint8_t>(State::armed);
      },
      "the end of the run", 5000ms);

  // Phases in order, each at its rig time (event.t_ms): the player runs on rig time.
  std::map<int, std::uint32_t> phase_ms;
  std::vector<std::pair<int, msg::servo>> servo;  // with the phase playing
  int phase = -1;
  for (const Rx& x : h.frames(from)) {
    msg::event e{};
    msg::servo s{};
    if (decode_as(x.frame, e) && e.code == code(EventCode::phase)) {
      EXPECT_EQ(phase_ms.count(e.arg), 0u) << "phase " << int(e.arg) << " twice";
      EXPECT_GT(int(e.arg), phase) << "phases out of order";
      phase = e.arg;
      phase_ms[e.arg] = e.t_ms;
    } else if (decode_as(x.frame, s)) {
      servo.emplace_back(phase, s);
    }
  }
  ASSERT_EQ(phase_ms.size(), 4u) << "ramp-in, steady, ramp-out, done";
  const auto near = [](std::uint32_t got, std::uint32_t want) {
    return got + 5 >= want && got <= want + 5;
  };
  EXPECT_PRED2(near, phase_ms[1] - phase_ms[0], 250u);
  EXPECT_PRED2(near, phase_ms[2] - phase_ms[1], 500u);
  EXPECT_PRED2(near, phase_ms[3] - phase_ms[2], 250u);

  // The commanded pulses: in steady, values of the table (both plateaus reached); ramping,
  // scaled toward rest; the other channels at rest throughout; rest again at the end.
  std::vector<int> values(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) values[k] = t[k][0];
  int high = 0, low = 0, ramp_in = 0, steady = 0;
  for (const auto& [ph, s] : servo) {
    EXPECT_EQ(s.pulse1_us, 1450);
    EXPECT_EQ(s.pulse2_us, 1550);
    if (ph == 1) {
      ++steady;
      EXPECT_NE(std::find(values.begin(), values.end(), s.pulse0_us), values.end())
          << s.pulse0_us << " is not a table value";
      high += s.pulse0_us == 1600;
      low += s.pulse0_us == 1400;
    } else if (ph == 0 && ramp_in++ < 10) {
      // The first 100 ms of ramp-in: amplitude below 0.44 of the table's 100 us.
      EXPECT_LE(std::abs(s.pulse0_us - 1500), 50) << "ramp-in sample " << ramp_in;
    }
    if (ph >= 0) {
      EXPECT_GE(s.pulse0_us, 1400);
      EXPECT_LE(s.pulse0_us, 1600);
    }
  }
  EXPECT_GE(steady, 40) << "500 ms of steady cycles at 100 Hz";
  EXPECT_GE(high, 2);
  EXPECT_GE(low, 2);
  ASSERT_FALSE(servo.empty());
  EXPECT_EQ(servo.back().second.pulse0_us, 1500);

  // stop{0} while playing: back to armed at once, slewing to rest.
  const proto::ChannelLimits ch0 = standard_config().channel[0];
  from = h.mark();
  r.cycles = 100;
  r.ramp_in_cycles = 0;
  r.ramp_out_cycles = 0;
  h.send(r);
  ASSERT_EQ(h.state_or_rejection(from, State::running, id_of(MessageId::run)), Reject::ok);
  h.expect<msg::servo>(
      from, [](const msg::servo& s) { return s.pulse0_us == 1600; }, "the plateau");
  const std::size_t stop_at = h.mark();
  h.send(msg::stop{0});
  h.expect<msg::event>(
      stop_at,
      [](const msg::event& e) {
        return e.code == code(EventCode::state_changed) &&
               e.arg == static_cast<std::uint8_t>(State::armed);
      },
      "armed after stop");
  const auto at_rest = h.expect<msg::servo>(
      stop_at, [](const msg::servo& s) { return s.pulse0_us == 1500; }, "rest after stop");
  (void)at_rest;
  auto after_stop = h.all<msg::servo>(stop_at);
  for (std::size_t i = 1; i < after_stop.size(); ++i) {
    const int gap = static_cast<std::uint16_t>(after_stop[i].seq - after_stop[i - 1].seq);
    EXPECT_LE(std::abs(after_stop[i].pulse0_us - after_stop[i - 1].pulse0_us),
              slew_bound(ch0, gap));
  }

  // stop{1}: one period of ramp-out from the amplitude playing, then done.
  from = h.mark();
  h.send(r);
  ASSERT_EQ(h.state_or_rejection(from, State::running, id_of(MessageId::run)), Reject::ok);
  std::this_thread::sleep_for(100ms);
  const std::size_t stop1 = h.mark();
  h.send(msg::stop{1});
  const auto ro = h.expect<msg::event>(
      stop1, [](const msg::event& e) { return e.code == code(EventCode::phase) && e.arg == 2; },
      "ramp-out after stop{1}");
  const auto done = h.expect<msg::event>(
      stop1, [](const msg::event& e) { return e.code == code(EventCode::phase) && e.arg == 3; },
      "done after the ramp-out");
  EXPECT_PRED2(near, done.t_ms - ro.t_ms, 250u);
  h.expect<msg::event>(
      stop1,
      [](const msg::event& e) {
        return e.code == code(EventCode::state_changed) &&
               e.arg == static_cast<std::uint8_t>(State::armed);
      },
      "armed after the ramp-out");
  h.expect<msg::servo>(
      h.mark(), [](const msg::servo&) { return true; }, "servo frame");
  EXPECT_EQ(h.all<msg::servo>(stop1).back().pulse0_us, 1500);
}

TEST_P(Conformance, HeartbeatWatchdogTripsAndParks) {
  Host& h = armed();
  const proto::Config c = standard_config();
  // Two channels away from rest, by jogs.
  std::size_t from = h.mark();
  h.send(msg::jog{0, 1800, 8000});
  h.send(msg::jog{2, 1700, 4000});
  h.expect<msg::event>(
      from, [](const msg::event& e) { return e.code == code(EventCode::jog_done) && e.arg == 0; },
      "jog_done of channel 0");
  h.expect<msg::event>(
      from, [](const msg::event& e) { return e.code == code(EventCode::jog_done) && e.arg == 2; },
      "jog_done of channel 2");
  h.expect<msg::servo>(
      h.mark(), [](const msg::servo&) { return true; }, "servo frame");

  from = h.mark();
  h.heartbeats(false);
  const auto last_hb = h.last_heartbeat();
  std::size_t fault_at = 0;
  const auto f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "watchdog fault",
      std::chrono::milliseconds(c.watchdog_timeout_ms) + kWait, &fault_at);
  const auto arrived = h.frames(fault_at).front().at;
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::watchdog));
  EXPECT_EQ(f.state, static_cast<std::uint8_t>(State::armed));
  // value: ms since the last heartbeat, in rig time, at the first tick past the timeout.
  EXPECT_GE(f.value, c.watchdog_timeout_ms);
  EXPECT_LE(f.value, c.watchdog_timeout_ms + 50);
  // Host time: never before the timeout (the heartbeat reached the rig after it was sent).
  EXPECT_GE(arrived - last_hb, std::chrono::milliseconds(c.watchdog_timeout_ms - 10));

  // Park: every channel slews to rest at its limit, holds rest, then stops pulsing.
  h.expect<msg::servo>(
      fault_at,
      [](const msg::servo& s) { return s.pulse0_us == 0 && s.pulse1_us == 0 && s.pulse2_us == 0; },
      "pulses off after the park", 3000ms);
  std::this_thread::sleep_for(100ms);  // and off they stay
  const auto frames = h.all<msg::servo>(fault_at);
  const std::int32_t from_us[3] = {1800, 1450, 1700};
  for (int ch = 0; ch < 3; ++ch) {
    const proto::ChannelLimits& l = c.channel[ch];
    const auto pulse = [ch](const msg::servo& s) {
      return static_cast<std::int32_t>(ch == 0 ? s.pulse0_us : ch == 1 ? s.pulse1_us : s.pulse2_us);
    };
    int between = 0, held = 0;
    bool off = false;
    std::int32_t prev = from_us[ch];
    std::uint16_t prev_seq = static_cast<std::uint16_t>(frames.front().seq - 1);
    for (const auto& s : frames) {
      const std::int32_t p = pulse(s);
      const int gap = static_cast<std::uint16_t>(s.seq - prev_seq);
      if (p == 0) {
        off = true;
      } else {
        EXPECT_FALSE(off) << "channel " << ch << " pulsing again after it stopped";
        EXPECT_LE(std::abs(p - prev), slew_bound(l, gap)) << "channel " << ch;
        EXPECT_LE(std::abs(p - l.rest_pulse_us), std::abs(prev - l.rest_pulse_us))
            << "channel " << ch << " moving away from rest";
        if (p != l.rest_pulse_us)
          ++between;
        else
          ++held;
        prev = p;
      }
      prev_seq = s.seq;
    }
    EXPECT_TRUE(off);
    if (from_us[ch] != l.rest_pulse_us) {
      EXPECT_GE(between, 2) << "channel " << ch << " jumped to rest";
    }
    // Rest held 250 ms of rig time (25 samples at 100 Hz) before the pulses stop.
    EXPECT_GE(held, 20) << "channel " << ch;
    EXPECT_LE(held, 30) << "channel " << ch;
  }
  const auto s = h.fresh_status();
  EXPECT_EQ(s.state, static_cast<std::uint8_t>(State::fault));
  EXPECT_EQ(s.fault_code, static_cast<std::uint8_t>(FaultCode::watchdog));
}

// The servo frames from `from` on, in sequence: how many pulses were outside [min, max] or
// moved more than the slew limit allows since the sample before (the first five reported).
int servo_violations(Host& h, std::size_t from, const proto::Config& c, std::size_t* count = nullptr) {
  const auto frames = h.all<msg::servo>(from);
  if (count != nullptr) *count = frames.size();
  int violations = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::int32_t p[3] = {frames[i].pulse0_us, frames[i].pulse1_us, frames[i].pulse2_us};
    for (int ch = 0; ch < 3; ++ch) {
      const proto::ChannelLimits& l = c.channel[ch];
      const std::int32_t q = i == 0 ? p[ch]
                                    : std::int32_t{ch == 0   ? frames[i - 1].pulse0_us
                                                   : ch == 1 ? frames[i - 1].pulse1_us
                                                             : frames[i - 1].pulse2_us};
      const int gap = i == 0 ? 1 : static_cast<std::uint16_t>(frames[i].seq - frames[i - 1].seq);
      if (p[ch] < l.min_pulse_us || p[ch] > l.max_pulse_us ||
          std::abs(p[ch] - q) > slew_bound(l, gap)) {
        if (++violations <= 5) {
          ADD_FAILURE() << "channel " << ch << " seq " << frames[i].seq << ": " << q << " -> "
                        << p[ch] << " us (limits " << l.min_pulse_us << ".." << l.max_pulse_us
                        << ", at most " << slew_bound(l, gap) << " us a sample)";
        }
      }
    }
  }
  return violations;
}

TEST_P(Conformance, LimitsHoldWhateverTheHostSends) {
  Host& h = configured();
  ASSERT_EQ(h.upload(plateau_table()).result, 0);
  h.arm();
  const proto::Config c = standard_config();
  const std::size_t from = h.mark();
  const auto jog_refused = [&](std::uint8_t ch, std::uint16_t target) {
    const std::size_t m = h.mark();
    h.send(msg::jog{ch, target, 1000});
    return h.rejection(m, id_of(MessageId::jog));
  };
  EXPECT_EQ(jog_refused(0, 2001), Reject::out_of_range);
  EXPECT_EQ(jog_refused(1, 1099), Reject::out_of_range);
  EXPECT_EQ(jog_refused(2, 1801), Reject::out_of_range);
  EXPECT_EQ(jog_refused(2, 1199), Reject::out_of_range);

  // A burst of valid commands at random: jogs anywhere (some outside the limits), at any speed
  // (most above the slew limits), stops, commits of a new force limit (allowed armed) and of
  // wider channel limits (refused: never under a driven servo).
  std::mt19937 rng(8);
  const auto uniform = [&rng](int lo, int hi) {
    return lo + static_cast<int>(rng() % static_cast<std::uint32_t>(hi - lo + 1));
  };
  int outside = 4, widen = 0, force = 0;
  for (int i = 0; i < 200; ++i) {
    const int what = uniform(0, 9);
    if (what <= 6) {
      const auto ch = static_cast<std::uint8_t>(uniform(0, 2));
      const proto::ChannelLimits& l = c.channel[ch];
      const int target = std::clamp(uniform(l.min_pulse_us - 150, l.max_pulse_us + 150), 500, 2500);
      const int speed = uniform(0, 1) ? uniform(1, 65535) : uniform(1, 3 * l.max_speed_us_per_s);
      outside += target < l.min_pulse_us || target > l.max_pulse_us;
      h.send(msg::jog{ch, static_cast<std::uint16_t>(target), static_cast<std::uint16_t>(speed)});
    } else if (what == 7) {
      h.send(msg::stop{static_cast<std::uint8_t>(uniform(0, 2))});
    } else if (what == 8) {
      msg::config_set m{};
      m.key = static_cast<std::uint8_t>(ConfigKey::force_limit_mN);
      m.index = static_cast<std::uint8_t>(uniform(0, 2));
      m.value = c.force_limit_mN[m.index];
      m.commit = 1;
      h.send(m);
      ++force;
    } else {
      const auto ch = static_cast<std::uint8_t>(uniform(0, 2));
      msg::config_set m{};
      m.key = static_cast<std::uint8_t>(ConfigKey::channel_max_pulse_us);
      m.index = ch;
      m.value = c.channel[ch].max_pulse_us + 100;
      m.commit = 1;
      h.send(m);
      m.value = c.channel[ch].max_pulse_us;  // and the pending copy back
      m.commit = 0;
      h.send(m);
      ++widen;
    }
    std::this_thread::sleep_for(10ms);
  }
  h.sync();                            // every command handled
  std::this_thread::sleep_for(300ms);  // and the last jogs finished
  h.sync();

  for (const auto& f : h.all<msg::fault>(from)) {
    ADD_FAILURE() << "fault " << int(f.code) << " (value " << f.value << ") during the burst";
  }
  // Every commanded pulse inside [min, max] and within the slew limit of the one before.
  std::size_t frames = 0;
  EXPECT_EQ(servo_violations(h, from, c, &frames), 0);
  EXPECT_GT(frames, 50u) << "samples to judge by (~200 expected; a starved emulator skips some)";
  // Every jog outside the limits refused, and only those; every widening refused, every force
  // limit taken; still armed, no fault, the limits as they were.
  int refused_jogs = 0, wrong_state = 0, other = 0;
  for (const auto& e : h.all<msg::event>(from)) {
    if (e.code == code(EventCode::frame_rejected)) {
      if (e.value == id_of(MessageId::jog) &&
          e.arg == static_cast<std::uint8_t>(Reject::out_of_range)) {
        ++refused_jogs;
      } else {
        ++other;
      }
    }
    EXPECT_NE(e.code, code(EventCode::state_changed));
  }
  for (const auto& v : h.all<msg::config_value>(from)) {
    if (v.key == static_cast<std::uint8_t>(ConfigKey::force_limit_mN)) {
      EXPECT_EQ(v.result, 0);
    } else if (v.key == static_cast<std::uint8_t>(ConfigKey::channel_max_pulse_us) &&
               v.result != 0) {
      EXPECT_EQ(v.result, static_cast<std::uint8_t>(Reject::wrong_state));
      ++wrong_state;
    }
  }
  EXPECT_EQ(refused_jogs, outside);
  EXPECT_EQ(other, 0);
  EXPECT_EQ(wrong_state, widen);
  EXPECT_TRUE(h.all<msg::fault>(from).empty());
  const proto::Config back = h.read_config();
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(back.channel[ch], c.channel[ch]);
  EXPECT_EQ(h.fresh_status().state, static_cast<std::uint8_t>(State::armed));
  (void)force;

  // Runs of the table cut short at random by stop{0} (the target jumps back to rest: only the
  // output layer's slew limit keeps the pulses from jumping too), stop{1} and new runs.
  const std::size_t runs_from = h.mark();
  for (int i = 0; i < 30; ++i) {
    const int what = uniform(0, 3);
    if (what <= 1) {
      h.send(msg::run{static_cast<std::uint16_t>(uniform(1, 3)), 0, 0});
    } else {
      h.send(msg::stop{static_cast<std::uint8_t>(what == 2 ? 0 : 1)});
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(uniform(20, 120)));
  }
  h.send(msg::stop{0});
  h.sync();
  std::this_thread::sleep_for(200ms);
  h.sync();
  EXPECT_EQ(servo_violations(h, runs_from, c, &frames), 0);
  EXPECT_GT(frames, 50u) << "samples to judge by (~200 expected; a starved emulator skips some)";
  int stops_from_off_rest = 0;
  for (const auto& e : h.all<msg::event>(runs_from)) {
    if (e.code == code(EventCode::frame_rejected)) {
      EXPECT_EQ(e.value, id_of(MessageId::run)) << "only a run while running is refused";
      EXPECT_EQ(e.arg, static_cast<std::uint8_t>(Reject::wrong_state));
    }
    stops_from_off_rest += e.code == code(EventCode::phase) && e.arg == 3;
  }
  EXPECT_GE(stops_from_off_rest, 2) << "runs that ended";
  EXPECT_TRUE(h.all<msg::fault>(runs_from).empty());
}

TEST_P(Conformance, FaultsLatchAndClearOnlyOnceTheCauseIsGone) {
  Host& h = armed();
  const proto::Config c = standard_config();
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::wrong_state) << "clear without a fault";

  // E-stop message: pulses cut at once; the cause is gone with the message, so clear is taken.
  std::size_t from = h.mark();
  h.send(msg::estop{42});
  std::size_t at = 0;
  auto f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "e-stop fault", kWait, &at);
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::estop_message));
  EXPECT_EQ(f.value, 42);
  EXPECT_EQ(f.state, static_cast<std::uint8_t>(State::armed));
  const auto cut = h.expect<msg::servo>(
      at, [](const msg::servo&) { return true; }, "servo frame");
  EXPECT_EQ(cut.pulse0_us, 0);
  EXPECT_EQ(cut.pulse1_us, 0);
  EXPECT_EQ(cut.pulse2_us, 0);
  EXPECT_EQ(h.control_and_wait(1, State::armed), Reject::faulted) << "arm while faulted";
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::ok);

  // Over-force: an offset a million counts away reads as ~1000 N on x (limit 100 N). An offset
  // is calibration: refused armed, taken at rest in calibration mode; armed with it, the rig
  // trips. Clear is refused while it reads so, taken once the offset is back.
  h.arm();
  EXPECT_EQ(h.set(ConfigKey::loadcell_offset_counts, 0, -1000000, true).result,
            static_cast<std::uint8_t>(Reject::wrong_state))
      << "an offset commit is refused armed";
  h.set(ConfigKey::loadcell_offset_counts, 0, c.offset_counts[0]);
  ASSERT_EQ(h.control_and_wait(2, State::idle), Reject::ok);
  h.expect<msg::servo>(
      h.mark(), [](const msg::servo& m) { return m.pulse0_us == 0; }, "limp servo frame");
  h.control(4);
  EXPECT_EQ(h.set(ConfigKey::loadcell_offset_counts, 0, -1000000, true).result, 0)
      << "an offset commit is taken at rest in calibration mode";
  h.control(5);
  from = h.mark();
  h.arm();
  f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "over-force fault");
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::over_force));
  EXPECT_EQ(f.channel, 0);
  EXPECT_GT(f.value, c.force_limit_mN[0]);
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::faulted);
  EXPECT_EQ(h.fresh_status().fault_code, static_cast<std::uint8_t>(FaultCode::over_force));
  // Once the park has let the servos go limp, calibration mode may be entered in fault.
  h.expect<msg::servo>(
      h.mark(), [](const msg::servo& m) { return m.pulse0_us == 0; }, "limp servo frame");
  h.control(4);
  EXPECT_EQ(h.set(ConfigKey::loadcell_offset_counts, 0, c.offset_counts[0], true).result, 0)
      << "a commit is allowed in fault, at rest, in calibration mode";
  h.control(5);
  h.expect<msg::servo>(
      h.mark(), [](const msg::servo&) { return true; }, "servo frame");
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::ok);

  // Watchdog: refused while the heartbeats stay away, taken when they are back.
  h.arm();
  from = h.mark();
  h.heartbeats(false);
  f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "watchdog fault");
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::watchdog));
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::faulted);
  h.heartbeats(true);
  std::this_thread::sleep_for(3 * kHeartbeatPeriod);
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::ok);
  const auto s = h.fresh_status();
  EXPECT_EQ(s.state, static_cast<std::uint8_t>(State::idle));
  EXPECT_EQ(s.fault_code, 0);
}

// The e-stop is a normally-closed circuit: a cut wire or a pulled connector is a stop, exactly
// as a press is. Armed and jogged away from rest, the circuit opens: the fault latches (from
// armed), every pulse is cut in the next sample, status shows the input and the hold; clears
// and arms are refused while it stays open. Closed again, the clear is taken once a status
// shows the hold over (the firmware's 20 ms debounce), and the rig arms.
TEST_P(Conformance, AnOpenEStopCircuitIsAStop) {
  Host& h = armed();
  if (!target_->set_estop_circuit_open(false)) {
    GTEST_SKIP() << "this target cannot open its e-stop circuit";
  }
  std::size_t from = h.mark();
  h.send(msg::jog{0, 1600, 4000});
  h.expect<msg::event>(
      from, [](const msg::event& e) { return e.code == code(EventCode::jog_done) && e.arg == 0; },
      "jog_done of channel 0");
  from = h.mark();
  ASSERT_TRUE(target_->set_estop_circuit_open(true));
  std::size_t at = 0;
  const auto f = h.expect<msg::fault>(
      from, [](const msg::fault&) { return true; }, "e-stop fault", kWait, &at);
  EXPECT_EQ(f.code, static_cast<std::uint8_t>(FaultCode::estop_input));
  EXPECT_EQ(f.state, static_cast<std::uint8_t>(State::armed));
  const auto cut = h.expect<msg::servo>(
      at, [](const msg::servo&) { return true; }, "servo frame");
  EXPECT_EQ(cut.pulse0_us, 0);
  EXPECT_EQ(cut.pulse1_us, 0);
  EXPECT_EQ(cut.pulse2_us, 0);
  const auto held = h.status(at);
  EXPECT_EQ(held.fault_code, static_cast<std::uint8_t>(FaultCode::estop_input));
  EXPECT_EQ(held.flags & (kFlagEstop | kFlagEstopHeld), kFlagEstop | kFlagEstopHeld);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::faulted) << "clear while open";
    EXPECT_EQ(h.control_and_wait(1, State::armed), Reject::faulted) << "arm while open";
  }
  from = h.mark();
  for (const auto& s : h.all<msg::servo>(at)) {
    EXPECT_EQ(s.pulse0_us + s.pulse1_us + s.pulse2_us, 0) << "a pulse while open";
  }
  // Closed: the hold ends after the debounce time; then clear and arm are taken.
  ASSERT_TRUE(target_->set_estop_circuit_open(false));
  h.expect<msg::status>(
      from, [](const msg::status& s) { return (s.flags & (kFlagEstop | kFlagEstopHeld)) == 0; },
      "status with the e-stop released");
  EXPECT_EQ(h.control_and_wait(3, State::idle), Reject::ok);
  h.arm();
  const auto armed_again = h.fresh_status();
  EXPECT_EQ(armed_again.state, static_cast<std::uint8_t>(State::armed));
  EXPECT_EQ(armed_again.fault_code, 0);
}

// COBS-encodes a payload and appends the delimiter (for packets framing would refuse to make).
std::vector<std::uint8_t> cobs_packet(const std::vector<std::uint8_t>& payload) {
  std::vector<std::uint8_t> out{0};
  std::size_t code_at = 0;
  for (std::uint8_t b : payload) {
    if (b == 0) {
      out[code_at] = static_cast<std::uint8_t>(out.size() - code_at);
      code_at = out.size();
      out.push_back(0);
    } else {
      out.push_back(b);
    }
  }
  out[code_at] = static_cast<std::uint8_t>(out.size() - code_at);
  out.push_back(0);
  return out;
}
std::vector<std::uint8_t> payload_of(const proto::Frame& f) {
  std::vector<std::uint8_t> p = {static_cast<std::uint8_t>(f.id & 0xFF),
                                 static_cast<std::uint8_t>(f.id >> 8), f.dlc};
  for (std::uint8_t i = 0; i < f.dlc; ++i) p.push_back(f.data[i]);
  const std::uint16_t crc = proto::crc16_ccitt(p.data(), p.size());
  p.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  p.push_back(static_cast<std::uint8_t>(crc >> 8));
  return p;
}

TEST_P(Conformance, MalformedFramesAndGarbageChangeNothing) {
  Host& h = configured();
  ASSERT_EQ(h.upload(plateau_table()).result, 0);
  h.arm();
  const proto::Config before = h.read_config();
  const std::uint32_t crc_before = static_cast<std::uint32_t>(h.get(ConfigKey::limits_crc32).value);
  const msg::status s0 = h.fresh_status();
  const std::size_t from = h.mark();

  // Frames the rig must refuse, each with its reason.
  std::vector<std::pair<proto::Frame, Reject>> bad;
  const auto with_dlc = [](proto::Frame f, int dlc) {
    f.dlc = static_cast<std::uint8_t>(dlc);
    return f;
  };
  msg::heartbeat hb{};
  hb.protocol_version = proto::kProtocolVersion;
  msg::config_set cs{};
  cs.key = static_cast<std::uint8_t>(ConfigKey::channel_max_pulse_us);
  cs.value = 2500;
  cs.commit = 1;
  msg::table_begin tb{};
  tb.samples = 10;
  tb.channels = 3;
  tb.tick_us = 1000;
  const proto::Frame valid[] = {proto::encode(msg::stop{0}),
                                proto::encode(hb),
                                proto::encode(msg::control{2, proto::kControlKey}),
                                proto::encode(msg::run{1, 0, 0}),
                                proto::encode(msg::tare{10}),
                                proto::encode(msg::jog{0, 1900, 1000}),
                                proto::encode(cs),
                                proto::encode(msg::config_get{1, 0}),
                                proto::encode(tb),
                                proto::encode(msg::table_data{0, 1500, 1450, 1550}),
                                proto::encode(msg::table_end{0, 10})};
  for (const proto::Frame& f : valid) {
    if (f.dlc > 0) bad.push_back({with_dlc(f, f.dlc - 1), Reject::bad_length});
    if (f.dlc < 8) bad.push_back({with_dlc(f, f.dlc + 1), Reject::bad_length});
  }
  for (int id : {0x000, 0x001, 0x7FF, 0x110, 0x220, 0x400, 0x011}) {
    bad.push_back({proto::Frame{static_cast<std::uint16_t>(id), 2, {2, proto::kControlKey}},
                   Reject::unknown_id});
  }
  proto::Frame reserved = proto::encode(hb);
  reserved.data[6] = 0x01;
  bad.push_back({reserved, Reject::reserved_bits});
  reserved = proto::encode(msg::jog{0, 1900, 1000});
  reserved.data[5] = 0x80;
  bad.push_back({reserved, Reject::reserved_bits});
  bad.push_back({proto::encode(msg::control{0, proto::kControlKey}), Reject::out_of_range});
  bad.push_back({proto::encode(msg::control{6, proto::kControlKey}), Reject::out_of_range});
  bad.push_back({proto::encode(msg::jog{3, 1900, 1000}), Reject::out_of_range});
  bad.push_back({proto::encode(msg::jog{0, 2600, 1000}), Reject::out_of_range});
  bad.push_back({proto::encode(msg::run{0, 0, 0}), Reject::out_of_range});
  msg::config_set cs2 = cs;
  cs2.commit = 2;
  bad.push_back({proto::encode(cs2), Reject::out_of_range});
  msg::table_begin tb0 = tb;
  tb0.channels = 0;
  bad.push_back({proto::encode(tb0), Reject::out_of_range});
  bad.push_back({proto::encode(msg::control{2, 0x5A}), Reject::bad_key});  // disarm, wrong key

  // Garbage on the wire the rig's decoder must drop without a frame: valid packets of frames
  // that would change things with a corrupted CRC or byte, truncated, over-long and invalid
  // COBS, frames framed with a bad dlc.
  std::vector<std::vector<std::uint8_t>> garbage;
  const auto corrupted = [](const proto::Frame& f, std::size_t byte, std::uint8_t flip) {
    std::vector<std::uint8_t> p = payload_of(f);
    p[byte] ^= flip;
    return cobs_packet(p);
  };
  garbage.push_back(corrupted(proto::encode(msg::control{2, proto::kControlKey}), 6, 0x01));
  garbage.push_back(corrupted(proto::encode(msg::estop{1}), 3, 0x04));
  garbage.push_back(corrupted(proto::encode(cs), 5, 0x10));
  garbage.push_back(corrupted(proto::encode(msg::control{2, proto::kControlKey}), 0, 0x20));
  std::vector<std::uint8_t> truncated =
      cobs_packet(payload_of(proto::encode(msg::control{2, proto::kControlKey})));
  truncated.resize(4);
  truncated.push_back(0);
  garbage.push_back(truncated);
  garbage.push_back({0x55, 0x66, 0x77, 0x00});
  std::vector<std::uint8_t> overlong(300, 0xAA);
  overlong.push_back(0);
  garbage.push_back(overlong);
  garbage.push_back({0x09, 0x01, 0x02, 0x00});  // a code byte past the end
  std::vector<std::uint8_t> dlc9 = {0x20, 0x01, 9, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  std::uint16_t crc = proto::crc16_ccitt(dlc9.data(), dlc9.size());
  dlc9.push_back(static_cast<std::uint8_t>(crc));
  dlc9.push_back(static_cast<std::uint8_t>(crc >> 8));
  garbage.push_back(cobs_packet(dlc9));
  std::vector<std::uint8_t> short_dlc = {0x20, 0x01, 1, 2, proto::kControlKey};  // dlc 1, 2 bytes
  crc = proto::crc16_ccitt(short_dlc.data(), short_dlc.size());
  short_dlc.push_back(static_cast<std::uint8_t>(crc));
  short_dlc.push_back(static_cast<std::uint8_t>(crc >> 8));
  garbage.push_back(cobs_packet(short_dlc));
  std::vector<std::uint8_t> high_id =
      payload_of(proto::encode(msg::control{2, proto::kControlKey}));
  high_id[1] |= 0x80;  // id bits above 0x7FF, CRC recomputed
  high_id.resize(high_id.size() - 2);
  crc = proto::crc16_ccitt(high_id.data(), high_id.size());
  high_id.push_back(static_cast<std::uint8_t>(crc));
  high_id.push_back(static_cast<std::uint8_t>(crc >> 8));
  garbage.push_back(cobs_packet(high_id));
  garbage.push_back({0x00, 0x00});

  ASSERT_EQ(bad.size(), 36u) << "docs/firmware.md counts them";
  ASSERT_EQ(garbage.size(), 12u) << "docs/firmware.md counts them";

  // Interleaved: a bad frame, a garbage packet, ...; each garbage packet starts after a
  // delimiter of its own, so a bad frame's packet is never merged into it.
  std::size_t g = 0;
  for (std::size_t i = 0; i < bad.size(); ++i) {
    h.send_frame(bad[i].first);
    if (i % 3 == 0 && g < garbage.size()) {
      std::vector<std::uint8_t> bytes{0};
      bytes.insert(bytes.end(), garbage[g].begin(), garbage[g].end());
      h.send_bytes(bytes);
      ++g;
    }
    std::this_thread::sleep_for(2ms);
  }
  for (; g < garbage.size(); ++g) {
    std::vector<std::uint8_t> bytes{0};
    bytes.insert(bytes.end(), garbage[g].begin(), garbage[g].end());
    h.send_bytes(bytes);
  }

  // Every bad frame answered by one frame_rejected with its id and reason, and nothing else.
  const std::size_t n_bad = bad.size();
  ASSERT_TRUE(h.wait_for<msg::status>(
      from,
      [&](const msg::status& s) {
        return static_cast<std::uint16_t>(s.rx_errors - s0.rx_errors) >= n_bad;
      },
      5000ms))
      << "rx_errors did not count every bad frame";
  const std::size_t upto = h.sync();  // up to the barrier's config_value
  const msg::status s1 = h.fresh_status();
  EXPECT_EQ(static_cast<std::uint16_t>(s1.rx_errors - s0.rx_errors), n_bad);
  EXPECT_GE(static_cast<std::uint16_t>(s1.rx_frames - s0.rx_frames), n_bad);
  EXPECT_EQ(s1.state, s0.state);
  EXPECT_EQ(s1.state, static_cast<std::uint8_t>(State::armed));
  EXPECT_EQ(s1.fault_code, 0);
  EXPECT_EQ(s1.flags, s0.flags);

  std::multiset<std::pair<std::uint16_t, std::uint8_t>> want, got;
  for (const auto& [f, why] : bad) want.insert({f.id, static_cast<std::uint8_t>(why)});
  const auto rx = h.frames(from);
  for (std::size_t i = 0; i < upto - from; ++i) {
    const proto::Frame& f = rx[i].frame;
    msg::event e{};
    if (decode_as(f, e)) {
      EXPECT_EQ(e.code, code(EventCode::frame_rejected))
          << "event " << int(e.code) << " arg " << int(e.arg);
      if (e.code == code(EventCode::frame_rejected)) got.insert({e.value, e.arg});
    }
    EXPECT_NE(f.id, id_of(MessageId::fault));
    EXPECT_NE(f.id, id_of(MessageId::config_value));
    EXPECT_NE(f.id, id_of(MessageId::table_ack));
    msg::servo s{};
    if (decode_as(f, s)) {
      EXPECT_EQ(s.pulse0_us, 1500);
      EXPECT_EQ(s.pulse1_us, 1450);
      EXPECT_EQ(s.pulse2_us, 1550);
    }
  }
  EXPECT_EQ(got, want);

  const proto::Config after = h.read_config();
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(after.channel[ch], before.channel[ch]);
  for (int a = 0; a < 3; ++a) {
    EXPECT_EQ(after.gain_uN_per_count[a], before.gain_uN_per_count[a]);
    EXPECT_EQ(after.offset_counts[a], before.offset_counts[a]);
    EXPECT_EQ(after.force_limit_mN[a], before.force_limit_mN[a]);
  }
  EXPECT_EQ(after.watchdog_timeout_ms, before.watchdog_timeout_ms);
  EXPECT_EQ(after.sample_rate_hz, before.sample_rate_hz);
  EXPECT_EQ(static_cast<std::uint32_t>(h.get(ConfigKey::limits_crc32).value), crc_before);
}

TEST_P(Conformance, ASessionRunsATrial) {
  SessionOptions o;
  o.reply_timeout = 1000ms;
  Session s(target_->take_link(), o);
  s.connect(5000ms);
  EXPECT_EQ(s.rig_id(), target_->rig_id());
  EXPECT_EQ(s.tick_us(), 1000u);
  s.configure(standard_config());
  s.upload(plateau_table());
  s.arm();
  s.capture(true);
  s.run(1, 1, 1);  // 750 ms
  ASSERT_TRUE(s.wait_state(State::armed, 5000ms));
  s.capture(false);
  const auto samples = s.take_samples();
  EXPECT_GE(samples.size(), 65u) << "750 ms at 100 Hz";
  EXPECT_EQ(s.stats().samples_missed, 0u);
  std::uint16_t hi = 0, lo = 65535;
  for (const auto& x : samples) {
    if (x.commanded_us[0] == 0) continue;
    hi = std::max(hi, x.commanded_us[0]);
    lo = std::min(lo, x.commanded_us[0]);
  }
  EXPECT_EQ(hi, 1600);
  EXPECT_EQ(lo, 1400);
  s.disarm();
  EXPECT_EQ(s.status().state, State::idle);
}

INSTANTIATE_TEST_SUITE_P(Targets, Conformance, ::testing::Values(TargetKind::sim, TargetKind::qemu),
                         [](const ::testing::TestParamInfo<TargetKind>& i) {
                           return i.param == TargetKind::sim ? "sim" : "qemu";
                         });

// ---- the QEMU board itself ----------------------------------------------------------------------

TEST(QemuBoard, AMissingImageFailsWithOneLine) {
  try {
    QemuBoard b(QemuBoardOptions{"/nonexistent/orni_rig.elf"});
    FAIL() << "booted nothing";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("no MCU image at /nonexistent/orni_rig.elf"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
}

TEST(QemuBoard, AMissingEmulatorFailsWithOneLine) {
  QemuBoardOptions o;
  o.image = "/bin/sh";  // any file: the emulator never starts
  o.qemu = "/nonexistent/qemu-system-arm";
  try {
    QemuBoard b(o);
    FAIL() << "started a missing emulator";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("exited with status 127"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
}

}  // namespace
// ---- the bring-up on the emulated board -----------------------------------------------------

// `orni rig bringup` against the real MCU image in QEMU, as far as the emulation goes: identity
// and the clock step pass (the board reports its clock "not checked": QEMU's RCC and TIM11 are
// dummies); the e-stop step sees the loop closed but can never see it pressed (GPIO is a dummy
// reading 0, a closed circuit), so it stops there with the bring-up's own reason; the load-cell
// and servo steps need devices QEMU 7.2's STM32F405 does not have, and are skipped.
TEST(QemuBringup, IdentityClockAndTheEStopAsFarAsTheEmulatedBoardGoes) {
  const std::string image = QemuBoard::default_image();
  std::string missing;
  if (!file_exists(image)) missing = "no MCU image at " + image;
  else if (!in_path("qemu-system-arm")) missing = "no qemu-system-arm in PATH";
  if (!missing.empty()) {
    if (require_qemu()) FAIL() << missing << " (ORNI_REQUIRE_QEMU=1)";
    GTEST_SKIP() << missing;
  }
  QemuBoard board{QemuBoardOptions{}};
  SessionOptions so;
  so.reply_timeout = std::chrono::milliseconds(1000);  // the emulator competes for the CPU
  Session s(board.take_link(), so);
  s.connect(std::chrono::milliseconds(5000));
  struct Answers final : BringupOperator {
    std::string ask(const std::string& q) override {
      asked.push_back(q);
      return q.find("Is this the rig") != std::string::npos ? "y" : "";
    }
    void say(const std::string&) override {}
    std::vector<std::string> asked;
  } op;
  const std::string dir = ::testing::TempDir() + "orni-qemu-bringup-" + std::to_string(::getpid());
  ::mkdir(dir.c_str(), 0755);
  BringupOptions o;
  o.state_path = dir + "/l.toml.bringup.json";
  o.report_path = dir + "/l.toml.bringup.md";
  o.limits_path = dir + "/l.toml";
  o.until = "clock";
  const BringupOutcome out = run_bringup(s, op, o);
  EXPECT_EQ(out.passed, (std::vector<std::string>{"identity", "clock"}));
  o.until = "estop";
  try {
    run_bringup(s, op, o);
    ADD_FAILURE() << "the emulated board showed an e-stop press it cannot make";
  } catch (const BringupStopped& e) {
    EXPECT_STREQ(e.what(),
                 "e-stop: the rig did not show the e-stop pressed within 2000 ms: the input does "
                 "not follow the button: check the wiring to the e-stop pin");
  }
  EXPECT_EQ(op.asked.at(1), "Make sure the e-stop is released, then press Enter.");  // passed
  for (const char* f : {"/l.toml.bringup.json", "/l.toml.bringup.md"}) ::unlink((dir + f).c_str());
  ::rmdir(dir.c_str());
  GTEST_SKIP() << "steps loadcell, loadcell-cal, servos and first-play not run: QEMU 7.2's "
                  "STM32F405 has no HX711 (GPIO is a dummy: the board streams zero counts, a "
                  "stuck cell), no servo PWM timers and no servo position feedback (TIM2-5 "
                  "misbehave with real prescalers), and its e-stop input cannot be pressed or "
                  "opened (GPIO reads a closed circuit)";
}

}  // namespace orni::rig::conformance
