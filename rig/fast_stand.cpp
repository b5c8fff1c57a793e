#include "rig/fast_stand.hpp"

#include <stdexcept>
#include <string_view>

namespace orni::rig {

void SimRigClock::sleep_until(time_point t) {
  const std::int64_t want =
      std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
  if (want > t_ns_) t_ns_ = want;
  while (rig_ != nullptr && offset_ns_ + rig_ns() < t_ns_) {
    rig_->pump();
    rig_->tick();
    if (on_tick_) on_tick_(*rig_);
  }
}

bool is_fast_stand_spec(const std::string& spec) { return spec.rfind("sim:", 0) == 0; }

SimRigConfig parse_fast_stand_spec(const std::string& spec) {
  if (!is_fast_stand_spec(spec)) {
    throw std::invalid_argument("'" + spec + "' is not a sim: link");
  }
  std::vector<std::string> items;
  const std::string body = spec.substr(4);
  for (std::size_t at = 0; at <= body.size();) {
    const std::size_t comma = std::min(body.find(',', at), body.size());
    if (comma > at) items.push_back(body.substr(at, comma - at));
    at = comma + 1;
  }
  std::string preset = "direct-sine", gap = "none";
  std::vector<std::string> rest;
  for (const std::string& it : items) {
    const auto eq = it.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw std::invalid_argument("sim: link: '" + it + "' is not key=value");
    }
    const std::string key = it.substr(0, eq), value = it.substr(eq + 1);
    if (key == "preset") {
      preset = value;
    } else if (key == "gap") {
      gap = value;
    } else if (key == "seed") {
      rest.push_back("rig.seed=" + value);
    } else {
      rest.push_back(it);
    }
  }
  SimRigConfig c;
  try {
    c = default_sim_rig(preset);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("sim: link: preset: ") + e.what());
  }
  try {
    apply_gap(c, gap);
    for (const std::string& s : rest) set_sim_rig(c, s);
    check_sim_rig(c);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("sim: link: ") + e.what());
  }
  return c;
}

FastStand::FastStand(const std::string& spec) : config_(parse_fast_stand_spec(spec)) {}

FastStand::~FastStand() { clock_.attach(nullptr); }

namespace {
// splitmix64 of the seed and the key: a rig's seed, so that nearby keys give unrelated noise.
std::uint64_t rig_seed(std::uint64_t seed, std::uint64_t key) {
  if (key == 0) return seed;
  std::uint64_t x = seed ^ (key * 0x9E3779B97F4A7C15ull);
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
}  // namespace

std::unique_ptr<drivers::Link> FastStand::open(std::uint64_t key) {
  clock_.attach(nullptr);
  if (sim_) closed_rigs_s_ += sim_->time_s();
  sim_.reset();
  auto [host, rig] = drivers::make_loopback_pair();
  rig_end_ = std::move(rig);
  SimRigConfig c = config_;
  c.seed = rig_seed(config_.seed, key);
  sim_ = std::make_unique<SimRig>(std::move(c), *rig_end_);
  sim_->set_link_cutter([this] { rig_end_->cut(); });
  clock_.attach(sim_.get());
  return std::move(host);
}

double FastStand::stand_time_s() const {
  return closed_rigs_s_ + (sim_ ? sim_->time_s() : 0.0);
}

}  // namespace orni::rig
