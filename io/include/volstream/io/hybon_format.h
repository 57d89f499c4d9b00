// The .hybon store's byte layout and geometry (docs/FORMATS.md "HYBON store"): header, brick
// records, branch-on-need node indices, level and brick extents, and the file reader.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/io/codec.h"
#include "volstream/io/hybon_packing.h"

namespace vs::io {

/// "VSHYBON1" read as a little-endian u64.
inline constexpr uint64_t kHybonMagic = 0x314e4f4259485356ull;
/// Version 2 adds the blosc and zfp codecs, the tolerance and the lossless codec of a lossy
/// store. Version 3 packs payloads (io/hybon_packing.h): level 0 in the input's sample type, σ
/// as 16-bit codes. Version 4 keeps the same layout and adds level-0 types kept from the
/// input's native samples (int32, uint32, int64, uint64, float64: hybonKeepsLevel0Native), which
/// a version-3 reader would not know. Version 5 adds stores in parts (`mpirun -n N volstream
/// hybon build`: an index naming part files that hold the payloads; header bytes 216-239, zero
/// in a single file), which a version-4 reader would misread as truncated. Versions 1 and 2 have
/// the same layout with those fields zero (float payloads); all of them are still read.
inline constexpr uint32_t kHybonVersion = 5;
inline constexpr uint32_t kHybonOldestReadVersion = 1;
inline constexpr uint32_t kHybonHeaderBytes = 256;
inline constexpr uint32_t kHybonRecordBytes = 64;
/// The coarse-level histogram code covers [μ − kσ, μ + kσ] with this k.
inline constexpr float kHybonCodeSigmas = 3.0f;

/// Values are part of the file format.
enum class HybonFilter : uint8_t { kBox = 0, kTent = 1, kCubic = 2 };
const char* hybonFilterName(HybonFilter f);
Result<HybonFilter> parseHybonFilter(const std::string& name);

/// Header flags.
enum : uint32_t {
    kHybonHasBackground = 1u << 0,  ///< samples equal to `background` are background
    kHybonHasNormals = 1u << 1,     ///< payloads carry quantized normals after σ
};

/// Brick record flags.
enum : uint16_t {
    kHybonUniform = 1u << 0,     ///< a uniform leaf: no payload, (mu, sigma) cover its subtree
    kHybonBackground = 1u << 1,  ///< every voxel of its subtree is background: no payload
    kHybonRawPayload = 1u << 2,  ///< stored uncompressed (compression did not pay)
    /// A lossy store's brick kept with the header's losslessCodec: it holds NaN (background) or
    /// the lossy codec missed the tolerance on one of its voxels.
    kHybonLosslessPayload = 1u << 3,
};

/// The fixed-size header at offset 0 (kHybonHeaderBytes on disk, little endian).
struct HybonHeader {
    uint32_t version = kHybonVersion;
    Dims3 dims;               ///< level-0 extent
    uint32_t levels = 1;      ///< levels 0 .. levels-1; the last is 1x1x1
    uint32_t brickSize = 32;  ///< B
    HybonFilter filter = HybonFilter::kBox;
    Codec codec = Codec::kNone;
    /// Of a lossy store (codec zfp): the codec of bricks flagged kHybonLosslessPayload.
    Codec losslessCodec = Codec::kNone;
    uint32_t flags = 0;
    double valueMin = 0.0;  ///< global range of the finite, non-background samples
    double valueMax = 0.0;
    double background = 0.0;  ///< meaningful with kHybonHasBackground
    double epsilon = 0.0;     ///< uniform-compression threshold on σ
    float codeSigmas = kHybonCodeSigmas;
    uint64_t recordCount = 0;
    uint64_t indexOffset = 0;    ///< where the record array starts
    uint64_t indexChecksum = 0;  ///< XXH3 of the record array bytes
    uint64_t nonFiniteSamples = 0;
    uint64_t backgroundSamples = 0;
    std::array<double, 3> spacing{1.0, 1.0, 1.0};
    std::array<double, 3> origin{0.0, 0.0, 0.0};
    /// Of a lossy store: every decoded μ and σ lies within this of the exact value (data units);
    /// 0 for a lossless store.
    double tolerance = 0.0;
    /// Version 3: how payloads are packed (io/hybon_packing.h). Level 0's samples are
    /// raw * level0Scale + level0Offset of `level0Type`; float32 keeps the float layout.
    ScalarType level0Type = ScalarType::kFloat32;
    double level0Scale = 1.0;
    double level0Offset = 0.0;
    HybonSigmaForm sigmaForm = HybonSigmaForm::kFloat32;
    /// Version 5, a store in parts: the part files (0 for a single file), the bytes and XXH3 of
    /// the part table that follows the record array, and the build's random id (also in every
    /// part's header). Records then name their part in reserved[0] and their offset is in it.
    uint32_t parts = 0;
    uint32_t partTableBytes = 0;
    uint64_t partTableChecksum = 0;
    uint64_t buildId = 0;

