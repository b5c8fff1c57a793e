#include "apps/live_console.hpp"

#include <cstdio>

#include "apps/commands.hpp"

namespace orni::app {

std::unique_ptr<LiveConsole> start_console(const std::string& spec, const std::string& title) {
  if (spec.empty()) return nullptr;
  console::ServerOptions o;
  try {
    o.at = console::parse_endpoint(spec);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  auto c = std::make_unique<LiveConsole>();
  c->hub.set_title(title);
  try {
    c->server = std::make_unique<console::Server>(c->hub, o);
  } catch (const std::runtime_error& e) {
    throw UsageError(std::string("--console: ") + e.what());
  }
  std::fprintf(stderr, "orni: console %s\n", c->server->url().c_str());
  std::fflush(stderr);
  return c;
}

}  // namespace orni::app
