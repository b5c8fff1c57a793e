// The live console: the hub (what a page is sent, bounded), the server against Beast clients
// (token, malformed and oversized requests and WebSocket frames, the client limit, Stop), and
// the operator's Stop through a real trial on the simulated rig in lockstep
// (tests/rig/lockstep_rig.hpp), whose outcome a flood of bad frames must not change.
#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <chrono>
#include <thread>

#include "console/hub.hpp"
#include "console/server.hpp"
#include "rig/live.hpp"
#include "rig/trial.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::console {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;

rig::RigSample sample_seq(std::uint16_t seq) {
  rig::RigSample s;
  s.seq = seq;
  s.force_mN = {static_cast<std::int16_t>(seq), -1, 2};
  s.commanded_us = {1500, 1501, 1502};
  return s;
}

TEST(Hub, SendsEveryFifthSampleBySeqOnceAndCountsWhatDoesNotFit) {
  Hub hub(HubOptions{.sample_capacity = 4, .decimate = 5, .history = 100});
  for (std::uint16_t q = 0; q < 30; ++q) hub.sample(sample_seq(q));  // seq 0, 5, .. 25: six kept
  const json f = json::parse(hub.frame());
  ASSERT_EQ(f["samples"].size(), 4u);  // the ring holds four; two dropped
  EXPECT_EQ(f["samples"][0], json({0, 0, -1, 2, 1500, 1501, 1502, 0, 0, 0}));
  EXPECT_EQ(f["samples"][3][0], 15);
  EXPECT_EQ(f["dropped"], 2);
  EXPECT_EQ(hub.stats().samples_published, 30u);
  EXPECT_EQ(json::parse(hub.frame())["samples"].size(), 0u);  // each sample sent once
}

TEST(Hub, AStopRequestIsTakenOnce) {
  Hub hub;
  EXPECT_FALSE(hub.take_stop_request());
  hub.request_stop();
  EXPECT_TRUE(hub.take_stop_request());
  EXPECT_FALSE(hub.take_stop_request());
  EXPECT_EQ(hub.stats().stop_requests, 1u);
}

TEST(Hub, TrialsGenerationsAndPhasesReachTheFrameAndTheSnapshot) {
  Hub hub;
  hub.trial_started(7);
  hub.trial_phase(rig::TrialPhase::upload);
  hub.event({proto::EventCode::phase, 1, 0, 0, -1});  // the firmware's steady phase
  json f = json::parse(hub.frame());
  EXPECT_EQ(f["phase"], "steady");
  EXPECT_EQ(f["individual"], 7);
  hub.trial_ended({7, rig::TrialOutcome::scored, "", 0.25, 0.01, {0.1}, 1.0});
  hub.trial_ended({8, rig::TrialOutcome::aborted, "x", 0, 0, {0.1}, 1.0});
  evolve::GenerationSummary g;
  g.generation = 3;
  g.best = 0.5;
  g.mean = NAN;  // not JSON: sent as null
  hub.generation(g);
  f = json::parse(hub.frame());
  ASSERT_EQ(f["trials"].size(), 2u);
  EXPECT_EQ(f["trials"][0]["n"], 1);
  EXPECT_EQ(f["trials"][1]["n"], 2);
  EXPECT_EQ(f["trials"][1]["outcome"], "aborted");
  EXPECT_EQ(f["generations"][0]["generation"], 3);
  EXPECT_TRUE(f["generations"][0]["mean"].is_null());
  EXPECT_EQ(json::parse(hub.frame())["trials"].size(), 0u);
  const json s = json::parse(hub.snapshot());  // a page arriving now sees the history
  EXPECT_EQ(s["trials"].size(), 2u);
  EXPECT_EQ(s["generations"].size(), 1u);
}

TEST(Hub, TheRealityGapIsPredictedOffTheTrialsThread) {
  Hub hub;
  std::mutex mu;
  std::condition_variable cv;
  std::thread::id predicted_on;
  hub.set_predictor([&](const rig::TrialReport& r) {
    std::lock_guard lock(mu);
    predicted_on = std::this_thread::get_id();
    cv.notify_all();
    return r.genes.at(0) * 2;
  });
  hub.trial_ended({4, rig::TrialOutcome::aborted, "", 0, 0, {9.0}, 1.0});  // not scored: no point
  hub.trial_ended({5, rig::TrialOutcome::scored, "", 0.3, 0.02, {0.2}, 1.0});
  {
    std::unique_lock lock(mu);
    cv.wait(lock, [&] { return predicted_on != std::thread::id(); });
  }
  json gap;
  while ((gap = json::parse(hub.snapshot())["gap"]).empty()) std::this_thread::yield();
  ASSERT_EQ(gap.size(), 1u);
  EXPECT_EQ(gap[0]["individual"], 5);
  EXPECT_DOUBLE_EQ(gap[0]["predicted_N"].get<double>(), 0.4);
  EXPECT_DOUBLE_EQ(gap[0]["measured_N"].get<double>(), 0.3);
  EXPECT_NE(predicted_on, std::this_thread::get_id());
}