    bool hasNormals() const { return (flags & kHybonHasNormals) != 0; }
};

/// One brick (or collapsed subtree) of the index: fixed 64 bytes, sorted by (level, nodeIndex).
struct HybonRecord {
    uint64_t nodeIndex = 0;    ///< branch-on-need index within its tree (see hybonNodeIndex)
    uint64_t offset = 0;       ///< payload offset in the file (0 when there is none)
    uint64_t storedBytes = 0;  ///< payload bytes on disk
    uint64_t checksum = 0;     ///< XXH3 of the stored payload bytes
    uint32_t code = 0;         ///< 32-bit histogram code
    uint16_t level = 0;
    uint16_t flags = 0;
    float min = 0.0f;  ///< min / max of μ over the stored voxels (incl. overlap)
    float max = 0.0f;
    float mu = 0.0f;  ///< mean and σ of every level-0 sample of the subtree's extent
    float sigma = 0.0f;
    /// reserved[0]: in a store in parts, the part holding the payload; else 0. reserved[1]: 0.
    uint32_t reserved[2] = {0, 0};
    uint32_t part() const { return reserved[0]; }

    bool hasPayload() const { return (flags & (kHybonUniform | kHybonBackground)) == 0; }
};
static_assert(sizeof(HybonRecord) == kHybonRecordBytes, "HybonRecord is the on-disk record");

// --- Geometry ------------------------------------------------------------------------------------

/// ceil(d / 2) per axis.
Dims3 hybonHalf(const Dims3& d);
/// The number of levels: until every axis is 1.
uint32_t hybonLevelCount(const Dims3& dims);
/// Level `level`'s extent.
Dims3 hybonLevelDims(const Dims3& dims, uint32_t level);
/// Bricks per axis at a level: ceil(levelDims / B).
Dims3 hybonBrickGrid(const Dims3& dims, uint32_t level, uint32_t brickSize);
/// The finest level whose brick grid is 1x1x1: the root of the branch-on-need tree. Levels above
/// it are a chain of single bricks (node index 1 each).
uint32_t hybonRootLevel(const Dims3& dims, uint32_t brickSize);
/// The voxels a brick stores: [b*B, min(dims, (b+1)*B + 1)) per axis (one voxel of overlap).
Box3 hybonBrickBox(const Dims3& levelDims, int64_t bx, int64_t by, int64_t bz, uint32_t brickSize);

/// Thesis Fig. 4.5 in 3D: the root is 1; a child's index is parent * 8 + c with
/// c = cx + 2 cy + 4 cz, so parent = index / 8 and child = index % 8. At levels above the root
/// level every brick is index 1.
uint64_t hybonNodeIndex(uint32_t level, uint32_t rootLevel, int64_t bx, int64_t by, int64_t bz);
/// The inverse: brick coordinates of `index` at `level`. False when it is malformed.
bool hybonNodeCoords(uint64_t index, uint32_t level, uint32_t rootLevel, int64_t* bx, int64_t* by,
                     int64_t* bz);

/// The code of span [lo, hi] over the range: bit k set where the span meets bin k of 32 equal
/// bins. A span outside the range sets the nearest end bin; an empty span (lo > hi) gives 0.
uint32_t hybonHistogramCode(double lo, double hi, double rangeMin, double rangeMax);

// --- Bytes ---------------------------------------------------------------------------------------

/// The header's 256 bytes (including its own XXH3 in the last 8).
std::vector<uint8_t> encodeHybonHeader(const HybonHeader& h);
/// Parses and validates (magic, version, checksum, sizes); `what` names the file in errors.
Result<HybonHeader> decodeHybonHeader(const uint8_t* bytes, size_t n, const std::string& what);

/// Payload layout of one brick, z-plane by z-plane: μ (float32, x fastest) of the plane, then its
/// σ (not at level 0), then its normals (uint16 per voxel) when the store has them.
uint64_t hybonPayloadBytes(const Box3& box, uint32_t level, bool normals);

/// The zfp form of a raw payload of a brick of `shape` (hybonPayloadBytes layout): μ, then σ
/// (above level 0), each as one zfp field at absolute `tolerance`, then the normals (zstd), each
/// section preceded by its u32 byte count. Returns false (and leaves `out` as it was) when the
/// brick cannot be coded within the tolerance: it holds a non-finite μ or σ (background), or a
/// decoded voxel misses the bound (checked with decodeHybonZfpPayload itself).
Result<bool> encodeHybonZfpPayload(const uint8_t* raw, const Dims3& shape, uint32_t level,
                                   bool normals, double tolerance, std::vector<uint8_t>& out);
/// The inverse into the raw layout (`outBytes` = its size); σ is clamped at 0. kCorrupt on any
/// inconsistency.
Status decodeHybonZfpPayload(const uint8_t* src, size_t n, const Dims3& shape, uint32_t level,
                             bool normals, double tolerance, uint8_t* out, size_t outBytes);

/// Quantized normals (u16 per voxel, with header flag kHybonHasNormals): the unit gradient of μ
/// as round(θ / π · 254) << 8 | round((φ + π) / 2π · 256) mod 256, θ = acos(n.z), φ = atan2(n.y,
/// n.x); kHybonNoNormal for background voxels and zero gradients. Worst-case error about 0.8°.
inline constexpr uint16_t kHybonNoNormal = 0xFFFF;
uint16_t hybonEncodeNormal(double nx, double ny, double nz);
/// The unit vector of a code; false (and no output) for kHybonNoNormal.
bool hybonDecodeNormal(uint16_t code, double* nx, double* ny, double* nz);

/// "level 2 brick (3,0,1) #node 77" for messages.
std::string hybonBrickName(const HybonRecord& r, uint32_t rootLevel);

// --- Stores in parts (version 5; docs/FORMATS.md "HYBON stores in parts") ------------------------
/// "VSHYPART" read as a little-endian u64: the magic of a part file's 256-byte header.
inline constexpr uint64_t kHybonPartMagic = 0x5452415059485356ull;
/// One part file of a store in parts, as the index names it.
struct HybonPart {
    uint64_t fileBytes = 0;  ///< the part file's size
    std::string name;        ///< relative to the index's folder: "NAME.d/part-K-ID"
};
/// The part file name of part `index` of build `buildId` for the index at `path`.
std::string hybonPartName(const std::string& indexPath, uint32_t index, uint64_t buildId);
/// A part file's header: magic, version, part index, part count, build id, file bytes, XXH3.
std::vector<uint8_t> encodeHybonPartHeader(uint32_t index, uint32_t parts, uint64_t buildId,
                                           uint64_t fileBytes);
/// Writes the index of a store in parts at `path` (under a temporary name, renamed when
/// complete): `header` (its parts and build id set here), the records (sorted here; each
/// names its part in reserved[0], its offset within it) and the part table.
Status writeHybonIndex(const std::string& path, HybonHeader header,
                       std::vector<HybonRecord> records, uint64_t buildId,
                       const std::vector<HybonPart>& parts);

/// An open store file: header and index in memory, payloads read with pread. Thread-safe. A
/// store in parts opens its index and every part file, each checked (size, header, build id)
/// before any record is used.
class HybonFile {
  public:
    static Result<std::unique_ptr<HybonFile>> open(const std::string& path);
    ~HybonFile();
    HybonFile(const HybonFile&) = delete;
    HybonFile& operator=(const HybonFile&) = delete;

