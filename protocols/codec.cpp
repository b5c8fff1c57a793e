// The rig wire protocol's codec: tables generated from catalogue.def, one generic packer, and
// the typed encode/decode built on it. Freestanding, integers only.
#include "protocols/codec.hpp"

#include <type_traits>

// Define ORNI_PROTO_NO_COMMENTS (e.g. for the MCU) to leave the catalogue's comment strings out
// of the tables (about 2.5 KiB of flash); names, ranges and layout stay.
#ifdef ORNI_PROTO_NO_COMMENTS
#define ORNI_COMMENT(c) ""
#else
#define ORNI_COMMENT(c) c
#endif

namespace orni::proto {
namespace {

// sender in the catalogue: `host` or `rig`; anything else fails to compile.
constexpr bool kFromHost_host = true;
constexpr bool kFromHost_rig = false;

// Every field's message argument and every ORNI_END must name the message being defined.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) \
  namespace check_##name_ {                               \
  using current = msg::name_;
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_) \
  static_assert(std::is_same_v<current, msg::message_>,                          \
                "catalogue: field " #name_ " names message " #message_ " inside another");
#define ORNI_END(name_)                                                               \
  static_assert(std::is_same_v<current, msg::name_>, "catalogue: ORNI_END(" #name_ \
                                                     ") closes another message");   \
  }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

// Field tables, one array per message.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) constexpr FieldInfo kFields_##name_[] = {
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)         \
  {#name_,   start_, bits_, (signed_) != 0, static_cast<std::int64_t>(min_), \
   static_cast<std::int64_t>(max_), ORNI_COMMENT(comment_)},
#define ORNI_END(name_) \
  }                     \
  ;
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

// Index of each message in kMessages.
enum MessageIndex : std::size_t {
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) kIndex_##name_,
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)
#define ORNI_END(name_)
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END
};

constexpr MessageInfo kMessages[] = {
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_)                                 \
  {id_,                                                                                   \
   #name_,                                                                                \
   dlc_,                                                                                  \
   kFromHost_##sender_,                                                                   \
   kFields_##name_,                                                                       \
   static_cast<std::uint8_t>(sizeof(kFields_##name_) / sizeof(kFields_##name_[0])), \
   ORNI_COMMENT(comment_)},
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)
#define ORNI_END(name_)
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END
};

// ---------------------------------------------------------------------------------------------
// Compile-time checks of the catalogue.

constexpr bool same_string(const char* a, const char* b) {
  while (*a != '\0' && *a == *b) {
    ++a;
    ++b;
  }
  return *a == *b;
}

static_assert(sizeof(kMessages) / sizeof(kMessages[0]) == kMessageCount);

constexpr bool ids_strictly_increasing_and_11_bit() {
  for (std::size_t i = 0; i < kMessageCount; ++i) {
    if (kMessages[i].id >= 0x800) return false;
    if (i > 0 && kMessages[i].id <= kMessages[i - 1].id) return false;
  }
  return true;
}
static_assert(ids_strictly_increasing_and_11_bit(),
              "catalogue: ids must be unique, strictly increasing in the file and < 0x800");

constexpr bool message_names_unique() {
  for (std::size_t i = 0; i < kMessageCount; ++i)
    for (std::size_t j = i + 1; j < kMessageCount; ++j)
      if (same_string(kMessages[i].name, kMessages[j].name)) return false;
  return true;
}
static_assert(message_names_unique(), "catalogue: message names must be unique");

constexpr bool dlcs_valid() {
  for (const MessageInfo& m : kMessages)
    if (m.dlc > 8) return false;
  return true;
}
static_assert(dlcs_valid(), "catalogue: dlc must be 0..8");

constexpr bool field_widths_valid() {
  for (const MessageInfo& m : kMessages)
    for (std::size_t i = 0; i < m.field_count; ++i)
      if (m.fields[i].bits < 1 || m.fields[i].bits > 32) return false;
  return true;
}
static_assert(field_widths_valid(), "catalogue: fields have 1..32 bits");