TEST(Endpoint, ParsesHostAndPortAndRefusesTheRest) {
  EXPECT_EQ(parse_endpoint("0").port, 0);
  EXPECT_EQ(parse_endpoint("0").host, "127.0.0.1");
  EXPECT_EQ(parse_endpoint("0.0.0.0:8080").host, "0.0.0.0");
  EXPECT_EQ(parse_endpoint("0.0.0.0:8080").port, 8080);
  EXPECT_THROW(parse_endpoint("65536"), std::invalid_argument);
  EXPECT_THROW(parse_endpoint("localhost:80"), std::invalid_argument);  // an address, not a name
  EXPECT_THROW(parse_endpoint(":80"), std::invalid_argument);
  EXPECT_THROW(parse_endpoint("80x"), std::invalid_argument);
}

TEST(Token, Is128RandomBitsInHex) {
  const std::string a = random_token(), b = random_token();
  EXPECT_EQ(a.size(), 32u);
  EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos);
  EXPECT_NE(a, b);
}

// A server on a free port with a known token, its log lines kept.
struct Served {
  explicit Served(ServerOptions o = {}) {
    o.token = "0123456789abcdef0123456789abcdef";
    o.log = [this](const std::string& l) {
      std::lock_guard lock(mu);
      lines.push_back(l);
    };
    server = std::make_unique<Server>(hub, o);
  }
  std::vector<std::string> log() {
    std::lock_guard lock(mu);
    return lines;
  }
  Hub hub;
  std::mutex mu;
  std::vector<std::string> lines;
  std::unique_ptr<Server> server;
};

tcp::socket connect_to(asio::io_context& io, std::uint16_t port) {
  tcp::socket s(io);
  s.connect({asio::ip::make_address("127.0.0.1"), port});
  return s;
}

http::response<http::string_body> request(std::uint16_t port, http::verb verb,
                                          const std::string& target,
                                          const std::string& token_header = "",
                                          const std::string& body = "") {
  asio::io_context io;
  beast::tcp_stream stream(connect_to(io, port));
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!token_header.empty()) req.set("X-Orni-Token", token_header);
  req.body() = body;
  req.prepare_payload();
  http::write(stream, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(stream, buf, res);
  return res;
}

// Raw bytes in, the status line out (what the server answers a request Beast would not write).
std::string raw_exchange(std::uint16_t port, const std::string& bytes) {
  asio::io_context io;
  tcp::socket s = connect_to(io, port);
  asio::write(s, asio::buffer(bytes));
  std::string got;
  beast::error_code ec;
  char buf[512];
  for (;;) {
    const std::size_t n = s.read_some(asio::buffer(buf), ec);
    if (ec) break;
    got.append(buf, n);
  }
  return got.substr(0, got.find("\r\n"));
}

const std::string kToken = "0123456789abcdef0123456789abcdef";

// A WebSocket upgrade request as a browser sends it; the server's answer.
http::status upgrade_status(std::uint16_t port, const std::string& target) {
  asio::io_context io;
  beast::tcp_stream stream(connect_to(io, port));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::upgrade, "websocket");
  req.set(http::field::connection, "upgrade");
  req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
  req.set(http::field::sec_websocket_version, "13");
  http::write(stream, req);
  beast::flat_buffer buf;
  http::response<http::string_body> res;
  http::read(stream, buf, res);
  return res.result();
}

// A server destroyed while its io thread has work in hand stops: with a frame period of 0 a
// frame tick completes at every turn of the io loop, so the shutdown nearly always finds one
// completed but not yet run, which used to arm the next tick, so ~Server's join never returned;
// a page connecting at the same time leaves an accept completed likewise.
TEST(Server, StopsWithATickOrAnAcceptInHand) {
  for (int i = 0; i < 300; ++i) {
    ServerOptions o;
    o.frame_period = std::chrono::milliseconds(0);
    Served s(o);
    if (i % 3 == 0) {
      asio::io_context io;
      tcp::socket c(io);
      boost::system::error_code ec;
      c.connect({asio::ip::make_address("127.0.0.1"), s.server->port()}, ec);
      EXPECT_FALSE(ec) << ec.message();
    }
  }
}

