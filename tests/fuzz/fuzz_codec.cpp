// Fuzzes the message codec (protocols/codec.hpp). The input is a sequence of Frames, 11 bytes
// each: id (2 bytes LE, any value, so also > 0x7FF), dlc (1 byte, any value 0..255), data (8).
//
// Invariants, for every frame:
//   - decode_raw refuses an unknown id with unknown_id, a wrong dlc with bad_length, and never
//     reads outside the Frame or writes more than `capacity` values (exactly sized buffers);
//   - an accepted frame has the catalogue dlc, every value inside its field's [min, max], the
//     same values as unpack_field, and encode_raw of those values gives the same frame back:
//     the same id, dlc and bytes (the bits some field covers; every bit with
//     -DORNI_FUZZ_STRICT_PADDING=ON);
//   - encode_raw of values taken from the input either refuses them (one is out of range) or
//     builds a frame that decodes back to exactly those values.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>

#include "fuzz_check.hpp"
#include "protocols/codec.hpp"

using namespace orni::proto;

namespace {

constexpr std::int64_t kSentinel = 0x5A5A5A5A5A5A5A5ALL;

void covered_bits(const MessageInfo& m, std::uint8_t mask[8]) {
  std::memset(mask, 0, 8);
  for (std::size_t k = 0; k < m.field_count; ++k) {
    const FieldInfo& fi = m.fields[k];
    for (unsigned b = fi.start_bit; b < unsigned(fi.start_bit) + fi.bits && b < 64; ++b)
      mask[b / 8] = static_cast<std::uint8_t>(mask[b / 8] | (1u << (b % 8)));
  }
}

void check_frame(const Frame& in) {
  // Decode from a Frame of its own on the heap, so that reading past it is caught.
  std::unique_ptr<Frame> f(new Frame(in));
  std::int64_t values[kMaxFields + 2];
  for (auto& v : values) v = kSentinel;
  const Reject r = decode_raw(*f, values, kMaxFields);
  FUZZ_CHECK(to_string(r) != nullptr && std::strcmp(to_string(r), "invalid") != 0);

  const MessageInfo* m = find_message(f->id);
  if (m == nullptr) {
    FUZZ_CHECK(r == Reject::unknown_id);
    return;
  }
  FUZZ_CHECK(m->id == f->id);
  FUZZ_CHECK(m->dlc <= 8 && m->field_count <= kMaxFields);
  FUZZ_CHECK(r == Reject::ok || r == Reject::bad_length || r == Reject::out_of_range ||
             r == Reject::reserved_bits);
  FUZZ_CHECK((f->dlc != m->dlc) == (r == Reject::bad_length));
  if (f->dlc == m->dlc) {
    // reserved_bits exactly when a bit inside the dlc that no field covers is set.
    std::uint8_t cover[8];
    covered_bits(*m, cover);
    bool stray = false;
    for (std::size_t i = 0; i < m->dlc; ++i) stray = stray || (f->data[i] & ~cover[i]) != 0;
    FUZZ_CHECK(stray == (r == Reject::reserved_bits));
  }
  FUZZ_CHECK(values[kMaxFields] == kSentinel && values[kMaxFields + 1] == kSentinel);

  // The same verdict whatever the capacity, and no value written past it.
  for (std::size_t cap = 0; cap <= m->field_count; ++cap) {
    std::unique_ptr<std::int64_t[]> small(new std::int64_t[cap]);
    FUZZ_CHECK(decode_raw(*f, small.get(), cap) == r);
  }
  if (r != Reject::ok) return;

  for (std::size_t k = 0; k < m->field_count; ++k) {
    const FieldInfo& fi = m->fields[k];
    FUZZ_CHECK(values[k] >= fi.min && values[k] <= fi.max);
    FUZZ_CHECK(values[k] == unpack_field(*f, fi));
  }
  for (std::size_t k = m->field_count; k < kMaxFields; ++k) FUZZ_CHECK(values[k] == kSentinel);

  Frame out;
  FUZZ_CHECK(encode_raw(f->id, values, m->field_count, out));
  FUZZ_CHECK(out.id == f->id);
  FUZZ_CHECK(out.dlc == f->dlc);
  std::uint8_t mask[8];
  covered_bits(*m, mask);
  for (std::size_t i = 0; i < 8; ++i) {
#if defined(ORNI_FUZZ_STRICT_PADDING)
    const std::uint8_t keep = i < m->dlc ? 0xFF : 0x00;
#else
    const std::uint8_t keep = mask[i];
#endif
    FUZZ_CHECK((out.data[i] & keep) == (f->data[i] & keep));
    if (i >= m->dlc) FUZZ_CHECK(out.data[i] == 0);
  }
}

// Values for message m from 8 input bytes: a mix of in-range and out-of-range values.
void check_encode(const MessageInfo& m, const std::uint8_t* bytes) {
  std::int64_t values[kMaxFields];
  for (std::size_t k = 0; k < m.field_count; ++k) {
    const FieldInfo& fi = m.fields[k];
    const std::uint8_t b = bytes[k % 8];
    std::uint32_t w;
    std::memcpy(&w, bytes + (k % 5), 4);
    switch (b & 3) {
      case 0: values[k] = fi.min + (b >> 2) - 32; break;  // around min
      case 1: values[k] = fi.max + (b >> 2) - 32; break;  // around max
      case 2: values[k] = static_cast<std::int32_t>(w); break;
      default: values[k] = static_cast<std::int64_t>(w) << (b >> 5); break;
    }
  }
  bool in_range = true;
  for (std::size_t k = 0; k < m.field_count; ++k)
    in_range = in_range && values[k] >= m.fields[k].min && values[k] <= m.fields[k].max;

  Frame out;
  out.id = 0x7AB;
  out.dlc = 0xEE;
  const bool ok = encode_raw(m.id, values, m.field_count, out);
  FUZZ_CHECK(ok == in_range);
  if (!ok) {
    FUZZ_CHECK(out.id == 0x7AB && out.dlc == 0xEE);  // untouched
    return;
  }
  FUZZ_CHECK(out.id == m.id && out.dlc == m.dlc);
  std::int64_t back[kMaxFields];
  FUZZ_CHECK(decode_raw(out, back, kMaxFields) == Reject::ok);
  for (std::size_t k = 0; k < m.field_count; ++k) FUZZ_CHECK(back[k] == values[k]);

  // A wrong count is refused.
  Frame untouched;
  if (m.field_count > 0)
    FUZZ_CHECK(!encode_raw(m.id, values, m.field_count - 1u, untouched));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  for (std::size_t at = 0; at + 11 <= size; at += 11) {
    Frame f;
    f.id = static_cast<std::uint16_t>(data[at] | (data[at + 1] << 8));
    f.dlc = data[at + 2];
    std::memcpy(f.data, data + at + 3, 8);
    check_frame(f);
    if (const MessageInfo* m = find_message(f.id)) check_encode(*m, data + at + 3);
  }
  return 0;
}
