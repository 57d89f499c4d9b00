// The builder's brick cutting: a level's new slices become bricks with one voxel of overlap.
// Layer mode gathers whole brick layers from the window and writes them in large pieces; plane
// mode (when a layer does not fit in the budget) adds every slice to the open layer's bricks.
#include <algorithm>
#include <cstring>

#include "builder_impl.h"
#include "volstream/cl/launch.h"

namespace vs::hybon::detail {

Status Builder::cutSlices(Level& L, int64_t z0, int64_t nz) {
    if (m_layerMode) {
        // A layer is complete once its overlap slice (and the normals' halo) is in.
        const int64_t have = z0 + nz - 1, B = m_opt.brickSize;
        while (L.nextLayer < L.layerHi &&
               std::min<int64_t>((L.nextLayer + 1) * B + normalHalo(m_opt), L.dims.z - 1) <= have)
            VS_RETURN_IF_ERROR(cutLayer(L, L.nextLayer++));
        return Status::Ok();
    }
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const bool native = L.index == 0 && m_nativeBytes;
    // Only the slices of the layers this builder cuts, each layer's overlap slice included.
    const int64_t B = m_opt.brickSize;
    const int64_t from = std::max(z0, L.layerLo * B);
    const int64_t to = std::min(z0 + nz, std::min(L.layerHi * B + 1, L.dims.z));
    for (int64_t z = from; z < to; ++z) {
        const size_t at = static_cast<size_t>(z - L.winZ0) * slice;
        SliceData d;
        d.mu = L.winMu.data() + at;
        d.sigma = L.index > 0 ? L.winSigma.data() + at : nullptr;
        d.native = native ? L.winNative.data() + at * m_nativeBytes : nullptr;
        VS_RETURN_IF_ERROR(cutSlice(L, z, d));
    }
    return Status::Ok();
}

Status Builder::gatherBrick(const Level& L, int64_t layer, int64_t bx, int64_t by,
                            uint8_t* bytes) const {
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const bool sigma = L.index > 0;
    const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
    VS_CHECK(box.lo.z >= L.winZ0 && box.hi.z <= L.winZ0 + L.winCount);
    const size_t w = static_cast<size_t>(box.hi.x - box.lo.x);
    const size_t h = static_cast<size_t>(box.hi.y - box.lo.y);
    const int64_t layerZ0 = layer * int64_t(m_opt.brickSize);
    auto row = [&](int64_t y) { return size_t(y) * size_t(L.dims.x) + size_t(box.lo.x); };
    // Packed payloads gather each plane in the float layout first, then pack it into `bytes`.
    const io::HybonPacking& packing = m_writer->packing();
    if (L.index == 0 && m_nativeBytes) {
        // A native level 0: each plane is the input's own samples, then the normals.
        const size_t es = m_nativeBytes;
        for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
            const size_t zs = static_cast<size_t>(z - L.winZ0) * slice;
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, bytes += w * es)
                std::memcpy(bytes, L.winNative.data() + (zs + row(y)) * es, w * es);
            if (m_opt.normals) {
                const uint16_t* src = m_normals.data() + static_cast<size_t>(z - layerZ0) * slice;
                for (int64_t y = box.lo.y; y < box.hi.y; ++y, bytes += w * 2)
                    std::memcpy(bytes, src + row(y), w * sizeof(uint16_t));
            }
        }
        return Status::Ok();
    }
    const bool pack = m_writer->takesPacked() && !packing.identity();
    std::vector<uint8_t> planeBuf;
    if (pack) planeBuf.resize(w * h * ((sigma ? 8 : 4) + (m_opt.normals ? 2 : 0)));
    for (int64_t z = box.lo.z; z < box.hi.z; ++z) {
        const size_t zs = static_cast<size_t>(z - L.winZ0) * slice;
        float* out = reinterpret_cast<float*>(pack ? planeBuf.data() : bytes);
        for (int plane = 0; plane < (sigma ? 2 : 1); ++plane) {
            const float* src = (plane ? L.winSigma.data() : L.winMu.data()) + zs;
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, out += w)
                std::memcpy(out, src + row(y), w * sizeof(float));
        }
        auto* o16 = reinterpret_cast<uint16_t*>(out);
        if (m_opt.normals) {
            const uint16_t* src = m_normals.data() + static_cast<size_t>(z - layerZ0) * slice;
            for (int64_t y = box.lo.y; y < box.hi.y; ++y, o16 += w)
                std::memcpy(o16, src + row(y), w * sizeof(uint16_t));
        }
        if (pack) {
            const auto* f = reinterpret_cast<const float*>(planeBuf.data());
            const size_t n = w * h;
            VS_RETURN_IF_ERROR(packing.packPlane(
                L.index, n, f, sigma ? f + n : nullptr,
                reinterpret_cast<const uint16_t*>(f + (sigma ? 2 : 1) * n), bytes));
            bytes += packing.planeBytes(n, L.index);
        } else {
            bytes = reinterpret_cast<uint8_t*>(o16);
        }
    }
    return Status::Ok();
}

