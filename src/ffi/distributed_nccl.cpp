// The NCCL backend for src/ffi/distributed.cpp, in a file of its own because its headers need
// CUDA's (the venv's nvidia-* packages; scripts/setup.sh adds the crt headers the runtime
// package lacks). Built only where they are; the symbols are in libtorch_cuda.
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#include <chrono>
c10::intrusive_ptr<c10d::Backend> depthfuse_nccl_backend(
    const c10::intrusive_ptr<c10d::Store>& store, int rank, int world, std::chrono::milliseconds timeout) {
  auto o = c10d::ProcessGroupNCCL::Options::create();
  o->timeout = timeout;
  return c10::make_intrusive<c10d::ProcessGroupNCCL>(store, rank, world, o);
}
