#include "stages/descriptor_space.h"

#include <cmath>

#include "engine/errors.h"
#include "stages/sh_fit.h"

namespace voxsphere::stages {

namespace {

/// Leading dimensions of an aligned descriptor before its coefficients (size + 5 shape numbers).
constexpr int32_t kAlignedHead = 6;

DistancePart degree_part(int32_t l) {
    return l <= kLowDegreeMax ? DistancePart::low_degrees : DistancePart::high_degrees;
}

/// The sign of Y_lm under the axis flips of S (stages/sh_fit.h's real SH).
int parity(int32_t l, int32_t m, const int s[3]) {
    const int32_t am = m < 0 ? -m : m;
    int v = 1;
    if (s[0] < 0) v *= ((m >= 0 ? am : am + 1) % 2 == 0) ? 1 : -1;
    if (s[1] < 0 && m < 0) v = -v;
    if (s[2] < 0 && (l + am) % 2 != 0) v = -v;
    return v;
}

}  // namespace

const char* distance_part_name(DistancePart part) {
    switch (part) {
        case DistancePart::size: return "size";
        case DistancePart::shape: return "shape";
        case DistancePart::low_degrees: return "low";
        case DistancePart::high_degrees: return "high";
    }
    return "?";
}

std::vector<DistancePart> descriptor_parts(const DescriptorOptions& options) {
    std::vector<DistancePart> out;
    out.reserve(static_cast<size_t>(descriptor_dimension(options)));
    switch (options.kind) {
        case DescriptorKind::singular_values:
            for (int32_t l = 1; l <= options.degree; ++l) out.insert(out.end(), 3, degree_part(l));
            break;
        case DescriptorKind::energies:
            for (int32_t l = 1; l <= options.degree; ++l) out.push_back(degree_part(l));
            break;
        case DescriptorKind::normalized_energies:
            out.push_back(DistancePart::size);
            for (int32_t l = 1; l <= options.degree; ++l) out.push_back(degree_part(l));
            break;
        case DescriptorKind::aligned:
            out.push_back(DistancePart::size);
            out.insert(out.end(), kAlignedHead - 1, DistancePart::shape);
            for (int32_t l = 1; l <= options.aligned_degree; ++l)
                out.insert(out.end(), 3 * static_cast<size_t>(2 * l + 1), degree_part(l));
            break;
    }
    return out;
}

std::vector<int32_t> sign_patterns(const DescriptorOptions& options, bool mirror) {
    if (options.kind != DescriptorKind::aligned) return {0};
    if (mirror) return {0, 1, 2, 3, 4, 5, 6, 7};
    return {0, 3, 5, 6};
}

std::string pattern_name(int32_t pattern) {
    std::string s = "diag(";
    for (int k = 0; k < 3; ++k) {
        s += (pattern >> k) & 1 ? "-1" : "+1";
        s += k < 2 ? "," : ")";
    }
    return s;
}

std::vector<float> pattern_factors(const DescriptorOptions& options, int32_t pattern) {
    if (pattern < 0 || pattern > 7)
        throw engine::InvalidInput("sign pattern " + std::to_string(pattern) +
                                   " outside 0..7");
    std::vector<float> f(static_cast<size_t>(descriptor_dimension(options)), 1.0F);
    if (options.kind != DescriptorKind::aligned) return f;
    const auto c = coefficient_pattern_factors(options.aligned_degree, pattern);
    // The descriptor holds rows 1.. of the coefficients after its head.
    for (size_t i = 3; i < c.size(); ++i) f[kAlignedHead + i - 3] = static_cast<float>(c[i]);
    return f;
}

std::vector<double> coefficient_pattern_factors(int32_t degree, int32_t pattern) {
    if (pattern < 0 || pattern > 7 || degree < 0)
        throw engine::InvalidInput("sign pattern " + std::to_string(pattern) + " of degree " +
                                   std::to_string(degree));
    const int s[3] = {(pattern & 1) ? -1 : 1, (pattern & 2) ? -1 : 1, (pattern & 4) ? -1 : 1};
    std::vector<double> f;
    f.reserve(3 * static_cast<size_t>(sh_count(degree)));
    for (int32_t l = 0; l <= degree; ++l)
        for (int32_t m = -l; m <= l; ++m) {
            const int p = parity(l, m, s);
            for (int k = 0; k < 3; ++k) f.push_back(static_cast<double>(p * s[k]));
        }
    return f;
}

std::vector<float> transformed_queries(std::span<const float> query,
                                       const DescriptorOptions& options,
                                       std::span<const int32_t> patterns) {
    const auto dim = static_cast<size_t>(descriptor_dimension(options));
    if (query.size() != dim)
        throw engine::InvalidInput("query has " + std::to_string(query.size()) +
                                   " values, the descriptors " + std::to_string(dim));
    std::vector<float> out;
    out.reserve(patterns.size() * dim);
    for (int32_t p : patterns) {
        const auto f = pattern_factors(options, p);
        for (size_t j = 0; j < dim; ++j) out.push_back(f[j] * query[j]);
    }
    return out;
}

double DistanceParts::total() const {
    double t = 0.0;
    for (double p : part) t += p;
    return t;
}

DistanceParts explain_distance(std::span<const float> query, std::span<const float> row,
                               std::span<const DistancePart> parts) {
    if (query.size() != row.size() || row.size() != parts.size())
        throw engine::InvalidInput("explain: query of " + std::to_string(query.size()) +
                                   ", row of " + std::to_string(row.size()) + ", layout of " +
                                   std::to_string(parts.size()) + " dimensions");
    double sq[kDistanceParts]{};
    double total = 0.0;
    for (size_t j = 0; j < row.size(); ++j) {
        const double d = static_cast<double>(query[j]) - static_cast<double>(row[j]);
        sq[static_cast<int>(parts[j])] += d * d;
        total += d * d;
    }
    DistanceParts out;
    const double dist = std::sqrt(total);
    if (dist > 0.0)
        for (int p = 0; p < kDistanceParts; ++p) out.part[p] = sq[p] / dist;
    return out;
}

}  // namespace voxsphere::stages
