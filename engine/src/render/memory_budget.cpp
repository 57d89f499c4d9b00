// The memory budget: what the renderer keeps between frames, part by part, and the shared pool
// given what the other parts leave (DESIGN §5: one budget for everything a renderer holds).
#include <algorithm>

#include "renderer_impl.h"

namespace vs::render {

MemoryUse Renderer::Impl::memoryUse() const {
    MemoryUse m;
    m.budget = budget;
    m.poolBudget = pool->budget();
    m.pool = pool->residentBytes();
    m.spareTiles = tileCache->spareBytes();
    m.cellClasses = cellClasses.bytes();
    m.staging = (stageData.capacity() + stageOut.capacity() + stagePix.capacity() +
                 stagePrior.capacity() + stagePriorNext.capacity()) *
                    sizeof(float) +
                (stageCells.capacity() + marchGrid.capacity()) * sizeof(uint32_t);
    for (const ClBuffer* b :
         {&tf1d, &table2d, &dummy, &splatOut, &priorDev, &compositeOut, &marchAcc})
        m.device += b->size();
    m.source = source ? source->heldBytes() : 0;
    return m;
}

void Renderer::Impl::fitPoolToBudget() {
    const MemoryUse m = memoryUse();
    const uint64_t rest = m.total() - m.pool;
    const uint64_t poolBudget = budget > rest ? budget - rest : 1;
    if (poolBudget < pool->budget()) pool->setBudget(poolBudget);
    framePeak = std::max(framePeak, memoryUse().total());
}

void Renderer::Impl::balanceMemory() {
    // The caches outside the pool are bounded by a share of the budget, so that a small budget
    // is not all spare tiles; the pool takes the rest. When the rest alone passes the budget
    // (a frame whose staging is larger than it), the pool keeps nothing between frames: every
    // frame still draws correctly, reading again what it needs.
    tileCache->setSpareLimit(size_t(budget / 16));
    cellClasses.setLimit(size_t(budget / 16));
    // Staging kept from frames under a larger budget is given back (the splat pass stages in
    // chunks of a quarter of the budget, so it regrows only as far as that).
    if (MemoryUse m = memoryUse(); m.staging > budget / 2) {
        stageData = {}, stageOut = {}, stagePix = {};
        std::vector<uint32_t>().swap(stageCells);
        std::vector<int32_t>().swap(marchGrid);
    }
    // Tiles the sweep evicts hand their storage to the spare store, which grows the rest: a
    // second round gives the pool what is left after that (the spare store is bounded, so two
    // rounds settle it).
    for (int round = 0; round < 2; ++round) {
        const MemoryUse m = memoryUse();
        const uint64_t rest = m.total() - m.pool;
        const uint64_t poolBudget = budget > rest ? budget - rest : 1;
        if (pool->budget() == poolBudget) break;
        pool->setBudget(poolBudget);
    }
}

}  // namespace vs::render
