// Consumer of the installed package: parses a type name, lists the embedded kernels, and loads the
// installed image module (OpenImageIO is not linked, only loaded).
#include <cstdio>

#include "volstream/core/types.h"
#include "volstream/io/image_io.h"
#include "volstream/kernels/embedded.h"

int main() {
    auto t = vs::parseScalarType("unsigned short");
    size_t n = 0;
    vs::kernels::embeddedFiles(&n);
    auto module = vs::io::loadImageModule();
    std::printf("type=%s embedded_kernel_files=%zu image_module=%s\n",
                t ? vs::scalarTypeName(*t) : "?", n,
                module.ok() ? module->c_str() : module.status().message().c_str());
    return (t && *t == vs::ScalarType::kUInt16 && n > 0 && module.ok()) ? 0 : 1;
}
