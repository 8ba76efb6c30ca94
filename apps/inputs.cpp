#include "apps/inputs.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engine/errors.h"

namespace voxsphere::apps {

namespace fs = std::filesystem;

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           std::equal(suffix.rbegin(), suffix.rend(), s.rbegin(), [](char a, char b) {
               return std::tolower(static_cast<unsigned char>(a)) == b;
           });
}

std::vector<std::string> split_csv_line(const std::string& line) {
    std::vector<std::string> out;
    std::string cell;
    bool quoted = false;
    for (char c : line) {
        if (c == '"') quoted = !quoted;
        else if (c == ',' && !quoted) {
            out.push_back(cell);
            cell.clear();
        } else if (c != '\r') cell += c;
    }
    out.push_back(cell);
    for (auto& s : out) {
        const auto b = s.find_first_not_of(" \t"), e = s.find_last_not_of(" \t");
        s = b == std::string::npos ? "" : s.substr(b, e - b + 1);
    }
    return out;
}

void read_manifest(const std::string& path, std::vector<InputFile>& out) {
    std::ifstream in(path);
    if (!in) throw engine::IoError(path + ": cannot open manifest");
    std::string line;
    if (!std::getline(in, line)) throw engine::InvalidInput(path + ": empty manifest");
    const auto header = split_csv_line(line);
    auto column = [&](const std::string& name) {
        const auto it = std::find(header.begin(), header.end(), name);
        return it == header.end() ? -1 : static_cast<int>(it - header.begin());
    };
    const int cpath = column("path"), clabel = column("label"), cid = column("id");
    if (cpath < 0) throw engine::InvalidInput(path + ": manifest has no 'path' column");
    const fs::path base = fs::path(path).parent_path();
    std::map<std::string, int> id_rows;                          // explicit id → row
    std::map<std::pair<std::string, int64_t>, int> object_rows;  // (path, label) → row
    int row = 1;
    while (std::getline(in, line)) {
        ++row;
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        const auto cells = split_csv_line(line);
        auto cell = [&](int c) { return c >= 0 && c < static_cast<int>(cells.size()) ? cells[c] : ""; };
        InputFile f;
        fs::path p = cell(cpath);
        f.path = p.is_absolute() ? p.string() : (base / p).string();
        if (!cell(clabel).empty()) {
            try {
                size_t used = 0;
                f.label = std::stoll(cell(clabel), &used);
                if (used != cell(clabel).size() || f.label < 0) throw std::invalid_argument("");
            } catch (const std::exception&) {
                throw engine::InvalidInput(path + ": row " + std::to_string(row) +
                                           ": bad label '" + cell(clabel) + "'");
            }
        }
        f.id = cell(cid);
        nlohmann::json metadata = nlohmann::json::object();
        for (int c = 0; c < static_cast<int>(header.size()); ++c)
            if (c != cpath && c != clabel && c != cid && !header[c].empty())
                metadata[header[c]] = cell(c);
        if (!metadata.empty()) f.metadata = metadata.dump();
        const std::string where = path + ": row " + std::to_string(row) + ": ";
        if (!f.id.empty()) {
            const auto [it, fresh] = id_rows.emplace(f.id, row);
            if (!fresh)
                throw engine::InvalidInput(where + "duplicate id '" + f.id + "' (also row " +
                                           std::to_string(it->second) + ")");
        } else {
            const auto [it, fresh] = object_rows.emplace(std::make_pair(f.path, f.label), row);
            if (!fresh)
                throw engine::InvalidInput(where + "duplicate object " + f.path +
                                           (f.label >= 0 ? " label " + std::to_string(f.label)
                                                         : std::string()) +
                                           " (also row " + std::to_string(it->second) + ")");
        }
        out.push_back(std::move(f));
    }
}

}  // namespace

bool is_image_path(const std::string& path) {
    for (const char* ext : {".nii", ".nii.gz", ".nrrd", ".nhdr", ".mha", ".mhd", ".mnc", ".mgz",
                            ".mgh", ".tif", ".tiff"})
        if (ends_with(path, ext)) return true;
    return false;
}

std::vector<InputFile> expand_inputs(const std::vector<std::string>& args) {
    std::vector<InputFile> out;
    for (const auto& arg : args) {
        std::error_code ec;
        const auto status = fs::status(arg, ec);
        if (ec || !fs::exists(status)) throw engine::IoError(arg + ": no such file or folder");
        if (fs::is_directory(status)) {
            std::vector<std::string> found;
            for (const auto& entry : fs::recursive_directory_iterator(arg, ec))
                if (entry.is_regular_file() && is_image_path(entry.path().string()))
                    found.push_back(entry.path().string());
            if (ec) throw engine::IoError(arg + ": cannot list folder (" + ec.message() + ")");
            std::sort(found.begin(), found.end());
            for (auto& f : found) out.push_back({f, -1, "", ""});
        } else if (ends_with(arg, ".csv")) {
            read_manifest(arg, out);
        } else {
            out.push_back({arg, -1, "", ""});
        }
    }
    return out;
}

}  // namespace voxsphere::apps
