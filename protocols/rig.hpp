// The rig wire protocol: message structs and their codec, generated from catalogue.def, and
// the enumerations the fields refer to. Freestanding: no heap, no exceptions, no RTTI, no
// standard library beyond <cstdint>/<cstddef>; builds for the host and for the rig's MCU.
#pragma once

#include <cstddef>
#include <cstdint>

namespace orni::proto {

inline constexpr std::uint8_t kProtocolVersion = 1;
inline constexpr std::uint8_t kControlKey = 0xA5;  // control.key
inline constexpr int kChannels = 3;
inline constexpr int kAxes = 3;

// A CAN-shaped frame: 11-bit id, 0..8 data bytes.
struct Frame {
  std::uint16_t id = 0;
  std::uint8_t dlc = 0;
  std::uint8_t data[8] = {};
};

// The enumerations, flag bits and op codes the fields refer to, generated from enums.def (their
// values, names and meanings are there and in docs/protocol.md, which is generated from it).
#define ORNI_ENUM(type_, ...) enum class type_ : std::uint8_t {
#define ORNI_VALUE(type_, name_, value_, ...) name_ = value_,
#define ORNI_BIT(type_, name_, bit_, ...) name_ = 1u << (bit_),
#define ORNI_ENUM_END(type_, ...) };
#define ORNI_SIGNAL_VALUES(message_, field_, type_)
#include "protocols/enums.def"
#undef ORNI_ENUM
#undef ORNI_VALUE
#undef ORNI_BIT
#undef ORNI_ENUM_END
#undef ORNI_SIGNAL_VALUES

// The name of an enumerator as enums.def gives it (journals and logs hold it); for a value that
// is not an enumerator (a StatusFlag: not exactly one flag) the enum's fallback ("unknown", or
// "invalid" for a Reject). Defined in names.cpp.
#define ORNI_ENUM(type_, ...) const char* to_string(type_ value);
#define ORNI_VALUE(...)
#define ORNI_BIT(...)
#define ORNI_ENUM_END(...)
#define ORNI_SIGNAL_VALUES(...)
#include "protocols/enums.def"
#undef ORNI_ENUM
#undef ORNI_VALUE
#undef ORNI_BIT
#undef ORNI_ENUM_END
#undef ORNI_SIGNAL_VALUES

// A status flag's bit in status.flags.
constexpr std::uint8_t flag(StatusFlag f) { return static_cast<std::uint8_t>(f); }

// The frames that make the rig safer: an e-stop, a stop, a disarm (control op disarm). A receive
// queue never drops one of them, whatever the load (drivers/rx_queue.hpp, the MCU's rings):
// when it is full it drops the oldest other frame instead. Judged by id and the op byte alone,
// so that a malformed e-stop (which still stops the rig) is kept too.
inline constexpr std::uint16_t kEstopId = 0x010;
inline constexpr std::uint16_t kStopId = 0x080;
inline constexpr std::uint16_t kControlId = 0x120;
inline constexpr bool is_safety_frame(const Frame& f) {
  return f.id == kEstopId || f.id == kStopId ||
         (f.id == kControlId && f.dlc >= 1 &&
          f.data[0] == static_cast<std::uint8_t>(ControlOp::disarm));
}

}  // namespace orni::proto
