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
#pragma once

#include <cstddef>
#include <cstdint>

namespace orni::mcu {

inline constexpr std::uint32_t kStoreBase = 0x080E0000;
inline constexpr std::uint32_t kStoreBytes = 128u * 1024u;
inline constexpr std::uint32_t kStoreSector = 11;
inline constexpr std::uint32_t kStoreSlotBytes = 128;

// Copies the first `size` (<= 128) bytes of the last slot written; false when none is.
bool flash_store_load(std::uint8_t* image, std::size_t size);
// Appends `size` (<= 128) bytes in the next erased slot (erasing the sector when none is left)
// and verifies them; false on a flash error, a timeout or a mismatch on read-back.
bool flash_store_save(const std::uint8_t* image, std::size_t size);
// FLASH_SR error bits of the last failed operation (0: none), for a debugger.
std::uint32_t flash_store_last_error();

}  // namespace orni::mcu
