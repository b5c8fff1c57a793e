// The simulated rig's end of a pty link: the device side of what a host opens with
// open_link("serial:/dev/pts/N@1000000") (COBS packets) or open_link("slcan:/dev/pts/N") (a
// Lawicel USB-CAN adapter, which this endpoint emulates), or with python-can's slcan client.
// It is a drivers::Link, so the simulated rig serves a pty exactly as it serves any other link.
//
// What a host sees
// - The slave is raw (no echo, no CR/LF translation, no XON/XOFF; termios belong to the tty,
//   so a host that changes them changes them for the next host too) and stays open inside the
//   endpoint for its whole life, so hosts may come and go: a host closing the slave does not
//   hang up the master (without that descriptor the master would read EIO / POLLHUP once the
//   last host closed, and, cooked, echo what the rig wrote before a host set raw mode), and the
//   next host to open the path is served at once.
// - The pty buffers what the rig sends while nobody reads: about 20 KB (measured on Linux 6.18:
//   20.9 KB of 15-byte packets, ~1400 packets, ~0.45 s of a 3 kHz stream). A new host reads
//   that backlog first, however old it is: well-formed frames, in order, possibly starting with
//   the tail of a packet an earlier host left half-read (one decode error on the host: COBS
//   resynchronises at the next 0x00, SLCAN at the next '\r'; orni's slcan link may instead take
//   such a fragment, or a stale "z\r", for the reply to its first C, which is harmless).
//   Beyond the backlog, frames are dropped (LinkStats::tx_dropped), never half-written: a
//   packet the pty took only in part is completed as soon as there is room, before anything
//   else is written. SLCAN replies are not dropped for a full pty: they wait (up to 64 bytes of
//   them) and a host that reads gets them, after the backlog.
// - cobs: one packet (protocols/framing.hpp) per send(); no leading delimiter. The host link's
//   own leading 0x00 is an empty packet here (ignored).
// - slcan: replies as a Lawicel CANUSB adapter, lines ending in '\r' ('\n' also ends a line;
//   empty lines are ignored without a reply):
//     C          close the channel                       "\r" (also when already closed)
//     S0..S8     bitrate (accepted, not enforced)        "\r" when closed, BEL when open
//     O          open                                    "\r" when closed, BEL when open
//     L          open listen-only                        "\r" when closed, BEL when open
//     V v N F    versions, serial number, status         "V1013\r" "vSTM32\r" "NORNI\r" "F00\r"
//     Z0 / Z1    timestamps off / on                     "\r" / BEL (not supported)
//     tIIIL..    a frame onto the bus (to receive())     "z\r" when open; BEL when closed or
//                                                        listen-only, or when malformed
//     T r R s    extended / remote frames, BTR           BEL (not part of the rig protocol)
//     a known command with wrong arguments (S9, Cx)      BEL
//     an unknown command, or a line over                 BEL, and a decode error
//       kSlcanMaxLine + 8 characters (discarded up to its end)
//   So python-can's open (C, S6, O, O: the second O is refused, as by a real adapter) leaves the
//   channel open, and so does orni's (C, S8, O). The channel state belongs to the adapter, not
//   to a host: it stays open when a host goes away, as a real adapter's does. The rig's frames
//   travel as "tIIIL..\r" lines only while the channel is open (normal or listen-only); a
//   closed adapter forwards nothing (tx_dropped).
// - cut(): the master is closed; a connected host reads EOF (POLLHUP), its link goes down, and
//   /dev/pts/N disappears at once (the number may be reused by another pty, so the symlink is
//   removed too). Nothing reopens: open a new endpoint.
//
// Stats (drivers::LinkStats), as seen from the rig side:
//   frames_sent / bytes_sent       frames (and bytes, replies included) written to the master
//   frames_received                frames decoded from the host and queued for receive()
//   decode_errors                  cobs: refused packets; slcan: malformed 't' lines, over-long
//                                  lines, unknown commands
//   tx_dropped                     frames not written: nobody reading and the pty full, or
//                                  (slcan) the channel closed; also slcan replies beyond the
//                                  64 bytes that may wait for room
//   adapter_acks / adapter_errors  slcan: replies this endpoint SENT (every non-BEL reply,
//                                  "z\r" and the V/v/N/F lines included / BEL replies); on the
//                                  host side the same fields count replies received
//   send_failures                  send() returned false (cut, or an invalid frame)
//
// Threading: as drivers::Link (one sender thread, one receiver thread); cut(), stats(),
// describe(), up() from any thread. A reader thread inside decodes the master's input and
// writes the SLCAN replies. send() allocates nothing and never blocks beyond a short mutex.
// Errors: open() throws std::runtime_error (OS errors, anything already at link_path);
// afterwards nothing throws.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "drivers/link.hpp"
#include "drivers/rx_queue.hpp"
#include "drivers/slcan_codec.hpp"
#include "protocols/framing.hpp"

