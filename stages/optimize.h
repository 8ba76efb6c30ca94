#pragma once
/// Optimization of a sphere map (thesis §2.2.3, §3.2 Paper II, §3.4 Paper IV): move the vertices on
/// the sphere to minimize area and/or length distortion while every triangle keeps (or regains)
/// its orientation. Our L-BFGS (Laplacian-preconditioned, flip-bounded Armijo line search) and
/// Gauss–Newton directions along the same line search (docs/methods/optimizer.md).
///
/// Energy, for a map u (unit vectors) of a surface with triangle areas A_t (total A) and edges
/// of length ℓ_e, with T_t = 4π·A_t/A, T̄ = 4π/F and ℓ'_e = ℓ_e·sqrt(4π/A):
///   area       F_A = (1/F) Σ_t ((E_t − T_t)/T̄)²          (Paper II: least squares on E_t)
///   isometric  F_L = Σ_e (λ_e − ℓ'_e)² / Σ_e ℓ'_e²       (Paper IV; λ_e = ‖u_i − u_j‖)
///   constraint F_C = (μ/F) Σ_t max(0, κ − D_t/(2T_t))²    (D_t = det[u_a,u_b,u_c])
///   barrier    F_B = (β/F) Σ_t ln²(s_t/κ_b) for 0 < s_t = D_t/(2T_t) < κ_b  (flip-free phase)
/// E_t is the *signed* Van Oosterom–Strackee area 2·atan2(D_t, 1 + a·b + b·c + c·a), so a flipped
/// triangle has a negative area that the area term itself pushes back up; the constraint term
/// adds a pull wherever D_t/(2T_t) (≈ r_t for small triangles) falls below the margin κ — on a
/// flipped triangle D_t < 0, so it pulls until the orientation is right, which Brechbühler's
/// angle inequalities cannot do (thesis §2.2.3). The constants 1/F, T̄ and Σℓ'² only scale the
/// terms to O(1); the minimizers are those of Σ(E_t − T_t)² and Σ(λ_e − ℓ'_e)².
/// λ_e is the chord, as the surface's ℓ_e is: it differs from the geodesic length θ by a factor
/// 2·sin(θ/2)/θ = 1 − θ²/24 (5e-5 at a 5k-vertex object's mean edge of 0.035 rad) and costs a
/// square root instead of an atan2 (session 8: the geodesic version's edge pass was 19 % of the
/// optimizer's time). D_L (DESIGN §6) is still measured on geodesic lengths.
///
/// The barrier is what lets the flip-free phase move far: without it the line search's flip bound
/// lets triangles degenerate geometrically and the steps shrink to nothing (a 100k-vertex
/// ellipsoid: D_A 0.08 after 133 iterations without, 0.024 after 50 with; README). It is off
/// while untangling, where flipped triangles must cross s = 0.
///
/// Two phases: *untangle* (start has flips: minimize without a feasibility test until no triangle
/// is flipped) and *optimize* (flip-free start: the first trial step is 0.8 × the exact first
/// flip along the direction, vertices of triangles that would flip almost at once are held for the
/// step, and any trial with a flipped triangle is rejected, so no accepted step creates a flip).
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "engine/config.h"
#include "engine/object_record.h"
#include "stages/untangle.h"

