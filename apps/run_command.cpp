#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <unordered_set>

#include "apps/commands.h"
#include "apps/inputs.h"
#include "apps/mpi.h"
#include "apps/progress.h"
#include "apps/task_source.h"
#include "engine/errors.h"
#include "engine/phantoms.h"
#include "engine/run_graph.h"
#include "io/image_io.h"
#include "io/run_store.h"
#include "io/store.h"

namespace voxsphere::apps {

int run_command(const RunRequest& request) {
    RunCounts* counts = request.counts;
    // A failure of the whole run: printed, or (request.counts) kept for the caller to raise.
    auto fail = [&](std::exception_ptr e, const std::string& message) {
        if (counts != nullptr) counts->error = std::move(e);
        else std::fprintf(stderr, "voxsphere: %s\n", message.c_str());
        return kExitError;
    };
    std::vector<InputFile> files;
    std::string store_path;
    try {
        files = expand_inputs(request.inputs);
        store_path = io::make_experiment_path(request.store, request.experiment);
    } catch (const std::exception& e) {
        return fail(std::current_exception(), e.what());
    }
    if (files.empty()) {
        const engine::InvalidInput e("no input images found");
        return fail(std::make_exception_ptr(e), e.what());
    }
    if (counts != nullptr) counts->store = store_path;
    const Mpi& mpi = request.mpi != nullptr ? *request.mpi : Mpi::none();
    const std::string toml = engine::to_toml(request.config);
    const std::string hash = io::config_hash(engine::to_toml(results_config(request.config)));
    const bool durable = request.config.run.fsync;
    Progress progress(request.config.run.progress, request.quiet || mpi.rank() != 0);
    engine::RunSummary summary;
    int64_t skipped = 0, skipped_failed = 0;
    std::string error;
    std::exception_ptr error_ptr;
    std::unique_ptr<io::StoreLock> lock;  // rank 0 holds it from preparing to merging
    std::unique_ptr<io::RunStore> store;
    try {
        // Rank 0 creates the store or compacts what an interrupted run left; the others wait.
        if (mpi.rank() == 0) {
            try {
                lock = std::make_unique<io::StoreLock>(store_path);
                io::prepare_store(store_path, toml, hash, request.overwrite, durable);
            } catch (...) {
                // The other ranks learn of the failure; this rank's own error is rethrown.
                static_cast<void>(mpi.barrier_or_abort(false));
                throw;
            }
        }
        if (!mpi.barrier_or_abort(true))
            throw engine::IoError(store_path + ": rank 0 could not prepare the store");
        store = std::make_unique<io::RunStore>(store_path, toml, hash, durable, mpi.rank() == 0);
        TaskSource source(std::move(files), request.config, progress, store->finished(),
                          store->failed(), mpi.rank(), mpi.size());
        const std::string host = host_name();
        engine::RunCallbacks callbacks;
        callbacks.next = [&] { return source.next(); };
        callbacks.process = [&](const engine::ObjectTask& task, engine::ObjectRecord& record) {
            process_task(task, request.config, record);
        };
        callbacks.write = [&](engine::ObjectRecord& record) {
            record.rank = mpi.rank();
            record.host = host;
            store->commit(record, record.sequence);
            progress.object_finished(record.id, record.status == engine::ObjectStatus::done,
                                     record.failed_stage + ": " + record.reason);
        };
        if (request.config.run.memory_limit_mib > 0) callbacks.estimate_bytes = estimate_bytes;
        engine::RunOptions options;
        options.threads = request.config.run.threads;
        options.max_in_flight = request.config.run.max_in_flight;
        options.memory_limit_bytes = request.config.run.memory_limit_mib * 1024 * 1024;
        try {
            summary = engine::run_objects(callbacks, options);
        } catch (const std::exception& e) {
            error = e.what();
            error_ptr = std::current_exception();
        }
        skipped = source.skipped();
        skipped_failed = source.skipped_failed();
    } catch (const std::exception& e) {
        error = e.what();
        error_ptr = std::current_exception();
    }
    progress.finish();
    // Every rank's objects are committed (or its run failed) before rank 0 merges the parts.
    const bool all_ok = mpi.all_true(error.empty());
    if (counts != nullptr) {
        counts->done = summary.done;
        counts->failed = summary.failed;
        counts->skipped = skipped;
        counts->skipped_failed = skipped_failed;
        counts->seconds = summary.seconds;
    }
    if (!error.empty() && counts != nullptr) return fail(error_ptr, error);
    if (!error.empty()) {
        std::fprintf(stderr, "voxsphere: %s\n", error.c_str());
        if (store != nullptr && store->committed() + skipped > 0)
            std::fprintf(stderr, "voxsphere: %s: the objects finished so far are kept; run the "
                                 "same command again to complete the store\n",
                         store_path.c_str());
        return kExitError;
    }
    if (!all_ok) return kExitError;  // another rank reported its error
    // The last collective before rank 0 merges alone (a failed merge must not leave the other
    // ranks waiting).
    const int64_t done = mpi.sum(summary.done), failed = mpi.sum(summary.failed),
                  skipped_all = mpi.sum(skipped), skipped_failed_all = mpi.sum(skipped_failed);
    // The exit code speaks of every object of the inputs, those a resumed run skipped included.
    const int64_t failed_total = failed + skipped_failed_all,
                  done_total = done + skipped_all - skipped_failed_all;
    if (mpi.rank() != 0) return failed_total > 0 ? kExitObjectsFailed : kExitOk;
    try {
        store->finish();
    } catch (const std::exception& e) {
        if (counts != nullptr) return fail(std::current_exception(), e.what());
        std::fprintf(stderr, "voxsphere: %s (the objects are kept in %s; run again to merge "
                             "them)\n",
                     e.what(), io::parts_folder(store_path).c_str());
        return kExitError;
    }
    if (!request.quiet) {
        std::fprintf(stderr, "voxsphere: %lld done, %lld failed", static_cast<long long>(done),
                     static_cast<long long>(failed));
        if (skipped_all > 0)
            std::fprintf(stderr, ", %lld already in the store (%lld of them failed)",
                         static_cast<long long>(skipped_all),
                         static_cast<long long>(skipped_failed_all));
        if (mpi.size() > 1) std::fprintf(stderr, " by %d ranks", mpi.size());
        std::fprintf(stderr, " in %.2f s -> %s\n", summary.seconds, store_path.c_str());
    }
    if (done_total == 0 && failed_total > 0) {
        // Also under --quiet: a run that failed as a whole says so in one line.
        if (request.quiet && counts == nullptr)
            std::fprintf(stderr, "voxsphere: %s: every object failed (%lld); see voxsphere "
                                 "inspect %s\n",
                         store_path.c_str(), static_cast<long long>(failed_total),
                         store_path.c_str());
        return kExitError;
    }
    return failed_total > 0 ? kExitObjectsFailed : kExitOk;
}

int compact_command(const std::string& store, bool quiet) {
    try {
        const io::StoreLock lock(store);
        const int64_t added = io::compact_store(store, /*durable=*/true);
        if (!quiet)
            std::fprintf(stderr, "voxsphere: %s: %lld objects merged\n", store.c_str(),
                         static_cast<long long>(added));
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

int generate_command(const std::string& dir, int64_t count, uint64_t seed, double min_vertices,
                     double max_vertices, bool quiet) {
    namespace fs = std::filesystem;
    try {
        if (!(min_vertices >= 50 && max_vertices >= min_vertices))
            throw engine::InvalidInput("--vertex-range: need 50 <= LO <= HI");
        const fs::path folder = fs::path(dir) / "generated";
        fs::create_directories(folder);
        const std::string manifest = (folder / "manifest.csv").string();
        std::FILE* out = std::fopen(manifest.c_str(), "w");
        if (out == nullptr) throw engine::IoError(manifest + ": cannot write");
        std::fprintf(out, "path,id,label,shape\n");
        for (int64_t i = 0; i < count; ++i) {
            std::string shape;
            const engine::Phantom p = engine::generated_phantom(i, seed, shape, min_vertices, max_vertices);
            io::write_label_image(p.image, (folder / (p.id + ".nii.gz")).string());
            std::fprintf(out, "%s.nii.gz,%s,1,%s\n", p.id.c_str(), p.id.c_str(), shape.c_str());
        }
        if (std::fclose(out) != 0) throw engine::IoError(manifest + ": write failed");
        if (!quiet)
            std::fprintf(stderr, "voxsphere: %lld phantoms -> %s\n",
                         static_cast<long long>(count), manifest.c_str());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: demo --generate: %s\n", e.what());
        return kExitError;
    }
    return kExitOk;
}

int demo_command(const std::string& dir, engine::Config config, bool quiet, bool stress,
                 bool report) {
    namespace fs = std::filesystem;
    RunRequest request;
    try {
        fs::create_directories(fs::path(dir) / "phantoms");
        for (const auto& phantom :
             stress ? engine::stress_phantoms() : engine::demo_phantoms()) {
            const std::string path = (fs::path(dir) / "phantoms" / (phantom.id + ".nii.gz")).string();
            io::write_label_image(phantom.image, path);
            request.inputs.push_back(path);
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "voxsphere: demo: %s\n", e.what());
        return kExitError;
    }
    request.store = (fs::path(dir) / "demo.h5").string();
    request.config = std::move(config);
    request.overwrite = true;
    request.quiet = quiet;
    const int code = run_command(request);
    if (code == kExitError) return code;
    print_metrics_table(request.store);
    std::printf("store: %s\n", request.store.c_str());
    if (report) {
        ReportRequest r;
        r.store = request.store;
        r.out_dir = (fs::path(dir) / "report").string();
        r.quiet = quiet;
        std::fflush(stdout);
        // The store is whole either way: a report that cannot be drawn (say, matplotlib is
        // missing) is reported on stderr but does not change the demo's exit code.
        if (report_command(r) != kExitOk)
            std::fprintf(stderr, "voxsphere: demo: no report (see above); the store is %s\n",
                         request.store.c_str());
    }
    return code;
}

}  // namespace voxsphere::apps