constexpr bool fields_fit_in_dlc() {
  for (const MessageInfo& m : kMessages)
    for (std::size_t i = 0; i < m.field_count; ++i)
      if (m.fields[i].start_bit + m.fields[i].bits > m.dlc * 8) return false;
  return true;
}
static_assert(fields_fit_in_dlc(), "catalogue: every field must fit in its message's dlc");

constexpr bool fields_disjoint() {
  for (const MessageInfo& m : kMessages) {
    std::uint64_t used = 0;
    for (std::size_t i = 0; i < m.field_count; ++i) {
      const FieldInfo& f = m.fields[i];
      const std::uint64_t mask = ((std::uint64_t{1} << f.bits) - 1) << f.start_bit;
      if ((used & mask) != 0) return false;
      used |= mask;
    }
  }
  return true;
}
static_assert(fields_disjoint(), "catalogue: two fields of a message overlap");

constexpr bool field_names_unique() {
  for (const MessageInfo& m : kMessages)
    for (std::size_t i = 0; i < m.field_count; ++i)
      for (std::size_t j = i + 1; j < m.field_count; ++j)
        if (same_string(m.fields[i].name, m.fields[j].name)) return false;
  return true;
}
static_assert(field_names_unique(), "catalogue: field names must be unique within a message");

constexpr bool ranges_representable() {
  for (const MessageInfo& m : kMessages)
    for (std::size_t i = 0; i < m.field_count; ++i) {
      const FieldInfo& f = m.fields[i];
      const std::int64_t lo = f.is_signed ? -(std::int64_t{1} << (f.bits - 1)) : 0;
      const std::int64_t hi = f.is_signed ? (std::int64_t{1} << (f.bits - 1)) - 1
                                          : (std::int64_t{1} << f.bits) - 1;
      if (f.min > f.max || f.min < lo || f.max > hi) return false;
    }
  return true;
}
static_assert(ranges_representable(),
              "catalogue: min <= max, both representable in the field's bits and signedness");

// ---------------------------------------------------------------------------------------------

constexpr bool field_in_frame(const FieldInfo& field) {
  return field.bits >= 1 && field.bits <= 32 && field.start_bit + field.bits <= 64;
}

bool in_range(const FieldInfo& field, std::int64_t raw) {
  return raw >= field.min && raw <= field.max;
}

// Validates f against m (dlc, ranges) and writes up to `capacity` raw values.
Reject unpack_message(const MessageInfo& m, const Frame& f, std::int64_t* values,
                      std::size_t capacity) {
  if (f.dlc != m.dlc) return Reject::bad_length;
  // Bits no field covers must be zero: a frame is either exactly what encode() makes of some
  // message, or it is refused (so a decoded frame re-encodes to the same bytes).
  std::uint64_t covered = 0, bits = 0;
  for (std::size_t i = 0; i < m.field_count; ++i) {
    covered |= ((std::uint64_t{1} << m.fields[i].bits) - 1) << m.fields[i].start_bit;
  }
  for (std::size_t b = 0; b < m.dlc; ++b) bits |= std::uint64_t{f.data[b]} << (8 * b);
  if ((bits & ~covered) != 0) return Reject::reserved_bits;
  for (std::size_t i = 0; i < m.field_count; ++i) {
    const std::int64_t raw = unpack_field(f, m.fields[i]);
    if (!in_range(m.fields[i], raw)) return Reject::out_of_range;
    if (values != nullptr && i < capacity) values[i] = raw;
  }
  return Reject::ok;
}

Frame pack_message(const MessageInfo& m, const std::int64_t* values) {
  Frame f;
  f.id = m.id;
  f.dlc = m.dlc;
  for (std::size_t i = 0; i < m.field_count; ++i) pack_field(f, m.fields[i], values[i]);
  return f;
}

}  // namespace

