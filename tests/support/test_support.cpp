// Scratch directories, data lookup and small compressors for the tests.
#include "support/test_support.h"

#include <unistd.h>
#include <zlib.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

namespace vs::test {

namespace fs = std::filesystem;

TempDir::TempDir() {
    static std::atomic<int> counter{0};
    std::random_device rd;
    m_path = fs::temp_directory_path() /
             ("volstream-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) +
              "-" + std::to_string(rd() % 100000));
    fs::create_directories(m_path);
}

TempDir::~TempDir() {
    std::error_code ec;
    fs::remove_all(m_path, ec);
}

std::optional<fs::path> sharedDataDir() {
    if (const char* env = std::getenv("VOLSTREAM_DATA_DIR")) {
        if (fs::is_directory(env)) return fs::path(env);
        return std::nullopt;
    }
#ifdef VOLSTREAM_DEFAULT_DATA_DIR
    if (fs::is_directory(VOLSTREAM_DEFAULT_DATA_DIR)) return fs::path(VOLSTREAM_DEFAULT_DATA_DIR);
#endif
    return std::nullopt;
}

fs::path sourceDir() {
    if (const char* env = std::getenv("VOLSTREAM_SOURCE_DIR")) return fs::path(env);
    return fs::current_path();
}

void writeFile(const std::string& path, const void* data, size_t size) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    if (!f) throw std::runtime_error("cannot write " + path);
    f.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
}

void writeFile(const std::string& path, const std::string& bytes) {
    writeFile(path, bytes.data(), bytes.size());
}

std::string readFile(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::ostringstream os;
    os << f.rdbuf();
    return os.str();
}

static std::string deflateBytes(const std::string& bytes, int windowBits) {
    z_stream zs{};
    if (deflateInit2(&zs, 6, Z_DEFLATED, windowBits, 8, Z_DEFAULT_STRATEGY) != Z_OK)
        throw std::runtime_error("deflateInit2 failed");
    std::string out(deflateBound(&zs, bytes.size()) + 64, '\0');
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
    zs.avail_in = static_cast<uInt>(bytes.size());
    zs.next_out = reinterpret_cast<Bytef*>(out.data());
    zs.avail_out = static_cast<uInt>(out.size());
    int rc = deflate(&zs, Z_FINISH);
    deflateEnd(&zs);
    if (rc != Z_STREAM_END) throw std::runtime_error("deflate failed");
    out.resize(zs.total_out);
    return out;
}

std::string gzipBytes(const std::string& bytes) { return deflateBytes(bytes, 15 + 16); }
std::string zlibBytes(const std::string& bytes) { return deflateBytes(bytes, 15); }

}  // namespace vs::test
