#include "cluster/wire.hpp"

#include <bit>
#include <cstring>
#include <limits>

namespace orni::cluster {
namespace {

// A format version first in every message, so a worker from another build of orni is refused
// with a clear line instead of misreading the bytes.
constexpr std::uint8_t kWireVersion = 1;

class Writer {
 public:
  Writer() { u8(kWireVersion); }
  void u8(std::uint8_t v) { out_.push_back(v); }
  void u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) out_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void f64(double v) { u64(std::bit_cast<std::uint64_t>(v)); }
  void count(std::size_t n) {
    if (n > std::numeric_limits<std::uint32_t>::max()) throw WireError("message too large");
    u32(static_cast<std::uint32_t>(n));
  }
  void str(const std::string& s) {
    count(s.size());
    out_.insert(out_.end(), s.begin(), s.end());
  }
  Bytes take() { return std::move(out_); }

 private:
  Bytes out_;
};

class Reader {
 public:
  Reader(std::span<const std::uint8_t> b, const char* what) : b_(b), what_(what) {
    const std::uint8_t v = u8();
    if (v != kWireVersion) {
      fail("wire format version " + std::to_string(v) + ", this orni speaks " +
           std::to_string(kWireVersion) + " (every rank must run the same orni)");
    }
  }
  std::uint8_t u8() {
    need(1);
    return b_[at_++];
  }
  std::uint32_t u32() {
    need(4);
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(b_[at_++]) << (8 * i);
    return v;
  }
  std::uint64_t u64() {
    need(8);
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(b_[at_++]) << (8 * i);
    return v;
  }
  double f64() { return std::bit_cast<double>(u64()); }
  bool flag() {
    const std::uint8_t v = u8();
    if (v > 1) fail("a flag of " + std::to_string(v));
    return v == 1;
  }
  // A count of items of at least `min_item_bytes` each: refused if the rest cannot hold them,
  // so a corrupt count never makes a huge allocation.
  std::size_t count(std::size_t min_item_bytes) {
    const std::uint32_t n = u32();
    if (min_item_bytes > 0 && n > (b_.size() - at_) / min_item_bytes) {
      fail("a count of " + std::to_string(n) + " with " + std::to_string(b_.size() - at_) +
           " bytes left");
    }
    return n;
  }
  std::string str() {
    const std::size_t n = count(1);
    std::string s(reinterpret_cast<const char*>(b_.data() + at_), n);
    at_ += n;
    return s;
  }
  void finish() const {
    if (at_ != b_.size()) fail(std::to_string(b_.size() - at_) + " bytes too many");
  }

 private:
  void need(std::size_t n) const {
    if (b_.size() - at_ < n) fail("cut short");
  }
  [[noreturn]] void fail(const std::string& why) const {
    throw WireError(std::string("malformed ") + what_ + " message: " + why);
  }
  std::span<const std::uint8_t> b_;
  std::size_t at_ = 0;
  const char* what_;
};

void put_result(Writer& w, const evolve::Result& r) {
  w.f64(r.fitness);
  w.u8(r.ok ? 1 : 0);
  w.str(r.outcome);
  w.str(r.reason);
  w.count(r.metrics.size());
  for (const auto& [name, value] : r.metrics) {
    w.str(name);
    w.f64(value);
  }
}

evolve::Result get_result(Reader& r) {
  evolve::Result out;
  out.fitness = r.f64();
  out.ok = r.flag();
  out.outcome = r.str();
  out.reason = r.str();
  const std::size_t n = r.count(12);  // a metric: a length and 8 bytes at least
  out.metrics.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::string name = r.str();
    const double v = r.f64();
    out.metrics.emplace_back(std::move(name), v);
  }
  return out;
}

}  // namespace

const char* tag_name(int tag) {
  switch (tag) {
    case kTagConfig:
      return "config";
    case kTagStop:
      return "stop";
    case kTagBatch:
      return "batch";
    case kTagPing:
      return "ping";
    case kTagHello:
      return "hello";
    case kTagResults:
      return "results";
    case kTagHeartbeat:
      return "heartbeat";
    case kTagFailed:
      return "failed";
    default:
      return "unknown";
  }
}

Bytes encode(const ConfigMsg& m) {
  Writer w;
  w.f64(m.timeout_s);
  w.count(m.config.size());
  for (const auto& [k, v] : m.config) {
    w.str(k);
    w.str(v);
  }
  return w.take();
}

ConfigMsg decode_config(std::span<const std::uint8_t> b) {
  Reader r(b, "config");
  ConfigMsg m;
  m.timeout_s = r.f64();
  const std::size_t n = r.count(8);
  for (std::size_t i = 0; i < n; ++i) {
    std::string k = r.str();
    std::string v = r.str();
    m.config.emplace_back(std::move(k), std::move(v));
  }
  r.finish();
  return m;
}

Bytes encode(const HelloMsg& m) {
  Writer w;
  w.u32(static_cast<std::uint32_t>(m.threads));
  w.u64(m.gene_count);
  w.u8(m.deterministic ? 1 : 0);
  w.str(m.describe);
  w.str(m.host);
  return w.take();
}

HelloMsg decode_hello(std::span<const std::uint8_t> b) {
  Reader r(b, "hello");
  HelloMsg m;
  m.threads = static_cast<std::int32_t>(r.u32());
  m.gene_count = r.u64();
  m.deterministic = r.flag();
  m.describe = r.str();
  m.host = r.str();
  r.finish();
  return m;
}

Bytes encode(const BatchMsg& m) {
  Writer w;
  w.u64(m.seq);
  w.count(m.genomes.size());
  for (const auto& g : m.genomes) {
    w.count(g.genes.size());
    for (double x : g.genes) w.f64(x);
  }
  return w.take();
}

BatchMsg decode_batch(std::span<const std::uint8_t> b) {
  Reader r(b, "batch");
  BatchMsg m;
  m.seq = r.u64();
  const std::size_t n = r.count(4);
  m.genomes.resize(n);
  for (auto& g : m.genomes) {
    const std::size_t genes = r.count(8);
    g.genes.resize(genes);
    for (double& x : g.genes) x = r.f64();
  }
  r.finish();
  return m;
}

Bytes encode(const ResultsMsg& m) {
  Writer w;
  w.u64(m.seq);
  w.count(m.results.size());
  for (const auto& res : m.results) put_result(w, res);
  return w.take();
}

ResultsMsg decode_results(std::span<const std::uint8_t> b) {
  Reader r(b, "results");
  ResultsMsg m;
  m.seq = r.u64();
  const std::size_t n = r.count(21);  // fitness, ok, three counts
  m.results.reserve(n);
  for (std::size_t i = 0; i < n; ++i) m.results.push_back(get_result(r));
  r.finish();
  return m;
}

Bytes encode(const HeartbeatMsg& m) {
  Writer w;
  w.u64(m.seq);
  return w.take();
}

HeartbeatMsg decode_heartbeat(std::span<const std::uint8_t> b) {
  Reader r(b, "heartbeat");
  HeartbeatMsg m;
  m.seq = r.u64();
  r.finish();
  return m;
}

Bytes encode(const FailedMsg& m) {
  Writer w;
  w.str(m.what);
  return w.take();
}

FailedMsg decode_failed(std::span<const std::uint8_t> b) {
  Reader r(b, "failed");
  FailedMsg m;
  m.what = r.str();
  r.finish();
  return m;
}

}  // namespace orni::cluster
