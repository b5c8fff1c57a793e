// Internal: factories of the concrete links (each in its own translation unit).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "drivers/link.hpp"

namespace orni::drivers::detail {

std::unique_ptr<Link> open_serial(const std::string& path, std::uint32_t baud);
std::unique_ptr<Link> open_tcp(const std::string& host, std::uint16_t port);
std::unique_ptr<Link> open_unix(const std::string& path);
std::unique_ptr<Link> open_slcan(const std::string& path, std::uint32_t baud);
std::unique_ptr<Link> open_socketcan(const std::string& ifname);

}  // namespace orni::drivers::detail