Status Builder::cutLayer(Level& L, int64_t layer) {
    const size_t n = static_cast<size_t>(L.grid.x * L.grid.y);
    BrickInfo* infos = L.bricks.data() + static_cast<size_t>(layer) * n;
    if (m_opt.normals) VS_RETURN_IF_ERROR(layerNormals(L, layer));
    // Bricks in file order, gathered into one batch up to a chunk size and written at once.
    const size_t chunkCap = static_cast<size_t>(layerChunkBytes(m_opt));
    std::vector<size_t> idx;
    for (size_t i = 0; i < n;) {
        m_chunk.clear();
        idx.clear();
        for (; i < n; ++i) {
            if (infos[i].ownedValid == 0) continue;  // a background leaf: nothing to store
            const int64_t bx = int64_t(i) % L.grid.x, by = int64_t(i) / L.grid.x;
            const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
            const size_t b = static_cast<size_t>(m_writer->payloadBytes(box.size(), L.index));
            if (!idx.empty() && m_chunk.totalBytes() + b > chunkCap) break;
            idx.push_back(i);
            m_chunk.add(b, {box.size(), L.index});
        }
        if (idx.empty()) break;
        m_writer->start(m_chunk);
        // Each brick is sealed (checksummed or encoded) right after its gather, still in cache.
        std::vector<Status> gathered(idx.size());
        parallelFor(*m_pool, idx.size(), [&](size_t begin, size_t end) {
            for (size_t j = begin; j < end; ++j) {
                const int64_t bx = int64_t(idx[j]) % L.grid.x, by = int64_t(idx[j]) / L.grid.x;
                gathered[j] = gatherBrick(L, layer, bx, by, m_chunk.payload(j));
                if (gathered[j].ok()) m_writer->seal(m_chunk, j);
            }
        });
        for (const Status& g : gathered) VS_RETURN_IF_ERROR(g);
        VS_RETURN_IF_ERROR(m_writer->commit(m_chunk));
        for (size_t j = 0; j < idx.size(); ++j) infos[idx[j]].payload = m_chunk.ref(j);
    }
    return Status::Ok();
}

Status Builder::layerNormals(Level& L, int64_t layer) {
    const int64_t B = m_opt.brickSize;
    const int64_t z0 = layer * B, z1 = std::min<int64_t>((layer + 1) * B + 1, L.dims.z);
    VS_CHECK(L.winZ0 <= std::max<int64_t>(0, z0 - 1) &&
             L.winZ0 + L.winCount >= std::min<int64_t>(z1 + 1, L.dims.z));
    const size_t slice = static_cast<size_t>(L.dims.sliceCount());
    const size_t count = static_cast<size_t>(z1 - z0) * slice;
    m_normals.resize(count);
    if (m_normalsOut.size() < count * sizeof(uint16_t)) {
        VS_ASSIGN_OR_RETURN(m_normalsOut, ClBuffer::create(m_ctx, count * sizeof(uint16_t),
                                                           BufferAccess::kWriteOnly));
    }
    VS_ASSIGN_OR_RETURN(
        ClBuffer in, ClBuffer::wrapHost(m_ctx, L.winMu.data(),
                                        static_cast<size_t>(L.winCount) * slice * sizeof(float)));
    VsHybonNormalParams p{};
    p.dimX = static_cast<vs_u32>(L.dims.x);
    p.dimY = static_cast<vs_u32>(L.dims.y);
    p.dimZ = static_cast<vs_u32>(L.dims.z);
    p.winZ0 = static_cast<vs_u32>(L.winZ0);
    p.winCount = static_cast<vs_u32>(L.winCount);
    p.z0 = static_cast<vs_u32>(z0);
    p.slices = static_cast<vs_u32>(z1 - z0);
    p.invSpacingX = static_cast<float>(1.0 / m_opt.spacing[0]);
    p.invSpacingY = static_cast<float>(1.0 / m_opt.spacing[1]);
    p.invSpacingZ = static_cast<float>(1.0 / m_opt.spacing[2]);
    VS_RETURN_IF_ERROR(launch(m_ctx, KernelName{"hybon_normals", "vs_hybon_normals"},
                              NDRange(size_t(L.dims.x), size_t(L.dims.y), size_t(z1 - z0)),
                              NDRange(), in, p, m_normalsOut));
    // A blocking read: the in-order queue also finishes any downsampling launched before.
    return m_normalsOut.download(m_normals.data(), count * sizeof(uint16_t));
}

Status Builder::cutSlice(Level& L, int64_t z, const SliceData& d) {
    const int64_t B = m_opt.brickSize;
    // Slice z belongs to layer z / B; when it starts a layer it is also the overlap slice of the
    // layer before, which it completes.
    const int64_t layer = z / B;
    if (z % B == 0 && z > 0 && L.owns(layer - 1)) {
        VS_RETURN_IF_ERROR(addToLayer(L, layer - 1, d));
        VS_RETURN_IF_ERROR(closeLayer(L));
    }
    if (!L.owns(layer)) return Status::Ok();  // another builder's (a build in parts)
    if (L.layer != layer) openLayer(L, layer);
    VS_RETURN_IF_ERROR(addToLayer(L, layer, d));
    if (z == L.dims.z - 1) VS_RETURN_IF_ERROR(closeLayer(L));
    return Status::Ok();
}

