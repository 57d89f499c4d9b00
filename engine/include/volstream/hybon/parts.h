// A HYBON build in parts (issue 19, `mpirun -n N volstream hybon build`): N processes each build
// one slab of brick layers into their own part file, and part 0 builds the levels above them and
// writes the index (docs/FORMATS.md "HYBON stores in parts"). Nothing here talks to other
// processes: the caller moves the bytes (the halo slices, the shares, the records) between them,
// so the same steps run under MPI or in one process (the tests do both).
//
// The split: ranks own consecutive brick layers of level `top`, and so the layers below them at
// every finer level. Each rank reads its own level-0 slices and gets from its neighbours the
// halo slices its windows need (the filter's taps at every level up to top and the bricks' one
// slice of overlap), builds levels 0..top with the single-process builder's windows and kernels
// in global coordinates, and cuts only its own bricks; so every slice it computes is the one the
// single-process build computes, from the same samples in the same order. Part 0 then builds the
// levels above top from every rank's level-top slices, collapses the whole tree from every
// rank's brick summaries, and writes the index last.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "volstream/core/status.h"
#include "volstream/core/types.h"
#include "volstream/hybon/builder.h"
#include "volstream/io/hybon_format.h"
#include "volstream/io/volume_source.h"

namespace vs {
class ClContext;
}

namespace vs::hybon {

/// Level-0 slices [z0, z0 + nz) as a build reads them: float32 samples into `f` and, where
/// level 0 is kept native (nativeBytes > 0), the input's own samples into `native`.
using Level0Reader = std::function<Status(int64_t z0, int64_t nz, float* f, uint8_t* native)>;
struct Level0Input {
    Level0Reader read;
    size_t nativeBytes = 0;  ///< bytes of one native sample, 0 when level 0 is not kept native
};
/// How buildHybon(ctx, source, ...) reads `source`: sets options' spacing, origin and level-0
/// type from it and returns the reader (any z order, any slab: the reader's own slab reads).
Level0Input level0Input(io::VolumeSource& source, BuildOptions& options);

/// How a build in parts splits the volume among `ranks` processes.
struct PartLayout {
    uint32_t top = 0;             ///< levels 0..top are built by the ranks
    std::vector<int64_t> bounds;  ///< ranks + 1 boundaries, in brick layers of level top
    struct Share {
        int64_t ownLo = 0, ownHi = 0;    ///< level-0 slices read from the input
        int64_t needLo = 0, needHi = 0;  ///< level-0 slices its windows need (halos included)
        std::vector<int64_t> layerLo, layerHi;  ///< per level 0..top: the brick layers it cuts
        std::vector<int64_t> firstSlice;        ///< per level 0..top: its window's first slice
        int64_t topLo = 0, topHi = 0;           ///< its own slices of level top (sent to part 0)
    };
    std::vector<Share> shares;  ///< per rank
    int ranks() const { return int(shares.size()); }
};
/// The split: the level `top` whose brick layers, split among the ranks with halos within the
/// neighbouring slabs, give the shortest build by a cost model: the slowest rank's slab plus
/// rank 0's serial work on the levels above top ((1/8)^(top+1) · 8/7 of the whole). Fails when
/// the volume has fewer level-0 brick layers than ranks.
Result<PartLayout> planParts(const Dims3& dims, const BuildOptions& options, int ranks);

/// One rank's part of a build in parts. Steps, in order, each collective in the caller's sense
/// (every rank does it before any goes on): buildSlab on every rank; part 0's buildTop with every
/// rank's share(); finishPart on every rank with its records from buildTop; part 0's writeIndex.
/// A PartBuild destroyed before finishPart leaves no file.
class PartBuild {
  public:
    /// `partPath`: this rank's part file; `options` as validateBuildOptions accepts them.
    static Result<std::unique_ptr<PartBuild>> create(ClContext& ctx, const Dims3& dims,
                                                     const BuildOptions& options,
                                                     const PartLayout& layout, int rank,
                                                     const std::string& partPath);
    ~PartBuild();
    PartBuild(const PartBuild&) = delete;
    PartBuild& operator=(const PartBuild&) = delete;

    /// Builds levels 0..top over this rank's share: `read` is asked for the level-0 slices
    /// [needLo, needHi) in order (its own ones and the halos its caller got from the neighbours).
    Status buildSlab(const Level0Reader& read, size_t nativeBytes);
    /// What part 0 needs of this rank: its bricks' summaries, sample counts and level-top slices.
    std::vector<uint8_t> share() const;
    /// Part 0, with every rank's share (index r: rank r's): builds the levels above top into
    /// part 0 and collapses the tree. Returns, per part, the records whose payloads it holds.
    Result<std::vector<std::vector<io::HybonRecord>>> buildTop(
        const std::vector<std::vector<uint8_t>>& shares);
    /// The same one share at a time, so that part 0 holds one rank's level-top slices at once:
    /// addShare for rank 0, 1, ... in order, then endTop.
    Status addShare(int rank, const std::vector<uint8_t>& share);
    Result<std::vector<std::vector<io::HybonRecord>>> endTop();
    /// Every rank, with its records from buildTop: squeezes out payloads the index does not
    /// keep, writes the part header and renames the part into place (offsets updated).
    Status finishPart(std::vector<io::HybonRecord>& records, uint64_t buildId);
    /// The part file's bytes after finishPart.
    uint64_t partBytes() const;
    /// Part 0, with every part's records (from finishPart) and file: writes the index at `out`.
    Status writeIndex(const std::string& out,
                      const std::vector<std::vector<io::HybonRecord>>& parts,
                      const std::vector<io::HybonPart>& files, uint64_t buildId);
    /// Part 0 after buildTop: the whole store's summary (storeBytes once the index is written).
    const BuildSummary& summary() const;

  private:
    struct Impl;
    explicit PartBuild(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> m;
};

}  // namespace vs::hybon
