// DTHT transfer-function narrowing at 256³: what dropping a bin from the active set costs against
// the voxels the bin holds, plus the time steps whose bookkeeping keeps the drop cheap.
// Usage: dtht_bin_drop_bench [--store=PATH] [--n=256] [--steps=6] [--reps=3] [--only=drops|steps]
//   The store is built at PATH (default /tmp/dtht_bin_drop_N.dtht) unless it is there already, so
//   two builds of this file (before and after a change) time the same store in one session.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "volstream/dtht/active_set.h"
#include "volstream/dtht/builder.h"
#include "volstream/io/dtht_format.h"

using namespace vs;

namespace {

/// A smooth drifting field clipped at 0: about half the voxels sit in bin 0 (a background, as in
/// viscous fingers), the top bins hold few; a step moves about a third of the voxels by more than
/// the bound.
Status fieldStep(int64_t n, int64_t t, float* out) {
    for (int64_t z = 0; z < n; ++z)
        for (int64_t y = 0; y < n; ++y)
            for (int64_t x = 0; x < n; ++x) {
                const double s = std::sin(0.05 * x + 0.006 * t) * std::cos(0.04 * y - 0.004 * t) +
                                 0.5 * std::sin(0.045 * z + 0.008 * t);
                out[(z * n + y) * n + x] = static_cast<float>(10.0 * std::max(0.0, s));
            }
    return Status::Ok();
}

dtht::QueryStats must(Result<dtht::QueryStats> q) {
    if (!q.ok()) {
        std::fprintf(stderr, "%s\n", q.status().toString().c_str());
        std::exit(1);
    }
    return *q;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

/// The centre of bin k: [centre(a), centre(b)] selects exactly bins a..b.
double binCentre(const io::DthtHeader& h, int k) {
    return h.rangeMin + (k + 0.5) * (h.rangeMax - h.rangeMin) / h.bins;
}

}  // namespace

int main(int argc, char** argv) {
    int64_t n = 256, steps = 6;
    int reps = 3;
    std::string store, only;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a.rfind("--store=", 0) == 0)
            store = a.substr(8);
        else if (a.rfind("--n=", 0) == 0)
            n = std::atoll(a.c_str() + 4);
        else if (a.rfind("--steps=", 0) == 0)
            steps = std::atoll(a.c_str() + 8);
        else if (a.rfind("--reps=", 0) == 0)
            reps = std::atoi(a.c_str() + 7);
        else if (a.rfind("--only=", 0) == 0)
            only = a.substr(7);
        else {
            std::fprintf(stderr,
                         "usage: %s [--store=PATH] [--n=256] [--steps=6] [--reps=3] "
                         "[--only=drops|steps]\n",
                         argv[0]);
            return 2;
        }
    }
    if (store.empty()) store = "/tmp/dtht_bin_drop_" + std::to_string(n) + ".dtht";
    if (!std::filesystem::exists(store)) {
        auto src = dtht::functionSource(
            Dims3{n, n, n}, steps, [n](int64_t t, float* out) { return fieldStep(n, t, out); });
        dtht::BuildOptions opt;  // lambda 1%, 100 bins, 32³ bricks, first keyframe only
        auto sum = dtht::buildDtht(*src, store, opt);
        if (!sum.ok()) {
            std::fprintf(stderr, "%s\n", sum.status().toString().c_str());
            return 1;
        }
    }
    auto opened = io::DthtReader::open(store);
    if (!opened.ok()) {
        std::fprintf(stderr, "%s\n", opened.status().toString().c_str());
        return 1;
    }
    std::shared_ptr<io::DthtReader> r = *opened;
    const io::DthtHeader& h = r->header();
    const int bins = h.bins;
    const double lo = h.rangeMin, hi = h.rangeMax;
    std::printf("store %s: %lld^3 x %lld steps, %d bins, brick %d\n", store.c_str(),
                (long long)h.dims.x, (long long)h.steps, bins, h.brick);

    // Single drops from the whole range: bin 0 (the background, many voxels), the top bin (few).
    struct Drop {
        const char* name;
        int k0, k1;  // bins kept, inclusive
    };
    const Drop drops[] = {{"drop bin 0 (background)", 1, bins - 1},
                          {"drop top bin", 0, bins - 2},
                          {"drop top 10 bins", 0, bins - 11}};
    if (only != "steps") {
        std::printf("\n%-26s %12s %12s %10s %10s\n", "change (from all bins)", "resident",
                    "removed", "median ms", "min ms");
        for (const Drop& d : drops) {
            std::vector<double> ms;
            int64_t resident = 0, removed = 0;
            for (int rep = 0; rep < reps; ++rep) {
                dtht::ActiveSet set(r);
                must(set.reset(0, lo, hi));
                resident = set.voxelCount();
                const dtht::QueryStats q =
                    must(set.setRange(binCentre(h, d.k0), binCentre(h, d.k1)));
                removed = q.removed;
                ms.push_back(q.ms);
            }
            std::printf("%-26s %12lld %12lld %10.3f %10.3f\n", d.name, (long long)resident,
                        (long long)removed, median(ms), *std::min_element(ms.begin(), ms.end()));
        }

        // Fig. 3.13's shrink: from every bin down to bin 0, one bin at a time (at step 0).
        {
            std::vector<std::vector<double>> ms(static_cast<size_t>(bins - 1));
            std::vector<int64_t> removed(ms.size()), resident(ms.size());
            for (int rep = 0; rep < reps; ++rep) {
                dtht::ActiveSet set(r);
                must(set.reset(0, lo, hi));
                for (int b = bins - 2; b >= 0; --b) {
                    const size_t i = static_cast<size_t>(bins - 2 - b);
                    resident[i] = set.voxelCount();
                    const dtht::QueryStats q = must(set.setRange(binCentre(h, 0), binCentre(h, b)));
                    removed[i] = q.removed;
                    ms[i].push_back(q.ms);
                }
            }
            double total = 0, few = 0, many = 0;
            int nFew = 0, nMany = 0;
            int64_t fewVoxels = 0, manyVoxels = 0;
            std::vector<double> med;
            for (size_t i = 0; i < ms.size(); ++i) {
                const double m = median(ms[i]);
                med.push_back(m);
                total += m;
                // "Few": the bin holds under 0.1% of the voxels; "many": the others.
                const double share = double(removed[i]) / double(h.dims.count());
                if (share < 0.001)
                    few += m, ++nFew, fewVoxels += removed[i];
                else
                    many += m, ++nMany, manyVoxels += removed[i];
            }
            std::printf(
                "\nshrink one bin at a time (%zu changes): total %.1f ms, median %.3f ms\n"
                "  %d bins holding < 0.1%% of the voxels (mean %lld voxels): mean %.3f ms\n"
                "  %d bins holding more (mean %lld voxels): mean %.3f ms\n",
                ms.size(), total, median(med), nFew, (long long)(nFew ? fewVoxels / nFew : 0),
                nFew ? few / nFew : 0.0, nMany, (long long)(nMany ? manyVoxels / nMany : 0),
                nMany ? many / nMany : 0.0);
        }
    }
    // Time steps over the whole range: the bookkeeping that makes drops cheap is paid here.
    for (const bool whole : {true, false}) {
        if (only == "drops") break;
        std::vector<double> ms;
        int64_t voxels = 0;
        uint64_t held = 0;
        for (int rep = 0; rep < reps; ++rep) {
            dtht::ActiveSet set(r);
            if (whole)
                must(set.reset(0, lo, hi));
            else
                must(set.reset(0, binCentre(h, bins / 4), binCentre(h, bins / 4 + 9)));
            for (int64_t t = 1; t < h.steps; ++t) {
                const dtht::QueryStats q = must(set.setTime(t));
                voxels += q.added + q.removed;
                ms.push_back(q.ms);
            }
            for (int64_t t = h.steps - 2; t >= 0; --t) ms.push_back(must(set.setTime(t)).ms);
            held = set.heldBytes();
        }
        std::printf(
            "time steps, %s: median %.3f ms per step over %zu steps (%lld voxels added+removed "
            "forward per run), heldBytes at step 0 %.1f MiB\n",
            whole ? "all bins" : "bins 25-34", median(ms), ms.size(), (long long)(voxels / reps),
            held / 1048576.0);
    }
    return 0;
}