namespace voxsphere::stages {

enum class Objective { area, isometric, combined };
/// Optimization variables: unit vectors moved along tangent steps and re-projected (no
/// singularity), or spherical coordinates (θ, φ) as in the thesis (singular at the poles; the
/// map is rotated first so that the axis of (θ, φ) goes through the centroid of the large
/// triangle whose centroid and antipode are farthest from every vertex).
enum class Variables { tangent, spherical };
/// `lbfgs`: ours, with a line search that starts below the first flip along the direction
/// (exact cubic root per triangle) and backtracks (Armijo). `gauss_newton`: the same line
/// search along Levenberg–Marquardt directions of the Gauss–Newton model of F (every term is a
/// sum of squared residuals), solved by conjugate gradients preconditioned with the Laplacian
/// factor (docs/methods/optimizer.md). `automatic` ("auto", the default): L-BFGS up to the free
/// start, Gauss–Newton from there on (free start, its untangling, the flip-free phase after it,
/// the area-bound finish): a map that L-BFGS converges on within free_after iterations is L-BFGS's
/// bit for bit, one it crawls on gets the directions that open it.
enum class Solver { lbfgs, gauss_newton, automatic };

struct OptimizeOptions {
    Objective objective = Objective::area;
    double area_weight = 1.0;       ///< weight of F_A in `combined`
    double length_weight = 0.1;     ///< weight of F_L in `combined`
    Variables variables = Variables::tangent;
    Solver solver = Solver::automatic;
    /// L-BFGS initial inverse Hessian γ·(L + εI)⁻¹ with the graph Laplacian L (ours, unit
    /// vectors): iterations stop growing with the vertex count (README figures).
    bool preconditioner = true;
    /// From this many vertices M⁻¹ is applied as one smoothed-aggregation V-cycle
    /// (stages/multigrid.h; O(V) setup and apply) instead of by the exact factor, whose cost
    /// grows as V^1.46 (README "Benchmarks").
    int32_t multigrid_vertices = 50'000;
    /// Start with equalize_latitude() when the start is flip-free; the result is kept only if
    /// it has no flip and a lower D_A (README "The optimizer", Equalized start).
    bool equalize_latitude = false;
    double flip_margin = 0.1;       ///< κ
    double constraint_weight = 10.0;  ///< μ
    double barrier_margin = 0.01;     ///< κ_b
    double barrier_weight = 0.01;     ///< β (0 = no barrier)
    int32_t lbfgs_rank = 8;         ///< L-BFGS memory (pairs)
    /// Gauss–Newton: at most this many conjugate-gradient iterations per direction, stopping
    /// at this relative residual (in M⁻¹'s norm). On the 39 hard objects of bench_hard.sh a cap
    /// of 20 gave more Gauss–Newton iterations for about the same work and a higher median D_A
    /// (0.039 against 0.024); the residual rarely falls to 0.1 within 50.
    int32_t newton_cg_iterations = 50;
    double newton_cg_tolerance = 0.1;
    /// Drop the L-BFGS memory after an iteration whose accepted step is below this fraction of
    /// the line search's first trial (0 = never). With the area objective the memory can
    /// blow the direction up along nearly flat (area-preserving) deformations; the line search
    /// then cuts it to 1e-5 and the iterations crawl (README, "Restart").
    double restart_step_ratio = 0.1;
    /// Untangle phase in rounds (README "The optimizer"): at most `untangle_iterations` L-BFGS
    /// iterations each; after a round with flips left, the tangled regions are re-embedded
    /// (`untangle_reembed`: convex-combination maps of disk patches, stages/untangle.h) and the
    /// next round's μ is `untangle_weight_growth` times larger. After `untangle_rounds` rounds
    /// the last one runs on the rest of the budget (0 rounds: the single untangle phase).
    int32_t untangle_rounds = 0;
    /// Free start (README "The optimizer", Free start): when the flip-free phase (from a
    /// flip-free start or after untangling) has run `free_after` iterations and D_A is still
    /// above converged_area_distortion, at most `free_iterations` L-BFGS iterations follow as if
    /// untangling (no feasibility test, no barrier: the orientation constraint term alone holds
    /// triangles back), on through flip-free iterates until one has D_A within
    /// converged_area_distortion (or the limits or the stall rule end it); flips at its end are
    /// untangled in the rounds (each at most untangle_iterations); flips left after them: back
    /// to where the free start began. Then the flip-free phase goes on (0 = off).
    int32_t free_iterations = 0;
    int32_t free_after = 100;
    int32_t untangle_iterations = 100;
    double untangle_weight_growth = 1.0;
    bool untangle_reembed = false;
    ReembedOptions reembed;
    int32_t max_iterations = 3000;  ///< over both phases
    /// Flip-free phase: stop when the last `decrease_window` iterations together lowered the
    /// objective by less than relative_decrease · f and D_A ≤ converged_area_distortion (0: any).
    double relative_decrease = 1e-9;
    int32_t decrease_window = 10;
    double converged_area_distortion = 0.0;
    /// Any phase: stop when an iteration lowers it by less than this · f, 5 times running.
    double stall_relative_decrease = 1e-9;
    double gradient_tolerance = 0.0;  ///< stop when max |projected gradient| ≤ this (0 = off)
    /// CPU seconds over all phases (infinity, the default: none, the iterations alone bound
    /// the work); the pipeline sets it only for auto.time_budget's later candidates.
    double time_budget = std::numeric_limits<double>::infinity();
    double target_area_distortion = 0.0;  ///< stop once D_A ≤ this (0 = off)
    /// ... checked every this many L-BFGS iterations (every Gauss–Newton one). 10 in the pipeline
    /// (the area-bound finish): a
    /// finish stopped at the first iterate with D_A ≤ 0.05 left min r at 0.13 on 40 ~5k-vertex
    /// phantoms, against 0.55 after the tenth; the optimizer benchmark checks every iteration.
    int32_t target_check_interval = 10;
    /// Area-bound finish: when the result of a combined/isometric objective has D_A above this,
    /// continue from it with the area objective alone until D_A ≤ area_bound (0 = off). The length
    /// term trades area for edge lengths; this caps the trade where the area bound matters more.
    double area_bound = 0.0;
    int32_t area_bound_iterations = 500;  ///< iteration budget of the finish (within the time budget)
    /// Target areas of the area term per triangle, any positive scale (normalized to sum 4π);
    /// empty = the surface's triangle areas. The hierarchy (Paper IV) passes the surface area
    /// each coarse triangle stands for. Not owned: must outlive the call.
    std::span<const double> target_areas;
};

[[nodiscard]] const char* to_string(Objective objective);
[[nodiscard]] const char* to_string(Variables variables);
/// Name ↔ enum; the parsers return false for unknown names.
bool objective_from_string(const std::string& name, Objective& out);
bool variables_from_string(const std::string& name, Variables& out);
[[nodiscard]] const char* to_string(Solver solver);
bool solver_from_string(const std::string& name, Solver& out);

/// The options of the config's `[optimize]` table (validated names; the barrier and the target
/// areas keep their defaults).
[[nodiscard]] OptimizeOptions optimize_options(const engine::Config::Optimize& config);

/// The energy above as a function of #V×3 positions x_i ≠ 0, evaluated at u_i = x_i/‖x_i‖ (so the
/// gradient is tangent: (I − u_i u_iᵀ)·∂F/∂u_i / ‖x_i‖). Parallel over triangles and edges with
/// TBB; each element caches two scalars of its gradient and the vertices gather them, and the sum runs
/// in fixed blocks, so results do not depend on the thread count. Not re-entrant (scratch buffers).
class MapEnergy {
public:
    MapEnergy(std::span<const double> vertices, std::span<const int32_t> triangles,
              const OptimizeOptions& options);

