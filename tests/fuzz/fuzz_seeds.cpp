// Writes the seed corpora of the fuzz targets, generated from the code so they follow it:
//   fuzz_seeds <packet_corpus_dir> [<codec_corpus_dir>]
// Packet seeds: single packets (dlc 0..8, zeros in the data, id 0 and 0x7FF) and a stream of
// several with garbage between them. Codec seeds: every catalogue message at its minimum,
// maximum and middle values, 11 bytes per frame (id LE, dlc, data[8]).
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "protocols/framing.hpp"
#if defined(ORNI_FUZZ_HAVE_CODEC)
#include "protocols/codec.hpp"
#endif

using namespace orni::proto;
using Bytes = std::vector<std::uint8_t>;

namespace {

bool write(const std::string& dir, const std::string& name, const Bytes& b) {
  const std::string path = dir + "/" + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    std::fprintf(stderr, "fuzz_seeds: cannot write %s\n", path.c_str());
    return false;
  }
  const bool ok = std::fwrite(b.data(), 1, b.size(), f) == b.size();
  return std::fclose(f) == 0 && ok;
}

Bytes packet(std::uint16_t id, const Bytes& data) {
  Frame f;
  f.id = id;
  f.dlc = static_cast<std::uint8_t>(data.size());
  for (std::size_t i = 0; i < data.size(); ++i) f.data[i] = data[i];
  std::uint8_t buf[kMaxPacket];
  const std::size_t n = encode_packet(f, buf, sizeof buf);
  return Bytes(buf, buf + n);
}

Bytes frame_bytes(const Frame& f) {
  Bytes b{static_cast<std::uint8_t>(f.id & 0xFF), static_cast<std::uint8_t>(f.id >> 8), f.dlc};
  b.insert(b.end(), f.data, f.data + 8);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: fuzz_seeds <packet_corpus_dir> [<codec_corpus_dir>]\n");
    return 2;
  }
  bool ok = true;
  const std::string pdir = argv[1];
  const std::vector<Bytes> packets = {
      packet(0x100, {0x01, 0x00}),
      packet(0x010, {}),
      packet(0x000, {0, 0, 0, 0, 0, 0, 0, 0}),
      packet(0x7FF, {0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}),
      packet(0x400, {0x2A, 0x00, 0x00, 0x01, 0xFF, 0xFF, 0x00, 0x80}),
      packet(0x080, {0x53}),
  };
  Bytes stream{0x00};
  for (std::size_t i = 0; i < packets.size(); ++i) {
    ok &= write(pdir, "packet" + std::to_string(i), packets[i]);
    stream.insert(stream.end(), packets[i].begin(), packets[i].end());
    stream.insert(stream.end(), {0x05, 0x01, 0x00, 0x00});  // garbage, then a resync
  }
  stream.insert(stream.end(), 20, 0x33);  // an over-long run
  stream.push_back(0x00);
  ok &= write(pdir, "stream", stream);

#if defined(ORNI_FUZZ_HAVE_CODEC)
  if (argc >= 3) {
    const std::string cdir = argv[2];
    std::size_t count = 0;
    const MessageInfo* all = all_messages(count);
    Bytes every;
    for (std::size_t i = 0; i < count; ++i) {
      const MessageInfo& m = all[i];
      for (int which = 0; which < 3; ++which) {
        std::int64_t values[kMaxFields];
        for (std::size_t k = 0; k < m.field_count; ++k) {
          const FieldInfo& fi = m.fields[k];
          values[k] = which == 0 ? fi.min : which == 1 ? fi.max : fi.min + (fi.max - fi.min) / 2;
        }
        Frame f;
        if (!encode_raw(m.id, values, m.field_count, f)) {
          std::fprintf(stderr, "fuzz_seeds: encode_raw refused %s\n", m.name);
          ok = false;
          continue;
        }
        const Bytes b = frame_bytes(f);
        ok &= write(cdir, std::string(m.name) + "_" + std::to_string(which), b);
        every.insert(every.end(), b.begin(), b.end());
      }
    }
    ok &= write(cdir, "every_message", every);
  }
#endif
  return ok ? 0 : 1;
}
