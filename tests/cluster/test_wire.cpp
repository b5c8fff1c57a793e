// The MPI messages as bytes: golden encodings, exact round trips of every double (NaN payloads,
// -0.0, subnormals, infinities), and refusal of short, long or corrupt buffers.
#include "cluster/wire.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

namespace orni::cluster {
namespace {

bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

// Doubles that an ordinary comparison or a decimal round trip would get wrong.
const double kAwkward[] = {
    -0.0,
    std::numeric_limits<double>::denorm_min(),
    -std::numeric_limits<double>::denorm_min() * 3,
    std::numeric_limits<double>::infinity(),
    -std::numeric_limits<double>::infinity(),
    std::bit_cast<double>(std::uint64_t{0x7ff8000000000abcULL}),  // quiet NaN with a payload
    std::bit_cast<double>(std::uint64_t{0xfff0000000000001ULL}),  // signalling NaN, sign set
    0.1 + 0.2,
    std::nextafter(1.0, 2.0),
    std::numeric_limits<double>::max(),
};

TEST(Wire, HeartbeatGoldenBytes) {
  // Version 1, then the sequence number little-endian.
  const Bytes b = encode(HeartbeatMsg{0x0102030405060708ULL});
  EXPECT_EQ(b, (Bytes{1, 8, 7, 6, 5, 4, 3, 2, 1}));
  EXPECT_EQ(decode_heartbeat(b).seq, 0x0102030405060708ULL);
}

TEST(Wire, DoublesTravelAsTheirRawBits) {
  BatchMsg m;
  m.seq = 7;
  m.genomes.push_back({{1.0}});
  const Bytes b = encode(m);
  // version, seq (8), genome count (4), gene count (4), then 1.0 = 0x3ff0000000000000 LE.
  ASSERT_EQ(b.size(), 1u + 8 + 4 + 4 + 8);
  EXPECT_EQ(Bytes(b.end() - 8, b.end()), (Bytes{0, 0, 0, 0, 0, 0, 0xf0, 0x3f}));
}

TEST(Wire, BatchRoundTripIsExact) {
  BatchMsg m;
  m.seq = 123456789012345ULL;
  m.genomes.push_back({std::vector<double>(std::begin(kAwkward), std::end(kAwkward))});
  m.genomes.push_back({});
  m.genomes.push_back({{-1.0, 1.0, 0.5}});
  const BatchMsg d = decode_batch(encode(m));
  EXPECT_EQ(d.seq, m.seq);
  ASSERT_EQ(d.genomes.size(), 3u);
  for (std::size_t g = 0; g < 3; ++g) {
    ASSERT_EQ(d.genomes[g].genes.size(), m.genomes[g].genes.size());
    for (std::size_t i = 0; i < m.genomes[g].genes.size(); ++i) {
      EXPECT_TRUE(same_bits(d.genomes[g].genes[i], m.genomes[g].genes[i])) << g << " " << i;
    }
  }
}

TEST(Wire, ResultsRoundTripIsExact) {
  ResultsMsg m;
  m.seq = 3;
  for (double v : kAwkward) {
    evolve::Result r;
    r.fitness = v;
    r.ok = std::isfinite(v);
    r.outcome = r.ok ? "completed" : "too-fast";
    r.reason = r.ok ? "" : "body speed 12.3 m/s at t = 0.25 s";
    r.metrics = {{"max_lift_N", v}, {"final_height_m", -v}, {"", 0.0}};
    m.results.push_back(r);
  }
  m.results.push_back({});  // defaults: empty strings, no metrics
  const ResultsMsg d = decode_results(encode(m));
  EXPECT_EQ(d.seq, 3u);
  ASSERT_EQ(d.results.size(), m.results.size());
  for (std::size_t i = 0; i < m.results.size(); ++i) {
    const auto& a = m.results[i];
    const auto& b = d.results[i];
    EXPECT_TRUE(same_bits(a.fitness, b.fitness)) << i;
    EXPECT_EQ(a.ok, b.ok);
    EXPECT_EQ(a.outcome, b.outcome);
    EXPECT_EQ(a.reason, b.reason);
    ASSERT_EQ(a.metrics.size(), b.metrics.size());
    for (std::size_t k = 0; k < a.metrics.size(); ++k) {
      EXPECT_EQ(a.metrics[k].first, b.metrics[k].first);
      EXPECT_TRUE(same_bits(a.metrics[k].second, b.metrics[k].second)) << i << " " << k;
    }
  }
}

TEST(Wire, ConfigHelloAndFailedRoundTrip) {
  ConfigMsg c;
  c.config = {{"preset", "direct-sine"},
              {"flight.duration_s", "0.4"},
              {"odd key", std::string("a\nb\0c", 5)}};
  c.timeout_s = 2.5;
  const ConfigMsg cd = decode_config(encode(c));
  EXPECT_EQ(cd.config, c.config);
  EXPECT_EQ(cd.timeout_s, 2.5);

  HelloMsg h{4, 31, false, "simulator cable-bezier", "node17"};
  const HelloMsg hd = decode_hello(encode(h));
  EXPECT_EQ(hd.threads, 4);
  EXPECT_EQ(hd.gene_count, 31u);
  EXPECT_FALSE(hd.deterministic);
  EXPECT_EQ(hd.describe, h.describe);
  EXPECT_EQ(hd.host, "node17");

  EXPECT_EQ(decode_failed(encode(FailedMsg{"unknown preset 'x'"})).what, "unknown preset 'x'");
}

TEST(Wire, ShortLongAndCorruptBuffersAreRefused) {
  ResultsMsg m;
  m.seq = 1;
  evolve::Result r;
  r.outcome = "completed";
  r.metrics = {{"max_lift_N", 1.5}};
  m.results = {r, r};
  const Bytes good = encode(m);
  // Every proper prefix is cut short.
  for (std::size_t n = 0; n < good.size(); ++n) {
    EXPECT_THROW(decode_results(std::span(good).first(n)), WireError) << n;
  }
  Bytes longer = good;
  longer.push_back(0);
  EXPECT_THROW(decode_results(longer), WireError);
  Bytes version = good;
  version[0] = 2;
  try {
    decode_results(version);
    FAIL();
  } catch (const WireError& e) {
    EXPECT_NE(std::string(e.what()).find("same orni"), std::string::npos) << e.what();
  }
  // A result count far beyond what the bytes can hold: refused before any allocation.
  Bytes huge = good;
  huge[9] = huge[10] = huge[11] = huge[12] = 0xff;
  EXPECT_THROW(decode_results(huge), WireError);
  // The ok flag is 0 or 1.
  Bytes flag = good;
  flag[1 + 8 + 4 + 8] = 2;
  EXPECT_THROW(decode_results(flag), WireError);
}

}  // namespace
}  // namespace orni::cluster
