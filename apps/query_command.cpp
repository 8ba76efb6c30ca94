#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "engine/errors.h"
#include "io/ann_index.h"
#include "io/image_io.h"
#include "io/store.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/search.h"

namespace voxsphere::apps {

namespace {

/// The descriptor of a new input, run through the store's own config (same degrees, same
/// normalization: comparable to the stored rows).
std::vector<float> input_descriptor(const QueryRequest& request, const io::StoreReader& store) {
    const engine::Config config =
        engine::parse_config(store.config_toml(), request.store + ": stored config");
    if (!config.descriptors.enabled)
        throw engine::InvalidInput(request.store + ": written with descriptors.enabled = false");
    io::ReadOptions ro;
    ro.max_voxels = config.input.max_voxels;
    const engine::LabelImage image = io::read_label_image(request.input, ro);
    const auto boxes = stages::label_boxes(image);
    int64_t label = request.label;
    const stages::LabelBox* box = nullptr;
    if (config.input.binary) {
        label = 0;
    } else if (label < 0) {
        if (boxes.size() != 1)
            throw engine::InvalidInput(request.input + ": " + std::to_string(boxes.size()) +
                                       " labels; choose one with --label");
        label = boxes[0].label;
    }
    for (const auto& b : boxes)
        if (b.label == label) box = &b;
    if (label != 0 && box == nullptr)
        throw engine::InvalidInput(request.input + ": label " + std::to_string(label) +
                                   ": empty mask");
    engine::ObjectRecord record;
    try {
        stages::run_pipeline(image, label, config, record, box);
    } catch (const std::exception& e) {
        throw engine::InvalidInput(request.input + ": label " + std::to_string(label) +
                                   ": failed in " + record.failed_stage + ": " + e.what());
    }
    return record.descriptors;
}

}  // namespace

int query_command(const QueryRequest& request) {
    try {
        const auto metric = stages::metric_from_string(request.metric);
        if (!metric)
            throw engine::InvalidInput("--metric: '" + request.metric + "' (l2, cosine)");
        const io::StoreReader store(request.store);
        const auto& index = store.index();
        const io::DescriptorMatrixReader matrix(request.store,
                                                static_cast<int64_t>(index.size()));
        if (matrix.dimension() == 0)
            throw engine::InvalidInput(request.store + ": no descriptor matrix (written with "
                                       "descriptors.enabled = false)");
        std::vector<float> query;
        std::string query_name;
        if (!request.id.empty()) {
            const int64_t row = store.find(request.id);
            if (row < 0)
                throw engine::InvalidInput(request.store + ": no object '" + request.id + "'");
            query.resize(static_cast<size_t>(matrix.dimension()));
            matrix.read(row, 1, query.data());
            if (std::isnan(query[0]))
                throw engine::InvalidInput(request.store + ": object '" + request.id +
                                           "' has no descriptors (" +
                                           index[static_cast<size_t>(row)].status + ": " +
                                           index[static_cast<size_t>(row)].reason + ")");
            query_name = request.id;
        } else {
            query = input_descriptor(request, store);
            query_name = request.input;
        }
        if (static_cast<int64_t>(query.size()) != matrix.dimension())
            throw engine::InvalidInput(query_name + ": " + std::to_string(query.size()) +
                                       " descriptors, the store has " +
                                       std::to_string(matrix.dimension()));
        stages::SearchOptions o;
        o.k = request.k;
        o.metric = *metric;
        const auto start = std::chrono::steady_clock::now();
        std::vector<stages::Neighbor> found;
        if (request.approximate) {
            if (*metric != stages::Metric::l2)
                throw engine::InvalidInput("--approximate: the index is for --metric l2 only");
            const auto ivf = io::ApproximateIndex::load(request.store + ".ivf");
            if (ivf.dimension() != matrix.dimension())
                throw engine::InvalidInput(request.store + ".ivf: dimension " +
                                           std::to_string(ivf.dimension()) +
                                           " differs from the store's (rebuild it)");
            found = ivf.search(query, request.k, request.nprobe);
        } else {
            found = stages::exact_knn(
                matrix.rows(), matrix.dimension(),
                [&](int64_t first, int64_t count, float* out) { matrix.read(first, count, out); },
                query, o);
        }
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (request.json) {
            for (size_t i = 0; i < found.size(); ++i) {
                const auto& r = index[static_cast<size_t>(found[i].row)];
                nlohmann::json j;
                j["rank"] = i + 1;
                j["id"] = r.id;
                j["source"] = r.source;
                j["label"] = r.label;
                j["distance"] = found[i].distance;
                std::printf("%s\n", j.dump().c_str());
            }
        } else {
            std::printf("%-4s  %-32s  %-6s  %-12s  %s\n", "rank", "id", "label", "distance",
                        "source");
            for (size_t i = 0; i < found.size(); ++i) {
                const auto& r = index[static_cast<size_t>(found[i].row)];
                std::printf("%-4zu  %-32s  %-6lld  %-12.6g  %s\n", i + 1, r.id.c_str(),
                            static_cast<long long>(r.label), found[i].distance,
                            r.source.c_str());
            }
            if (!request.quiet)
                std::fprintf(stderr, "%s: %lld descriptors of dimension %lld searched in %.3f s "
                             "(%s, %s)\n", query_name.c_str(),
                             static_cast<long long>(matrix.rows()),
                             static_cast<long long>(matrix.dimension()), seconds,
                             request.approximate ? "approximate" : "exact",
                             request.metric.c_str());
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

int index_command(const std::string& store_path, int32_t nlist, bool quiet) {
    try {
        const io::StoreReader store(store_path);
        const io::DescriptorMatrixReader matrix(store_path,
                                                static_cast<int64_t>(store.index().size()));
        if (matrix.dimension() == 0)
            throw engine::InvalidInput(store_path + ": no descriptor matrix");
        io::IvfOptions o;
        o.nlist = nlist;
        o.train_rows = std::max<int64_t>(o.train_rows, 40 * static_cast<int64_t>(nlist));
        const auto start = std::chrono::steady_clock::now();
        const auto index = io::ApproximateIndex::build(
            matrix.rows(), matrix.dimension(),
            [&](int64_t first, int64_t count, float* out) { matrix.read(first, count, out); }, o);
        index.save(store_path + ".ivf");
        if (!quiet)
            std::fprintf(stderr, "%s.ivf: %lld descriptors in %d lists, built in %.1f s\n",
                         store_path.c_str(), static_cast<long long>(index.size()), nlist,
                         std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                             .count());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

}  // namespace voxsphere::apps
