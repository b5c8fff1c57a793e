// Which orni this is (`git describe` of the source tree when it was configured) and the command
// line it was started with; both go into every journal's meta (orni.version, orni.command_line).
#pragma once

#include <string>

namespace orni::app {

// e.g. "acdd189-dirty" or "v0.3-12-gacdd189"; "unknown" outside a git checkout.
const char* orni_version();

// main() keeps its arguments here; command_line() gives them back as one shell-quoted line
// ("" before remember_command_line).
void remember_command_line(int argc, char** argv);
const std::string& command_line();

}  // namespace orni::app
