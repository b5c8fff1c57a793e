// The protocol's frame sequences, encoded once: a waveform-table upload and the config walk
// that sets a whole Config. The host session, the tests and the benches all send these, so they
// cannot disagree on the order or the contents of a frame. Freestanding (header only): no heap,
// no exceptions; a sequence is handed frame by frame to a callable.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/codec.hpp"
#include "protocols/contract.hpp"

namespace orni::proto {

// One upload (docs/protocol.md, "Uploading and playing a waveform table"): table_begin, one
// table_data per sample in index order, table_end with the samples' CRC-32 (table_crc32).
// samples: sample-major, kChannels pulses each, the first `channels` used (the others are sent
// as they are). A test that wants a broken upload takes the frames one by one and changes one.
struct TableUpload {
  const std::uint16_t (*samples)[kChannels] = nullptr;
  std::uint16_t count = 0;
  std::uint8_t channels = kChannels;
  std::uint16_t tick_us = 0;
  std::uint8_t table_id = 0;

  msg::table_begin begin() const {
    msg::table_begin b{};
    b.samples = count;
    b.channels = channels;
    b.tick_us = tick_us;
    b.table_id = table_id;
    return b;
  }
  msg::table_data data(std::uint16_t k) const {
    msg::table_data d{};
    d.index = k;
    d.pulse0_us = samples[k][0];
    d.pulse1_us = samples[k][1];
    d.pulse2_us = samples[k][2];
    return d;
  }
  msg::table_end end() const {
    msg::table_end e{};
    e.crc32 = table_crc32(samples, count, channels);
    e.samples = count;
    return e;
  }
  // The whole upload in order, each frame encoded, to send(const Frame&).
  template <class Send>
  void send_all(Send&& send) const {
    send(encode(begin()));
    for (std::uint16_t k = 0; k < count; ++k) send(encode(data(k)));
    send(encode(end()));
  }
};

// The config walk: setting a whole Config is one config_set per item of kConfigItems, in that
// order, the last with commit = 1 (kConfigItems ends with the sample rate).
inline msg::config_set config_set_item(const Config& config, std::size_t i) {
  const ConfigItem& it = kConfigItems.item[i];
  msg::config_set m{};
  m.key = static_cast<std::uint8_t>(it.key);
  m.index = it.index;
  m.value = config_value(config, it);
  m.commit = i + 1 == kConfigItemCount ? 1 : 0;
  return m;
}
// Every config_set of the walk in order, to f(const msg::config_set&).
template <class F>
void for_each_config_set(const Config& config, F&& f) {
  for (std::size_t i = 0; i < kConfigItemCount; ++i) f(config_set_item(config, i));
}

}  // namespace orni::proto