    const std::string& path() const { return m_path; }
    const HybonHeader& header() const { return m_header; }
    uint32_t rootLevel() const { return m_rootLevel; }
    /// Bytes of the store: its file, or its index plus every part.
    uint64_t fileBytes() const { return m_fileBytes; }
    /// The part files of a store in parts (empty for a single file).
    const std::vector<HybonPart>& parts() const { return m_parts; }
    const std::vector<HybonRecord>& records() const { return m_records; }

    /// The record of (level, nodeIndex), or -1 (binary search: the lookup table).
    int64_t find(uint32_t level, uint64_t nodeIndex) const;
    /// The decoded payload of record `i` in the float layout (hybonPayloadBytes of its box),
    /// unpacked from the store's packing. Corrupt names the brick.
    Status readPayload(size_t i, void* out, uint64_t outBytes) const;
    /// The payload of record `i` as the store packs it (HybonPacking's plane-by-plane layout,
    /// before any codec): a native level 0's own samples, for instance. kInvalidArgument for a
    /// brick a lossy codec coded (it has only the float layout).
    Status readPacked(size_t i, std::vector<uint8_t>& packed) const;
    const HybonPacking& packing() const { return m_packing; }

  private:
    HybonFile() = default;
    /// Record `i`'s stored bytes, checksum checked, with the codec they are in, the brick's box
    /// and level, and its name for messages.
    struct Stored {
        std::vector<uint8_t> bytes;
        Codec codec = Codec::kNone;
        Box3 box;
        uint32_t level = 0;
        std::string name;
    };
    Result<Stored> readStored(size_t i) const;
    /// Stored bytes (consumed) in `codec` to the packed plane-by-plane layout.
    Status storedToPacked(std::vector<uint8_t>& stored, Codec codec, const Box3& box,
                          uint32_t level, std::vector<uint8_t>& packed) const;
    Status openParts();

