// Speed of the rig protocol (issue 4): codec and framing throughput, and the CAN bus load of the
// 1 kHz stream with real frame lengths (bit stuffing computed on the actual bits, CRC-15
// included). The firmware core's step() is in bench_firmware.cpp.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <vector>

#include "protocols/codec.hpp"
#include "protocols/framing.hpp"

namespace {

namespace proto = orni::proto;
namespace msg = orni::proto::msg;

msg::loadcell sample_loadcell(int i) {
  msg::loadcell m;
  m.seq = static_cast<std::uint16_t>(i);
  m.force_x_mN = static_cast<std::int16_t>(i % 300 - 150);
  m.force_y_mN = static_cast<std::int16_t>(-(i % 200));
  m.force_z_mN = static_cast<std::int16_t>(2400 + i % 100);
  return m;
}

void BM_CodecRoundTrip(benchmark::State& state) {
  int i = 0;
  msg::loadcell out;
  for (auto _ : state) {
    const proto::Frame f = proto::encode(sample_loadcell(i++));
    benchmark::DoNotOptimize(proto::decode(f, out));
    benchmark::DoNotOptimize(out);
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()),
                                                      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CodecRoundTrip);

void BM_SerialFraming(benchmark::State& state) {
  // A packet encoded and fed byte by byte through the streaming decoder.
  proto::PacketDecoder dec;
  std::uint8_t buf[32];
  int i = 0;
  std::int64_t bytes = 0;
  for (auto _ : state) {
    const std::size_t n = proto::encode_packet(proto::encode(sample_loadcell(i++)), buf, sizeof buf);
    for (std::size_t k = 0; k < n; ++k) benchmark::DoNotOptimize(dec.feed(buf[k]));
    bytes += static_cast<std::int64_t>(n);
  }
  state.SetBytesProcessed(bytes);
}
BENCHMARK(BM_SerialFraming);

// Bits on the wire of one standard CAN data frame, exactly: SOF, 11-bit id, RTR, IDE, r0, DLC,
// data and CRC-15 are bit-stuffed (a complement bit after five equal bits); then CRC delimiter,
// ACK slot and delimiter, EOF (7) and the interframe space (3).
int can_frame_bits(const proto::Frame& f) {
  std::vector<int> bits;
  auto put = [&](std::uint32_t v, int n) {
    for (int i = n - 1; i >= 0; --i) bits.push_back(static_cast<int>((v >> i) & 1u));
  };
  put(0, 1);  // SOF
  put(f.id, 11);
  put(0, 1);  // RTR
  put(0, 1);  // IDE
  put(0, 1);  // r0
  put(f.dlc, 4);
  for (int b = 0; b < f.dlc; ++b) put(f.data[b], 8);
  std::uint32_t crc = 0;  // CRC-15/CAN, polynomial 0x4599, over SOF .. data
  for (int b : bits) {
    const int top = static_cast<int>((crc >> 14) & 1u);
    crc = (crc << 1) & 0x7FFFu;
    if ((top ^ b) != 0) crc ^= 0x4599u;
  }
  put(crc, 15);
  // After five equal bits on the wire (stuff bits included) comes one of the other value, which
  // starts the next run.
  int stuffed = 0, run = 0, last = -1;
  for (int b : bits) {
    run = b == last ? run + 1 : 1;
    last = b;
    if (run == 5) {
      ++stuffed;
      last = 1 - b;
      run = 1;
    }
  }
  return static_cast<int>(bits.size()) + stuffed + 1 + 2 + 7 + 3;
}

// The streaming traffic of a trial at 1 kHz: a load-cell and a servo frame per sample, the
// sample time every 10th, status at 10 Hz, the host's heartbeat at 20 Hz.
void BM_BusLoad1kHz(benchmark::State& state) {
  double bits_per_s = 0;
  for (auto _ : state) {
    double total = 0;
    for (int i = 0; i < 1000; ++i) {
      total += can_frame_bits(proto::encode(sample_loadcell(i)));
      msg::servo s;
      s.seq = static_cast<std::uint16_t>(i);
      s.pulse0_us = static_cast<std::uint16_t>(1500 + i % 300);
      s.pulse1_us = static_cast<std::uint16_t>(1400 + i % 200);
      s.pulse2_us = static_cast<std::uint16_t>(1500 - i % 300);
      total += can_frame_bits(proto::encode(s));
      if (i % 10 == 0) {
        msg::loadcell_time t;
        t.seq = static_cast<std::uint16_t>(i);
        t.t_us = static_cast<std::uint32_t>(i) * 1000u;
        total += can_frame_bits(proto::encode(t));
      }
      if (i % 100 == 0) {
        msg::status st;
        st.state = 2;
        st.protocol_version = proto::kProtocolVersion;
        st.rx_frames = static_cast<std::uint16_t>(i);
        total += can_frame_bits(proto::encode(st));
      }
      if (i % 50 == 0) {
        msg::heartbeat h;
        h.protocol_version = proto::kProtocolVersion;
        h.counter = static_cast<std::uint8_t>(i);
        total += can_frame_bits(proto::encode(h));
      }
    }
    bits_per_s = total;
  }
  state.counters["bits_per_s"] = bits_per_s;
  state.counters["load_pct_1Mbit"] = bits_per_s / 1e6 * 100.0;
}
BENCHMARK(BM_BusLoad1kHz)->Iterations(1);

}  // namespace
