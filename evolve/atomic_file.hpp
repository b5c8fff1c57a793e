// Replacing a file whole or not at all, and creating files nobody else can have prepared.
//
// write_file_atomically writes a new temporary file beside the target under a name nobody can
// predict, created with O_CREAT | O_EXCL | O_NOFOLLOW (so whatever is already at that name, a
// planted symlink above all, is never opened, let alone truncated), fsyncs it, renames it over
// the target and fsyncs the directory. A crash leaves either the old file or the new one; a
// failure leaves the old one and removes the temporary. A symlink at the target itself is
// replaced by the new file, never followed.
#pragma once

#include <sys/types.h>

#include <functional>
#include <string>

namespace orni::evolve {

// Throws std::runtime_error naming the path on any failure; the old file is then untouched and
// no temporary is left behind.
void write_file_atomically(const std::string& path, const std::string& text);

// A new file `dir`/`prefix``suffix()`, created with O_RDWR | O_CREAT | O_EXCL | O_NOFOLLOW |
// O_CLOEXEC and `mode` (less the umask): a name already taken by anything (file, directory,
// symlink, even a dangling one) is skipped, never opened, and the next suffix tried, up to 64
// names. Returns the descriptor and sets `path`; std::runtime_error if no name could be had.
// `suffix` defaults to 16 random characters from the kernel's generator (tests pass their
// own to plant things at the names it will try).
int create_unique_file(const std::string& dir, const std::string& prefix, std::string& path,
                       mode_t mode = 0644, const std::function<std::string()>& suffix = {});

// 16 characters of [A-Za-z0-9] from getrandom(2): about 95 bits, not guessable in advance.
std::string random_suffix();

// fsyncs a directory so that a rename or unlink in it is durable. Returns false if it could
// not be opened or synced.
bool sync_directory(const std::string& dir);

// The directory holding `path` ("." for a bare name).
std::string directory_of(const std::string& path);

}  // namespace orni::evolve
