#pragma once
/// The HDF5 store (DESIGN §4). Only io/store.cpp includes HDF5; only the engine's single serial
/// writer node calls StoreWriter (HDF5 is not thread-safe).
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "engine/object_record.h"

namespace voxsphere::io {

inline constexpr int32_t kStoreFormatVersion = 10;  ///< 2: optimization columns; 3: area-bound finish; 4: hierarchy and auto columns; 5: run provenance (metadata, rank, host), generation and config hash; 6: cluster_reembedded; 7: cluster_resolved; 8: cluster_relaxed; 9: optimize_free_iterations; 10: stretch and held-back errors
/// The oldest version StoreReader reads: the columns a later version added read as absent (NaN).
/// StoreWriter appends only to stores of kStoreFormatVersion.
inline constexpr int32_t kOldestReadableStoreVersion = 9;

/// One row of the object index table.
struct IndexRow {
    std::string id, source, status, reason, failed_stage, method;
    std::string metadata, host;  ///< run provenance (engine::ObjectRecord)
    int32_t rank = 0;
    int64_t label = 0;
    int64_t vertices = 0, triangles = 0;
    int64_t vertex_offset = 0, triangle_offset = 0, coefficient_offset = 0;
    int32_t sh_degree = -1;
    engine::MapMetrics metrics;
    engine::ExtractReport extract;
    double total_seconds = 0.0;

    // Offsets (first row) and counts (rows) of the object's slices of the ragged datasets
    // (docs/store_format.md). `vertices`, `triangles` above are the counts of /surface/vertices
    // and /surface/triangles; every other ragged dataset has its own count, 0 when absent.
    int64_t lattice_offset = 0, lattice_count = 0;
    int64_t quad_offset = 0, quads = 0;
    int64_t ring_offsets_offset = 0, ring_offsets_count = 0;  ///< /surface/ring_offsets (#V+1)
    int64_t ring_offset = 0, ring_count = 0;                  ///< /surface/ring (neighbours)
    int64_t ring_edge_offset = 0, ring_edge_count = 0;  ///< /surface/ring_edge (0 or ring_count)
    int64_t sphere_offset = 0, sphere_count = 0;
    int64_t theta_offset = 0, theta_count = 0;
    int64_t phi_offset = 0, phi_count = 0;
    int64_t coefficient_count = 0;
    int64_t timing_offset = 0, timing_count = 0;
    int64_t recon_offset = 0, recon_count = 0;
    int64_t normalized_offset = 0, normalized_count = 0;  ///< /sh/normalized_coefficients

    int64_t split_vertices = 0;
    int64_t midpoint_vertices = 0;
    int32_t north = -1, south = -1;
    engine::SolveReport latitude_report, longitude_report;
    engine::OptimizeReport optimize;
    engine::ClusterReport clusters;  ///< `sizes` travels as the text column cluster_sizes
    std::string cluster_sizes;       ///< "281,281": ClusterReport::sizes
    std::string method_reason;       ///< why param.method=auto chose the method
    engine::HierarchyReport hierarchy;  ///< per-level vectors travel as the text columns below
    std::string hierarchy_vertices, hierarchy_flips_inserted, hierarchy_flips,
        hierarchy_area_distortion, hierarchy_iterations, hierarchy_seconds;
    engine::ImageFrame frame;
    // Normalization of the coefficients (engine::ObjectRecord's fields of the same names).
    std::array<double, 3> normalize_translation{};
    std::array<double, 9> normalize_rotation{};
    std::array<double, 9> normalize_parameter_rotation{};
    std::array<double, 3> ellipsoid_axes{};
    double shape_scale = engine::kNaN;
    engine::KernelReport kernel;                           ///< star-shaped path
    int64_t kernel_run_offset = 0, kernel_run_count = 0;  ///< /kernel/runs
    engine::RepairReport repair;                           ///< topology repair (issue #9)
    int64_t repair_change_offset = 0, repair_change_count = 0;  ///< /repair/changes
    int64_t repair_run_offset = 0, repair_run_count = 0;        ///< /repair/runs
    /// Rows recon_offset .. recon_offset + recon_count of /reconstruction (loaded with the index).
    std::vector<engine::ReconstructionError> reconstruction;
};

/// The index row of `record` as the store would write it (the identity, counts, metrics and
/// reports; offsets 0), without writing it: `inspect --json`'s fields of an object in memory.
[[nodiscard]] IndexRow index_row(const engine::ObjectRecord& record);

/// Attributes of a store file beyond its config: the compaction generation of a logical store
/// (io/run_store.h) and the hash of the config's result-relevant part.
struct StoreTags {
    int64_t generation = 0;
    std::string config_hash;
    bool part = false;  ///< a file of one object (io/run_store's parts): small chunks
};

class StoreWriter {
public:
    /// Opens an existing, whole store file for appending (io/run_store's compaction appends the
    /// committed parts to a copy of the main file). \throws engine::IoError if it is not a
    /// store of this format version or its index columns differ in length.
    struct AppendExisting {};
    StoreWriter(const std::string& path, AppendExisting);
    /// Creates `path` (truncating an existing store only if `overwrite`), writing the effective
    /// config (TOML text) and software version as attributes.
    /// \throws engine::IoError if the file cannot be created or exists and !overwrite.
    StoreWriter(const std::string& path, const std::string& config_toml, bool overwrite,
                const StoreTags& tags = {});
    ~StoreWriter();
    StoreWriter(const StoreWriter&) = delete;
    StoreWriter& operator=(const StoreWriter&) = delete;