    /// F(x); fills `gradient` (#V×3) when non-null and `flips` (det ≤ 0) when non-null.
    double evaluate(std::span<const double> x, double* gradient, int64_t* flips) const;

    /// The gradient (#V×3) at the x of the last evaluate() call, from the scalars it cached:
    /// a line search evaluates trials without gradient and asks for it once one is accepted.
    void last_gradient(double* gradient) const;

    /// The barrier term on (flip-free phase) or off (untangling).
    void set_barrier(bool on) { barrier_ = on; }

    /// When on, evaluate() also caches the Gauss–Newton curvature of every term (F is a sum of
    /// squared residuals r: H = 2 JᵀJ, J = ∂r/∂x), for gauss_newton_product().
    void set_gauss_newton_cache(bool on) const;

    /// out = H·v, the Gauss–Newton matrix at the x of the last evaluate() call applied to the
    /// tangent field v (#V×3); out is tangent too. Matrix-free: per triangle the directional
    /// derivatives of det and den along v, times the cached 2×2 curvature, gathered per vertex
    /// as the gradient is.
    void gauss_newton_product(std::span<const double> v, std::span<double> out) const;


    /// Triangles with det[u_a,u_b,u_c] ≤ 0 (no energy).
    [[nodiscard]] int64_t count_flips(std::span<const double> x) const;

