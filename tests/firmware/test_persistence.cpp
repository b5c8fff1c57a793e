// The committed configuration kept across power cycles: stored after a commit once nothing is
// driven, loaded at construction and used as the active configuration, and ignored when the
// image is damaged or belongs to another rig or tick.
#include <gtest/gtest.h>

#include "tests/firmware/harness.hpp"

namespace orni::fw::test {
namespace {

using proto::ConfigKey;
using Image = std::vector<std::uint8_t>;

Image image_of(const Config& c, Identity id = {42, 1000}) {
  std::uint8_t img[kConfigImageBytes];
  encode_config_image(c, id, img);
  return Image(img, img + kConfigImageBytes);
}

TEST(Persistence, TheImageLayoutIsAsDocumented) {
  const Image img = image_of(standard_config());
  ASSERT_EQ(img.size(), 112u);
  EXPECT_EQ(std::string(img.begin(), img.begin() + 4), "ORNC");
  EXPECT_EQ(img[4] | img[5] << 8, 1);    // format version
  EXPECT_EQ(img[6] | img[7] << 8, 112);  // length
  EXPECT_EQ(img[8], 42);                 // rig id
  EXPECT_EQ(img[12] | img[13] << 8, 1000);
  EXPECT_EQ(img[16] | img[17] << 8, 1000);  // channel 0 min
  // The CRC at the end covers everything before it (an independent bitwise CRC-32).
  const std::uint32_t crc = img[108] | img[109] << 8 | img[110] << 16 |
                            static_cast<std::uint32_t>(img[111]) << 24;
  EXPECT_EQ(crc, Rig::bitwise_crc32(Image(img.begin(), img.begin() + 108)));
  Config back;
  ASSERT_TRUE(decode_config_image(img.data(), img.size(), {42, 1000}, back, kTestCeilings));
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(back.channel[ch], standard_config().channel[ch]);
  EXPECT_EQ(back.gain_uN_per_count[2], -500);
  EXPECT_EQ(back.sample_rate_hz, 1000);
}

TEST(Persistence, ACommitIsStoredAtTheNextTick) {
  Rig rig({42, 1000}, 0, std::nullopt, Image{});
  EXPECT_EQ(rig.core().stored_config(), StoredConfig::none);
  EXPECT_EQ(rig.configure(), Reject::ok);
  EXPECT_TRUE(rig.core().store_pending());
  EXPECT_EQ(rig.fake().stores, 0);
  rig.tick();
  EXPECT_EQ(rig.fake().stores, 1);
  EXPECT_FALSE(rig.core().store_pending());
  EXPECT_EQ(*rig.fake().storage, image_of(standard_config()));
}

TEST(Persistence, AStoredConfigurationIsActiveAtStartAndTheRigArmsWithoutAnUpload) {
  Image flash;
  {
    Rig first({42, 1000}, 0, std::nullopt, Image{});
    first.configure();
    first.tick();
    flash = *first.fake().storage;
  }
  Rig rig({42, 1000}, 0, std::nullopt, flash);
  EXPECT_EQ(rig.core().stored_config(), StoredConfig::loaded);
  EXPECT_TRUE(rig.core().limits_valid());
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(rig.core().active_config().channel[ch], standard_config().channel[ch]);
  }
  EXPECT_EQ(rig.get(ConfigKey::limits_crc32).result, 0);
  EXPECT_EQ(static_cast<std::uint32_t>(rig.get(ConfigKey::limits_crc32).value),
            limits_crc32(standard_config()));
  // Still needs a heartbeat and a live load cell to arm.
  rig.settle_estop();
  std::size_t m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::not_ready);
  rig.loadcell_on();
  rig.heartbeat();
  rig.tick();
  m = rig.mark();
  rig.arm();
  EXPECT_EQ(rig.last_reject(m), Reject::ok);
  EXPECT_EQ(rig.core().state(), State::armed);
  // Loading is not a commit: nothing is written back.
  rig.tick(3);
  EXPECT_EQ(rig.fake().stores, 0);
}

