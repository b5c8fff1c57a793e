// Host links to the rig: one Link interface over serial (COBS framing), a TCP or Unix-domain
// stream socket (the same COBS framing: e.g. the emulated board's USART, which QEMU binds to a
// socket), SLCAN (Lawicel ASCII over a serial port), SocketCAN (raw CAN socket) and an
// in-process loopback.
//
// Threading: every Link is safe for one sender thread (send) and one receiver thread (receive)
// at a time, concurrently; stats(), describe() and up() may be called from any thread.
// Two threads calling send() at once, or two calling receive() at once, is not supported.
//
// Errors: opening a link (open_link, the constructors) throws on failure — std::invalid_argument
// for a malformed spec, std::runtime_error for an OS error — with a one-line message. Once open,
// the I/O path never throws: send() returns false when the link is down, receive() returns
// nullopt on timeout or when the link is down and nothing is queued; decode errors on the wire
// are counted in stats() and never take the link down. Write errors and EOF do.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "protocols/rig.hpp"

namespace orni::drivers {

// Counts since the link was opened.
struct LinkStats {
  std::uint64_t frames_sent = 0;      // frames handed to the wire (or the peer)
  std::uint64_t frames_received = 0;  // frames decoded and queued for receive()
  std::uint64_t send_failures = 0;    // send() calls that returned false
  std::uint64_t decode_errors = 0;    // malformed packets / lines from the wire (not fatal)
  std::uint64_t rx_overflows = 0;     // frames dropped because the receive queue was full
  std::uint64_t bytes_sent = 0;       // bytes written to the wire (serial, slcan)
  std::uint64_t bytes_received = 0;   // bytes read from the wire (serial, slcan)
  std::uint64_t adapter_acks = 0;     // slcan: "\r" / "z\r" / "Z\r" command replies
  std::uint64_t adapter_errors = 0;   // slcan: "\a" (BEL) error replies
                                      // (rig::PtyEndpoint, the adapter side: replies sent)
  std::uint64_t injected_drops = 0;   // loopback: frames dropped by fault injection
  // Frames send() accepted (returned true) but could not put on the wire: nobody is reading
  // and the OS buffer is full, or the channel is closed (rig::PtyEndpoint's SLCAN adapter).
  std::uint64_t tx_dropped = 0;
};

class Link {
 public:
  virtual ~Link();
  // Queues or writes one frame. false: the link is down (or the frame is not a valid 11-bit /
  // 0..8-byte frame); nothing was sent.
  virtual bool send(const proto::Frame& f) = 0;
  // The next received frame, waiting at most timeout (0: poll). nullopt on timeout, or at once
  // when the link is down and nothing is queued.
  virtual std::optional<proto::Frame> receive(std::chrono::microseconds timeout) = 0;
  virtual LinkStats stats() const = 0;
  // One line naming the link, e.g. "serial:/dev/ttyACM0@1000000".
  virtual std::string describe() const = 0;
  // false once the link has failed (write error, EOF, cut); it does not come back up.
  virtual bool up() const = 0;
  // Writes raw bytes to the wire as they are, bypassing the framing (counted in bytes_sent,
  // not frames_sent): for tests and tools that must put malformed input on the wire (e.g.
  // garbage COBS packets). Same thread rule as send(). Links over a byte stream (serial, tcp,
  // unix, slcan) implement it; the others (loopback, socketcan) have no bytes and return false,
  // as does a link that is down.
  virtual bool send_bytes(const std::uint8_t* bytes, std::size_t n);
};

// Opens a link from a spec:
//   loopback                 in-process; what is sent comes back to receive()
//   serial:PATH@BAUD         COBS packets (protocols/framing.hpp), raw 8N1 at BAUD
//   tcp:HOST:PORT            COBS packets on a TCP connection (client; TCP_NODELAY); an IPv6
//                            HOST in brackets, tcp:[::1]:5555
//   unix:PATH                COBS packets on a Unix-domain stream socket (client)
//   slcan:PATH[@BAUD]        Lawicel SLCAN at 1 Mbit/s CAN; BAUD is the serial rate
//                            (default 115200; irrelevant for USB CDC adapters)
//   socketcan:IFNAME         raw CAN socket on IFNAME (e.g. can0, vcan0)
// Socket links connect once, at open (no retry: a server that is not listening yet is a
// runtime_error, e.g. "Connection refused"); the peer closing the connection takes the link
// down, like EOF on a serial port. Bytes the peer sent before the connection are the peer's
// business: QEMU's `-chardev socket,server=on,wait=on` holds the emulated board until a client
// connects, so nothing it sends is lost (see rig/qemu_board.hpp).
// Throws std::invalid_argument (malformed spec) or std::runtime_error (open failed).
std::unique_ptr<Link> open_link(const std::string& spec);

// The serial baud rates a spec may name (standard termios rates), ascending.
const std::uint32_t* accepted_baud_rates(std::size_t& count);
bool is_accepted_baud(std::uint32_t baud);

// A parsed link spec (exposed for tests and for --help texts).
struct LinkSpec {
  enum class Kind { loopback, serial, slcan, socketcan, tcp, unix_socket };
  Kind kind = Kind::loopback;
  std::string path;         // device path (serial, slcan), interface name (socketcan), host
                            // name or address (tcp; an IPv6 address without brackets), socket
                            // path (unix_socket)
  std::uint32_t baud = 0;   // serial, slcan
  std::uint16_t port = 0;   // tcp
};
// Throws std::invalid_argument with a one-line message naming what is wrong.
LinkSpec parse_link_spec(const std::string& spec);

// ---- loopback -------------------------------------------------------------------------------

// One end of an in-process link. Fault injection applies to frames this end sends.
class LoopbackLink : public Link {
 public:
  struct Shared;
  LoopbackLink(std::shared_ptr<Shared> shared, int side);
  ~LoopbackLink() override;  // the peer sees the link go down
  LoopbackLink(const LoopbackLink&) = delete;
  LoopbackLink& operator=(const LoopbackLink&) = delete;

  bool send(const proto::Frame& f) override;
  std::optional<proto::Frame> receive(std::chrono::microseconds timeout) override;
  LinkStats stats() const override;
  std::string describe() const override;
  bool up() const override;

  // Drop every nth frame this end sends (n = 0: drop none; n = 1: drop all). Counted in this
  // end's injected_drops; send() still returns true (a dropped frame is lost on the wire).
  void drop_every(std::uint32_t n);
  // Cuts the link, both directions, for good: both ends go down.
  void cut();

 private:
  std::shared_ptr<Shared> shared_;
  int side_;
};

// Two connected ends: what a sends arrives at b's receive, and the other way round.
std::pair<std::unique_ptr<LoopbackLink>, std::unique_ptr<LoopbackLink>> make_loopback_pair();
// One end whose sends come back to itself (open_link("loopback")).
std::unique_ptr<LoopbackLink> make_loopback_self();

// Receive queue depth of every link; beyond it the oldest frame is dropped (rx_overflows).
inline constexpr std::size_t kRxQueueCapacity = 4096;

}  // namespace orni::drivers
