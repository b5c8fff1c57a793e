// The simulated rig served on SocketCAN and a host session on a second socket of the same
// interface: the whole protocol on a real kernel CAN stack. Runs in the vcan VM
// (scripts/vcan_vm.sh, ctest rig_socketcan_in_vm); on a host without vcan0 it skips, unless
// ORNI_REQUIRE_VCAN=1 says vcan0 must be there.
#include <gtest/gtest.h>
#include <net/if.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "drivers/link.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/lockstep_host.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;

bool have_vcan0() {
  if (::if_nametoindex("vcan0") != 0) return true;
  const char* req = std::getenv("ORNI_REQUIRE_VCAN");
  if (req != nullptr && std::strcmp(req, "1") == 0) {
    ADD_FAILURE() << "ORNI_REQUIRE_VCAN=1 but there is no vcan0";
  }
  return false;
}

TEST(SocketCanRig, ASessionConfiguresArmsAndCapturesOverVcan0) {
  if (!have_vcan0()) GTEST_SKIP() << "no vcan0 here";
  auto rig_link = drivers::open_link("socketcan:vcan0");
  SimRigConfig cfg = default_sim_rig("direct-sine");
  cfg.identity.rig_id = 5;
  SimRig sim(cfg, *rig_link);
  std::thread runner([&] { sim.run(1.0); });
  struct Join {
    SimRig& sim;
    std::thread& t;
    ~Join() {
      sim.request_stop();
      t.join();
    }
  } join{sim, runner};
  {
    // The VM emulates its CPU: generous reply timeouts.
    SessionOptions o;
    o.reply_timeout = 1000ms;
    o.attempts = 5;
    Session s(drivers::open_link("socketcan:vcan0"), o);
    s.connect();
    EXPECT_EQ(s.rig_id(), 5u);
    proto::Config fc = test::LockstepHost::config_for(cfg);
    fc.watchdog_timeout_ms = 1000;  // the emulated CPU falls behind real time (late ticks)
    s.configure(fc);
    s.tare(20);
    s.arm();
    s.capture(true);
    const bool done = s.jog(0, 1600, 2000, 2000ms);
    ASSERT_TRUE(done) << "state " << to_string(s.status().state) << ", fault "
                      << to_string(s.status().fault) << ", rig time " << sim.time_s()
                      << " s, late ticks " << sim.stats().late_ticks;
    ASSERT_TRUE(s.wait_samples(100, 2000ms));  // the servo settles; feedback comes at 100 Hz
    s.capture(false);
    const auto samples = s.take_samples();
    EXPECT_GE(samples.size(), 40u);
    EXPECT_EQ(s.stats().samples_missed, 0u);
    const auto fb = s.measured_us();
    ASSERT_TRUE(fb);
    EXPECT_NEAR((*fb)[0], 1600, 5);
    s.disarm();
  }
  EXPECT_EQ(sim.stats().send_failures, 0u);
  std::printf("rig time %.3f s, %llu late ticks, %llu frames in, %llu out\n", sim.time_s(),
              static_cast<unsigned long long>(sim.stats().late_ticks),
              static_cast<unsigned long long>(sim.stats().frames_in),
              static_cast<unsigned long long>(sim.stats().frames_out));
}

}  // namespace
}  // namespace orni::rig
