// The .dtht store's byte layout: header, set table, per-set branch-on-need octree directories and
// leaf payloads (list or array), with a streaming writer and a pread-based reader.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/io/atomic_file.h"
#include "volstream/io/codec.h"

namespace vs::io {

class RandomAccessFile;

inline constexpr uint64_t kDthtMagic = 0x3130544854445356ull;  ///< "VSDTHT01" little endian
/// Version 2 added quantized values (DthtValueCoding); version 3 codes a set's leaves in frames
/// of whole leaves with varint leaf records (docs/FORMATS.md). Versions 1 and 2 still read.
inline constexpr uint32_t kDthtVersion = 3;
inline constexpr uint32_t kDthtOldestVersion = 1;
inline constexpr size_t kDthtHeaderBytes = 256;
inline constexpr size_t kDthtSetEntryBytes = 40;
/// Versions 1 and 2: the fixed leaf record of their per-leaf layout.
inline constexpr size_t kDthtLeafRecordBytes = 32;
/// Version 3: one frame record (leaves, stored bytes, raw bytes, flags, XXH3-64).
inline constexpr size_t kDthtFrameRecordBytes = 24;
/// Frame flag: stored without the store's codec (it did not shrink the frame, or codec none).
inline constexpr uint32_t kDthtFrameUncoded = 1;
/// A frame takes whole leaves until it holds at least this much raw stream: one codec frame for
/// most sets, a bounded buffer for the largest.
inline constexpr uint64_t kDthtFrameRawBytes = uint64_t(1) << 20;

/// What a stored set holds. Values are part of the file format.
enum class DthtSetKind : uint8_t {
    kActive = 0,   ///< A(t, k): voxels whose represented value c_t is in bin k (keyframes only)
    kForward = 1,  ///< arrow t -> t+1: voxels of A(t+1, k) not in A(t, k) with the same value
    kReverse = 2,  ///< arrow t+1 -> t: voxels of A(t, k) not in A(t+1, k) with the same value
};
inline constexpr int kDthtSetKinds = 3;
const char* dthtSetKindName(DthtSetKind kind);

/// How one leaf brick's voxels are laid out. Values are part of the file format.
enum class DthtLeafEncoding : uint8_t {
    /// count local indices (u16 if the brick has <= 65536 voxels, else u32), then values;
    /// quantized stores keep each index but the first as the gap (index − previous − 1)
    kList = 0,
    kBitmask =
        1,  ///< ceil(n/8) bytes of presence bits (bit i of byte i/8), then values in index order
    kDense = 2,  ///< every voxel of the brick present: n values
};
/// Versions 1 and 2: set in the encoding byte when the leaf is stored without the store's codec
/// (it did not help). Version 3 keeps this per frame (kDthtFrameUncoded); the bit must be clear.
inline constexpr uint8_t kDthtLeafUncompressed = 0x80;
/// Set in the encoding byte of a quantized store's leaf whose codes are all 0 (no escapes): the
/// codes are not stored.
inline constexpr uint8_t kDthtLeafZeroCodes = 0x40;

/// How leaf values are stored. Values are part of the file format.
enum class DthtValueCoding : uint8_t {
    kFloat32 = 0,    ///< the represented values as float32 (exact)
    kQuantized = 1,  ///< per-bin integer codes of a DthtQuantizer (error-bounded), see below
};

/// One payload file of a store built by several processes (issue 19): the steps [firstStep,
/// firstStep + steps) and the arrows leaving them live in the file `name` (relative to the
/// index's folder). Each part starts with a keyframe.
struct DthtPart {
    int64_t firstStep = 0, steps = 0;
    uint64_t fileBytes = 0;
    uint64_t buildId = 0;  ///< the build's random id, also in the part's own header
    std::string name;
};
inline constexpr uint64_t kDthtPartMagic = 0x5452415054445356ull;  ///< "VSDTPART" little endian
inline constexpr size_t kDthtPartHeaderBytes = 64;

/// Store-wide parameters (the header).
struct DthtHeader {
    uint32_t version = kDthtVersion;  ///< as read (a writer always writes kDthtVersion)
    Dims3 dims;
    int32_t brick = 32;   ///< B, leaf bricks are B^3 (edge bricks smaller)
    int32_t bins = 100;   ///< b equal-width bins over [rangeMin, rangeMax]
    int64_t steps = 0;    ///< τ
    double lambda = 0.0;  ///< error bound as a fraction of the range
    double rangeMin = 0.0, rangeMax = 0.0;
    Codec codec = Codec::kNone;
    int64_t keyframeInterval = 0;  ///< 0 = first step only, 1 = every step, K = every K steps
    double listThreshold = 0.0;    ///< leaves with more than this fraction active were arrays
    std::array<double, 3> spacing{1, 1, 1};
    std::array<double, 3> origin{0, 0, 0};
    int64_t nonFinite = 0;  ///< non-finite input samples, stored as background (never active)
    DthtValueCoding valueCoding = DthtValueCoding::kFloat32;
    /// kQuantized: the codec's share of the bound, absolute (|f − ĉ| <= tolerance where a voxel
    /// was updated); 0 for kFloat32.
    double tolerance = 0.0;
    /// Empty: every set lies in the store's own file. Else the payload files, in step order,
    /// covering every step; each part's first step is a keyframe.
    std::vector<DthtPart> parts;