TEST(Persistence, ADamagedOrForeignImageIsIgnored) {
  const Image good = image_of(standard_config());
  auto starts_unconfigured = [](const Image& img, Identity id = {42, 1000}) {
    Rig rig(id, 0, std::nullopt, img);
    EXPECT_EQ(rig.core().stored_config(), StoredConfig::invalid);
    EXPECT_FALSE(rig.core().limits_valid());
    rig.loadcell_on();
    rig.heartbeat();
    rig.tick();
    const std::size_t m = rig.mark();
    rig.arm();
    EXPECT_EQ(rig.last_reject(m), Reject::no_limits);
  };
  for (std::size_t i : {0u, 5u, 20u, 60u, 107u, 110u}) {
    Image bad = good;
    bad[i] ^= 0x04;  // one flipped bit anywhere: magic, version, values, the CRC itself
    SCOPED_TRACE(i);
    starts_unconfigured(bad);
  }
  starts_unconfigured(Image(good.begin(), good.begin() + 60));  // torn write: the rest erased
  starts_unconfigured(Image(112, 0xFF));                        // erased flash
  starts_unconfigured(good, {43, 1000});                        // another rig's image
  starts_unconfigured(good, {42, 500});                         // another tick
  // Intact but a configuration the firmware would refuse (min above rest): ignored too.
  Config c = standard_config();
  c.channel[1].min_pulse_us = 1450;
  starts_unconfigured(image_of(c));
}

TEST(Persistence, ACommitWhileArmedIsStoredOnlyOnceDisarmed) {
  Rig rig({42, 1000}, 0, std::nullopt, Image{});
  armed(rig);  // committed idle and stored by the tick before arming
  EXPECT_EQ(rig.fake().stores, 1);
  rig.fake().stores = 0;
  rig.set(ConfigKey::watchdog_timeout_ms, 0, 150, true);  // a tightening: allowed while armed
  EXPECT_EQ(rig.core().active_config().watchdog_timeout_ms, 150);
  tick_hb(rig, 20);
  EXPECT_EQ(rig.fake().stores, 0);
  EXPECT_TRUE(rig.core().store_pending());
  rig.control(2);  // disarm: the outputs stop at the next tick, then it is stored
  rig.tick();
  EXPECT_EQ(rig.fake().stores, 1);
  Config back;
  ASSERT_TRUE(
      decode_config_image(rig.fake().storage->data(), 112, {42, 1000}, back, kTestCeilings));
  EXPECT_EQ(back.watchdog_timeout_ms, 150);
}

TEST(Persistence, TheSameConfigurationCommittedAgainIsNotWrittenAgain) {
  Rig rig({42, 1000}, 0, std::nullopt, Image{});
  rig.configure();
  rig.tick();
  rig.configure();
  rig.tick();
  EXPECT_EQ(rig.fake().stores, 1);
  rig.set(ConfigKey::force_limit_mN, 1, 4000, true);
  rig.tick();
  EXPECT_EQ(rig.fake().stores, 2);
}

TEST(Persistence, AFailedStoreIsCountedAndTheCommitStillHolds) {
  Rig rig({42, 1000}, 0, std::nullopt, Image{});
  rig.fake().store_fails = true;
  EXPECT_EQ(rig.configure(), Reject::ok);
  rig.tick();
  EXPECT_EQ(rig.core().store_failures(), 1u);
  EXPECT_TRUE(rig.core().limits_valid());
  // The next commit of the same values tries again (nothing is known to be stored).
  rig.fake().store_fails = false;
  rig.configure();
  rig.tick();
  EXPECT_EQ(rig.fake().stores, 2);
  EXPECT_EQ(*rig.fake().storage, image_of(standard_config()));
}

TEST(Persistence, WithoutStorageHooksNothingIsPending) {
  Rig rig;
  rig.configure();
  EXPECT_FALSE(rig.core().store_pending());
  EXPECT_EQ(rig.core().stored_config(), StoredConfig::none);
}

}  // namespace
}  // namespace orni::fw::test
