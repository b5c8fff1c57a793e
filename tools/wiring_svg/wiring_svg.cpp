// wiring_svg: draws the wiring diagram of a rig board as SVG from its board table
// (firmware/mcu/boards/NAME.hpp), so that docs/figures/wiring-NAME.svg cannot drift from the
// firmware's pin map. The CTest test wiring_svg_matches_boards regenerates every board's figure
// and compares it with the committed one; the regen_wiring target rewrites them.
//
//     wiring_svg --list          the boards, one a line
//     wiring_svg NAME            the SVG of board NAME on stdout
//
// Left: the MCU board with each pin it uses (silkscreen label, port pin, function). Right: the
// parts, each with its terminals; a wire from each pin to every terminal it drives or reads.
// Supplies are net labels (3V3, GND, servo V+), not wires. Deterministic: same table, same bytes.
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "firmware/mcu/boards/all.hpp"

namespace {

namespace bd = orni::mcu::boards;

struct Terminal {
  std::string label;  // the part's terminal
  int pin = -1;       // index into the MCU pin rows, -1: a net label instead
  std::string net;    // for pin -1: "3V3", "GND", ...
};
struct Part {
  std::string title;
  std::string color;
  std::vector<Terminal> terminals;
};
struct PinRow {
  std::string text;
  std::string color;
};

std::string esc(std::string_view s) {
  std::string o;
  for (char c : s) {
    if (c == '&') o += "&amp;";
    else if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else o += c;
  }
  return o;
}

std::string port_pin(bd::Pin p) {
  return std::string("P") + static_cast<char>('A' + static_cast<int>(p.port)) + std::to_string(p.pin);
}
std::string pin_text(bd::Pin p, const std::string& function) {
  const std::string pp = port_pin(p);
  const std::string label = p.label ? p.label : pp;
  return (label == pp ? pp : label + " (" + pp + ")") + "  " + function;
}

struct Diagram {
  std::vector<PinRow> pins;
  std::vector<Part> parts;
  int add_pin(bd::Pin p, const std::string& function, const std::string& color) {
    pins.push_back({pin_text(p, function), color});
    return static_cast<int>(pins.size()) - 1;
  }
};

const char* kServo = "#d9480f", *kSerial = "#1864ab", *kCan = "#7048e8", *kLoad = "#2b8a3e",
           *kStop = "#c92a2a";

void add_servos(const bd::Board& b, Diagram& d) {
  Part servos{"Servos (power: the separate servo supply)", kServo, {}};
  for (int i = 0; i < 3; ++i) {
    const bd::Servo& s = b.servos[i];
    const std::string fn = "servo " + std::to_string(i) + ": TIM" +
                           std::to_string(static_cast<int>(s.timer)) + " CH" +
                           std::to_string(s.channel) + ", AF" + std::to_string(s.af);
    servos.terminals.push_back({"servo " + std::to_string(i) + " signal", d.add_pin(s.pin, fn, kServo), ""});
  }
  servos.terminals.push_back({"servo V+ (all three)", -1, "SERVO V+"});
  servos.terminals.push_back({"servo GND (all three)", -1, "GND"});
  d.parts.push_back(servos);
}

void add_links(const bd::Board& b, Diagram& d) {
  if (b.serial.wired) {
    const std::string u = "USART" + std::to_string(static_cast<int>(b.serial.uart));
    Part p{"3.3 V USB-serial adapter (1 Mbit/s)", kSerial, {}};
    p.terminals.push_back({"RX", d.add_pin(b.serial.tx, u + " TX, AF" + std::to_string(b.serial.af), kSerial), ""});
    p.terminals.push_back({"TX", d.add_pin(b.serial.rx, u + " RX, AF" + std::to_string(b.serial.af), kSerial), ""});
    p.terminals.push_back({"GND", -1, "GND"});
    d.parts.push_back(p);
  }
  if (b.can.wired) {
    Part p{"CAN transceiver, 3.3 V (e.g. SN65HVD230)", kCan, {}};
    p.terminals.push_back({"D (TXD)", d.add_pin(b.can.tx, "CAN1 TX, AF9", kCan), ""});
    p.terminals.push_back({"R (RXD)", d.add_pin(b.can.rx, "CAN1 RX, AF9", kCan), ""});
    p.terminals.push_back({"VCC", -1, "3V3"});
    p.terminals.push_back({"GND", -1, "GND"});
    p.terminals.push_back({"CANH / CANL: the bus, 120 ohm at each end", -1, "BUS"});
    d.parts.push_back(p);
  }
}

void add_loadcell(const bd::Board& b, Diagram& d) {
  const char* axis[3] = {"x", "y", "z"};
  int sck_row[3] = {-1, -1, -1};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < i; ++j)
      if (b.loadcell[j].sck == b.loadcell[i].sck) sck_row[i] = sck_row[j];
    if (sck_row[i] < 0) {
      bool shared = false;
      for (int j = i + 1; j < 3; ++j) shared = shared || b.loadcell[j].sck == b.loadcell[i].sck;
      sck_row[i] = d.add_pin(b.loadcell[i].sck,
                             shared ? "HX711 SCK (shared)" : std::string("HX711 ") + axis[i] + " SCK",
                             kLoad);
    }
  }
  for (int i = 0; i < 3; ++i) {
    Part p{std::string("HX711 ") + axis[i] + " (load cell " + axis[i] + " on E+/E-/A+/A-)", kLoad, {}};
    p.terminals.push_back({"PD_SCK", sck_row[i], ""});
    p.terminals.push_back(
        {"DOUT", d.add_pin(b.loadcell[i].dout, std::string("HX711 ") + axis[i] + " DOUT, pull-up", kLoad), ""});
    p.terminals.push_back({"VCC and VDD", -1, "3V3"});
    p.terminals.push_back({"GND", -1, "GND"});
    d.parts.push_back(p);
  }
}

