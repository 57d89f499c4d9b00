// Consumer of the installed package: parses a type name through io, lists the embedded kernels.
#include <cstdio>

#include "volstream/core/types.h"
#include "volstream/kernels/embedded.h"

int main() {
    auto t = vs::parseScalarType("unsigned short");
    size_t n = 0;
    vs::kernels::embeddedFiles(&n);
    std::printf("type=%s embedded_kernel_files=%zu\n", t ? vs::scalarTypeName(*t) : "?", n);
    return (t && *t == vs::ScalarType::kUInt16 && n > 0) ? 0 : 1;
}
