#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "apps/analysis.h"
#include "apps/commands.h"
#include "engine/errors.h"
#include "io/ann_index.h"
#include "io/image_io.h"
#include "io/store.h"
#include "stages/extract.h"
#include "stages/pipeline.h"
#include "stages/descriptor_space.h"
#include "stages/descriptors.h"
#include "stages/search.h"

namespace voxsphere::apps {

namespace {

/// The record of a new input, run through the store's own config (image_record).
engine::ObjectRecord input_record(const QueryRequest& request, const io::StoreReader& store) {
    const engine::Config config =
        engine::parse_config(store.config_toml(), request.store + ": stored config");
    io::ReadOptions ro;
    ro.max_voxels = config.input.max_voxels;
    if (!config.descriptors.enabled)
        throw engine::InvalidInput(request.store + ": written with descriptors.enabled = false");
    return image_record(io::read_label_image(request.input, ro), request.label, store,
                        request.store, request.input);
}

}  // namespace

std::vector<float> image_descriptor(const engine::LabelImage& image, int64_t label,
                                    const io::StoreReader& store, const std::string& path,
                                    const std::string& input) {
    return image_record(image, label, store, path, input).descriptors;
}

engine::ObjectRecord image_record(const engine::LabelImage& image, int64_t label,
                                  const io::StoreReader& store, const std::string& path,
                                  const std::string& input) {
    const engine::Config config =
        engine::parse_config(store.config_toml(), path + ": stored config");
    if (!config.descriptors.enabled)
        throw engine::InvalidInput(path + ": written with descriptors.enabled = false");
    const auto boxes = stages::label_boxes(image);
    const stages::LabelBox* box = nullptr;
    if (config.input.binary) {
        label = 0;
    } else if (label < 0) {
        if (boxes.size() != 1)
            throw engine::InvalidInput(input + ": " + std::to_string(boxes.size()) +
                                       " labels; choose one with --label");
        label = boxes[0].label;
    }
    for (const auto& b : boxes)
        if (b.label == label) box = &b;
    if (label != 0 && box == nullptr)
        throw engine::InvalidInput(input + ": label " + std::to_string(label) + ": empty mask");
    engine::ObjectRecord record;
    try {
        stages::run_pipeline(image, label, config, record, box);
    } catch (const std::exception& e) {
        throw engine::InvalidInput(input + ": label " + std::to_string(label) + ": failed in " +
                                   record.failed_stage + ": " + e.what());
    }
    return record;
}

std::unique_ptr<io::DescriptorMatrixReader> open_descriptors(const std::string& path,
                                                             const io::StoreReader& store) {
    auto matrix = std::make_unique<io::DescriptorMatrixReader>(
        path, static_cast<int64_t>(store.index().size()));
    if (matrix->dimension() == 0)
        throw engine::InvalidInput(path + ": no descriptor matrix (written with "
                                   "descriptors.enabled = false)");
    return matrix;
}

std::vector<float> stored_descriptor(const std::string& path, const io::StoreReader& store,
                                     const io::DescriptorMatrixReader& matrix,
                                     const std::string& id) {
    const int64_t row = store.find(id);
    if (row < 0) throw engine::InvalidInput(path + ": no object '" + id + "'");
    std::vector<float> query(static_cast<size_t>(matrix.dimension()));
    matrix.read(row, 1, query.data());
    if (std::isnan(query[0])) {
        const auto& r = store.index()[static_cast<size_t>(row)];
        throw engine::InvalidInput(path + ": object '" + id + "' has no descriptors (" +
                                   r.status + ": " + r.reason + ")");
    }
    return query;
}

void check_dimension(std::span<const float> query, const std::string& query_name,
                     const io::DescriptorMatrixReader& matrix) {
    if (static_cast<int64_t>(query.size()) != matrix.dimension())
        throw engine::InvalidInput(query_name + ": " + std::to_string(query.size()) +
                                   " descriptors, the store has " +
                                   std::to_string(matrix.dimension()));
}

std::vector<stages::Neighbor> exact_neighbors(const io::DescriptorMatrixReader& matrix,
                                              std::span<const float> query, int32_t k,
                                              stages::Metric metric) {
    stages::SearchOptions o;
    o.k = k;
    o.metric = metric;
    // One query or several (the minimum over them: stages::exact_knn_min).
    return stages::exact_knn_min(
        matrix.rows(), matrix.dimension(),
        [&](int64_t first, int64_t count, float* out) { matrix.read(first, count, out); },
        query, o);
}

SearchSpace search_space(const io::StoreReader& store, const std::string& path, bool mirror) {
    SearchSpace space;
    space.options =
        stages::descriptor_options(engine::parse_config(store.config_toml(), path + ": stored config"));
    space.patterns = stages::sign_patterns(space.options, mirror);
    return space;
}

std::vector<stages::Neighbor> space_neighbors(const io::DescriptorMatrixReader& matrix,
                                              std::span<const float> query, int32_t k,
                                              stages::Metric metric, const SearchSpace& space) {
    if (space.patterns.size() <= 1) return exact_neighbors(matrix, query, k, metric);
    return exact_neighbors(matrix,
                           stages::transformed_queries(query, space.options, space.patterns), k,
                           metric);
}

std::vector<stages::DistanceParts> explain_neighbors(const io::DescriptorMatrixReader& matrix,
                                                     std::span<const float> query,
                                                     const std::vector<stages::Neighbor>& found,
                                                     const SearchSpace& space) {
    const auto parts = stages::descriptor_parts(space.options);
    std::vector<float> row(static_cast<size_t>(matrix.dimension()));
    std::vector<stages::DistanceParts> out;
    for (const auto& n : found) {
        matrix.read(n.row, 1, row.data());
        const int32_t pattern = space.patterns.at(static_cast<size_t>(n.query));
        const auto q = stages::transformed_queries(query, space.options, {&pattern, 1});
        out.push_back(stages::explain_distance(q, row, parts));
    }
    return out;
}

stages::Metric parse_metric(const std::string& name) {
    const auto metric = stages::metric_from_string(name);
    if (!metric) throw engine::InvalidInput("--metric: '" + name + "' (l2, cosine)");
    return *metric;
}

int query_command(const QueryRequest& request) {
    try {
        const stages::Metric metric = parse_metric(request.metric);
        const io::StoreReader store(request.store);
        const auto& index = store.index();
        const auto matrix_ptr = open_descriptors(request.store, store);
        const io::DescriptorMatrixReader& matrix = *matrix_ptr;
        std::vector<float> query;
        std::string query_name;
        engine::ObjectRecord input;  // the --input object (its coefficients for --refine)
        if (!request.id.empty()) {
            query = stored_descriptor(request.store, store, matrix, request.id);
            query_name = request.id;
        } else {
            input = input_record(request, store);
            query = input.descriptors;
            query_name = request.input;
        }
        check_dimension(query, query_name, matrix);
        const SearchSpace space = search_space(store, request.store, request.mirror);
        if (request.explain && metric != stages::Metric::l2)
            throw engine::InvalidInput("--explain: the parts are of the l2 distance (--metric l2)");
        if (request.refine < 0) throw engine::InvalidInput("--refine: must be >= 0");
        if (request.refine > 0 && (request.explain || metric != stages::Metric::l2))
            throw engine::InvalidInput("--refine: for --metric l2, without --explain");
        const int32_t k = std::max(request.k, request.refine);
        const auto start = std::chrono::steady_clock::now();
        std::vector<stages::Neighbor> found;
        if (request.approximate) {
            if (metric != stages::Metric::l2)
                throw engine::InvalidInput("--approximate: the index is for --metric l2 only");
            const auto ivf = io::ApproximateIndex::load(request.store + ".ivf");
            if (ivf.dimension() != matrix.dimension())
                throw engine::InvalidInput(request.store + ".ivf: dimension " +
                                           std::to_string(ivf.dimension()) +
                                           " differs from the store's (rebuild it)");
            const auto queries = stages::transformed_queries(query, space.options, space.patterns);
            found = stages::merge_neighbors(ivf.search_batch(queries, k, request.nprobe), k);
        } else {
            found = space_neighbors(matrix, query, k, metric, space);
        }
        if (request.refine > 0) {
            const stages::RefineOptions ro;
            const auto coefficients = refine_coefficients(
                request.id.empty() ? input : store.read_object(request.id), ro.degree);
            found = refine_neighbors(store, matrix, query, coefficients, std::move(found), space,
                                     ro);
        }
        if (found.size() > static_cast<size_t>(request.k))
            found.resize(static_cast<size_t>(request.k));
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        std::vector<stages::DistanceParts> parts;
        if (request.explain) parts = explain_neighbors(matrix, query, found, space);
        const bool patterned = space.patterns.size() > 1;
        auto pattern_of = [&](const stages::Neighbor& n) {
            return stages::pattern_name(space.patterns[static_cast<size_t>(n.query)]);
        };
        if (request.json) {
            for (size_t i = 0; i < found.size(); ++i) {
                const auto& r = index[static_cast<size_t>(found[i].row)];
                nlohmann::json j;
                j["rank"] = i + 1;
                j["id"] = r.id;
                j["source"] = r.source;
                j["label"] = r.label;
                j["distance"] = found[i].distance;
                if (patterned) j["pattern"] = pattern_of(found[i]);
                if (request.explain)
                    for (int p = 0; p < stages::kDistanceParts; ++p)
                        j[stages::distance_part_name(static_cast<stages::DistancePart>(p))] =
                            parts[i].part[p];
                std::printf("%s\n", j.dump().c_str());
            }
        } else {
            std::printf("%-4s  %-32s  %-6s  %-12s", "rank", "id", "label", "distance");
            if (patterned) std::printf("  %-14s", "pattern");
            if (request.explain)
                std::printf("  %-10s  %-10s  %-10s  %-10s", "size", "shape", "low", "high");
            std::printf("  %s\n", "source");
            for (size_t i = 0; i < found.size(); ++i) {
                const auto& r = index[static_cast<size_t>(found[i].row)];
                std::printf("%-4zu  %-32s  %-6lld  %-12.6g", i + 1, r.id.c_str(),
                            static_cast<long long>(r.label), found[i].distance);
                if (patterned) std::printf("  %-14s", pattern_of(found[i]).c_str());
                if (request.explain)
                    for (double v : parts[i].part) std::printf("  %-10.4g", v);
                std::printf("  %s\n", r.source.c_str());
            }
            if (!request.quiet)
                std::fprintf(stderr, "%s: %lld descriptors of dimension %lld searched in %.3f s "
                             "(%s, %s, %s, %zu sign pattern%s%s)\n", query_name.c_str(),
                             static_cast<long long>(matrix.rows()),
                             static_cast<long long>(matrix.dimension()), seconds,
                             request.approximate ? "approximate" : "exact",
                             request.metric.c_str(),
                             stages::descriptor_kind_name(space.options.kind),
                             space.patterns.size(), space.patterns.size() == 1 ? "" : "s",
                             request.refine > 0 ? ", refined" : "");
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