    Dims3 brickGrid() const;
    int64_t brickCount() const { return brickGrid().count(); }
    /// Keyframes: step 0, every keyframeInterval-th step, and each part's first step.
    bool isKeyframe(int64_t t) const;
    /// The nearest keyframe at or before t.
    int64_t keyframeAtOrBefore(int64_t t) const;
    /// The part holding step t's active sets and the arrows t -> t+1 and back (0 when single).
    size_t partOf(int64_t t) const;
    /// The voxel box of brick `index` (linear in the brick grid, x fastest).
    Box3 brickBox(int64_t index) const;
};

/// One entry of the set table: where set (kind, t, bin) lies. Empty sets have bytes == 0.
struct DthtSetEntry {
    uint64_t offset = 0;  ///< file offset of the set's first leaf payload
    uint64_t bytes = 0;   ///< leaf payloads plus directory, contiguous
    uint64_t voxels = 0;
    uint32_t leaves = 0;
    uint32_t dirBytes = 0;  ///< the directory is the last dirBytes of the region
    uint64_t dirChecksum = 0;
};

/// One decoded leaf: the brick and its (local index, value) pairs in increasing index order.
struct DthtLeaf {
    int64_t brick = 0;
    std::vector<uint32_t> index;  ///< local, x fastest within the brick's own extent
    std::vector<float> value;
};

/// The deterministic per-value quantizer of kQuantized stores. Bin k (of the store's equal-width
/// bins) is cut into `subcells()` equal cells of width 2·tolerance or less; a value of bin k is
/// represented by the centre of its cell, so it stays in bin k and within tolerance of the value.
/// A value is coded by its cell in its bin (a small integer), decoded from (bin, code) alone: the
/// same value decodes to the same float in every set that holds it (active sets and both arrows),
/// which a block transform such as zfp cannot promise (it decodes a value from its whole block).
/// Values the grid cannot represent bit for bit travel as an escape code plus the exact float.
class DthtQuantizer {
  public:
    /// kInvalidArgument when tolerance is not finite and > 0, or too small for 2^30 cells a bin.
    static Result<DthtQuantizer> make(double rangeMin, double rangeMax, int bins, double tolerance);
    /// The quantizer of a kQuantized header.
    static Result<DthtQuantizer> fromHeader(const DthtHeader& h) {
        return make(h.rangeMin, h.rangeMax, h.bins, h.tolerance);
    }
    uint32_t subcells() const { return m_cells; }
    /// Bytes of one code: 1, 2 or 4 (the cells of a bin plus the escape code).
    uint32_t codeBytes() const { return m_codeBytes; }
    uint32_t escapeCode() const { return m_cells; }
    /// The cell of v in bin `bin` (clamped into the bin's cells).
    uint32_t cellOf(float v, int bin) const;
    /// The centre of cell `code` of bin `bin`, as float32.
    float centre(uint32_t code, int bin) const;
    /// centre(cellOf(v, bin), bin) when it is v bit for bit, else escapeCode().
    uint32_t encode(float v, int bin) const {
        const uint32_t q = cellOf(v, bin);
        return centre(q, bin) == v ? q : m_cells;
    }