    std::string m_path;
    int m_fd = -1;
    std::vector<int> m_partFds;  // a store in parts: one per part, records' reserved[0] indexes
    std::vector<HybonPart> m_parts;
    HybonHeader m_header;
    HybonPacking m_packing;
    uint32_t m_rootLevel = 0;
    uint64_t m_fileBytes = 0;
    std::vector<HybonRecord> m_records;
};

class AtomicFileWriter;

/// Writes a store: payloads first (as bricks complete, in any order), then the sorted index and
/// the header, all under a temporary name renamed on finish(). Not thread-safe.
class HybonWriter {
  public:
    static Result<std::unique_ptr<HybonWriter>> create(const std::string& path);
    ~HybonWriter();
    HybonWriter(const HybonWriter&) = delete;
    HybonWriter& operator=(const HybonWriter&) = delete;

    /// Reserves `bytes` for a payload that arrives piece by piece in file order (z-planes of an
    /// uncompressed brick); returns the slot. The checksum is computed as the pieces arrive.
    uint64_t reserve(uint64_t bytes);
    /// Writes the next `n` bytes of slot `slot`.
    Status writeNext(uint64_t slot, const void* data, size_t n);
    /// Closes a slot whose bytes are all written: its offset and checksum.
    Result<std::pair<uint64_t, uint64_t>> finishSlot(uint64_t slot);
    /// Appends a whole payload; returns its offset.
    Result<uint64_t> append(const void* data, size_t n);
    /// Appends `bytes` from a background thread (a bounded queue: blocks while more than a few
    /// MiB wait), so writing overlaps the caller's work; returns the offset at once. A write error
    /// is returned by the next appendQueued(), drain() or finish().
    Result<uint64_t> appendQueued(std::vector<uint8_t> bytes);
    /// A buffer for appendQueued() with at least `capacity` bytes reserved, recycled from written
    /// ones (fresh allocations would fault their pages in again); its size and bytes are left as
    /// they were, so resize() it (shrinking or regrowing it costs no zero-fill of reused bytes).
    std::vector<uint8_t> queueBuffer(size_t capacity);
    /// Waits until every queued payload is written; the first write error, if any.
    Status drain();
    /// Payload bytes written so far (including any no record refers to).
    uint64_t payloadBytes() const { return m_end - kHybonHeaderBytes; }

    /// Writes the index (records sorted by level, node index; offsets as returned above) and the
    /// header, and renames onto the final path. Payloads no record refers to (subtrees collapsed
    /// after they were written) are squeezed out by copying the live ones to a second temporary
    /// file first, so the store never carries dead bytes.
    Status finish(HybonHeader header, std::vector<HybonRecord> records);
    /// A part file of a store in parts instead: squeezes out payloads none of `records` (this
    /// part's) refers to, as finish() does, updates their offsets, writes the part header and
    /// renames. The caller takes the records into the index (writeHybonIndex).
    Status finishPart(uint32_t index, uint32_t parts, uint64_t buildId,
                      std::vector<HybonRecord>& records);
    /// The file's size after finish() or finishPart().
    uint64_t finishedBytes() const { return m_finishedBytes; }

  private:
    /// Drains the queue and, where some payloads are dead, copies the live ones of `records`
    /// in file order to a second temporary (offsets updated); returns the file to finish and
    /// the end of its payloads.
    Result<std::pair<AtomicFileWriter*, uint64_t>> compact(std::vector<HybonRecord>& records);
    HybonWriter() = default;
    struct Slot;
    std::unique_ptr<AtomicFileWriter> m_file;
    std::unique_ptr<AtomicFileWriter> m_compacted;
    uint64_t m_end = kHybonHeaderBytes;
    uint64_t m_finishedBytes = 0;
    uint64_t m_nextSlot = 0;
    std::unordered_map<uint64_t, std::unique_ptr<Slot>> m_slots;
    struct Queue;
    std::unique_ptr<Queue> m_queue;  // appendQueued()'s thread, started on first use
};

/// Writes a 4D float32 NRRD (raw, attached header) of `bins` x dims: the full-histogram export.
Status writeHistogramNrrd(const std::string& path, int bins, const Dims3& dims, const float* data);

}  // namespace vs::io
