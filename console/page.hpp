// The console's page (console/page.html), embedded at build time.
#pragma once

#include <string_view>

namespace orni::console {

extern const std::string_view kPageHtml;

}  // namespace orni::console