TEST(Server, ThePageNeedsTheToken) {
  Served s;
  const auto port = s.server->port();
  EXPECT_EQ(s.server->url(), "http://127.0.0.1:" + std::to_string(port) + "/?token=" + kToken);
  EXPECT_EQ(request(port, http::verb::get, "/").result(), http::status::unauthorized);
  EXPECT_EQ(request(port, http::verb::get, "/?token=" + std::string(32, 'f')).result(),
            http::status::forbidden);
  EXPECT_EQ(request(port, http::verb::get, "/?token=" + kToken.substr(0, 31)).result(),
            http::status::forbidden);
  const auto ok = request(port, http::verb::get, "/?token=" + kToken);
  EXPECT_EQ(ok.result(), http::status::ok);
  EXPECT_NE(ok.body().find("<title>Orni live console</title>"), std::string::npos);
  // Nothing the page uses comes from elsewhere.
  EXPECT_EQ(ok.body().find("http://"), std::string::npos);
  EXPECT_EQ(ok.body().find("https://"), std::string::npos);
  EXPECT_EQ(s.server->stats().refused_token, 3u);
  EXPECT_EQ(s.server->stats().pages_served, 1u);
  const auto log = s.log();
  ASSERT_EQ(log.size(), 3u);
  EXPECT_NE(log[0].find("GET / from 127.0.0.1"), std::string::npos) << log[0];
  EXPECT_NE(log[0].find("without the token: 401"), std::string::npos) << log[0];
  EXPECT_NE(log[1].find("wrong token: 403"), std::string::npos) << log[1];
}

TEST(Server, StopNeedsTheTokenAndPostAndOnlyThenReachesTheHub) {
  Served s;
  const auto port = s.server->port();
  EXPECT_EQ(request(port, http::verb::post, "/stop").result(), http::status::unauthorized);
  EXPECT_EQ(request(port, http::verb::post, "/stop", "nope").result(), http::status::forbidden);
  EXPECT_EQ(request(port, http::verb::get, "/stop?token=" + kToken).result(),
            http::status::method_not_allowed);
  EXPECT_FALSE(s.hub.take_stop_request());
  EXPECT_EQ(request(port, http::verb::post, "/stop", kToken).result(), http::status::accepted);
  EXPECT_TRUE(s.hub.take_stop_request());
  EXPECT_EQ(s.server->stats().stops, 1u);
}

TEST(Server, MalformedAndOversizedRequestsGetAnErrorAndChangeNothing) {
  Served s;
  const auto port = s.server->port();
  EXPECT_EQ(raw_exchange(port, "GARBAGE\r\n\r\n"), "HTTP/1.1 400 Bad Request");
  EXPECT_EQ(raw_exchange(port, "GET / HTTP/9\r\n\r\n"), "HTTP/1.1 400 Bad Request");
  EXPECT_EQ(raw_exchange(port, "POST /stop HTTP/1.1\r\nX-Orni-Token: " + kToken +
                                   "\r\nContent-Length: 5000\r\n\r\n" + std::string(5000, 'x')),
            "HTTP/1.1 413 Payload Too Large");
  EXPECT_EQ(raw_exchange(port, "GET /?token=" + kToken + " HTTP/1.1\r\nX-Pad: " +
                                   std::string(5000, 'p') + "\r\n\r\n"),
            "HTTP/1.1 413 Payload Too Large");
  EXPECT_EQ(request(port, http::verb::get, "/etc/passwd?token=" + kToken).result(),
            http::status::not_found);
  EXPECT_FALSE(s.hub.take_stop_request());  // the oversized POST /stop did not stop anything
  const ServerStats st = s.server->stats();
  EXPECT_EQ(st.refused_malformed, 3u);
  EXPECT_EQ(st.refused_oversized, 2u);
  EXPECT_EQ(s.log().size(), 5u);
}

// A WebSocket client; `token` empty: none in the target.
struct Page {
  Page(std::uint16_t port, const std::string& token) : ws(connect_to(io, port)) {
    ws.handshake(res, "127.0.0.1", token.empty() ? "/ws" : "/ws?token=" + token);
  }
  json next() {
    beast::flat_buffer b;
    ws.read(b);
    return json::parse(beast::buffers_to_string(b.data()));
  }
  asio::io_context io;
  websocket::stream<tcp::socket> ws;
  websocket::response_type res;
};