void add_estop(const bd::Board& b, Diagram& d) {
  const bool to_ground = b.estop.wiring == bd::EstopWiring::nc_to_ground_pullup;
  Part p{"E-stop: NC contact, in series with the test connector", kStop, {}};
  p.terminals.push_back({"NC contact, one side",
                         d.add_pin(b.estop.pin, to_ground ? "e-stop, pull-up: high = stop"
                                                          : "e-stop, pull-down: low = stop",
                                   kStop),
                         ""});
  p.terminals.push_back({"NC contact, other side", -1, to_ground ? "GND" : "3V3"});
  d.parts.push_back(p);
}

Diagram build(const bd::Board& b) {
  Diagram d;
  add_servos(b, d);
  add_links(b, d);
  add_loadcell(b, d);
  add_estop(b, d);
  return d;
}

constexpr int kRowH = 22, kTop = 96, kBoardX = 30, kBoardW = 330, kPartX = 620, kPartW = 330,
              kWidth = 980;

// y of every terminal and part header, top to bottom; the pin rows take their first terminal's.
struct Layout {
  std::vector<int> part_y;                 // header row of each part
  std::vector<std::vector<int>> term_y;    // per part, per terminal
  std::vector<int> pin_y;                  // per MCU pin row
  int bottom = 0;
};
Layout lay_out(const Diagram& d) {
  Layout l;
  l.pin_y.assign(d.pins.size(), -1);
  int y = kTop + 60;  // below the board's own heading
  for (const Part& p : d.parts) {
    l.part_y.push_back(y);
    y += kRowH;
    std::vector<int> ys;
    for (const Terminal& t : p.terminals) {
      ys.push_back(y);
      if (t.pin >= 0 && l.pin_y[t.pin] < 0) l.pin_y[t.pin] = y;
      y += kRowH;
    }
    l.term_y.push_back(ys);
    y += kRowH / 2;
  }
  l.bottom = y;
  return l;
}

void header(std::string& o, const bd::Board& b, int height) {
  o += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  o += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(kWidth) + "\" height=\"" +
       std::to_string(height) + "\" viewBox=\"0 0 " + std::to_string(kWidth) + " " +
       std::to_string(height) + "\" font-family=\"DejaVu Sans, Arial, sans-serif\" font-size=\"12\">\n";
  o += "<!-- generated by tools/wiring_svg from firmware/mcu/boards/" + esc(b.name) +
       ".hpp: do not edit, run the regen_wiring target -->\n";
  o += "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  o += "<text x=\"30\" y=\"32\" font-size=\"18\" font-weight=\"bold\">Orni rig wiring: " + esc(b.title) +
       "</text>\n";
  o += "<text x=\"30\" y=\"54\" fill=\"#495057\">board " + esc(b.name) + "; pins from " +
       esc(b.pinout_source) + "</text>\n";
  o += "<text x=\"30\" y=\"74\" fill=\"#495057\">Nets by name: every GND is one ground (logic, servo "
       "supply, adapter); 3V3 is the board's 3.3 V output; SERVO V+ only from the servo supply.</text>\n";
}