void Builder::openLayer(Level& L, int64_t layer) {
    L.layer = layer;
    L.acc.assign(static_cast<size_t>(L.grid.x * L.grid.y), BrickAcc{});
    const bool stream = m_writer->codec() == io::Codec::kNone;
    L.staging.clear();
    for (int64_t by = 0; by < L.grid.y; ++by)
        for (int64_t bx = 0; bx < L.grid.x; ++bx) {
            const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
            const uint64_t bytes = m_writer->payloadBytes(box.size(), L.index);  // no normals here
            if (stream)
                L.acc[static_cast<size_t>(by * L.grid.x + bx)].stream = m_writer->openStream(bytes);
            else
                L.staging.add(static_cast<size_t>(bytes), {box.size(), L.index});
        }
    if (!stream) m_writer->start(L.staging);
}

Status Builder::addToLayer(Level& L, int64_t layer, const SliceData& d) {
    const float* mu = d.mu;
    const float* sigma = d.sigma;
    // The statistics came from the device (mergePlaneStats); this only moves samples.
    const bool stream = m_writer->codec() == io::Codec::kNone;
    const io::HybonPacking& packing = m_writer->packing();
    const bool pack = m_writer->takesPacked() && !packing.identity();
    for (int64_t by = 0; by < L.grid.y; ++by)
        for (int64_t bx = 0; bx < L.grid.x; ++bx) {
            const Box3 box = io::hybonBrickBox(L.dims, bx, by, layer, m_opt.brickSize);
            const int64_t w = box.hi.x - box.lo.x, h = box.hi.y - box.lo.y;
            const size_t i = static_cast<size_t>(by * L.grid.x + bx);
            BrickAcc& a = L.acc[i];
            // Where this plane goes: the brick's staged payload, or (a stream, or packing) the
            // float plane buffer first.
            uint8_t* dst = stream ? nullptr : L.staging.payload(i) + a.filled;
            float* pm = (stream || pack) ? L.plane.data() : reinterpret_cast<float*>(dst);
            float* ps = pm + w * h;
            for (int64_t y = 0; y < h; ++y) {
                const size_t src = static_cast<size_t>((box.lo.y + y) * L.dims.x + box.lo.x);
                std::memcpy(pm + y * w, mu + src, static_cast<size_t>(w) * sizeof(float));
                if (sigma)
                    std::memcpy(ps + y * w, sigma + src, static_cast<size_t>(w) * sizeof(float));
            }
            const size_t n = static_cast<size_t>(w * h);
            const void* out = pm;
            size_t bytes = n * (sigma ? 2 : 1) * sizeof(float);
            if (d.native) {
                // A native level 0: the plane is the input's own samples, row by row.
                const size_t es = m_nativeBytes;
                uint8_t* packed = stream ? L.packedPlane.data() : dst;
                for (int64_t y = 0; y < h; ++y) {
                    const size_t src = static_cast<size_t>((box.lo.y + y) * L.dims.x + box.lo.x);
                    std::memcpy(packed + size_t(y * w) * es, d.native + src * es, size_t(w) * es);
                }
                bytes = n * es;
                out = packed;
            } else if (pack) {
                bytes = static_cast<size_t>(packing.planeBytes(n, L.index));
                uint8_t* packed = stream ? L.packedPlane.data() : dst;
                VS_RETURN_IF_ERROR(
                    packing.packPlane(L.index, n, pm, sigma ? ps : nullptr, nullptr, packed));
                out = packed;
            }
            a.filled += bytes;
            if (stream) VS_RETURN_IF_ERROR(m_writer->writeStream(a.stream, out, bytes));
        }
    return Status::Ok();
}

Status Builder::closeLayer(Level& L) {
    if (L.layer < 0) return Status::Ok();
    const size_t n = L.acc.size();
    BrickInfo* infos = L.bricks.data() + static_cast<size_t>(L.layer * L.grid.y * L.grid.x);
    if (m_writer->codec() == io::Codec::kNone) {
        for (size_t i = 0; i < n; ++i) {
            VS_ASSIGN_OR_RETURN(infos[i].payload,
                                m_writer->closeStream(L.acc[i].stream, L.acc[i].filled));
        }
    } else {
        parallelFor(*m_pool, n, [&](size_t begin, size_t end) {
            for (size_t i = begin; i < end; ++i)
                if (infos[i].ownedValid > 0) m_writer->seal(L.staging, i);  // else background
        });
        VS_RETURN_IF_ERROR(m_writer->commit(L.staging));
        for (size_t i = 0; i < n; ++i) {
            if (infos[i].ownedValid == 0) continue;
            VS_CHECK_EQ(L.acc[i].filled, L.staging.bytes(i));
            infos[i].payload = L.staging.ref(i);
        }
    }
    L.acc.clear();
    L.layer = -1;
    return Status::Ok();
}

}  // namespace vs::hybon::detail
