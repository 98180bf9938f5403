// The viewer's files on the HTTP port (server/static_files.h, server/http_session.h):
// the lookup in a temporary folder (index, types, every way out of the folder refused),
// then the daemon serving it, and the page it answers without a viewer.

#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "core/errors.h"
#include "server/static_files.h"
#include "tests/server/daemon_fixture.h"

namespace {

namespace fs = std::filesystem;
using facerelay::server::BadInput;
using facerelay::server::StaticFiles;
using facerelay::server::StaticStatus;
using namespace facerelay::test::fixture;

void write_file(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

// <scratch>/site: the viewer; <scratch>/secret.txt beside it, outside.
fs::path make_site() {
  const fs::path root = facerelay::test::scratch_dir("facerelay_static_files_test");
  const fs::path site = root / "site";
  write_file(site / "index.html", "<!doctype html><title>viewer</title>");
  write_file(site / "assets" / "app.js", "console.log(1);");
  write_file(site / "assets" / "app.js.map", "{}");
  write_file(site / "assets" / "style.css", "body{}");
  write_file(site / "assets" / "mesh.wasm", std::string("\0asm", 4));
  write_file(site / "docs" / "index.html", "<p>docs</p>");
  write_file(root / "secret.txt", "secret");
  std::error_code ec;
  fs::create_symlink(root / "secret.txt", site / "link_out.txt", ec);
  fs::create_directory_symlink(root, site / "dir_out", ec);
  fs::create_symlink(site / "assets" / "app.js", site / "link_in.js", ec);
  return site;
}

TEST(StaticFiles, FindsFilesInsideWithTheirTypes) {
  const StaticFiles files(make_site());
  const auto found = files.find("/");
  ASSERT_EQ(found.status, StaticStatus::kOk) << found.reason;
  EXPECT_EQ(found.path.filename(), "index.html");
  EXPECT_EQ(found.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(files.find("/assets/app.js").content_type, "text/javascript; charset=utf-8");
  EXPECT_EQ(files.find("/assets/app.js.map").content_type, "application/json");
  EXPECT_EQ(files.find("/assets/style.css").content_type, "text/css; charset=utf-8");
  EXPECT_EQ(files.find("/assets/mesh.wasm").content_type, "application/wasm");
  EXPECT_EQ(files.find("/docs/").path.parent_path().filename(), "docs");
  EXPECT_EQ(files.find("/assets/%61pp.js").status, StaticStatus::kOk);
  EXPECT_EQ(files.find("/link_in.js").status, StaticStatus::kOk) << "a link that stays inside";
  EXPECT_EQ(facerelay::server::content_type_of("x.png"), "image/png");
  EXPECT_EQ(facerelay::server::content_type_of("x.svg"), "image/svg+xml");
  EXPECT_EQ(facerelay::server::content_type_of("x.json"), "application/json");
  EXPECT_EQ(facerelay::server::content_type_of("x.bin"), "application/octet-stream");
}

TEST(StaticFiles, RefusesEveryWayOut) {
  const StaticFiles files(make_site());
  for (const char* path :
       {"/../secret.txt", "/assets/../../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2fsecret.txt",
        "/link_out.txt", "/dir_out/secret.txt", "/assets/..\\..\\secret.txt", "/a%00b",
        "/bad%zzescape", "/trailing%2", "relative.html"}) {
    const auto found = files.find(path);
    EXPECT_EQ(found.status, StaticStatus::kRefused) << path << ": " << found.reason;
    EXPECT_EQ(found.reason.find(files.directory().string()), std::string::npos)
        << "no daemon path in the reason";
  }
  EXPECT_EQ(files.find("/missing.html").status, StaticStatus::kNotFound);
  EXPECT_EQ(files.find("/assets").status, StaticStatus::kNotFound) << "a folder is no file";
  EXPECT_EQ(files.find("//etc/passwd").status, StaticStatus::kNotFound)
      << "an absolute path stays inside";
  EXPECT_THROW(StaticFiles(files.directory() / "index.html"), facerelay::IoError);
}

class ViewerTest : public facerelay::test::DaemonFixture {
 protected:
  void configure(facerelay::server::ServerOptions& options) override {
    options.viewer_directory = make_site();
  }
  std::string scratch_name() const override { return "facerelay_static_files_test"; }
};

TEST_F(ViewerTest, ServesTheViewerAndRefusesPathsOut) {
  const std::uint16_t port = server_->metrics_port();
  const std::string index = http_request(port, "GET", "/");
  EXPECT_EQ(index.rfind("HTTP/1.1 200", 0), 0u) << index.substr(0, 200);
  EXPECT_NE(index.find("Content-Type: text/html; charset=utf-8"), std::string::npos);
  EXPECT_NE(index.find("<title>viewer</title>"), std::string::npos);
  const std::string script = http_request(port, "GET", "/assets/app.js?v=1");
  EXPECT_EQ(script.rfind("HTTP/1.1 200", 0), 0u);
  EXPECT_NE(script.find("Content-Type: text/javascript"), std::string::npos);
  EXPECT_NE(script.find("console.log(1);"), std::string::npos);
  const std::string head = http_request(port, "HEAD", "/assets/app.js");
  EXPECT_EQ(head.rfind("HTTP/1.1 200", 0), 0u);
  EXPECT_NE(head.find("Content-Length: 15"), std::string::npos) << head;
  EXPECT_EQ(head.find("console.log"), std::string::npos) << "HEAD has no body";

  EXPECT_EQ(http_request(port, "GET", "/missing.js").rfind("HTTP/1.1 404", 0), 0u);
  EXPECT_EQ(http_request(port, "GET", "/../secret.txt").rfind("HTTP/1.1 404", 0), 0u);
  const std::string escaped = http_request(port, "GET", "/%2e%2e/secret.txt");
  EXPECT_EQ(escaped.rfind("HTTP/1.1 404", 0), 0u);
  EXPECT_EQ(escaped.find("secret\n"), std::string::npos);
  EXPECT_EQ(http_request(port, "GET", "/link_out.txt").find("\r\n\r\nsecret"), std::string::npos);
  EXPECT_EQ(server_->bad_input_count(BadInput::kViewerPathRefused), 3u);
  EXPECT_EQ(http_exchange(port,
                          "POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n"
                          "Connection: close\r\n\r\n")
                .rfind("HTTP/1.1 405", 0),
            0u);
  EXPECT_EQ(http_request(port, "GET", "/metrics").rfind("HTTP/1.1 200", 0), 0u);
}

class NoViewerTest : public facerelay::test::DaemonFixture {
 protected:
  std::string scratch_name() const override { return "facerelay_static_files_test"; }
};

TEST_F(NoViewerTest, TheRootSaysTheViewerIsNotInstalled) {
  const std::string page = http_request(server_->metrics_port(), "GET", "/");
  EXPECT_EQ(page.rfind("HTTP/1.1 200", 0), 0u);
  EXPECT_NE(page.find("The viewer is not installed"), std::string::npos);
  EXPECT_NE(page.find("--viewer-directory"), std::string::npos);
  EXPECT_EQ(http_request(server_->metrics_port(), "GET", "/index.html").rfind("HTTP/1.1 404", 0),
            0u);
}

}  // namespace