    /// Largest t ≤ cap such that the path x + s·d (per vertex, s ∈ [0, t)) flips no triangle of
    /// the flip-free map x: the first positive root of the cubic det(a + t·da, b + t·db,
    /// c + t·dc) over all triangles (re-projection onto the sphere does not change det's sign).
    [[nodiscard]] double max_feasible_step(std::span<const double> x, std::span<const double> d,
                                           double cap) const;

    /// Sets d to zero at the vertices of every triangle that flips before `step` along d;
    /// returns the number of vertices whose direction was cleared.
    int64_t freeze_blocking(std::span<const double> x, std::span<double> d, double step) const;

    /// D_A = Σ (A_t/A)|ln r_t| of the map (DESIGN §6); +∞ when a triangle is flipped.
    [[nodiscard]] double area_distortion(std::span<const double> x) const;

    [[nodiscard]] int32_t vertex_count() const { return vertex_count_; }
    /// T_t per triangle (normalized to sum 4π).
    [[nodiscard]] std::span<const double> target_areas() const { return target_area_; }
    [[nodiscard]] int64_t triangle_count() const {
        return static_cast<int64_t>(triangles_.size() / 3);
    }

private:
    /// out_i = (I − u_i u_iᵀ)/‖x_i‖ · Σ over i's triangles (c_det ∂det/∂u_i + c_den ∂den/∂u_i)
    /// + Σ over i's edges c_e (u_i − u_o), from per-element scalars (2 per triangle, 1 per edge).
    void gather(const double* tri, const double* edge, double* out) const;

    std::span<const int32_t> triangles_;
    int32_t vertex_count_ = 0;
    bool barrier_ = false;
    double barrier_weight_ = 0.0, barrier_margin_ = 0.0;
    double area_weight_ = 0.0, length_weight_ = 0.0, constraint_weight_ = 0.0, margin_ = 0.0;
    double inv_mean_target_ = 0.0, length_norm_ = 0.0;
    std::vector<double> target_area_;    ///< T_t
    std::vector<int32_t> edges_;         ///< #E×2 unique edges (only with a length term)
    std::vector<double> target_length_;  ///< ℓ'_e
    // vertex → (triangle·3 + corner) and vertex → (edge·2 + end), CSR
    std::vector<int32_t> tri_start_, tri_slots_, edge_start_, edge_slots_;
    // scratch; tri_grad_: ∂F/∂det, ∂F/∂den per triangle; edge_grad_: ∂F/∂λ / λ per edge
    mutable std::vector<double> u_, norm_, tri_grad_, edge_grad_;
    // Gauss–Newton: tri_gn_ the 2×2 curvature in (det, den) per triangle (3 numbers), edge_gn_
    // 2w/λ² per edge; gn_tri_, gn_edge_ the product's per-element scalars
    mutable bool gauss_newton_ = false;
    mutable std::vector<double> tri_gn_, edge_gn_, gn_tri_, gn_edge_;
    mutable std::vector<int8_t> tri_flip_;
};

using engine::OptimizeReport;

/// Area-equalizing latitude (ours; README "The optimizer", Equalized start): the z coordinates
/// of the map (#V×3 unit vectors; north at +z for the harmonic family) replaced, in the order of
/// z, by those of the spherical caps whose area fractions equal the target area above each
/// vertex (each vertex carries a third of its triangles' `target_areas`, counted up to its
/// middle); azimuths are kept, and a vertex on the axis stays there. The map z → z' is monotone,
/// so every vertex keeps its place in the latitude order: a harmonic map's pole caps (its area
/// ratio max ~2,000 on a 200k-vertex voxel sphere, from the single Dirichlet vertex at each pole)
/// get their share of the sphere. It may flip large triangles: callers check.
/// 	hrows InvalidInput for mismatched sizes or a non-positive target area.
void equalize_latitude(std::span<const int32_t> triangles, std::span<const double> target_areas,
                       std::vector<double>& sphere);

/// Optimizes `sphere` (#V×3 unit vectors, a map of the closed genus-0 `triangles`) in place.
/// Never throws for a map that stays tangled: the report says so (after.flips > 0).
/// \throws InvalidInput for mismatched sizes.
OptimizeReport optimize_map(std::span<const double> vertices, std::span<const int32_t> triangles,
                            std::vector<double>& sphere, const OptimizeOptions& options);

}  // namespace voxsphere::stages