TEST(Server, AWebSocketUpgradeNeedsTheToken) {
  Served s;
  const auto port = s.server->port();
  try {
    Page p(port, "");
    FAIL() << "upgraded without the token";
  } catch (const beast::system_error& e) {
    EXPECT_EQ(e.code(), websocket::error::upgrade_declined);
  }
  EXPECT_EQ(upgrade_status(port, "/ws"), http::status::unauthorized);
  EXPECT_EQ(upgrade_status(port, "/ws?token=bad"), http::status::forbidden);
  EXPECT_EQ(s.server->stats().clients_total, 0u);
  Page ok(port, kToken);
  EXPECT_EQ(ok.next()["type"], "snapshot");
  s.hub.sample(sample_seq(0));
  json f;
  do f = ok.next(); while (f["samples"].empty());
  EXPECT_EQ(f["type"], "frame");
  EXPECT_EQ(f["samples"][0][0], 0);
}

// Reads until the server closes; the close code it sent.
websocket::close_code closed_with(Page& p) {
  beast::flat_buffer b;
  beast::error_code ec;
  while (!ec) {
    p.ws.read(b, ec);
    b.consume(b.size());
  }
  EXPECT_EQ(ec, websocket::error::closed);
  return static_cast<websocket::close_code>(p.ws.reason().code);
}

TEST(Server, AnOversizedOrUnexpectedWebSocketMessageClosesThePage) {
  Served s;
  const auto port = s.server->port();
  {
    Page p(port, kToken);
    p.ws.write(asio::buffer(std::string(5000, 'x')));
    EXPECT_EQ(closed_with(p), websocket::close_code::too_big);
  }
  {
    Page p(port, kToken);
    p.ws.write(asio::buffer(std::string("{\"stop\":true}")));
    EXPECT_EQ(closed_with(p), websocket::close_code::policy_error);
  }
  EXPECT_FALSE(s.hub.take_stop_request());  // only POST /stop stops
  EXPECT_EQ(s.server->stats().refused_oversized, 1u);
  EXPECT_EQ(s.server->stats().refused_malformed, 1u);
}

TEST(Server, PagesBeyondTheLimitAreRefused) {
  ServerOptions o;
  o.max_clients = 2;
  Served s(o);
  const auto port = s.server->port();
  Page a(port, kToken), b(port, kToken);
  EXPECT_EQ(upgrade_status(port, "/ws?token=" + kToken), http::status::service_unavailable);
  EXPECT_EQ(s.server->stats().refused_busy, 1u);
  EXPECT_EQ(s.server->stats().clients, 2u);
}

// Bytes that are no WebSocket frame a client may send: unmasked, a reserved opcode, a
// control frame over 125 bytes. Sent after a proper upgrade.
void flood_malformed(std::uint16_t port, int connections) {
  const std::string bad[] = {std::string("\x81\x05hello", 7),             // unmasked text
                             std::string("\x83\x80\x00\x00\x00\x00", 6),  // opcode 3
                             std::string("\x89\xfe\x01\x00\x00\x00\x00\x00", 8)};  // 256-byte ping
  for (int i = 0; i < connections; ++i) {
    asio::io_context io;
    websocket::stream<tcp::socket> ws(connect_to(io, port));
    ws.handshake("127.0.0.1", "/ws?token=" + kToken);
    beast::error_code ec;
    asio::write(ws.next_layer(), asio::buffer(bad[i % 3]), ec);
    char buf[4096];
    while (!ec) ws.next_layer().read_some(asio::buffer(buf), ec);  // until the server closes
  }
}

rig::TableBuild small_flap() {
  rig::TableBuild b;
  b.sample_tick_us = 1000;
  for (int k = 0; k < 200; ++k) {
    b.table.push_back({static_cast<std::uint16_t>(std::lround(1500 + 60 * std::sin(2 * M_PI * k / 200.0))),
                       1500, 1500});
  }
  b.period_s = 0.2;
  b.pattern_period_s = 0.2;
  return b;
}