  private:
    double m_lo = 0, m_binWidth = 0, m_cellWidth = 0;
    uint32_t m_cells = 1, m_codeBytes = 1;
};

/// Leaf payload bytes (before the codec) for `count` of `brickVoxels` active, per encoding, with
/// float32 values (valueBytes 4) or codes of valueBytes each; escaped values add 4 bytes each.
uint64_t dthtLeafRawBytes(DthtLeafEncoding enc, uint64_t count, uint64_t brickVoxels,
                          uint32_t valueBytes = 4);

/// The branch-on-need octree over the brick grid: each axis of a node splits at the largest power
/// of two below its size. Returns the linear brick indices in depth-first (file) order.
std::vector<int64_t> bonBrickOrder(const Dims3& brickGrid);
/// The depth-first child-mask bytes of the octree holding exactly the bricks `present` (indexed
/// by linear brick index); empty subtrees have no node. Empty when nothing is present.
std::vector<uint8_t> bonEncodeMasks(const Dims3& brickGrid, const std::vector<bool>& present);
/// Inverse of bonEncodeMasks: the present bricks in depth-first order; kCorrupt on bad masks.
Result<std::vector<int64_t>> bonDecodeMasks(const Dims3& brickGrid, std::span<const uint8_t> masks);

/// Writes a .dtht. Leaves are added in any interleaving of sets (a builder walks bricks, not
/// sets); each set's leaves stay in memory until flush(), which writes every open set contiguously
/// (one pread reads a set back). The set table and header are written at commit().
class DthtWriter {
  public:
    /// header.listThreshold: a leaf with more than this fraction of its voxels active is an array.
    /// kQuantized: values are coded losslessly (escaped where off the grid), so a reader returns
    /// exactly the floats given to addLeaf; a builder passes values it represented on the grid.
    static Result<std::unique_ptr<DthtWriter>> create(const std::string& path,
                                                      const DthtHeader& header);
    /// A part file of a multi-file store: only the sets of steps [part.firstStep,
    /// part.firstStep + part.steps) (arrows leaving them included) may be added; commit() writes
    /// the part's 64-byte header instead of the store's header and set table, and the caller
    /// takes table() into the index (writeDthtIndex). `header` is the whole store's.
    static Result<std::unique_ptr<DthtWriter>> createPart(const std::string& path,
                                                          const DthtHeader& header,
                                                          uint32_t partIndex, const DthtPart& part);
    /// Adds one leaf of set (kind, t, bin). Within a set, bricks come in bonBrickOrder order and
    /// `index` is strictly increasing. A set must be complete at the flush() after its first leaf.
    Status addLeaf(DthtSetKind kind, int64_t t, int bin, int64_t brick,
                   std::span<const uint32_t> index, std::span<const float> value);
    /// Writes every open set (frames then directory) and forgets them.
    Status flush();
    /// The raw stream a frame gathers before it is cut (default kDthtFrameRawBytes; 1 puts every
    /// leaf in a frame of its own). Any value gives a valid store; tests vary it.
    void setFrameTarget(uint64_t rawBytes) { m_frameTarget = rawBytes > 0 ? rawBytes : 1; }
    /// Flushes, writes the set table, patches the header and renames onto the final path (a
    /// part: patches its header and renames).
    Status commit();
    /// The set table so far (3·τ·b entries; a part fills only its own steps' entries).
    const std::vector<DthtSetEntry>& table() const { return m_table; }

    const DthtHeader& header() const { return m_header; }
    /// Stored bytes (leaves + directories, after the codec) and voxels per set kind so far.
    std::array<uint64_t, kDthtSetKinds> bytesByKind{};
    std::array<uint64_t, kDthtSetKinds> voxelsByKind{};
    /// Leaves written per DthtLeafEncoding.
    std::array<uint64_t, 3> leavesByEncoding{};
    uint64_t fileBytes() const { return m_file->size(); }
    /// Bytes held by open sets (the writer's buffer: raw leaf streams until flush codes them).
    uint64_t bufferedBytes() const { return m_buffered; }

  private:
    struct OpenSet {
        DthtSetKind kind;
        int64_t t;
        int bin;
        int64_t lastPos = -1;
        uint64_t voxels = 0;
        std::vector<uint8_t> payload;   // the leaves' raw stream, coded in frames by flush()
        std::vector<uint8_t> records;   // varint leaf records
        std::vector<uint64_t> leafRaw;  // raw bytes per leaf, where frames may be cut
        std::vector<int64_t> bricks;
    };
    DthtWriter(std::unique_ptr<AtomicFileWriter> file, const DthtHeader& header);
    size_t entryIndex(DthtSetKind kind, int64_t t, int bin) const;

