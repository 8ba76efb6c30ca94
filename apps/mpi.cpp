#include "apps/mpi.h"

#include <cstdlib>

#ifdef VOXSPHERE_HAVE_MPI
// The C API only (OpenMPI's deprecated C++ bindings need libmpi_cxx).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace voxsphere::apps {

Mpi::Mpi([[maybe_unused]] int* argc, [[maybe_unused]] char*** argv) {
#ifdef VOXSPHERE_HAVE_MPI
    if (std::getenv("OMPI_COMM_WORLD_SIZE") == nullptr && std::getenv("PMI_SIZE") == nullptr)
        return;
    int provided = 0;
    // Only the main thread calls MPI (collectives before and after the TBB graph).
    MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
    initialized_ = true;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
#endif
}

Mpi::~Mpi() {
#ifdef VOXSPHERE_HAVE_MPI
    if (initialized_) MPI_Finalize();
#endif
}

const Mpi& Mpi::none() {
    static const Mpi world;
    return world;
}

bool Mpi::all_true(bool ok) const {
#ifdef VOXSPHERE_HAVE_MPI
    if (initialized_ && size_ > 1) {
        int mine = ok ? 1 : 0, all = 0;
        MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_LAND, MPI_COMM_WORLD);
        return all != 0;
    }
#endif
    return ok;
}

int64_t Mpi::sum(int64_t value) const {
#ifdef VOXSPHERE_HAVE_MPI
    if (initialized_ && size_ > 1) {
        long long mine = value, all = 0;
        MPI_Allreduce(&mine, &all, 1, MPI_LONG_LONG, MPI_SUM, MPI_COMM_WORLD);
        return all;
    }
#endif
    return value;
}

}  // namespace voxsphere::apps
