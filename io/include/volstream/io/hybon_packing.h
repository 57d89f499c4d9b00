// How a HYBON store (version 3) lays a brick's payload on disk before its codec, against the
// float layout every reader works in (hybonPayloadBytes): level 0 in the input's own sample type
// where that is narrower than float32, coarse σ as 16-bit codes with a per-plane step.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"

namespace vs::io {

struct HybonHeader;

/// Values are part of the file format (header byte kOffSigmaForm).
enum class HybonSigmaForm : uint8_t {
    kFloat32 = 0,  ///< σ planes as float32 (versions 1 and 2; lossy stores)
    /// σ planes as u16 codes after a float32 step s: code c < 65534 is σ = c·s, 65534 is +inf,
    /// 65535 NaN; s = (largest finite σ of the plane) / 65533, so |σ̂ − σ| ≤ s / 2 plus the half
    /// ulp of rounding c·s to float32. Since σ ≤ range / 2, that is at most range / 262132:
    /// within DESIGN §3's 1e-5 of the range, and a sixteenth of the finest spacing of the
    /// renderer's (μ, σ) table (64 entries on a quadratic σ axis, first step range / 7938).
    kU16PerPlane = 1,
};

inline constexpr uint16_t kHybonSigmaInf = 65534;
inline constexpr uint16_t kHybonSigmaNaN = 65535;
inline constexpr uint32_t kHybonSigmaSteps = 65533;

/// Whether a level 0 can be packed as `type` from the float32 values the engine computes in
/// (value = raw * scale + offset): the 8- and 16-bit integers, whose every value float32 holds
/// exactly, so the raw value is found again from the float.
bool hybonPacksLevel0As(ScalarType type);
/// Whether a level 0 of `type` is kept as the input's own samples, copied as they are read rather
/// than found again from float32: the 32- and 64-bit integers and float64, which float32 does not
/// hold exactly (integers from 2^24 on, most doubles). The engine still computes in the float32
/// those samples convert to; the store keeps them exactly.
bool hybonKeepsLevel0Native(ScalarType type);
/// Whether a store's level 0 can be of `type` at all: float32, packed or kept native.
bool hybonStoresLevel0As(ScalarType type);

/// The packing of one store: built from its header, shared by the builder (pack) and the reader
/// (unpack). Immutable and thread-safe once made.
class HybonPacking {
  public:
    /// The packing `h` describes; kCorrupt names what does not fit (an unpackable level-0 type, a
    /// non-finite scale).
    static Result<HybonPacking> fromHeader(const HybonHeader& h);

    /// True when the stored layout is the float layout itself, with nothing between it and the
    /// codec (versions 1 and 2): no conversion on either side.
    bool identity() const { return !m_sections && m_level0 == ScalarType::kFloat32 && !m_sigmaU16; }
    /// Version 3: a codec is given the packed payload in sections (every plane's μ, then every
    /// step, σ, normals) rather than plane by plane, so that a section is one kind of sample and
    /// stays aligned for the codec's byte shuffle; an integer level 0's planes go in as the
    /// residuals of a planar predictor (left + up − upleft, modulo the type's width). Stores
    /// without a codec (and raw bricks) keep the plane-by-plane layout, which a builder can write
    /// as planes arrive.
    bool sectionsForCodec() const { return m_sections; }
    /// `packed` (bytes(shape, level)) in sections, into as many bytes at `out`.
    void toSections(const uint8_t* packed, const Dims3& shape, uint32_t level, uint8_t* out) const;
    /// The inverse.
    void fromSections(const uint8_t* sections, const Dims3& shape, uint32_t level,
                      uint8_t* packed) const;
    /// The element size a shuffling codec is given: level 0's sample size, 4 above it.
    size_t codecElementSize(uint32_t level) const;
    /// Packed bytes of one z-plane of `n` voxels at `level`.
    uint64_t planeBytes(uint64_t n, uint32_t level) const;
    /// Packed bytes of a brick of `shape`.
    uint64_t bytes(const Dims3& shape, uint32_t level) const;
    /// Level 0 is packed from the input's native samples (hybonKeepsLevel0Native): a level-0
    /// plane is those samples as they are, then the normals; packPlane cannot make it from μ.
    bool level0Native() const { return m_native; }
    /// Bytes of one level-0 sample as stored.
    size_t level0SampleBytes() const { return scalarSize(m_level0); }

    /// One plane of `n` voxels: μ (NaN for background), σ above level 0 (else null), normals when
    /// the store has them (else null) into planeBytes(n, level) bytes at `out`. At level 0 a μ
    /// the level-0 type cannot give back exactly is kInvalidArgument naming the value.
    Status packPlane(uint32_t level, size_t n, const float* mu, const float* sigma,
                     const uint16_t* normals, uint8_t* out) const;
    /// A whole brick in the float layout (hybonPayloadBytes) into bytes(shape, level) at `out`.
    Status pack(const uint8_t* floatLayout, const Dims3& shape, uint32_t level, uint8_t* out) const;
    /// The inverse: `n` packed bytes of a brick of `shape` into its float layout (`outBytes`).
    /// kCorrupt on a size mismatch.
    Status unpack(const uint8_t* packed, size_t n, const Dims3& shape, uint32_t level,
                  uint8_t* floatLayout, size_t outBytes) const;

  private:
    int32_t encodeLevel0(float v) const;  // the raw value, or INT32_MIN where there is none
    /// The parts of one plane of `n` voxels in order (at most 4; unused ones 0).
    std::array<uint64_t, 4> planeParts(uint64_t n, uint32_t level) const;
    void decodeLevel0(const uint8_t* in, size_t n, float* out) const;
    /// The planar predictor on one integer level-0 plane (shape.x x shape.y), or its inverse.
    void predictLevel0(uint8_t* plane, const Dims3& shape, bool undo) const;
    /// toSections (true) or fromSections: one transposition, read one way or the other.
    void transposeSections(const uint8_t* from, const Dims3& shape, uint32_t level, uint8_t* to,
                           bool toSections) const;

    ScalarType m_level0 = ScalarType::kFloat32;
    bool m_native = false;  // hybonKeepsLevel0Native(m_level0)
    double m_scale = 1.0, m_offset = 0.0;
    bool m_sigmaU16 = false;
    bool m_sections = false;
    bool m_normals = false;
    bool m_hasBackground = false;  // background is μ equal to m_background, stored as its raw value
    float m_background = 0.0f;
    int32_t m_backgroundRaw = 0;
    int32_t m_rawMin = 0, m_rawMax = 0;
    /// A scaled level 0: (value, raw) of every raw value, sorted by value, for the inverse.
    std::vector<std::pair<float, int32_t>> m_values;
};

}  // namespace vs::io
