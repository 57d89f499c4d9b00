// HYBON stores in parts (version 5, `mpirun -n N volstream hybon build`; docs/FORMATS.md "HYBON
// stores in parts"): the part files' names and headers, the index that names them, and the
// reader's check of every part before a record is used.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "file_util.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/hybon_format.h"

namespace vs::io {
namespace {

template <typename T>
void putAt(std::vector<uint8_t>& b, size_t at, T v) {
    std::memcpy(b.data() + at, &v, sizeof v);
}
template <typename T>
T getAt(const uint8_t* b, size_t at) {
    T v;
    std::memcpy(&v, b + at, sizeof v);
    return v;
}

// The part header: u64 magic, u32 version, u32 part index, u32 parts, u32 0, u64 build id,
// u64 file bytes, zeros, u64 XXH3 of bytes 0..247.
enum : size_t {
    kPartMagic = 0,
    kPartVersion = 8,
    kPartIndex = 12,
    kPartCount = 16,
    kPartBuildId = 24,
    kPartFileBytes = 32,
    kPartChecksum = kHybonHeaderBytes - 8,
};

std::vector<uint8_t> encodePartTable(const std::vector<HybonPart>& parts) {
    std::vector<uint8_t> out;
    for (const HybonPart& p : parts) {
        const size_t at = out.size();
        const size_t padded = (p.name.size() + 7) / 8 * 8;
        out.resize(at + 16 + padded, 0);
        putAt<uint64_t>(out, at, p.fileBytes);
        putAt<uint32_t>(out, at + 8, static_cast<uint32_t>(p.name.size()));
        std::memcpy(out.data() + at + 16, p.name.data(), p.name.size());
    }
    return out;
}

}  // namespace

std::string hybonPartName(const std::string& indexPath, uint32_t index, uint64_t buildId) {
    return detail::partFileName(indexPath, index, buildId);
}

std::vector<uint8_t> encodeHybonPartHeader(uint32_t index, uint32_t parts, uint64_t buildId,
                                           uint64_t fileBytes) {
    std::vector<uint8_t> b(kHybonHeaderBytes, 0);
    putAt<uint64_t>(b, kPartMagic, kHybonPartMagic);
    putAt<uint32_t>(b, kPartVersion, kHybonVersion);
    putAt<uint32_t>(b, kPartIndex, index);
    putAt<uint32_t>(b, kPartCount, parts);
    putAt<uint64_t>(b, kPartBuildId, buildId);
    putAt<uint64_t>(b, kPartFileBytes, fileBytes);
    putAt<uint64_t>(b, kPartChecksum, checksum64(b.data(), kPartChecksum));
    return b;
}

Status writeHybonIndex(const std::string& path, HybonHeader header,
                       std::vector<HybonRecord> records, uint64_t buildId,
                       const std::vector<HybonPart>& parts) {
    if (parts.empty()) return invalidArgument(path + ": an index of parts needs parts");
    for (const HybonRecord& r : records)
        if (r.part() >= parts.size())
            return invalidArgument(path + ": a record names part " + std::to_string(r.part()) +
                                   " of " + std::to_string(parts.size()));
    std::sort(records.begin(), records.end(), [](const HybonRecord& a, const HybonRecord& b) {
        return std::make_pair(a.level, a.nodeIndex) < std::make_pair(b.level, b.nodeIndex);
    });
    const std::vector<uint8_t> table = encodePartTable(parts);
    header.version = kHybonVersion;
    header.parts = static_cast<uint32_t>(parts.size());
    header.partTableBytes = static_cast<uint32_t>(table.size());
    header.partTableChecksum = checksum64(table.data(), table.size());
    header.buildId = buildId;
    header.recordCount = records.size();
    header.indexOffset = kHybonHeaderBytes;
    const size_t indexBytes = records.size() * sizeof(HybonRecord);
    header.indexChecksum = checksum64(records.data(), indexBytes);
    VS_ASSIGN_OR_RETURN(auto out, AtomicFileWriter::create(path));
    const std::vector<uint8_t> hb = encodeHybonHeader(header);
    VS_RETURN_IF_ERROR(out->writeAt(0, hb.data(), hb.size()));
    VS_RETURN_IF_ERROR(out->writeAt(kHybonHeaderBytes, records.data(), indexBytes));
    VS_RETURN_IF_ERROR(out->writeAt(kHybonHeaderBytes + indexBytes, table.data(), table.size()));
    return out->commit();
}

Status HybonFile::openParts() {
    const HybonHeader& h = m_header;
    const uint64_t tableAt = h.indexOffset + h.recordCount * kHybonRecordBytes;
    auto bad = [&](const std::string& why) { return corrupt(m_path + ": " + why); };
    if (tableAt + h.partTableBytes != m_fileBytes)
        return bad("truncated store: the part table (" + std::to_string(h.partTableBytes) +
                   " bytes at offset " + std::to_string(tableAt) + ") does not end the " +
                   std::to_string(m_fileBytes) + "-byte index");
    std::vector<uint8_t> table(h.partTableBytes);
    size_t done = 0;
    while (done < table.size()) {
        const ssize_t r = ::pread(m_fd, table.data() + done, table.size() - done,
                                  static_cast<off_t>(tableAt + done));
        if (r <= 0) return ioError(m_path + ": cannot read the part table");
        done += static_cast<size_t>(r);
    }
    if (checksum64(table.data(), table.size()) != h.partTableChecksum)
        return bad("part table checksum mismatch");
    const std::filesystem::path folder = std::filesystem::path(m_path).parent_path();
    size_t at = 0;
    for (uint32_t i = 0; i < h.parts; ++i) {
        if (table.size() - at < 16) return bad("part table shorter than its parts");
        HybonPart part;
        part.fileBytes = getAt<uint64_t>(table.data(), at);
        const uint32_t nameBytes = getAt<uint32_t>(table.data(), at + 8);
        if (nameBytes == 0 || nameBytes > 4096 || table.size() - at - 16 < nameBytes)
            return bad("part table shorter than its parts");
        part.name.assign(reinterpret_cast<const char*>(table.data() + at + 16), nameBytes);
        at += 16 + (size_t(nameBytes) + 7) / 8 * 8;
        if (!detail::safePartName(part.name))
            return bad("part " + std::to_string(i) + ": unsafe file name '" + part.name + "'");
        const std::string partPath = (folder / part.name).string();
        const int fd = ::open(partPath.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0)
            return (errno == ENOENT ? notFound : ioError)(m_path + ": part " + std::to_string(i) +
                                                          " (" + partPath +
                                                          ") is missing: " + std::strerror(errno));
        m_partFds.push_back(fd);
        struct stat st {};
        if (::fstat(fd, &st) != 0) return ioError(partPath + ": fstat failed");
        if (uint64_t(st.st_size) != part.fileBytes)
            return bad("part " + std::to_string(i) + " (" + partPath + ") has " +
                       std::to_string(st.st_size) + " bytes, the index says " +
                       std::to_string(part.fileBytes) + " (truncated or from another build)");
        uint8_t hb[kHybonHeaderBytes];
        if (::pread(fd, hb, sizeof hb, 0) != ssize_t(sizeof hb) ||
            getAt<uint64_t>(hb, kPartMagic) != kHybonPartMagic ||
            getAt<uint64_t>(hb, kPartChecksum) != checksum64(hb, kPartChecksum))
            return bad("part " + std::to_string(i) + " (" + partPath +
                       ") has no valid part header");
        if (getAt<uint32_t>(hb, kPartIndex) != i || getAt<uint32_t>(hb, kPartCount) != h.parts ||
            getAt<uint64_t>(hb, kPartBuildId) != h.buildId ||
            getAt<uint64_t>(hb, kPartFileBytes) != part.fileBytes)
            return bad("part " + std::to_string(i) + " (" + partPath +
                       ") belongs to another build or another place in it");
        m_parts.push_back(std::move(part));
    }
    if (at != table.size()) return bad("trailing bytes after the part table");
    return Status::Ok();
}

}  // namespace vs::io
