// Codecs, checksums and the atomic writer: round trips, corrupt payloads, and a full disk.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "support/test_support.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/codec.h"
#include "volstream/io/volume_writer.h"

namespace vs::io {
namespace {

std::vector<uint8_t> compressibleBytes(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::vector<uint8_t> v(n);
    // Runs of 64 equal bytes with a random byte every 61: compressible by any codec, never trivial.
    for (size_t i = 0; i < n; ++i)
        v[i] = static_cast<uint8_t>(i % 61 == 0 ? rng() % 256 : (i / 64) % 13);
    return v;
}

TEST(Codec, EveryCodecRoundTrips) {
    const auto data = compressibleBytes(100000, 1);
    for (Codec c : {Codec::kNone, Codec::kZstd, Codec::kLz4}) {
        std::vector<uint8_t> enc{0xAA};  // encode appends: keep a prefix to prove it
        ASSERT_TRUE(encodePayload(c, data.data(), data.size(), enc).ok()) << codecName(c);
        EXPECT_EQ(enc[0], 0xAA);
        if (c != Codec::kNone) {
            EXPECT_LT(enc.size(), data.size() / 2) << codecName(c);
        }
        std::vector<uint8_t> dec(data.size());
        ASSERT_TRUE(decodePayload(c, enc.data() + 1, enc.size() - 1, dec.data(), dec.size()).ok());
        EXPECT_EQ(dec, data) << codecName(c);
    }
}

TEST(Codec, CorruptOrTruncatedPayloadIsAnErrorNotData) {
    const auto data = compressibleBytes(50000, 2);
    for (Codec c : {Codec::kZstd, Codec::kLz4}) {
        std::vector<uint8_t> enc;
        ASSERT_TRUE(encodePayload(c, data.data(), data.size(), enc).ok());
        std::vector<uint8_t> dec(data.size());
        auto truncated = decodePayload(c, enc.data(), enc.size() / 2, dec.data(), dec.size());
        EXPECT_EQ(truncated.code(), StatusCode::kCorrupt) << codecName(c);
        auto wrongSize = decodePayload(c, enc.data(), enc.size(), dec.data(), dec.size() - 1);
        EXPECT_EQ(wrongSize.code(), StatusCode::kCorrupt) << codecName(c);
    }
    std::vector<uint8_t> dec(10);
    EXPECT_EQ(decodePayload(Codec::kNone, dec.data(), 9, dec.data(), 10).code(),
              StatusCode::kCorrupt);
    EXPECT_FALSE(parseCodec("gzip").ok());
    EXPECT_EQ(*parseCodec("lz4"), Codec::kLz4);
}

TEST(Checksum, DetectsASingleFlippedBit) {
    auto data = compressibleBytes(4096, 3);
    const uint64_t a = checksum64(data.data(), data.size());
    data[1234] ^= 0x10;
    EXPECT_NE(a, checksum64(data.data(), data.size()));
}

TEST(AtomicFileWriter, NothingUnderTheFinalNameUntilCommit) {
    test::TempDir dir;
    const std::string path = dir.file("out.bin");
    {
        auto w = AtomicFileWriter::create(path);
        ASSERT_TRUE(w.ok());
        ASSERT_TRUE((*w)->append("hello", 5).ok());
        EXPECT_FALSE(std::filesystem::exists(path));
        EXPECT_TRUE(std::filesystem::exists((*w)->tempPath()));
        ASSERT_TRUE((*w)->writeAt(0, "J", 1).ok());
        ASSERT_TRUE((*w)->commit().ok());
    }
    EXPECT_EQ(test::readFile(path), "Jello");
    {
        // Abandoned without commit: the temporary disappears, the old file is untouched.
        auto w = AtomicFileWriter::create(path);
        ASSERT_TRUE(w.ok());
        ASSERT_TRUE((*w)->append("other", 5).ok());
    }
    EXPECT_EQ(test::readFile(path), "Jello");
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                            std::filesystem::directory_iterator()),
              1);
    EXPECT_EQ(AtomicFileWriter::create(dir.file("no/such/dir/x")).status().code(),
              StatusCode::kIoError);
}

TEST(AtomicFileWriter, WriteTextFileReplacesWholeFilesOnly) {
    test::TempDir dir;
    const std::string path = dir.file("stats.json");
    ASSERT_TRUE(writeTextFile(path, "{\"a\": 1}\n").ok());
    EXPECT_EQ(test::readFile(path), "{\"a\": 1}\n");
    ASSERT_TRUE(writeTextFile(path, "").ok());  // an empty text is a real (empty) file
    EXPECT_EQ(test::readFile(path), "");
    const Status s = writeTextFile(dir.file("missing/stats.json"), "x");
    EXPECT_EQ(s.code(), StatusCode::kIoError);
    EXPECT_NE(s.message().find("missing"), std::string::npos) << s.toString();
}

// A file-size limit stands in for a full disk: in a child process (the limit is per process),
// writing past it must fail with a "disk full" error and leave nothing under the final name.
TEST(AtomicFileWriter, DiskFullIsAClearErrorAndLeavesNothingBehind) {
    test::TempDir dir;
    const std::string path = dir.file("big.nrrd");
    test::writeFile(path, "previous contents");
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
        ::signal(SIGXFSZ, SIG_IGN);  // get EFBIG instead of being killed
        rlimit lim{64 * 1024, 64 * 1024};
        ::setrlimit(RLIMIT_FSIZE, &lim);
        std::vector<float> v(100000, 1.0f);
        Status s = writeNrrd(path, {100, 100, 10}, v.data());
        const bool ok = !s.ok() && s.message().find("disk full") != std::string::npos &&
                        s.message().find("big.nrrd") != std::string::npos;
        ::_exit(ok ? 0 : 1);
    }
    int status = 0;
    ::waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 0);
    EXPECT_EQ(test::readFile(path), "previous contents");
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                            std::filesystem::directory_iterator()),
              1);
}

}  // namespace
}  // namespace vs::io
