// MPI start-up, agreement between ranks and IceT compositing for distributed runs (issue 19).
#include "volstream/distributed/mpi.h"

#include <IceT.h>
#include <IceTMPI.h>
#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

namespace vs::dist {
namespace {

bool g_active = false;
int g_rank = 0, g_size = 1;

MPI_Comm mpiOf(const Comm& c) {
    MPI_Comm m;
    c.toMpi(&m);
    return m;
}

int envInt(const char* name, int fallback) {
    const char* v = std::getenv(name);
    if (!v || !*v) return fallback;
    char* end = nullptr;
    const long x = std::strtol(v, &end, 10);
    return end && *end == '\0' && x > 0 && x < (1 << 20) ? int(x) : fallback;
}

}  // namespace

static_assert(sizeof(MPI_Comm) <= sizeof(uint64_t), "an MPI_Comm fits Comm's handle");

Comm Comm::world() {
    Comm c;
    const MPI_Comm w = MPI_COMM_WORLD;
    std::memcpy(&c.m_handle, &w, sizeof w);
    c.m_rank = g_rank;
    c.m_size = g_size;
    return c;
}

Result<Comm> Comm::fromMpi(const void* mpiComm) {
    int initialised = 0, finalised = 0;
    MPI_Initialized(&initialised);
    MPI_Finalized(&finalised);
    if (!initialised || finalised)
        return invalidArgument("an MPI communicator was given, but MPI is not initialised");
    MPI_Comm m;
    std::memcpy(&m, mpiComm, sizeof m);
    if (m == MPI_COMM_NULL) return invalidArgument("the MPI communicator is MPI_COMM_NULL");
    Comm c;
    std::memcpy(&c.m_handle, &m, sizeof m);
    if (MPI_Comm_rank(m, &c.m_rank) != MPI_SUCCESS || MPI_Comm_size(m, &c.m_size) != MPI_SUCCESS)
        return invalidArgument("not a valid MPI communicator");
    return c;
}

void Comm::toMpi(void* out) const { std::memcpy(out, &m_handle, sizeof(MPI_Comm)); }

bool startedByMpirun() {
    // Open MPI's launcher sets OMPI_COMM_WORLD_SIZE; PMIx launchers (Open MPI 5, srun --mpi=pmix)
    // set PMIX_RANK; MPICH's hydra sets PMI_RANK.
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK"})
        if (std::getenv(v)) return true;
    return false;
}

void shareCoresForPocl() {
    const int local = envInt("OMPI_COMM_WORLD_LOCAL_SIZE", envInt("MPI_LOCALNRANKS", 1));
    const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
    const std::string share = std::to_string(std::max(1, cores / local));
    setenv("POCL_CPU_MAX_CU_COUNT", share.c_str(), /*overwrite=*/0);
    setenv("POCL_MAX_PTHREAD_COUNT", share.c_str(), /*overwrite=*/0);
    setenv("POCL_AFFINITY", "0", /*overwrite=*/0);
}

Status start(int* argc, char*** argv) {
    int provided = 0;
    if (MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS)
        return internalError("MPI_Init_thread failed");
    MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
    MPI_Comm_size(MPI_COMM_WORLD, &g_size);
    g_active = true;
    return Status::Ok();
}

void stop() {
    if (!g_active) return;
    g_active = false;
    MPI_Finalize();
}

bool active() { return g_active; }
int rank() { return g_rank; }
int size() { return g_size; }

Status agree(const Status& local, const Comm& comm) {
    const MPI_Comm m = mpiOf(comm);
    const int me = comm.rank(), n = comm.size();
    int failed = local.ok() ? n : me;  // the lowest failed rank, n when none
    int first = n;
    MPI_Allreduce(&failed, &first, 1, MPI_INT, MPI_MIN, m);
    if (first == n) return Status::Ok();
    constexpr int kLen = 1024;
    char msg[kLen] = {};
    if (me == first) std::strncpy(msg, local.message().c_str(), kLen - 1);
    MPI_Bcast(msg, kLen, MPI_CHAR, first, m);
    const std::string text = "rank " + std::to_string(first) + ": " + msg;
    // The failed rank keeps its own code; the others stop because of it.
    if (me == first) return Status(local.code(), text);
    return cancelled(text);
}

std::vector<uint64_t> allGather(uint64_t value, const Comm& comm) {
    std::vector<uint64_t> all(static_cast<size_t>(comm.size()));
    MPI_Allgather(&value, 1, MPI_UINT64_T, all.data(), 1, MPI_UINT64_T, mpiOf(comm));
    return all;
}

Status sameEverywhere(uint64_t value, const std::string& what, const Comm& comm) {
    const std::vector<uint64_t> all = allGather(value, comm);
    for (size_t r = 1; r < all.size(); ++r)
        if (all[r] != all[0])
            return invalidArgument("rank " + std::to_string(r) + " has another " + what +
                                   " than rank 0");
    return Status::Ok();
}

std::vector<double> allGather(double value, const Comm& comm) {
    std::vector<double> all(static_cast<size_t>(comm.size()));
    MPI_Allgather(&value, 1, MPI_DOUBLE, all.data(), 1, MPI_DOUBLE, mpiOf(comm));
    return all;
}

std::vector<std::vector<uint8_t>> gatherToRoot(const std::vector<uint8_t>& bytes,
                                               const Comm& comm) {
    // Sizes first (64-bit), then the bytes in pieces MPI's int counts can take.
    const MPI_Comm m = mpiOf(comm);
    const int me = comm.rank(), n = comm.size();
    const std::vector<uint64_t> sizes = allGather(static_cast<uint64_t>(bytes.size()), comm);
    std::vector<std::vector<uint8_t>> all;
    if (me == 0) {
        all.resize(static_cast<size_t>(n));
        all[0] = bytes;
        for (int r = 1; r < n; ++r) all[size_t(r)].resize(size_t(sizes[size_t(r)]));
    }
    constexpr uint64_t kPiece = uint64_t(1) << 30;
    for (int r = 1; r < n; ++r) {
        for (uint64_t at = 0; at < sizes[size_t(r)]; at += kPiece) {
            const int count = int(std::min(kPiece, sizes[size_t(r)] - at));
            if (me == r)
                MPI_Send(bytes.data() + at, count, MPI_BYTE, 0, 7, m);
            else if (me == 0)
                MPI_Recv(all[size_t(r)].data() + at, count, MPI_BYTE, r, 7, m, MPI_STATUS_IGNORE);
        }
    }
    return all;
}

Status gatherToRootEach(const std::vector<uint8_t>& bytes,
                        const std::function<Status(int, const std::vector<uint8_t>&)>& take,
                        const Comm& comm) {
    const MPI_Comm m = mpiOf(comm);
    const int me = comm.rank(), n = comm.size();
    const std::vector<uint64_t> sizes = allGather(static_cast<uint64_t>(bytes.size()), comm);
    constexpr uint64_t kPiece = uint64_t(1) << 30;
    Status status = Status::Ok();
    if (me == 0) status = take(0, bytes);
    std::vector<uint8_t> got;
    for (int r = 1; r < n; ++r) {
        // Rank 0 asks for each rank's bytes in turn, so the others do not all send at once.
        if (me == 0) {
            MPI_Send(nullptr, 0, MPI_BYTE, r, 9, m);
            got.resize(size_t(sizes[size_t(r)]));
            for (uint64_t at = 0; at < sizes[size_t(r)]; at += kPiece)
                MPI_Recv(got.data() + at, int(std::min(kPiece, sizes[size_t(r)] - at)), MPI_BYTE, r,
                         8, m, MPI_STATUS_IGNORE);
            if (status.ok()) status = take(r, got);
        } else if (me == r) {
            MPI_Recv(nullptr, 0, MPI_BYTE, 0, 9, m, MPI_STATUS_IGNORE);
            for (uint64_t at = 0; at < sizes[size_t(r)]; at += kPiece)
                MPI_Send(bytes.data() + at, int(std::min(kPiece, sizes[size_t(r)] - at)), MPI_BYTE,
                         0, 8, m);
        }
    }
    return status;
}

std::vector<std::vector<uint8_t>> exchange(const std::vector<std::vector<uint8_t>>& sendTo,
                                           const Comm& comm) {
    const MPI_Comm m = mpiOf(comm);
    const int me = comm.rank(), n = comm.size();
    std::vector<uint64_t> out(size_t(n), 0), in(size_t(n), 0);
    for (size_t r = 0; r < sendTo.size() && r < size_t(n); ++r) out[r] = sendTo[r].size();
    MPI_Alltoall(out.data(), 1, MPI_UINT64_T, in.data(), 1, MPI_UINT64_T, m);
    std::vector<std::vector<uint8_t>> got(static_cast<size_t>(n));
    std::vector<MPI_Request> requests;
    constexpr uint64_t kPiece = uint64_t(1) << 30;
    for (int r = 0; r < n; ++r) {
        if (r == me) {
            if (out[size_t(r)]) got[size_t(r)] = sendTo[size_t(r)];
            continue;
        }
        got[size_t(r)].resize(size_t(in[size_t(r)]));
        for (uint64_t at = 0; at < in[size_t(r)]; at += kPiece) {
            requests.emplace_back();
            MPI_Irecv(got[size_t(r)].data() + at, int(std::min(kPiece, in[size_t(r)] - at)),
                      MPI_BYTE, r, 11, m, &requests.back());
        }
        for (uint64_t at = 0; at < out[size_t(r)]; at += kPiece) {
            requests.emplace_back();
            // MPI's C binding takes a non-const buffer for sends in older headers.
            MPI_Isend(const_cast<uint8_t*>(sendTo[size_t(r)].data()) + at,
                      int(std::min(kPiece, out[size_t(r)] - at)), MPI_BYTE, r, 11, m,
                      &requests.back());
        }
    }
    MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
    return got;
}

uint64_t hashBytes(const std::string& bytes, uint64_t seed) {
    uint64_t h = seed;
    for (unsigned char c : bytes) {
        h ^= c;
        h *= 0x100000001b3ull;
    }
    return h;
}

Status compositeBlend(const float* rgba, int width, int height, const std::vector<int>& frontToBack,
                      std::vector<float>& out, CompositeStats& stats, const Comm& on) {
    if (int(frontToBack.size()) != on.size())
        return invalidArgument("composite: the order names " + std::to_string(frontToBack.size()) +
                               " ranks, not " + std::to_string(on.size()));
    IceTCommunicator comm = icetCreateMPICommunicator(mpiOf(on));
    IceTContext context = icetCreateContext(comm);
    icetDiagnostics(ICET_DIAG_OFF);
    icetResetTiles();
    icetAddTile(0, 0, width, height, 0);  // one tile, shown on rank 0
    icetPhysicalRenderSize(width, height);
    icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
    icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
    icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
    icetStrategy(ICET_STRATEGY_REDUCE);
    icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC);
    icetEnable(ICET_ORDERED_COMPOSITE);
    // Transparent: the scene's background goes under the blended image once, on rank 0.
    icetDisable(ICET_CORRECT_COLORED_BACKGROUND);
    std::vector<IceTInt> order(frontToBack.begin(), frontToBack.end());
    icetCompositeOrder(order.data());
    // No bounds given: every rank's image may cover the whole tile. The matrices only place
    // bounds, so identities do.
    const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    const IceTFloat background[4] = {0, 0, 0, 0};
    const auto t0 = std::chrono::steady_clock::now();
    IceTImage image = icetCompositeImage(rgba, nullptr, nullptr, identity, identity, background);
    stats.ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    stats.strategy = std::string(icetGetStrategyName()) + "/" + icetGetSingleImageStrategyName();
    Status st = Status::Ok();
    if (const IceTEnum err = icetGetError(); err != ICET_NO_ERROR) {
        char b[64];
        std::snprintf(b, sizeof b, "IceT compositing failed (error 0x%x)", unsigned(err));
        st = internalError(b);
    } else if (on.rank() == 0) {
        if (icetImageIsNull(image) || icetImageGetWidth(image) != width ||
            icetImageGetHeight(image) != height) {
            st = internalError("IceT returned no image of " + std::to_string(width) + "x" +
                               std::to_string(height) + " on rank 0");
        } else {
            out.resize(size_t(width) * size_t(height) * 4);
            icetImageCopyColorf(image, out.data(), ICET_IMAGE_COLOR_RGBA_FLOAT);
        }
    }
    icetDestroyContext(context);
    icetDestroyMPICommunicator(comm);
    return st;
}

}  // namespace vs::dist
