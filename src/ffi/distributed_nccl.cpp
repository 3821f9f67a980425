// The NCCL backend for src/ffi/distributed.cpp, built as a shared library of its own
// (libdepthfuse_nccl.so) that links libtorch_cuda: the binary does not, so a CPU run never loads
// CUDA's libraries, and distributed.cpp opens this one only when a GPU group asks for NCCL. Its
// headers need CUDA's (the venv's nvidia-* packages; scripts/setup.sh adds the crt headers the
// runtime package lacks).
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#include <chrono>

// A new NCCL backend on `store` (borrowed), returned with one reference held for the caller.
extern "C" c10d::Backend* depthfuse_nccl_backend_new(c10d::Store* store, int rank, int world,
                                                     long timeout_ms) {
  auto s = c10::intrusive_ptr<c10d::Store>::unsafe_reclaim_from_nonowning(store);
  auto o = c10d::ProcessGroupNCCL::Options::create();
  o->timeout = std::chrono::milliseconds(timeout_ms);
  return c10::make_intrusive<c10d::ProcessGroupNCCL>(s, rank, world, o).release();
}
