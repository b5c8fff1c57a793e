// The rig wire protocol's codec: one struct per message, typed encode/decode, and the catalogue
// as data (for the DBC generator, tests, logs and generic tools). Everything here is generated
// from protocols/catalogue.def with X-macros, so the structs, the tables and the DBC cannot
// drift apart. Freestanding: no heap, no exceptions, no RTTI, integers only.
//
// Bit layout: Intel (little-endian) numbering as in DBC `@1`: bit k of a frame is bit k % 8 of
// data[k / 8]; a field occupies bits [start_bit, start_bit + bits) with its least significant
// bit at start_bit. Signed fields are two's complement, sign-extended on decode. The physical
// value is the raw value (factor 1, offset 0); the unit is in the field's name.
//
// Typed and generic paths share one packer (pack_field/unpack_field over FieldInfo), so they
// cannot disagree.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "protocols/rig.hpp"

namespace orni::proto {

// ---------------------------------------------------------------------------------------------
// Message ids, in catalogue order (ascending: lower id = higher CAN priority).
enum class MessageId : std::uint16_t {
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) name_ = id_,
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)
#define ORNI_END(name_)
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END
};

namespace detail {

// The C++ type of a field: the narrowest of 8/16/32 bits that holds it, by signedness.
template <unsigned Bits, bool Signed>
struct field_type {
  static_assert(Bits >= 1 && Bits <= 32, "catalogue fields have 1..32 bits");
  using type = std::conditional_t<
      Bits <= 8, std::conditional_t<Signed, std::int8_t, std::uint8_t>,
      std::conditional_t<Bits <= 16, std::conditional_t<Signed, std::int16_t, std::uint16_t>,
                         std::conditional_t<Signed, std::int32_t, std::uint32_t>>>;
};
template <unsigned Bits, bool Signed>
using field_t = typename field_type<Bits, Signed>::type;

// Fields per message, in catalogue order: {0+1+1, 0+1, ...}.
inline constexpr std::uint8_t kFieldCounts[] = {
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) 0
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_) +1
#define ORNI_END(name_) ,
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END
};

constexpr std::size_t max_field_count() {
  std::size_t m = 0;
  for (std::uint8_t n : kFieldCounts) m = n > m ? n : m;
  return m;
}

}  // namespace detail

// Number of messages in the catalogue, and the most fields any message has (the capacity that
// always suffices for decode_raw).
inline constexpr std::size_t kMessageCount = sizeof(detail::kFieldCounts);
inline constexpr std::size_t kMaxFields = detail::max_field_count();

// ---------------------------------------------------------------------------------------------
// One struct per message; fields in catalogue order, zero-initialised. kId and kDlc are the
// message's id and data length.
namespace msg {
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) \
  struct name_ {                                          \
    static constexpr MessageId kId = MessageId::name_;    \
    static constexpr std::uint8_t kDlc = dlc_;
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_) \
  detail::field_t<bits_, (signed_) != 0> name_{};
#define ORNI_END(name_)                                                   \
  friend constexpr bool operator==(const name_&, const name_&) = default; \
  }                                                                       \
  ;
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END
}  // namespace msg

// ---------------------------------------------------------------------------------------------
// Typed codec, one overload per message.
//
// encode: packs the struct as it is (fields are not range-checked, so a test can build an
// out-of-range frame; bits beyond a field's width are dropped); unused bytes up to the dlc are 0.
// decode: Reject::ok; unknown_id if f.id is not this message's id; bad_length if f.dlc differs
// from the catalogue dlc; out_of_range if any field's raw value is outside its catalogue
// [min, max]. Never reads beyond f.dlc bytes (nor beyond 8). `out` is unspecified on error.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) \
  Frame encode(const msg::name_& m);                      \
  Reject decode(const Frame& f, msg::name_& out);
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)
#define ORNI_END(name_)
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

// ---------------------------------------------------------------------------------------------
// Catalogue introspection.
struct FieldInfo {
  const char* name;
  std::uint8_t start_bit;
  std::uint8_t bits;
  bool is_signed;
  std::int64_t min;  // allowed raw range, inclusive
  std::int64_t max;
  const char* comment;
};

struct MessageInfo {
  std::uint16_t id;
  const char* name;
  std::uint8_t dlc;
  bool from_host;  // sender: host (true) or rig (false)
  const FieldInfo* fields;
  std::uint8_t field_count;
  const char* comment;
};

// The message with this id, nullptr when unknown.
const MessageInfo* find_message(std::uint16_t id);
// Every message, in catalogue (= id) order; count receives kMessageCount.
const MessageInfo* all_messages(std::size_t& count);

// Generic raw access. decode_raw validates like decode (unknown_id if no message has f.id,
// bad_length, out_of_range) and writes each field's raw value (sign-extended) in catalogue order;
// it writes at most `capacity` values (kMaxFields always suffices), validating all of them.
Reject decode_raw(const Frame& f, std::int64_t* values, std::size_t capacity);
// Builds the frame of message `id` from `count` raw values in catalogue order. false (and `out`
// untouched) if the id is unknown, count is not the message's field count, or a value is
// outside its field's [min, max].
bool encode_raw(std::uint16_t id, const std::int64_t* values, std::size_t count, Frame& out);

// Low-level bit access, the one packer behind everything above. A field that does not fit in
// 8 bytes or has 0 or more than 32 bits reads as 0 and is not written. unpack_field reads only
// the bytes the field covers; it does not look at f.dlc (the callers check it first).
std::int64_t unpack_field(const Frame& f, const FieldInfo& field);
void pack_field(Frame& f, const FieldInfo& field, std::int64_t raw);

}  // namespace orni::proto