// One lockstep trial of small_flap() on a fresh simulated rig, the session telling `live`.
rig::TrialResult lockstep_trial(rig::LiveSink* live,
                                std::function<void(rig::SimRig&)> on_tick = {}) {
  const rig::SimRigConfig c = rig::default_sim_rig("direct-sine");
  rig::SessionOptions opt;
  opt.live = live;
  rig::test::LockstepRig r(c, 1.0, opt);
  const proto::Config cfg = rig::test::LockstepHost::config_for(c);
  r.session().connect();
  r.session().configure(cfg);
  r.session().tare(100);
  if (on_tick) r.clock().on_tick(std::move(on_tick));
  const std::array<proto::ChannelLimits, 3> lim = {cfg.channel[0], cfg.channel[1], cfg.channel[2]};
  rig::TrialResult t = rig::run_trial(r.session(), small_flap(), {}, 1000, lim, false);
  EXPECT_EQ(r.session().status().state, proto::State::idle);  // disarmed whatever happened
  return t;
}

TEST(Console, AFloodOfMalformedFramesLeavesTheTrialAndThePublisherUnharmed) {
  const rig::TrialResult alone = lockstep_trial(nullptr);
  ASSERT_EQ(alone.outcome, rig::TrialOutcome::scored) << alone.reason;

  Served s;
  const auto port = s.server->port();
  Page watcher(port, kToken);
  std::thread flood([port] { flood_malformed(port, 150); });
  const rig::TrialResult watched = lockstep_trial(&s.hub);
  flood.join();
  // The same trial, tick for tick: the console changed nothing in it.
  ASSERT_EQ(watched.outcome, rig::TrialOutcome::scored) << watched.reason;
  EXPECT_EQ(watched.fitness_N, alone.fitness_N);
  EXPECT_EQ(watched.samples.size(), alone.samples.size());
  // The server counts a refusal on its own thread after the client has sent it: wait for the
  // count to settle (a condition, with a deadline), then hold it to exactly the flood.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (s.server->stats().refused_malformed < 150u && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::yield();
  }
  EXPECT_EQ(s.server->stats().refused_malformed, 150u);
  // The publisher went on: the page that stayed open got the trial's samples and its end.
  EXPECT_GE(s.hub.stats().samples_published, watched.samples.size());
  EXPECT_EQ(s.hub.stats().samples_dropped, 0u);
  std::size_t rows = 0;
  for (json f = watcher.next(); rows < watched.samples.size() / 5; f = watcher.next()) {
    rows += f.value("samples", json::array()).size();
  }
  EXPECT_GE(rows, watched.samples.size() / 5);
}

TEST(Console, StopEndsTheTrialThroughTheSessionUnscored) {
  Hub hub;
  int running_ticks = 0;
  double peak_after_stop_us = 0;
  bool stopped = false;
  const rig::TrialResult t = lockstep_trial(&hub, [&](rig::SimRig& rig) {
    if (rig.core().state() != proto::State::running) return;
    if (++running_ticks == 500) {  // mid-trial: ramp-in (200) done, steady
      hub.request_stop();
      stopped = true;
    }
    if (stopped) peak_after_stop_us = std::max(peak_after_stop_us, std::abs(rig.servo_position_us(0) - 1500));
  });
  EXPECT_EQ(t.outcome, rig::TrialOutcome::aborted);
  EXPECT_EQ(t.reason, rig::kOperatorStopReason);
  EXPECT_TRUE(t.pause_run);
  EXPECT_EQ(t.fitness_N, 0);
  // It ramped out: the firmware's ramp-out phase came after the stop, and the trial ended
  // long before its six cycles (1.2 s) had played.
  bool ramp_out = false;
  for (const rig::RigEvent& e : t.events) {
    if (e.code == proto::EventCode::phase && e.arg == 2) ramp_out = true;
  }
  EXPECT_TRUE(ramp_out);
  EXPECT_LT(running_ticks, 1000);
  EXPECT_LE(peak_after_stop_us, 61);  // never beyond the table's own swing
  EXPECT_FALSE(hub.take_stop_request());  // used up by the trial
}

TEST(Console, AStopBetweenTrialsEndsTheNextBeforeAnythingMoves) {
  Hub hub;
  hub.request_stop();
  bool moved = false;
  const rig::TrialResult t = lockstep_trial(&hub, [&](rig::SimRig& rig) {
    if (rig.core().state() != proto::State::idle) moved = true;
  });
  EXPECT_EQ(t.outcome, rig::TrialOutcome::aborted);
  EXPECT_EQ(t.reason, rig::kOperatorStopBeforeReason);
  EXPECT_TRUE(t.pause_run);
  EXPECT_FALSE(moved);  // never armed
  EXPECT_TRUE(t.samples.empty());
}

}  // namespace
}  // namespace orni::console
