#pragma once
/// MPI scale-out of `voxsphere run` (DESIGN §3, issue #8): under `mpirun -n K`, rank r takes the
/// objects whose number in input order is ≡ r (mod K), runs its own TBB graph and commits its
/// objects as parts of the one store (io/run_store.h); rank 0 prepares the store first and merges
/// every rank's parts at the end, so the shards become one store file. Without mpirun (or when
/// built without MPI) the world is one rank and every collective is the identity.
#include <cstdint>
#include <memory>

namespace voxsphere::apps {

class Mpi {
public:
    /// Initializes MPI when the process was started by mpirun (OpenMPI's OMPI_COMM_WORLD_SIZE or
    /// PMI's PMI_SIZE is set) and MPI support is built in; else a world of one.
    Mpi(int* argc, char*** argv);
    ~Mpi();  ///< MPI_Finalize
    Mpi(const Mpi&) = delete;
    Mpi& operator=(const Mpi&) = delete;

    /// A world of one rank.
    [[nodiscard]] static const Mpi& none();

    [[nodiscard]] int rank() const { return rank_; }
    [[nodiscard]] int size() const { return size_; }
    /// Barrier that also tells whether every rank passed `ok` (logical and).
    [[nodiscard]] bool barrier_or_abort(bool ok) const { return all_true(ok); }
    [[nodiscard]] bool all_true(bool ok) const;
    [[nodiscard]] int64_t sum(int64_t value) const;

private:
    Mpi() = default;
    int rank_ = 0, size_ = 1;
    bool initialized_ = false;
};

}  // namespace voxsphere::apps