std::string render(const bd::Board& b) {
  const Diagram d = build(b);
  const Layout l = lay_out(d);
  const int height = l.bottom + 30;
  std::string o;
  header(o, b, height);
  // The MCU board.
  o += "<rect x=\"" + std::to_string(kBoardX) + "\" y=\"" + std::to_string(kTop - 4) + "\" width=\"" +
       std::to_string(kBoardW) + "\" height=\"" + std::to_string(l.bottom - kTop - kRowH / 2) +
       "\" rx=\"8\" fill=\"#f1f3f5\" stroke=\"#343a40\" stroke-width=\"1.5\"/>\n";
  o += "<text x=\"" + std::to_string(kBoardX + 12) + "\" y=\"" + std::to_string(kTop + 14) +
       "\" font-weight=\"bold\">STM32F405 board</text>\n";
  o += "<text x=\"" + std::to_string(kBoardX + 12) + "\" y=\"" + std::to_string(kTop + 32) +
       "\" fill=\"#495057\">pin: silkscreen label (port pin), function</text>\n";
  const int pin_x = kBoardX + kBoardW;
  for (std::size_t i = 0; i < d.pins.size(); ++i) {
    const int y = l.pin_y[i];
    o += "<text x=\"" + std::to_string(pin_x - 10) + "\" y=\"" + std::to_string(y + 4) +
         "\" text-anchor=\"end\" fill=\"" + d.pins[i].color + "\">" + esc(d.pins[i].text) + "</text>\n";
    o += "<circle cx=\"" + std::to_string(pin_x) + "\" cy=\"" + std::to_string(y) +
         "\" r=\"3.5\" fill=\"" + d.pins[i].color + "\"/>\n";
  }
  // The parts, their terminals, and the wires.
  for (std::size_t p = 0; p < d.parts.size(); ++p) {
    const Part& part = d.parts[p];
    const int y0 = l.part_y[p];
    const int h = kRowH * static_cast<int>(part.terminals.size() + 1);
    o += "<rect x=\"" + std::to_string(kPartX) + "\" y=\"" + std::to_string(y0 - 14) + "\" width=\"" +
         std::to_string(kPartW) + "\" height=\"" + std::to_string(h) + "\" rx=\"6\" fill=\"#ffffff\" stroke=\"" +
         part.color + "\" stroke-width=\"1.5\"/>\n";
    o += "<text x=\"" + std::to_string(kPartX + 10) + "\" y=\"" + std::to_string(y0 + 2) +
         "\" font-weight=\"bold\" fill=\"" + part.color + "\">" + esc(part.title) + "</text>\n";
    for (std::size_t t = 0; t < part.terminals.size(); ++t) {
      const Terminal& term = part.terminals[t];
      const int y = l.term_y[p][t];
      o += "<text x=\"" + std::to_string(kPartX + 12) + "\" y=\"" + std::to_string(y + 4) + "\">" +
           esc(term.label) + "</text>\n";
      if (term.pin < 0) {
        o += "<text x=\"" + std::to_string(kPartX - 8) + "\" y=\"" + std::to_string(y + 4) +
             "\" text-anchor=\"end\" font-weight=\"bold\" fill=\"#343a40\">" + esc(term.net) + " &#8212;</text>\n";
        continue;
      }
      const int from_y = l.pin_y[term.pin];
      const int mid_x = pin_x + 40 + 14 * (term.pin % 14);
      o += "<path d=\"M" + std::to_string(pin_x) + "," + std::to_string(from_y) + " H" +
           std::to_string(mid_x) + " V" + std::to_string(y) + " H" + std::to_string(kPartX) +
           "\" fill=\"none\" stroke=\"" + d.pins[term.pin].color + "\" stroke-width=\"1.6\"/>\n";
      o += "<circle cx=\"" + std::to_string(kPartX) + "\" cy=\"" + std::to_string(y) + "\" r=\"3.5\" fill=\"" +
           d.pins[term.pin].color + "\"/>\n";
      if (y != from_y)  // a pin that drives more than one terminal branches here
        o += "<circle cx=\"" + std::to_string(mid_x) + "\" cy=\"" + std::to_string(from_y) +
             "\" r=\"3\" fill=\"" + d.pins[term.pin].color + "\"/>\n";
    }
  }
  if (b.led.pin.present())
    o += "<text x=\"" + std::to_string(kBoardX + 12) + "\" y=\"" + std::to_string(kTop + 50) +
         "\" fill=\"#495057\">on board: LED " + esc(pin_text(b.led.pin, "")) + "</text>\n";
  o += "</svg>\n";
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: wiring_svg --list | wiring_svg BOARD\n");
    return 2;
  }
  const std::string_view arg = argv[1];
  if (arg == "--list") {
    for (const bd::Board* b : bd::kAll) std::printf("%s\n", b->name);
    return 0;
  }
  for (const bd::Board* b : bd::kAll) {
    if (arg != b->name) continue;
    const std::string svg = render(*b);
    if (std::fwrite(svg.data(), 1, svg.size(), stdout) != svg.size() || std::fflush(stdout) != 0) {
      std::fprintf(stderr, "wiring_svg: cannot write the output\n");
      return 1;
    }
    return 0;
  }
  std::string names;
  for (const bd::Board* b : bd::kAll) names += std::string(names.empty() ? "" : " ") + b->name;
  std::fprintf(stderr, "wiring_svg: no board '%s' (boards: %s)\n", argv[1], names.c_str());
  return 2;
}
