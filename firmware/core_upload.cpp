// The firmware core's table upload: table_begin, table_data (each sample checked as it
// arrives), table_end's verdict in the documented order.
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"
#include "protocols/crc.hpp"

namespace orni::fw {

using namespace detail;
using proto::inside_limits;
using proto::step_within_slew;

void Core::on_table_begin(const Frame& f, std::uint32_t now) {
  msg::table_begin m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  // A begin always opens an upload (aborting one in progress); a refused one only records
  // why, answered once by table_ack at table_end, and leaves the current table alone.
  upload_ = Upload{};
  upload_.active = true;
  upload_.table_id = m.table_id;
  upload_.channels = m.channels;
  upload_.samples = m.samples;
  upload_.tick_us = m.tick_us;
  if (state_ == State::fault) {
    upload_.error = Reject::faulted;
  } else if (state_ != State::idle && state_ != State::armed) {
    upload_.error = Reject::wrong_state;
  } else if (!limits_valid_) {
    upload_.error = Reject::no_limits;
  } else if (m.samples < 2 || m.samples > kMaxTableSamples || m.channels < 1 ||
             m.channels > kChannels) {
    upload_.error = Reject::out_of_range;
  } else if (m.tick_us % tick_us_ != 0) {
    upload_.error = Reject::inconsistent;
  } else {
    table_valid_ = false;  // the buffer is about to be overwritten
  }
}

void Core::on_table_data(const Frame& f, std::uint32_t now) {
  msg::table_data m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (!upload_.active) return reject_frame(f, Reject::wrong_state, now);
  if (upload_.error != Reject::ok) return;
  if (state_ != State::idle && state_ != State::armed) {
    upload_.error = state_ == State::fault ? Reject::faulted : Reject::wrong_state;
    return;
  }
  if (m.index != upload_.next || upload_.next >= upload_.samples) {
    upload_.error = Reject::incomplete_table;
    return;
  }
  table_[m.index][0] = m.pulse0_us;
  table_[m.index][1] = m.pulse1_us;
  table_[m.index][2] = m.pulse2_us;
  std::uint8_t bytes[2 * kChannels];
  for (std::uint8_t c = 0; c < upload_.channels; ++c) {
    bytes[2 * c] = static_cast<std::uint8_t>(table_[m.index][c]);
    bytes[2 * c + 1] = static_cast<std::uint8_t>(table_[m.index][c] >> 8);
  }
  upload_.crc = proto::crc32(bytes, static_cast<std::size_t>(2 * upload_.channels), upload_.crc);
  check_upload_sample(m.index);
  ++upload_.next;
}

// check_table's checks that sample k of the upload can answer on arrival: inside the limits,
// and (k > 0) the step from sample k - 1 within the slew limit; the first failure of each kind
// is kept. Channel order within a sample and sample order across them are check_table's, so
// the first one kept is the one it would report.
void Core::check_upload_sample(std::uint16_t k) {
  Upload& u = upload_;
  for (std::uint8_t c = 0; c < u.channels; ++c) {
    const ChannelLimits& l = active_.channel[c];
    if (u.outside.result == Reject::ok && !inside_limits(table_[k][c], l)) {
      u.outside.result = Reject::outside_limits;
      u.outside.channel = c;
      u.outside.index = k;
    }
    if (k > 0 && u.slew.result == Reject::ok &&
        !step_within_slew(table_[k - 1][c], table_[k][c], l, u.tick_us)) {
      u.slew.result = Reject::slew_exceeded;
      u.slew.channel = c;
      u.slew.index = k;
    }
  }
}

void Core::on_table_end(const Frame& f, std::uint32_t now) {
  msg::table_end m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  msg::table_ack ack{};
  ack.channel = kNone;
  if (!upload_.active) {
    ack.result = static_cast<std::uint8_t>(Reject::incomplete_table);
    send(proto::encode(ack));
    return;
  }
  const Upload u = upload_;
  upload_ = Upload{};
  ack.table_id = u.table_id;
  TableVerdict v;
  v.result = u.error;
  if (v.result == Reject::ok && state_ != State::idle && state_ != State::armed) {
    v.result = state_ == State::fault ? Reject::faulted : Reject::wrong_state;
  }
  if (v.result == Reject::incomplete_table ||
      (v.result == Reject::ok && (m.samples != u.samples || u.next != u.samples))) {
    v.result = Reject::incomplete_table;
    v.index = u.next;
  }
  // The samples were checked as they came (on_table_data); what is left is the decision, in
  // check_table's order after the CRC, and the one step no sample could check: the wrap.
  if (v.result == Reject::ok && u.crc != m.crc32) v.result = Reject::crc_mismatch;
  if (v.result == Reject::ok) v = u.outside;
  if (v.result == Reject::ok) v = u.slew;
  if (v.result == Reject::ok) {
    const std::uint16_t last = static_cast<std::uint16_t>(u.samples - 1);
    for (std::uint8_t c = 0; c < u.channels; ++c) {
      if (!step_within_slew(table_[last][c], table_[0][c], active_.channel[c], u.tick_us)) {
        v.result = Reject::slew_exceeded;
        v.channel = c;
        v.index = 0;
        v.detail = 1;
        break;
      }
    }
  }
  if (v.result == Reject::ok) {
    table_valid_ = true;
    table_samples_ = u.samples;
    table_channels_ = u.channels;
    table_tick_us_ = u.tick_us;
  }
  ack.result = static_cast<std::uint8_t>(v.result);
  ack.channel = v.channel;
  ack.index = v.index;
  ack.detail = v.detail;
  send(proto::encode(ack));
}

}  // namespace orni::fw