namespace orni::rig {

enum class PtyFraming { cobs, slcan };

class PtyEndpoint : public drivers::Link {
 public:
  // The serial rate named in a cobs host_spec() (a pty ignores it; the spec needs one).
  static constexpr std::uint32_t kHostBaud = 1000000;

  // Opens a pty master and its slave. link_path non-empty: also a symlink there to the slave,
  // so a restarted rig can be found at a path the operator chose. It is created only where
  // nothing is (symlink(2), atomic): anything at the path, a stale symlink of a killed rig
  // included, makes open() throw, since it may name a pty now given to another rig or program.
  // The symlink is removed by cut() and the destructor if it still points to this slave.
  static std::unique_ptr<PtyEndpoint> open(PtyFraming framing, const std::string& link_path = "");
  ~PtyEndpoint() override;  // cut()
  PtyEndpoint(const PtyEndpoint&) = delete;
  PtyEndpoint& operator=(const PtyEndpoint&) = delete;

  PtyFraming framing() const { return framing_; }
  const std::string& slave_path() const { return slave_path_; }
  const std::string& link_path() const { return link_path_; }
  // What a host passes to drivers::open_link: "serial:P@1000000" or "slcan:P", where P is the
  // symlink path when there is one, else the slave path.
  std::string host_spec() const;

  // Closes the master for good: a connected host sees EOF and its link goes down; up() is false
  // afterwards, send() returns false, receive() returns what was already queued. Idempotent.
  void cut();

  // false: the endpoint is cut (or the frame is invalid). true: the frame was written, or
  // dropped and counted in tx_dropped (nobody reading, or the slcan channel closed).
  bool send(const proto::Frame& f) override;
  std::optional<proto::Frame> receive(std::chrono::microseconds timeout) override;
  drivers::LinkStats stats() const override;
  // "pty-cobs:/dev/pts/N" or "pty-slcan:/dev/pts/N", plus " as LINK_PATH" with a symlink.
  std::string describe() const override;
  bool up() const override { return up_.load(); }

 private:
  enum class Channel : std::uint8_t { closed, open, listen_only };
  // Bytes that may wait for room in the pty: the rest of one packet or line (at most
  // kSlcanMaxLine) and the SLCAN replies queued behind it.
  static constexpr std::size_t kPendingCapacity = 64;

  explicit PtyEndpoint(PtyFraming framing);

  // Writes one packet, line or reply, whole or (a frame the pty has no room for) not at all;
  // false only when the endpoint is cut (or n == 0). Takes tx_mu_, then mu_.
  bool write_unit(const std::uint8_t* bytes, std::size_t n, bool is_frame);
  // Writes what waits in pending_, as far as the pty takes it. Call with tx_mu_ and mu_ held.
  void flush_pending_locked();

  // Reader thread.
  void reader_loop();
  void on_bytes(const std::uint8_t* p, std::size_t n);
  void on_slcan_line();
  void reply(const char* text, bool ok);
  void wake();
  void remove_symlink();  // once, and only if the symlink still points to our slave

  const PtyFraming framing_;
  std::string slave_path_;
  std::string link_path_;
  int master_ = -1;  // closed by cut() under tx_mu_, after the reader has stopped
  int slave_ = -1;   // held open: no hang-up when a host closes; raw termios
  int wake_ = -1;    // eventfd: wakes the reader (stop, or a pending remainder to write)
  std::atomic<bool> up_{true};
  std::atomic<bool> stop_{false};
  std::atomic<Channel> channel_{Channel::closed};
  std::thread reader_;
  std::mutex cut_mu_;
  bool cut_done_ = false;      // under cut_mu_
  bool owns_symlink_ = false;  // under cut_mu_ (after open)

  // The rest of a packet the pty took only in part, and replies waiting for room: written
  // before anything else.
  std::mutex tx_mu_;
  std::uint8_t pending_[kPendingCapacity] = {};
  std::size_t pending_len_ = 0;  // under tx_mu_
  std::atomic<bool> has_pending_{false};

  mutable std::mutex mu_;  // stats_
  drivers::LinkStats stats_{};
  drivers::detail::RxQueue rx_;

  // Reader-thread state.
  proto::PacketDecoder decoder_{};
  char line_[drivers::kSlcanMaxLine + 8] = {};
  std::size_t line_len_ = 0;
  bool overlong_ = false;
};

}  // namespace orni::rig