std::int64_t unpack_field(const Frame& f, const FieldInfo& field) {
  if (!field_in_frame(field)) return 0;
  const unsigned first = field.start_bit / 8u;
  const unsigned last = (field.start_bit + field.bits - 1u) / 8u;
  std::uint64_t word = 0;  // at most 5 bytes: 32 bits + 7 bits of offset
  for (unsigned b = last + 1u; b-- > first;) word = (word << 8) | f.data[b];
  const std::uint64_t mask = (std::uint64_t{1} << field.bits) - 1u;
  const std::uint64_t raw = (word >> (field.start_bit % 8u)) & mask;
  if (field.is_signed && ((raw >> (field.bits - 1u)) & 1u) != 0) {
    return static_cast<std::int64_t>(raw) - (std::int64_t{1} << field.bits);
  }
  return static_cast<std::int64_t>(raw);
}

void pack_field(Frame& f, const FieldInfo& field, std::int64_t raw) {
  if (!field_in_frame(field)) return;
  const unsigned shift = field.start_bit % 8u;
  const std::uint64_t mask = ((std::uint64_t{1} << field.bits) - 1u) << shift;
  const std::uint64_t value = (static_cast<std::uint64_t>(raw) << shift) & mask;
  const unsigned first = field.start_bit / 8u;
  const unsigned last = (field.start_bit + field.bits - 1u) / 8u;
  for (unsigned b = first; b <= last; ++b) {
    const unsigned at = (b - first) * 8u;
    const auto byte_mask = static_cast<std::uint8_t>(mask >> at);
    const auto byte_value = static_cast<std::uint8_t>(value >> at);
    f.data[b] = static_cast<std::uint8_t>((f.data[b] & ~byte_mask) | byte_value);
  }
}

const MessageInfo* find_message(std::uint16_t id) {
  std::size_t lo = 0;
  std::size_t hi = kMessageCount;
  while (lo < hi) {  // ids are strictly increasing (static_assert above)
    const std::size_t mid = lo + (hi - lo) / 2;
    if (kMessages[mid].id == id) return &kMessages[mid];
    if (kMessages[mid].id < id) {
      lo = mid + 1;
    } else {
      hi = mid;
    }
  }
  return nullptr;
}

const MessageInfo* all_messages(std::size_t& count) {
  count = kMessageCount;
  return kMessages;
}

Reject decode_raw(const Frame& f, std::int64_t* values, std::size_t capacity) {
  const MessageInfo* m = find_message(f.id);
  if (m == nullptr) return Reject::unknown_id;
  return unpack_message(*m, f, values, capacity);
}

bool encode_raw(std::uint16_t id, const std::int64_t* values, std::size_t count, Frame& out) {
  const MessageInfo* m = find_message(id);
  if (m == nullptr || count != m->field_count) return false;
  if (count > 0 && values == nullptr) return false;
  for (std::size_t i = 0; i < count; ++i)
    if (!in_range(m->fields[i], values[i])) return false;
  out = pack_message(*m, values);
  return true;
}

// Typed codec: each message's fields go through the same tables and packer.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) \
  Frame encode(const msg::name_& m) {                     \
    const std::int64_t values[] = {
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_) \
  static_cast<std::int64_t>(m.name_),
#define ORNI_END(name_)                                \
  }                                                    \
  ;                                                    \
  static_assert(sizeof(values) / sizeof(values[0]) ==  \
                kMessages[kIndex_##name_].field_count); \
  return pack_message(kMessages[kIndex_##name_], values); \
  }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_)                        \
  Reject decode(const Frame& f, msg::name_& out) {                               \
    const MessageInfo& info = kMessages[kIndex_##name_];                         \
    if (f.id != info.id) return Reject::unknown_id;                              \
    std::int64_t values[kMaxFields] = {};                                        \
    const Reject r = unpack_message(info, f, values, kMaxFields);                \
    if (r != Reject::ok) return r;                                               \
    std::size_t i = 0;
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_) \
  out.name_ = static_cast<decltype(out.name_)>(values[i++]);
#define ORNI_END(name_) \
  (void)i;              \
  return Reject::ok;    \
  }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

}  // namespace orni::proto