    /// Appends one object (done or failed) and flushes; the index row is written last.
    /// \throws engine::IoError on a write error (disk full names the file); the writer is
    ///         unusable afterwards. engine::InvalidInput for a duplicate id or arrays whose sizes
    ///         are not multiples of their widths, or a non-empty surface.ring_edge whose length
    ///         differs from surface.ring.neighbors.
    void append(const engine::ObjectRecord& record);
    /// Rewrites the generation attribute. \throws engine::IoError.
    void set_generation(int64_t generation);
    /// Flushes and closes (also done by the destructor, which never throws).
    void close();

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// Streams a descriptor matrix (`/descriptors/matrix`, float32, rows × D: row i belongs to
/// index row i; NaN rows for objects without descriptors) in row blocks (hyperslabs), so the
/// matrix need not fit in memory. Opens a store or a file of write_descriptor_matrix.
class DescriptorMatrixReader {
public:
    /// \param max_rows rows to expose at most (a store's object count: rows beyond it are
    /// left-overs of an interrupted append); −1: all. A file without the matrix has 0 × 0.
    /// \throws engine::IoError if the file cannot be opened or the matrix is not 1-D/2-D.
    explicit DescriptorMatrixReader(const std::string& path, int64_t max_rows = -1);
    ~DescriptorMatrixReader();
    DescriptorMatrixReader(const DescriptorMatrixReader&) = delete;
    DescriptorMatrixReader& operator=(const DescriptorMatrixReader&) = delete;

    [[nodiscard]] int64_t rows() const;
    [[nodiscard]] int64_t dimension() const;
    /// Rows per HDF5 chunk (reads of whole chunks are the cheapest).
    [[nodiscard]] int64_t chunk_rows() const;
    /// Rows [first, first + count) into out (count × dimension() floats, row-major).
    /// \throws engine::IoError on a read error or a range beyond rows().
    void read(int64_t first, int64_t count, float* out) const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// Writes an HDF5 file holding only a descriptor matrix (`data` rows × `dimension`, the same
/// layout, chunking and type as a store's): for benchmarks and tools that search synthetic or
/// exported descriptors. \throws engine::IoError, engine::InvalidInput for bad sizes.
void write_descriptor_matrix(const std::string& path, std::span<const float> data,
                             int64_t dimension);

class StoreReader {
public:
    /// \throws engine::IoError if `path` is missing, not HDF5, not a voxsphere store, or of a
    /// newer format version.
    explicit StoreReader(const std::string& path);
    ~StoreReader();
    StoreReader(const StoreReader&) = delete;
    StoreReader& operator=(const StoreReader&) = delete;

    [[nodiscard]] const std::vector<IndexRow>& index() const;
    [[nodiscard]] std::string config_toml() const;
    [[nodiscard]] std::string software_version() const;
    [[nodiscard]] int32_t format_version() const;
    /// Creation time of the store (ISO 8601, UTC).
    [[nodiscard]] std::string created() const;
    /// StoreTags::generation (0 when absent) and StoreTags::config_hash ("" when absent).
    [[nodiscard]] int64_t generation() const;
    [[nodiscard]] std::string config_hash() const;
    /// Row of `id` in index(), or -1 if there is none.
    [[nodiscard]] int64_t find(const std::string& id) const;
    /// The whole record of one object (surface, sphere, coefficients, timings, metrics); reads
    /// only that object's slices (hyperslabs).
    /// \throws engine::InvalidInput if the id is unknown, engine::IoError on a read error.
    /// With `with_arrays` false, only the index fields and the stage timings (no surface,
    /// sphere or coefficient arrays): cheap enough to do for every object of a large store.
    [[nodiscard]] engine::ObjectRecord read_object(const std::string& id,
                                                   bool with_arrays = true) const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace voxsphere::io
