#pragma once
/// Max-min relaxation of a sphere map's smallest area ratios (ours; thesis §3.2–3.3 leave the
/// last slivers to the optimizer). Paper III's weights (stages/convex) and Paper II's T_v rounds
/// (stages/clusters) move whole rows or the whole sphere; once the smallest triangles are slivers (one corner near the opposite edge) or sit in
/// a few-vertex dense spot, neither moves them. This step moves single vertices: each corner of
/// a triangle whose area ratio r_t = (E_t/4π)/(A_t/A) is within `below` × the map's min (and
/// under `ceiling`) is put where the smallest r_t of its star is largest, in sweeps that stop
/// once one raises the map's min by less than `min_gain` ("smart smoothing" in the sense of
/// Freitag and Ollivier-Gooch, with the min area ratio as the quality). In the gnomonic plane at
/// the vertex a triangle's area is affine in the vertex's position, so the position is a
/// 3-variable linear program (max s subject to area_t(p) ≥ s·w_t over the star), solved exactly
/// by its vertices; the move is kept only if the true spherical ratios of the star rise. Great
/// circles are lines in the gnomonic plane, so a star with positive planar areas is an
/// embedding on the sphere: a move never adds a flip, the map's min ratio never falls and
/// triangles outside the moved stars are untouched.
///
/// Joint moves (ours, session 20): a flipped triangle of a coarse map can have corners none of
/// which can unflip it alone (inia19 87's Paper III map: one corner's ring has an empty kernel,
/// the other two have neighbours beyond their hemisphere, where the gnomonic plane fails). Flips
/// left after the sweeps are taken region by region (flipped triangles sharing a corner): their
/// corners, then also their neighbours (`joint_rings`), are moved together to the max-min of the
/// area ratios of every triangle they touch, a nonlinear program in 2 tangent coordinates per
/// vertex solved by a log-barrier interior-point method (joint_max_min). It starts feasible
/// (s below the smallest ratio, flips included) and follows the central path, so it can carry a
/// flipped triangle through to positive area; the move is kept only if the touched triangles
/// end with positive area and none below the map's smallest positive ratio (to a relative 1e-12:
/// ties are decided by rounding), so a joint move also never adds a flip nor lowers the min by
/// more than that. The sweeps then run again.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace voxsphere::stages {

struct RelaxOptions {
    int32_t sweeps = 100;   ///< Gauss–Seidel sweeps over the selected corners (0: off)
    double below = 100.0;   ///< corners of triangles with r_t < below × (the map's min r_t)
    double ceiling = 1e-2;  ///< … and r_t < ceiling (no triangle below it: done)
    /// Stop after `patience` sweeps in a row that raised the min by less than this factor.
    /// Measured on issue #4's 37 objects (README "Clusters"): a long relaxation (1.01, 3: up
    /// to 100 sweeps, ~1 move per vertex and sweep on the large clusters) leaves maps from which
    /// the optimizer stalls (hippocampus-subfields brain5 104: 13,094 moves, D_A 0.66 instead of
    /// 0.050); stopping at the first sweep under 10 % (1,215 moves) keeps its 0.050, and
    /// stopping at the third such sweep in a row (session 18) raises inia19 87's Paper III gain
    /// to 1.4e4 (its map keeps 1 flip, so the criterion's count stays 33: session 18 counted it
    /// by the optimized map's flips, a mistake found in session 19) and lowers none.
    double min_gain = 1.1;
    int32_t patience = 3;
    /// Joint moves of the flips left after the sweeps: at most this many vertices moved
    /// together (0: off), the region's corners and up to `joint_rings` rings around them.
    int32_t joint_vertices = 24;
    int32_t joint_rings = 1;
};

struct RelaxReport {
    int32_t sweeps = 0;         ///< sweeps run
    int64_t moves = 0;          ///< vertex moves kept (a joint move counts its vertices)
    int32_t joint_moves = 0;    ///< joint moves kept (regions of flips unflipped together)
    double ratio_before = 0.0;  ///< min r_t before and after (signed: < 0 for a flipped triangle)
    double ratio_after = 0.0;
};

/// The linear program of one vertex: max s subject to g₁p₁ + g₂p₂ + c ≥ s·w for every row
/// {g₁, g₂, c, w} (w > 0; a triangle of the star: its planar area in the gnomonic plane is
/// c + g·p, w its target area there). The optimum is a vertex of the feasible set, where three
/// constraints are active, so every triple is solved (stars have 3–20 triangles: at most 1,140
/// 3×3 solves, each checked against all rows). \returns false if no triple is feasible (fewer
/// than 3 rows, or all parallel); else (p₁, p₂) and s.
bool max_min_position(std::span<const std::array<double, 4>> rows, double& p1, double& p2,
                      double& s);

/// The max-min of the area ratios r_t = E_t/target_t (E_t the signed spherical area of
/// triangle t of `sphere`) over the triangles `touched` (#T×3 corners into `sphere`) when the
/// vertices `free` move together (targets > 0). Each free vertex moves in its tangent plane
/// and is projected back, the planes rebased at every step (so no vertex is held to the
/// hemisphere around its start). A log-barrier interior-point method on (p, s): minimize
/// −s − μ Σ_t ln(r_t(p) − s) with Gauss–Newton steps (the barrier's Hessian without the
/// ratios' own curvature) and a backtracking line search that keeps every r_t − s > 0, μ
/// divided by 10 over `stages` stages of at most 60 steps. A local method (a start far from an
/// embedding may stay at s < 0). Dense: for a few dozen vertices. Moves the free vertices of
/// `sphere` to the result and \returns the min r_t there (touched triangles only; the caller
/// decides whether to keep it).
double joint_max_min(std::span<const int32_t> free, std::span<const int32_t> touched,
                     std::span<const double> target, std::vector<double>& sphere,
                     int32_t stages = 8);

/// Relaxes `sphere` (#V×3 unit vectors) of the surface `vertices` (#V×3) with `triangles`
/// (#F×3, outward) in place (RelaxOptions). Flipped triangles count with negative ratio, so
/// their corners are relaxed first and a move may unflip them; none is created.
/// \throws engine::InvalidInput if the sizes do not match.
RelaxReport relax_min_area_ratio(std::span<const double> vertices,
                                 std::span<const int32_t> triangles, std::vector<double>& sphere,
                                 const RelaxOptions& options = {});

}  // namespace voxsphere::stages
