// The rig's committed configuration kept in flash across power cycles: sector 11 of the
// STM32F405 (128 KiB at 0x080E0000, RM0090 §3.3 table 5), far above the image (the build keeps
// that under 64 KiB, scripts/build_mcu.sh). main.cpp binds these to Hal::load_config and
// Hal::store_config; the image itself (with its CRC-32) is the core's (fw::kConfigImageBytes).
//
// The sector is an append-only log of 128-byte slots (1024 of them): a store programs the next
// erased slot and reads it back; only when every slot is used is the sector erased (typically
// 1 s, at most 2 s at x32 parallelism, DS8626 table 40: the core stores only while the rig is
// idle with no servo pulsing, because reading flash stalls during an erase and the program runs
// from flash). A load returns the last slot written; a torn write (power lost while
// programming) leaves a slot whose CRC fails, the core ignores it and the next store goes to the
// slot after it.
//
// Programming (RM0090 §3.6): unlock with KEY1/KEY2 into FLASH_KEYR, PSIZE x32 (2.7..3.6 V),
// sector erase with SER + SNB 11 + STRT, word programming with PG, BSY polled after each; every
// wait is bounded by the DWT cycle counter (and by a pass count, should it not run), errors in
// FLASH_SR fail the store, and the controller is locked again whatever happened.
//
// The slot log itself (flash_log_load / flash_log_save below) is written against a Flash with
// five primitives, so that it builds on the host and is tested there against a simulated NOR
// sector with torn writes (tests/firmware/test_flash_store.cpp); flash_store.cpp binds it to the
// STM32's flash controller.
#pragma once

#include <cstddef>
#include <cstdint>

namespace orni::mcu {

inline constexpr std::uint32_t kStoreBase = 0x080E0000;
inline constexpr std::uint32_t kStoreBytes = 128u * 1024u;
inline constexpr std::uint32_t kStoreSector = 11;
inline constexpr std::uint32_t kStoreSlotBytes = 128;
inline constexpr std::uint32_t kStoreSlots = kStoreBytes / kStoreSlotBytes;
inline constexpr std::uint32_t kStoreErasedWord = 0xFFFFFFFFu;

// What the log needs of the flash (addresses are absolute, words 4-byte aligned):
//   std::uint32_t read_word(std::uint32_t addr) const;
//   bool begin();   // ready to program (not busy, unlocked, stale flags cleared); on false it
//                   // has locked the controller again itself
//   bool erase();   // the whole store sector to kStoreErasedWord
//   bool program_word(std::uint32_t addr, std::uint32_t word);
//   void end();     // locked, data cache reset
template <class Flash>
bool flash_log_load(const Flash& f, std::uint8_t* image, std::size_t size);
template <class Flash>
bool flash_log_save(Flash& f, const std::uint8_t* image, std::size_t size);

// Copies the first `size` (<= 128) bytes of the last slot written; false when none is.
bool flash_store_load(std::uint8_t* image, std::size_t size);
// Appends `size` (<= 128) bytes in the next erased slot (erasing the sector when none is left)
// and verifies them; false on a flash error, a timeout or a mismatch on read-back.
bool flash_store_save(const std::uint8_t* image, std::size_t size);
// FLASH_SR error bits of the last failed operation (0: none), for a debugger.
std::uint32_t flash_store_last_error();

namespace flash_log {

constexpr std::uint32_t slot_addr(std::uint32_t slot) { return kStoreBase + slot * kStoreSlotBytes; }

// Word i of an image padded with 0xFF to whole words, little-endian.
inline std::uint32_t word_of(const std::uint8_t* image, std::size_t size, std::size_t i) {
  std::uint32_t w = 0;
  for (std::size_t b = 0; b < 4; ++b) {
    const std::size_t k = 4 * i + b;
    w |= std::uint32_t{k < size ? image[k] : std::uint8_t{0xFF}} << (8 * b);
  }
  return w;
}

template <class Flash>
bool slot_erased(const Flash& f, std::uint32_t slot, std::size_t words) {
  for (std::size_t i = 0; i < words; ++i) {
    if (f.read_word(slot_addr(slot) + 4 * static_cast<std::uint32_t>(i)) != kStoreErasedWord) return false;
  }
  return true;
}

// The first slot whose first word is erased: slots are written in order.
template <class Flash>
std::uint32_t first_free_slot(const Flash& f) {
  std::uint32_t s = 0;
  while (s < kStoreSlots && f.read_word(slot_addr(s)) != kStoreErasedWord) ++s;
  return s;
}

}  // namespace flash_log

template <class Flash>
bool flash_log_load(const Flash& f, std::uint8_t* image, std::size_t size) {
  if (size > kStoreSlotBytes) return false;
  const std::uint32_t free = flash_log::first_free_slot(f);
  if (free == 0) return false;
  const std::uint32_t addr = flash_log::slot_addr(free - 1);
  for (std::size_t k = 0; k < size; ++k) {
    const auto at = static_cast<std::uint32_t>(k);
    image[k] = static_cast<std::uint8_t>(f.read_word(addr + (at & ~3u)) >> (8 * (at & 3u)));
  }
  return true;
}

template <class Flash>
bool flash_log_save(Flash& f, const std::uint8_t* image, std::size_t size) {
  if (size == 0 || size > kStoreSlotBytes) return false;
  const std::size_t words = (size + 3) / 4;
  if (!f.begin()) return false;
  // The next slot that is wholly erased (one torn by a power loss is skipped); erase the
  // sector when none is left.
  std::uint32_t slot = flash_log::first_free_slot(f);
  while (slot < kStoreSlots && !flash_log::slot_erased(f, slot, words)) ++slot;
  bool ok = true;
  if (slot >= kStoreSlots) {
    ok = f.erase();
    slot = 0;
  }
  for (std::size_t i = 0; ok && i < words; ++i) {
    ok = f.program_word(flash_log::slot_addr(slot) + 4 * static_cast<std::uint32_t>(i),
                       flash_log::word_of(image, size, i));
  }
  f.end();
  for (std::size_t i = 0; ok && i < words; ++i) {
    ok = f.read_word(flash_log::slot_addr(slot) + 4 * static_cast<std::uint32_t>(i)) ==
         flash_log::word_of(image, size, i);
  }
  return ok;
}

}  // namespace orni::mcu
