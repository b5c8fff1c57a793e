// The MCU's configuration store (firmware/mcu/flash_store.hpp), its slot log run on the host
// against a simulated NOR sector: programming only clears bits, an erase sets the whole sector
// to 0xFF, and a power loss can cut a store after any number of words (a torn write) or in the
// middle of an erase. Appends, the skip over a torn slot, the wrap that erases, and what a load
// returns after each.
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <vector>

#include "firmware/mcu/flash_store.hpp"

namespace orni::mcu {
namespace {

constexpr std::size_t kImage = 112;  // fw::kConfigImageBytes
constexpr std::size_t kWords = kImage / 4;

class NorSector {
 public:
  NorSector() { mem_.fill(kStoreErasedWord); }
  // The primitives flash_log_* use.
  std::uint32_t read_word(std::uint32_t addr) const { return mem_.at(index(addr)); }
  bool begin() {
    ++begins_;
    return !refuse_begin_;
  }
  bool erase() {
    ++erases_;
    if (power_ == 0) {  // lost half-way: the first half erased, the rest as it was
      for (std::size_t i = 0; i < mem_.size() / 2; ++i) mem_[i] = kStoreErasedWord;
      return false;
    }
    mem_.fill(kStoreErasedWord);
    return true;
  }
  bool program_word(std::uint32_t addr, std::uint32_t word) {
    if (power_ == 0) return false;
    if (power_ > 0) --power_;
    mem_.at(index(addr)) &= word;  // NOR: a 1 can only become a 0
    ++programmed_;
    return true;
  }
  void end() { ++ends_; }

  // The power goes after `words` more programmed words (-1: never).
  void power_for(int words) { power_ = words; }
  void refuse_begin() { refuse_begin_ = true; }
  std::uint32_t word(std::uint32_t slot, std::size_t i) const {
    return read_word(flash_log::slot_addr(slot) + 4 * static_cast<std::uint32_t>(i));
  }
  int erases() const { return erases_; }
  int begins() const { return begins_; }
  int ends() const { return ends_; }
  std::uint64_t programmed() const { return programmed_; }

