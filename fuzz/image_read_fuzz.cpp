// libFuzzer target: io::read_label_image on arbitrary bytes. The first byte picks the format
// (NIfTI .nii, NRRD .nrrd, MetaImage .mha, FreeSurfer .mgh, gzip NIfTI .nii.gz, gzip MGH .mgz);
// the rest is written to a temporary file with that extension (the readers take a path and pick
// the format by extension). Every outcome must be an image whose label count matches its frame
// or one of the engine's exceptions with a message; input.max_voxels is 2^20 so that no header
// makes the target allocate gigabytes.
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "engine/errors.h"
#include "io/image_io.h"

using namespace voxsphere;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size < 1) return 0;
    static constexpr std::array<const char*, 6> kExt{".nii", ".nrrd", ".mha", ".mgh", ".nii.gz", ".mgz"};
    const char* ext = kExt[data[0] % kExt.size()];
    const std::string path = "/tmp/voxsphere_fuzz_" + std::to_string(::getpid()) + ext;
    {
        std::ofstream out(path, std::ios::binary | std::ios::trunc);
        out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
    }
    io::ReadOptions o;
    o.max_voxels = 1 << 20;
    try {
        const engine::LabelImage im = io::read_label_image(path, o);
        if (static_cast<int64_t>(im.labels.size()) != im.frame.voxel_count() ||
            im.frame.voxel_count() > o.max_voxels) {
            std::fprintf(stderr, "image with %zu labels for %lld voxels\n", im.labels.size(),
                         static_cast<long long>(im.frame.voxel_count()));
            std::abort();
        }
    } catch (const engine::IoError& e) {
        if (e.what()[0] == '\0') std::abort();
    } catch (const engine::InvalidInput& e) {
        if (e.what()[0] == '\0') std::abort();
    }
    std::remove(path.c_str());
    return 0;
}
