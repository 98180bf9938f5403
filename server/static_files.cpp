#include "server/static_files.h"

#include <system_error>
#include <vector>

#include "core/errors.h"

namespace facerelay::server {

namespace {

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// `path` with its percent-escapes decoded; false for a bad escape.
bool percent_decoded(std::string_view path, std::string& out) {
  out.clear();
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (path[i] != '%') {
      out.push_back(path[i]);
      continue;
    }
    if (i + 2 >= path.size()) return false;
    const int high = hex_value(path[i + 1]);
    const int low = hex_value(path[i + 2]);
    if (high < 0 || low < 0) return false;
    out.push_back(static_cast<char>(16 * high + low));
    i += 2;
  }
  return true;
}

bool is_inside(const std::filesystem::path& file, const std::filesystem::path& directory) {
  auto f = file.begin();
  for (auto d = directory.begin(); d != directory.end(); ++d, ++f) {
    if (f == file.end() || *f != *d) return false;
  }
  return f != file.end();
}

StaticLookup refused(std::string reason) {
  return {StaticStatus::kRefused, {}, {}, std::move(reason)};
}

}  // namespace

std::string_view content_type_of(const std::filesystem::path& name) {
  const std::string extension = name.extension().string();
  if (extension == ".html" || extension == ".htm") return "text/html; charset=utf-8";
  if (extension == ".js" || extension == ".mjs") return "text/javascript; charset=utf-8";
  if (extension == ".css") return "text/css; charset=utf-8";
  if (extension == ".map" || extension == ".json") return "application/json";
  if (extension == ".png") return "image/png";
  if (extension == ".svg") return "image/svg+xml";
  if (extension == ".wasm") return "application/wasm";
  if (extension == ".ico") return "image/x-icon";
  if (extension == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

StaticFiles::StaticFiles(const std::filesystem::path& directory) {
  std::error_code ec;
  directory_ = std::filesystem::canonical(directory, ec);
  if (ec || !std::filesystem::is_directory(directory_, ec)) {
    throw IoError("facerelayd: the viewer directory '" + directory.string() + "' is no folder");
  }
}

StaticLookup StaticFiles::find(std::string_view path) const {
  std::string decoded;
  if (!path.starts_with('/')) return refused("the path does not start with '/'");
  if (!percent_decoded(path, decoded)) return refused("a malformed percent-escape");
  if (decoded.find('\0') != std::string::npos || decoded.find('\\') != std::string::npos) {
    return refused("a NUL or a backslash in the path");
  }
  if (decoded.ends_with('/')) decoded += "index.html";
  std::filesystem::path relative;
  std::size_t start = 1;
  while (start <= decoded.size()) {
    std::size_t end = decoded.find('/', start);
    if (end == std::string::npos) end = decoded.size();
    const std::string_view segment = std::string_view(decoded).substr(start, end - start);
    if (segment == "..") return refused("a '..' segment in the path");
    if (!segment.empty() && segment != ".") relative /= std::string(segment);
    start = end + 1;
  }
  if (relative.empty()) return {StaticStatus::kNotFound, {}, {}, "no file named"};
  std::error_code ec;
  const std::filesystem::path file = std::filesystem::canonical(directory_ / relative, ec);
  if (ec) return {StaticStatus::kNotFound, {}, {}, "no such file"};
  if (!is_inside(file, directory_)) return refused("the file lies outside the viewer directory");
  if (!std::filesystem::is_regular_file(file, ec)) {
    return {StaticStatus::kNotFound, {}, {}, "no such file"};
  }
  return {StaticStatus::kOk, file, content_type_of(file), {}};
}

}  // namespace facerelay::server
