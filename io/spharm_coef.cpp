#include "io/spharm_coef.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "engine/errors.h"

namespace voxsphere::io {

namespace {

/// A cursor over the file's text that names the file and the position in its errors.
class Tokens {
public:
    Tokens(std::string path, std::string text) : path_(std::move(path)), text_(std::move(text)) {}

    void expect(char c, const char* what) {
        skip_space();
        if (pos_ >= text_.size() || text_[pos_] != c)
            fail(std::string("expected '") + c + "' " + what);
        ++pos_;
    }
    /// Consumes c if it is the next token.
    bool accept(char c) {
        skip_space();
        if (pos_ < text_.size() && text_[pos_] == c) {
            ++pos_;
            return true;
        }
        return false;
    }
    double number(const char* what) {
        skip_space();
        const char* begin = text_.c_str() + pos_;
        char* end = nullptr;
        const double v = std::strtod(begin, &end);
        if (end == begin || !std::isfinite(v)) fail(std::string("expected a number ") + what);
        pos_ += static_cast<size_t>(end - begin);
        return v;
    }
    bool at_end() {
        skip_space();
        return pos_ >= text_.size();
    }
    [[noreturn]] void fail(const std::string& reason) const {
        int64_t line = 1;
        for (size_t i = 0; i < pos_ && i < text_.size(); ++i) line += text_[i] == '\n';
        throw engine::IoError(path_ + ": line " + std::to_string(line) +
                              ": not a SPHARM-PDM coefficient file (" + reason + ")");
    }

private:
    void skip_space() {
        while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    }
    std::string path_, text_;
    size_t pos_ = 0;
};

}  // namespace

void write_spharm_coef(const std::string& path, std::span<const double> coefficients) {
    const size_t count = coefficients.size() / 3;
    const auto root = static_cast<size_t>(std::lround(std::sqrt(static_cast<double>(count))));
    if (coefficients.size() % 3 != 0 || count == 0 || root * root != count)
        throw engine::InvalidInput(path + ": " + std::to_string(coefficients.size()) +
                                   " values are not (N+1)²×3 coefficients");
    FILE* file = std::fopen(path.c_str(), "w");
    if (file == nullptr) throw engine::IoError(path + ": cannot create the coefficient file");
    std::fprintf(file, "{ %zu,", count);
    for (size_t i = 0; i < count; ++i)
        std::fprintf(file, "{%.15f, %.15f, %.15f}%s", coefficients[3 * i], coefficients[3 * i + 1],
                     coefficients[3 * i + 2], i + 1 < count ? ",\n" : "");
    std::fprintf(file, "}");
    const bool failed = std::ferror(file) != 0;
    if (std::fclose(file) != 0 || failed) throw engine::IoError(path + ": write failed");
}

SpharmCoef read_spharm_coef(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw engine::IoError(path + ": cannot open the coefficient file");
    std::stringstream ss;
    ss << in.rdbuf();
    Tokens t(path, ss.str());
    t.expect('{', "at the start");
    const double count = t.number("(the coefficient count)");
    const auto n = static_cast<int64_t>(count);
    const auto root = static_cast<int64_t>(std::llround(std::sqrt(std::max(count, 0.0))));
    if (count != static_cast<double>(n) || n < 1 || root * root != n)
        t.fail("the count " + std::to_string(count) + " is not (N+1)² for an integer N ≥ 0");
    t.expect(',', "after the count");
    SpharmCoef out;
    out.degree = static_cast<int32_t>(root - 1);
    out.coefficients.reserve(3 * static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
        const std::string which = "in triple " + std::to_string(i + 1) + " of " + std::to_string(n);
        t.expect('{', which.c_str());
        for (int k = 0; k < 3; ++k) {
            out.coefficients.push_back(t.number(which.c_str()));
            if (k < 2) t.expect(',', which.c_str());
        }
        t.expect('}', which.c_str());
        if (i + 1 < n)
            t.expect(',', ("after triple " + std::to_string(i + 1)).c_str());
        else
            t.accept(',');
    }
    t.expect('}', ("after the last of " + std::to_string(n) + " triples").c_str());
    if (!t.at_end()) t.fail("text after the closing '}'");
    return out;
}

}  // namespace voxsphere::io
