// `voxsphere experiment FILE [INPUT...] --out DIR`: every variant of an experiment file over the
// same objects into DIR/<variant>.h5, as one task graph over (object, variant) pairs. Each
// variant's store is the store `voxsphere run` makes with that variant's config (the same
// config hash, the same object order and part names), so it resumes like one.
#include <cstdio>
#include <deque>
#include <filesystem>
#include <memory>
#include <unordered_set>

#include "apps/commands.h"
#include "apps/experiment.h"
#include "apps/inputs.h"
#include "apps/progress.h"
#include "apps/task_source.h"
#include "engine/errors.h"
#include "engine/run_graph.h"
#include "io/run_store.h"
#include "io/store.h"

namespace voxsphere::apps {

namespace fs = std::filesystem;

namespace {

/// One variant's store, open for the run.
struct VariantStore {
    std::string path, toml, hash;
    std::unique_ptr<io::StoreLock> lock;
    std::unique_ptr<io::RunStore> store;
    int64_t done = 0, failed = 0;  ///< computed by this run
};

/// Ids that every store holds already: their files need not be read at all.
std::unordered_set<std::string> in_every_store(const std::vector<VariantStore>& stores) {
    std::unordered_set<std::string> ids = stores.front().store->finished();
    for (const auto& s : stores)
        for (auto it = ids.begin(); it != ids.end();)
            it = s.store->finished().count(*it) != 0 ? std::next(it) : ids.erase(it);
    return ids;
}

/// `text` as one word of a POSIX shell command line.
std::string shell_word(const std::string& text) {
    const bool plain = !text.empty() && text.find_first_not_of(
                                            "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                            "0123456789_./-=+,:") == std::string::npos;
    if (plain) return text;
    std::string q(1, '\'');
    for (const char c : text) {
        if (c == '\'') q.append("'\\''");
        else q.push_back(c);
    }
    q.push_back('\'');
    return q;
}

/// The `voxsphere run` command that makes the store of variant `v`.
std::string command_line(const Experiment& e, const ExperimentVariant& v,
                         const std::vector<std::string>& inputs, const std::string& store) {
    std::vector<std::string> words{"voxsphere", "run"};
    words.insert(words.end(), inputs.begin(), inputs.end());
    words.insert(words.end(), {"--out", store});
    if (!e.config_file.empty()) words.insert(words.end(), {"--config", e.config_file});
    for (const auto& a : set_arguments(e, v)) words.push_back(a);
    std::string s;
    for (const auto& w : words) {
        if (!s.empty()) s.push_back(' ');
        s.append(shell_word(w));
    }
    return s;
}

}  // namespace

int experiment_command(const ExperimentRequest& request) {
    Experiment e;
    std::vector<std::string> inputs;
    std::vector<InputFile> files;
    try {
        e = load_experiment(request.file);
        inputs = request.inputs.empty() ? e.inputs : request.inputs;
        if (inputs.empty())
            throw engine::InvalidInput(request.file + ": no inputs (give `inputs` in the file or "
                                                      "INPUT... on the command line)");
        files = expand_inputs(inputs);
        if (files.empty()) throw engine::InvalidInput("no input images found");
        std::error_code ec;
        fs::create_directories(request.out_dir, ec);
        if (ec)
            throw engine::IoError(request.out_dir + ": cannot create folder (" + ec.message() +
                                  ")");
    } catch (const std::exception& ex) {
        std::fprintf(stderr, "voxsphere: %s\n", ex.what());
        return kExitError;
    }
    for (auto& v : e.variants) {
        if (request.threads >= 0) v.config.run.threads = request.threads;
        v.config.run.experiment = e.name;
        v.config.run.variant = v.name;
    }
    const auto variant_count = static_cast<int64_t>(e.variants.size());
    const engine::Config& first = e.variants.front().config;
    Progress progress(first.run.progress, request.quiet);
    Progress file_progress(false, true);  // the pairs' progress is `progress`
    std::vector<VariantStore> stores(e.variants.size());
    std::string error;
    bool started = false;  // the graph ran: what it committed is kept
    engine::RunSummary summary;
    try {
        for (size_t i = 0; i < stores.size(); ++i) {
            auto& s = stores[i];
            const auto& config = e.variants[i].config;
            s.path = (fs::path(request.out_dir) / (e.variants[i].name + ".h5")).string();
            s.toml = engine::to_toml(config);
            s.hash = io::config_hash(engine::to_toml(results_config(config)));
            s.lock = std::make_unique<io::StoreLock>(s.path);
            if (!request.overwrite && fs::exists(s.path) &&
                io::StoreReader(s.path).config_hash() != s.hash)
                throw engine::IoError(s.path + ": holds results of another config than variant '" +
                                      e.variants[i].name + "' of " + request.file +
                                      ": use --overwrite to replace the stores or another --out");
            io::prepare_store(s.path, s.toml, s.hash, request.overwrite, config.run.fsync);
            s.store = std::make_unique<io::RunStore>(s.path, s.toml, s.hash, config.run.fsync);
        }
        const std::unordered_set<std::string> skip = in_every_store(stores), none;
        TaskSource source(files, first, file_progress, skip, none, 0, 1);
        std::deque<engine::ObjectTask> pairs;
        int64_t emitted = 0;
        engine::RunCallbacks callbacks;
        // Pair (object n, variant v) has the sequence n × V + v; each store's part of it is
        // named n, as `run` names it.
        callbacks.next = [&]() -> std::optional<engine::ObjectTask> {
            while (pairs.empty()) {
                auto task = source.next();
                if (!task) return std::nullopt;
                for (int64_t v = 0; v < variant_count; ++v) {
                    if (stores[static_cast<size_t>(v)].store->finished().count(task->id) != 0)
                        continue;
                    engine::ObjectTask pair = *task;
                    pair.sequence = task->sequence * variant_count + v;
                    pairs.push_back(std::move(pair));
                }
                progress.set_total(emitted + static_cast<int64_t>(pairs.size()) +
                                       source.unread_files() * variant_count,
                                   source.unread_files() == 0);
            }
            engine::ObjectTask pair = std::move(pairs.front());
            pairs.pop_front();
            ++emitted;
            return pair;
        };
        callbacks.process = [&](const engine::ObjectTask& task, engine::ObjectRecord& record) {
            process_task(task, e.variants[static_cast<size_t>(task.sequence % variant_count)].config,
                         record);
        };
        const std::string host = host_name();
        callbacks.write = [&](engine::ObjectRecord& record) {
            const auto v = static_cast<size_t>(record.sequence % variant_count);
            record.host = host;
            stores[v].store->commit(record, record.sequence / variant_count);
            const bool ok = record.status == engine::ObjectStatus::done;
            ++(ok ? stores[v].done : stores[v].failed);
            progress.object_finished(e.variants[v].name + "/" + record.id, ok,
                                     record.failed_stage + ": " + record.reason);
        };
        if (first.run.memory_limit_mib > 0) callbacks.estimate_bytes = estimate_bytes;
        engine::RunOptions options;
        options.threads = first.run.threads;
        options.max_in_flight = first.run.max_in_flight;
        options.memory_limit_bytes = first.run.memory_limit_mib * 1024 * 1024;
        started = true;
        summary = engine::run_objects(callbacks, options);
        progress.set_total(emitted, true);
        for (auto& s : stores) s.store->finish();
    } catch (const std::exception& ex) {
        error = ex.what();
    }
    if (started) progress.finish();
    if (!error.empty()) {
        std::fprintf(stderr, "voxsphere: %s\n", error.c_str());
        if (started)
            std::fprintf(stderr, "voxsphere: %s: the objects finished so far are kept; run the "
                                 "same command again to complete the experiment\n",
                         request.out_dir.c_str());
        return kExitError;
    }
    int64_t failed_total = 0, done_total = 0;
    if (!request.quiet)
        std::fprintf(stderr, "voxsphere: experiment %s: %zu variants in %.2f s\n",
                     e.name.c_str(), stores.size(), summary.seconds);
    for (size_t i = 0; i < stores.size(); ++i) {
        int64_t done = 0, failed = 0;
        try {
            const io::StoreReader reader(stores[i].path);  // index() refers into it
            for (const auto& row : reader.index()) ++(row.status == "done" ? done : failed);
        } catch (const std::exception& ex) {
            std::fprintf(stderr, "voxsphere: %s\n", ex.what());
            return kExitError;
        }
        done_total += done;
        failed_total += failed;
        if (!request.quiet)
            std::fprintf(stderr, "  %-28s %lld done, %lld failed (%lld computed now) -> %s\n    = %s\n",
                         e.variants[i].name.c_str(), static_cast<long long>(done),
                         static_cast<long long>(failed),
                         static_cast<long long>(stores[i].done + stores[i].failed),
                         stores[i].path.c_str(),
                         command_line(e, e.variants[i], inputs, stores[i].path).c_str());
    }
    if (done_total == 0 && failed_total > 0) return kExitError;
    return failed_total > 0 ? kExitObjectsFailed : kExitOk;
}

}  // namespace voxsphere::apps
