#include "engine/object_record.h"

namespace voxsphere::engine {

namespace {
template <class T>
int64_t bytes(const std::vector<T>& v) {
    return static_cast<int64_t>(v.capacity() * sizeof(T));
}
}  // namespace

int64_t ObjectRecord::array_bytes() const {
    return bytes(surface.vertices) + bytes(surface.lattice) + bytes(surface.quads) +
           bytes(surface.triangles) + bytes(surface.ring.offsets) +
           bytes(surface.ring.neighbors) + bytes(surface.ring_edge) + bytes(sphere) + bytes(theta) + bytes(phi) +
           bytes(coefficients) + bytes(descriptors) + bytes(normalized_coefficients) +
           bytes(kernel_runs) + bytes(repair_changes) + bytes(repair_runs);
}

const char* to_string(ObjectStatus status) {
    switch (status) {
        case ObjectStatus::pending: return "pending";
        case ObjectStatus::done: return "done";
        case ObjectStatus::failed: return "failed";
    }
    return "unknown";
}

}  // namespace voxsphere::engine
