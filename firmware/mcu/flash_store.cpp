#include "firmware/mcu/flash_store.hpp"

#include "firmware/mcu/board.hpp"
#include "firmware/mcu/stm32f405.hpp"

namespace orni::mcu {
namespace {

constexpr std::uint32_t kErrors = flash::SR_OPERR | flash::SR_WRPERR | flash::SR_PGAERR |
                                  flash::SR_PGPERR | flash::SR_PGSERR;
// Bounds on the waits, twice the datasheet maxima (DS8626 table 40, x32): sector erase 2 s,
// word program 100 us.
constexpr std::uint32_t kEraseTimeoutMs = 4000;
constexpr std::uint32_t kProgramTimeoutUs = 200;

std::uint32_t g_last_error = 0;

// Waits for FLASH_SR.BSY to clear, at most `cycles` core clock cycles (CYCCNT), and at most as
// many passes should the counter not run (each pass takes more than a cycle).
bool wait_not_busy(std::uint32_t cycles) {
  const std::uint32_t start = reg(dwt::CYCCNT);
  for (std::uint32_t pass = 0; pass < cycles; ++pass) {
    if ((reg(flash::SR) & flash::SR_BSY) == 0) return true;
    if (reg(dwt::CYCCNT) - start >= cycles) break;
  }
  return (reg(flash::SR) & flash::SR_BSY) == 0;
}

std::uint32_t cycles_per_ms() { return clocks().sysclk_hz / 1000u; }

bool unlock() {
  if ((reg(flash::CR) & flash::CR_LOCK) != 0) {
    reg(flash::KEYR) = flash::KEY1;
    reg(flash::KEYR) = flash::KEY2;
  }
  return (reg(flash::CR) & flash::CR_LOCK) == 0;
}

void lock() {
  clear_bits(flash::CR, flash::CR_PG | flash::CR_SER | flash::CR_SNB_Msk);
  set_bits(flash::CR, flash::CR_LOCK);
}

// The data cache may hold words read before they were programmed or erased (RM0090 §3.5.2):
// reset it, with the cache off, after every operation.
void flush_data_cache() {
  const std::uint32_t acr = reg(flash::ACR);
  reg(flash::ACR) = acr & ~flash::ACR_DCEN;
  reg(flash::ACR) = (acr & ~flash::ACR_DCEN) | flash::ACR_DCRST;
  reg(flash::ACR) = acr & ~flash::ACR_DCRST;
}

bool check_errors() {
  const std::uint32_t sr = reg(flash::SR);
  if ((sr & kErrors) != 0) {
    g_last_error = sr & kErrors;
    reg(flash::SR) = kErrors;  // write 1 to clear
    return false;
  }
  return true;
}

bool erase_sector() {
  modify(flash::CR, flash::CR_PSIZE_Msk | flash::CR_SNB_Msk | flash::CR_PG,
         flash::CR_PSIZE_X32 | flash::CR_SER | (kStoreSector << flash::CR_SNB_Pos));
  set_bits(flash::CR, flash::CR_STRT);
  const bool done = wait_not_busy(kEraseTimeoutMs * cycles_per_ms());
  clear_bits(flash::CR, flash::CR_SER | flash::CR_SNB_Msk);
  flush_data_cache();
  return done && check_errors();
}

bool program_word(std::uint32_t addr, std::uint32_t word) {
  modify(flash::CR, flash::CR_PSIZE_Msk | flash::CR_SER, flash::CR_PSIZE_X32 | flash::CR_PG);
  reg(addr) = word;
  const bool done = wait_not_busy(kProgramTimeoutUs * (cycles_per_ms() / 1000u + 1u));
  clear_bits(flash::CR, flash::CR_PG);
  return done && check_errors();
}

// The STM32F405's flash controller, for the slot log (flash_store.hpp).
struct Stm32Flash {
  std::uint32_t read_word(std::uint32_t addr) const { return reg(addr); }
  bool begin() {
    g_last_error = 0;
    if (!wait_not_busy(cycles_per_ms()) || !unlock()) {
      lock();
      return false;
    }
    reg(flash::SR) = kErrors | flash::SR_EOP;  // stale flags from an earlier operation
    return true;
  }
  bool erase() { return erase_sector(); }
  bool program_word(std::uint32_t addr, std::uint32_t word) { return mcu::program_word(addr, word); }
  void end() {
    lock();
    flush_data_cache();
  }
};

}  // namespace

bool flash_store_load(std::uint8_t* image, std::size_t size) {
  return flash_log_load(Stm32Flash{}, image, size);
}

bool flash_store_save(const std::uint8_t* image, std::size_t size) {
  Stm32Flash f;
  return flash_log_save(f, image, size);
}

std::uint32_t flash_store_last_error() { return g_last_error; }

}  // namespace orni::mcu