    std::optional<DthtPart> m_part;  // a part file: the steps it may hold
    uint32_t m_partIndex = 0;

    std::unique_ptr<AtomicFileWriter> m_file;
    DthtHeader m_header;
    Dims3 m_grid;
    std::vector<DthtSetEntry> m_table;
    std::vector<int64_t> m_order;  // brick -> position in depth-first order
    std::unordered_map<size_t, OpenSet> m_open;
    uint64_t m_buffered = 0;
    uint64_t m_frameTarget = kDthtFrameRawBytes;
    std::vector<uint8_t> m_scratch, m_raw;
    std::optional<DthtQuantizer> m_quant;
    std::vector<float> m_escaped;
};

/// The set table's bytes (kDthtSetEntryBytes an entry: u64 offset, u64 bytes, u64 voxels, u32
/// leaves, u32 dirBytes, u64 directory checksum), and back; what a store's table and a part's
/// table sent to the index writer are made of.
std::vector<uint8_t> encodeSetTable(const std::vector<DthtSetEntry>& entries);
std::vector<DthtSetEntry> decodeSetTable(std::span<const uint8_t> bytes);

/// Writes the index of a multi-file store at `path`: `header` (with its parts, each part's
/// fileBytes as committed) and the set table merged from every part's table() (an entry is
/// taken from the part that filled it; two parts filling one entry is an error).
Status writeDthtIndex(const std::string& path, const DthtHeader& header,
                      const std::vector<std::vector<DthtSetEntry>>& partTables);
/// The part file name of part `index` of build `buildId` for the index at `path`:
/// "NAME.d/part-K-ID" relative to the index's folder, where NAME is the index's file name.
std::string dthtPartName(const std::string& path, uint32_t index, uint64_t buildId);

/// Reads a .dtht with pread; thread-safe (readSet/decodeSet may run on several threads at once).
class DthtReader {
  public:
    /// Validates the header and loads the set table; every inconsistency is a kCorrupt naming it.
    static Result<std::shared_ptr<DthtReader>> open(const std::string& path);
    ~DthtReader();

    const DthtHeader& header() const { return m_header; }
    const std::string& path() const { return m_path; }
    /// Bytes of the store: its file, or the index plus every part.
    uint64_t fileBytes() const { return m_fileBytes; }
    /// Set table entry; (kind, t, bin) must be valid (kForward/kReverse: t < steps − 1).
    const DthtSetEntry& entry(DthtSetKind kind, int64_t t, int bin) const;
    bool validSet(DthtSetKind kind, int64_t t, int bin) const;

    /// The raw bytes of one set (one pread); empty for an empty set.
    Result<std::vector<uint8_t>> readSet(DthtSetKind kind, int64_t t, int bin) const;
    /// Reads one set into `out` (entry().bytes bytes), for callers that own the buffer type.
    Status readSetTo(DthtSetKind kind, int64_t t, int bin, void* out) const;
    /// Decodes a set read by readSet: checks the directory and every frame's (versions 1–2:
    /// leaf's) checksum, calls `leaf` once per leaf in depth-first order, frame by frame (a
    /// damaged frame fails after the frames before it were handed out). Errors name the set and
    /// the brick (a frame: its first and last brick).
    Status decodeSet(DthtSetKind kind, int64_t t, int bin, std::span<const uint8_t> bytes,
                     const std::function<void(const DthtLeaf&)>& leaf) const;
    /// "forward arrow 3->4 bin 17" — how messages name a set.
    std::string setName(DthtSetKind kind, int64_t t, int bin) const;

  private:
    DthtReader() = default;
    const RandomAccessFile& fileOf(int64_t t) const;
    std::string m_path;
    std::unique_ptr<RandomAccessFile> m_file;
    std::vector<std::unique_ptr<RandomAccessFile>> m_parts;
    uint64_t m_fileBytes = 0;
    DthtHeader m_header;
    std::vector<DthtSetEntry> m_table;
    std::optional<DthtQuantizer> m_quant;
};

/// Writes a header struct into its 256 fixed bytes (exposed for the format tests).
void dthtEncodeHeader(const DthtHeader& h, uint64_t tableOffset, uint8_t* out);

}  // namespace vs::io
