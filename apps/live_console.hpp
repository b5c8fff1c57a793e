// `--console [HOST:]PORT`: the live console (console/) for one command, its URL printed once.
#pragma once

#include <memory>
#include <string>

#include "console/hub.hpp"
#include "console/server.hpp"

namespace orni::app {

struct LiveConsole {
  console::Hub hub;
  std::unique_ptr<console::Server> server;
};

// Null when `spec` is empty. Otherwise serves the console and prints
// `orni: console http://HOST:PORT/?token=T` on stderr; UsageError for a bad spec or a port
// that cannot be bound.
std::unique_ptr<LiveConsole> start_console(const std::string& spec, const std::string& title);

// The help text of the flag (one place for every command that has it).
inline constexpr const char* kConsoleHelp =
    "serve the live console on [HOST:]PORT (default host 127.0.0.1; port 0 picks one); the URL "
    "with its token is printed at start (docs/console.md)";

}  // namespace orni::app
