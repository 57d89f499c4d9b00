// Opens the render source a scene's data names; the one place that maps a store kind to its
// source (a new store kind adds a case here and its source beside this file).
#include "dtht_source.h"
#include "hybon_source.h"
#include "volstream/render/scene.h"

namespace vs::render {

Result<std::shared_ptr<RenderSource>> openSceneSource(const SceneData& data,
                                                      const SourceResources& resources) {
    switch (data.kind) {
        case SceneData::Kind::kHybon: {
            if (!resources.pool || !resources.executor)
                return invalidArgument("render source: a HYBON store needs a pool and executor");
            VS_ASSIGN_OR_RETURN(std::shared_ptr<HybonSource> s,
                                HybonSource::open(data.path, resources));
            return std::shared_ptr<RenderSource>(std::move(s));
        }
        case SceneData::Kind::kDtht: {
            VS_ASSIGN_OR_RETURN(std::shared_ptr<DthtSource> s,
                                DthtSource::open(data.path, data.time, data.range));
            return std::shared_ptr<RenderSource>(std::move(s));
        }
    }
    return invalidArgument("render source: unknown data kind");
}

}  // namespace vs::render
