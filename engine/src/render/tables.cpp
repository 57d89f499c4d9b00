// Transfer-function tables: the sampled 1D table, and for Gaussian mode the (mu, sigma) table
// built on the device from the function's control points (DESIGN §5), with its opacity bound.
#include <vector>

#include "references.h"
#include "renderer_impl.h"

namespace vs::render {

// The 1D table whenever the transfer function (or range) changed; the (mu, sigma) table only for
// Gaussian mode above level 0, built on the device from the function's control points.
Status Renderer::Impl::ensureTables(uint32_t level, bool gaussian, FrameStats& st) {
    const auto [lo, hi] = source->valueRange();
    uint64_t h = scene.transferFunction.hash();
    h = hashDouble(hashDouble(h, lo), hi);
    if (!tfValid || tfUploaded != h) {
        const auto t0 = Clock::now();
        const std::vector<Rgba> samples = scene.transferFunction.sample(int(opt.tfSize), lo, hi);
        std::vector<float> premul(samples.size() * 4);
        for (size_t i = 0; i < samples.size(); ++i) {
            const Rgba& c = samples[i];
            premul[4 * i + 0] = c[0] * c[3];
            premul[4 * i + 1] = c[1] * c[3];
            premul[4 * i + 2] = c[2] * c[3];
            premul[4 * i + 3] = c[3];
        }
        VS_ASSIGN_OR_RETURN(tf1d, ClBuffer::fromVector(*ctx, premul, BufferAccess::kReadOnly));
        tfUploaded = h;
        tfValid = true;
        tableValid = false;
        st.passes.push_back("transfer_function");
        st.passMs["transfer_function"] = msSince(t0);
    }
    if (!gaussian || level == 0 ||
        (tableValid && tableBuilt == h &&
         (scene.opacityFloor <= 0.0 || !opt.floorCells || alphaMaxFor == h)))
        return Status::Ok();
    const auto t0 = Clock::now();
    // The function on [lo, hi] exactly: the end points evaluated there, the inner points as they
    // are (outside the control points V is constant, so the clamped ends are exact too).
    std::vector<float> pts;
    auto push = [&](double v, const Rgba& c) {
        pts.insert(pts.end(), {float(v), c[0], c[1], c[2], c[3]});
    };
    push(lo, scene.transferFunction.evaluate(lo));
    for (const TfPoint& p : scene.transferFunction.points())
        if (p.value > lo && p.value < hi) push(p.value, p.rgba);
    push(hi, scene.transferFunction.evaluate(hi));
    VS_ASSIGN_OR_RETURN(ClBuffer points, ClBuffer::fromVector(*ctx, pts, BufferAccess::kReadOnly));
    if (!table2d.valid()) {
        VS_ASSIGN_OR_RETURN(table2d,
                            ClBuffer::create(*ctx, size_t(opt.muSize) * opt.sigmaSize * 16));
    }
    VS_ASSIGN_OR_RETURN(ClKernel * k, kernel("render", "vs_render_gaussian_table", ""));
    const cl_uint n = cl_uint(pts.size() / 5);
    const float sigmaMax = float(hi - lo) / 2.0f;
    VS_RETURN_IF_ERROR(launch(*ctx, *k, NDRange(opt.muSize, opt.sigmaSize), NDRange(), points, n,
                              float(lo), float(hi), sigmaMax, cl_uint(opt.muSize),
                              cl_uint(opt.sigmaSize), table2d));
    if (scene.opacityFloor > 0.0 && opt.floorCells) {
        // The floor's classification reads the table's opacities on the host.
        std::vector<float> rgba(size_t(opt.muSize) * opt.sigmaSize * 4);
        VS_RETURN_IF_ERROR(table2d.download(rgba.data(), rgba.size() * sizeof(float)));
        alphaMax.build(rgba, opt.muSize, opt.sigmaSize, float(lo), float(hi), sigmaMax);
        alphaMaxFor = h;
    }
    VS_RETURN_IF_ERROR(ctx->finish());
    tableBuilt = h;
    tableValid = true;
    st.passes.push_back("gaussian_table");
    st.passMs["gaussian_table"] = msSince(t0);
    return Status::Ok();
}

std::array<double, 4> gaussianTableReference(const TransferFunction& tf, double lo, double hi,
                                             double mu, double sigma) {
    auto premul = [&](double v) {
        const Rgba c = tf.evaluate(v);
        return std::array<double, 4>{double(c[0]) * c[3], double(c[1]) * c[3], double(c[2]) * c[3],
                                     double(c[3])};
    };
    if (!(sigma > 0)) return premul(mu);
    // Midpoint rule on a grid fine against both sigma and the range.
    const int n = 200000;
    std::array<double, 4> acc{0, 0, 0, 0};
    double mass = 0;
    const double h = (hi - lo) / n;
    for (int i = 0; i < n; ++i) {
        const double s = lo + (i + 0.5) * h;
        const double z = (s - mu) / sigma;
        const double w = std::exp(-0.5 * z * z);
        if (w == 0) continue;
        const auto c = premul(s);
        for (int k = 0; k < 4; ++k) acc[k] += w * c[k];
        mass += w;
    }
    if (mass > 0)
        for (double& v : acc) v /= mass;
    return acc;
}

}  // namespace vs::render
