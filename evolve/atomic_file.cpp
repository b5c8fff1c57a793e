#include "evolve/atomic_file.hpp"

#include <fcntl.h>
#include <sys/random.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <stdexcept>

namespace orni::evolve {

std::string random_suffix() {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
  unsigned char bytes[16];
  std::size_t got = 0;
  while (got < sizeof bytes) {
    const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    got += static_cast<std::size_t>(n);
  }
  if (got < sizeof bytes) {
    // No getrandom (very old kernel): std::random_device reads /dev/urandom.
    std::random_device rd;
    for (std::size_t i = got; i < sizeof bytes; ++i) bytes[i] = static_cast<unsigned char>(rd());
  }
  std::string s;
  s.reserve(sizeof bytes);
  for (const unsigned char b : bytes) s += kAlphabet[b % 62];  // 62 * 4 = 248: bias < 2 %
  return s;
}

std::string directory_of(const std::string& path) {
  std::string dir = std::filesystem::path(path).parent_path().string();
  return dir.empty() ? "." : dir;
}

int create_unique_file(const std::string& dir, const std::string& prefix, std::string& path,
                       mode_t mode, const std::function<std::string()>& suffix) {
  int last_errno = EEXIST;
  for (int attempt = 0; attempt < 64; ++attempt) {
    const std::string candidate = dir + "/" + prefix + (suffix ? suffix() : random_suffix());
    const int fd =
        ::open(candidate.c_str(), O_RDWR | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, mode);
    if (fd >= 0) {
      path = candidate;
      return fd;
    }
    last_errno = errno;
    if (errno != EEXIST && errno != EINTR) break;  // EEXIST: taken (by anything): next name
  }
  throw std::runtime_error("cannot create a temporary file in " + dir + ": " +
                           std::strerror(last_errno));
}

bool sync_directory(const std::string& dir) {
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) return false;
  const bool ok = ::fsync(dfd) == 0;
  ::close(dfd);
  return ok;
}

void write_file_atomically(const std::string& path, const std::string& text) {
  const std::filesystem::path target(path);
  const std::string dir = directory_of(path);
  const std::string name = target.filename().string();
  if (name.empty() || name == "." || name == "..") {
    throw std::runtime_error("cannot write " + path + ": not a file name");
  }
  std::string tmp;
  int fd = -1;
  try {
    fd = create_unique_file(dir, "." + name + ".tmp-", tmp);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error("cannot write " + path + ": " + e.what());
  }
  // From here on the temporary is ours, and removed unless renamed into place.
  auto fail = [&](const std::string& what, int err) {
    if (fd >= 0) ::close(fd);
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot write " + path + ": " + what + ": " + std::strerror(err));
  };
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) fail("writing " + tmp, errno);
    if (n == 0) fail("writing " + tmp, EIO);
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) fail("syncing " + tmp, errno);
  const int closed = ::close(fd);
  fd = -1;
  if (closed != 0) fail("closing " + tmp, errno);
  // rename(2) replaces the name `path`: a symlink there is replaced, not followed.
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail("renaming " + tmp + " over it", errno);
  // The rename itself is durable once the directory is synced. The new file is in place
  // whatever happens here, so a failure to sync is not reported as a failed write.
  sync_directory(dir);
}

}  // namespace orni::evolve