 private:
  static std::size_t index(std::uint32_t addr) {
    EXPECT_GE(addr, kStoreBase);
    EXPECT_EQ(addr % 4, 0u);
    return (addr - kStoreBase) / 4;
  }
  std::array<std::uint32_t, kStoreBytes / 4> mem_{};
  int power_ = -1;
  bool refuse_begin_ = false;
  int erases_ = 0, begins_ = 0, ends_ = 0;
  std::uint64_t programmed_ = 0;
};

// An image whose bytes say which store it was: n, then a counter.
std::array<std::uint8_t, kImage> image(std::uint8_t n) {
  std::array<std::uint8_t, kImage> a{};
  for (std::size_t k = 0; k < kImage; ++k) a[k] = static_cast<std::uint8_t>(n + k);
  return a;
}

std::vector<std::uint8_t> load(const NorSector& f) {
  std::array<std::uint8_t, kImage> got{};
  if (!flash_log_load(f, got.data(), got.size())) return {};
  return {got.begin(), got.end()};
}

std::vector<std::uint8_t> bytes(const std::array<std::uint8_t, kImage>& a) { return {a.begin(), a.end()}; }

TEST(FlashStore, AnErasedSectorHoldsNothing) {
  NorSector f;
  EXPECT_TRUE(load(f).empty());
}

TEST(FlashStore, StoresAppendInOrderAndALoadReturnsTheLast) {
  NorSector f;
  for (std::uint8_t n = 1; n <= 3; ++n) {
    const auto img = image(n);
    ASSERT_TRUE(flash_log_save(f, img.data(), img.size()));
    EXPECT_EQ(load(f), bytes(img));
  }
  // Slot k holds store k + 1, little-endian words, padded with 0xFF past the image.
  EXPECT_EQ(f.word(0, 0), 0x04030201u);
  EXPECT_EQ(f.word(1, 0), 0x05040302u);
  EXPECT_EQ(f.word(2, 0), 0x06050403u);
  EXPECT_EQ(f.word(2, kWords), kStoreErasedWord);  // bytes 112..127 of the slot untouched
  EXPECT_EQ(f.word(3, 0), kStoreErasedWord);
  EXPECT_EQ(f.erases(), 0);
  EXPECT_EQ(f.programmed(), 3u * kWords);
  EXPECT_EQ(f.begins(), 3);
  EXPECT_EQ(f.ends(), 3);  // locked again after every store
}

TEST(FlashStore, AnImageThatIsNotWholeWordsIsPaddedWithErasedBytes) {
  NorSector f;
  const std::uint8_t odd[5] = {0x11, 0x22, 0x33, 0x44, 0x55};
  ASSERT_TRUE(flash_log_save(f, odd, sizeof odd));
  EXPECT_EQ(f.word(0, 0), 0x44332211u);
  EXPECT_EQ(f.word(0, 1), 0xFFFFFF55u);
  std::uint8_t back[5] = {};
  ASSERT_TRUE(flash_log_load(f, back, sizeof back));
  EXPECT_EQ(back[4], 0x55);
}

TEST(FlashStore, SizesOutsideOneSlotAreRefusedWithoutTouchingTheFlash) {
  NorSector f;
  std::array<std::uint8_t, kStoreSlotBytes + 1> big{};
  EXPECT_FALSE(flash_log_save(f, big.data(), big.size()));
  EXPECT_FALSE(flash_log_save(f, big.data(), 0));
  EXPECT_EQ(f.begins(), 0);
  EXPECT_FALSE(flash_log_load(f, big.data(), big.size()));
}

TEST(FlashStore, AControllerThatCannotBeUnlockedFailsTheStore) {
  NorSector f;
  f.refuse_begin();
  const auto img = image(1);
  EXPECT_FALSE(flash_log_save(f, img.data(), img.size()));
  EXPECT_EQ(f.programmed(), 0u);
  EXPECT_TRUE(load(f).empty());
}

// Power lost after the first word of store 2: the slot holds 4 bytes of it and 108 erased ones.
// A load returns that torn slot (the core's CRC then refuses it and the rig starts without a
// configuration, fw::StoredConfig); the next store skips it and goes to the slot after.
TEST(FlashStore, ATornWriteIsLoadedAsItIsAndSkippedByTheNextStore) {
  NorSector f;
  const auto one = image(1), two = image(2), three = image(3);
  ASSERT_TRUE(flash_log_save(f, one.data(), one.size()));
  f.power_for(1);
  EXPECT_FALSE(flash_log_save(f, two.data(), two.size()));
  EXPECT_EQ(f.ends(), 2);  // locked again even so
  std::vector<std::uint8_t> torn(kImage, 0xFF);
  for (std::size_t k = 0; k < 4; ++k) torn[k] = two[k];
  EXPECT_EQ(load(f), torn);
  // After the power comes back.
  f.power_for(-1);
  ASSERT_TRUE(flash_log_save(f, three.data(), three.size()));
  EXPECT_EQ(load(f), bytes(three));
  EXPECT_EQ(f.word(1, 0), 0x05040302u);  // the torn slot, left as it was
  EXPECT_EQ(f.word(2, 0), 0x06050403u);
}

// Power lost before the first word: the slot is still wholly erased, so the last store is still
// the one loaded, and the next store uses that very slot.
TEST(FlashStore, APowerLossBeforeTheFirstWordLosesNothing) {
  NorSector f;
  const auto one = image(1), two = image(2);
  ASSERT_TRUE(flash_log_save(f, one.data(), one.size()));
  f.power_for(0);
  EXPECT_FALSE(flash_log_save(f, two.data(), two.size()));
  EXPECT_EQ(load(f), bytes(one));
  f.power_for(-1);
  ASSERT_TRUE(flash_log_save(f, two.data(), two.size()));
  EXPECT_EQ(load(f), bytes(two));
  EXPECT_EQ(f.word(1, 0), 0x05040302u);
}

// A slot whose first word is erased but not the rest (which in-order programming of an image
// starting with the magic "ORNC" cannot leave; a stray write could) is not free: a store goes
// to the next slot that is wholly erased, while a load stops at the first erased first word,
// so what is stored after it is not found.
TEST(FlashStore, ASlotNotWhollyErasedIsNeverProgrammedOver) {
  NorSector f;
  const auto one = image(1);
  ASSERT_TRUE(f.program_word(flash_log::slot_addr(0) + 8, 0x12345678u));
  ASSERT_TRUE(flash_log_save(f, one.data(), one.size()));
  EXPECT_EQ(f.word(0, 2), 0x12345678u);
  EXPECT_EQ(f.word(1, 0), 0x04030201u);
  // Slot 0's first word is erased: the log reads as empty up to it.
  EXPECT_TRUE(load(f).empty());
}

// Every slot used: the next store erases the sector and starts again at slot 0.
TEST(FlashStore, AFullSectorIsErasedAndTheLogStartsAgain) {
  NorSector f;
  for (std::uint32_t k = 0; k < kStoreSlots; ++k) {
    const auto img = image(static_cast<std::uint8_t>(k));
    ASSERT_TRUE(flash_log_save(f, img.data(), img.size())) << k;
  }
  EXPECT_EQ(f.erases(), 0);
  EXPECT_EQ(load(f), bytes(image(static_cast<std::uint8_t>(kStoreSlots - 1))));
  const auto next = image(200);
  ASSERT_TRUE(flash_log_save(f, next.data(), next.size()));
  EXPECT_EQ(f.erases(), 1);
  EXPECT_EQ(load(f), bytes(next));
  EXPECT_EQ(f.word(0, 0), 0xCBCAC9C8u);
  EXPECT_EQ(f.word(1, 0), kStoreErasedWord);
  EXPECT_EQ(f.word(kStoreSlots - 1, 0), kStoreErasedWord);
}

// The last slot torn, then the wrap: the torn slot is skipped into the erase.
TEST(FlashStore, ATornLastSlotLeadsToTheErase) {
  NorSector f;
  for (std::uint32_t k = 0; k + 1 < kStoreSlots; ++k) {
    const auto img = image(1);
    ASSERT_TRUE(flash_log_save(f, img.data(), img.size()));
  }
  const auto two = image(2), three = image(3);
  f.power_for(3);
  EXPECT_FALSE(flash_log_save(f, two.data(), two.size()));
  f.power_for(-1);
  ASSERT_TRUE(flash_log_save(f, three.data(), three.size()));
  EXPECT_EQ(f.erases(), 1);
  EXPECT_EQ(load(f), bytes(three));
}

// Power lost during the wrap's erase (the first half of the sector erased): the store fails
// and programs nothing; a load finds slot 0 erased and returns nothing (the rig starts without
// a configuration). The next store finds slot 0 free and goes there without a second erase.
TEST(FlashStore, APowerLossDuringTheEraseFailsTheStore) {
  NorSector f;
  for (std::uint32_t k = 0; k < kStoreSlots; ++k) {
    const auto img = image(1);
    ASSERT_TRUE(flash_log_save(f, img.data(), img.size()));
  }
  const auto two = image(2);
  f.power_for(0);
  EXPECT_FALSE(flash_log_save(f, two.data(), two.size()));
  EXPECT_EQ(f.programmed(), std::uint64_t{kStoreSlots} * kWords);
  EXPECT_TRUE(load(f).empty());  // slot 0 erased: nothing before it
  f.power_for(-1);
  ASSERT_TRUE(flash_log_save(f, two.data(), two.size()));
  EXPECT_EQ(f.erases(), 1);  // slot 0 was free: no second erase
  EXPECT_EQ(load(f), bytes(two));
  EXPECT_EQ(f.word(kStoreSlots / 2, 0), 0x04030201u);  // the unerased half, left behind
}

}  // namespace
}  // namespace orni::mcu
