// to_string of every protocol enumeration, generated from enums.def. Freestanding: string
// literals only.
#include "protocols/rig.hpp"

namespace orni::proto {

#define ORNI_ENUM(type_, ...)      \
  const char* to_string(type_ value) { \
    switch (value) {
#define ORNI_VALUE(type_, name_, value_, text_, ...) \
  case type_::name_: return text_;
#define ORNI_BIT(type_, name_, bit_, text_, ...) \
  case type_::name_: return text_;
#define ORNI_ENUM_END(type_, fallback_, ...) \
  }                                          \
  return fallback_;                          \
  }
#define ORNI_SIGNAL_VALUES(...)
#include "protocols/enums.def"
#undef ORNI_ENUM
#undef ORNI_VALUE
#undef ORNI_BIT
#undef ORNI_ENUM_END
#undef ORNI_SIGNAL_VALUES

}  // namespace orni::proto
