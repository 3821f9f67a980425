// libtorch's distributed engine (c10d) for depthfuse's data-parallel training
// (src/distributed.rs): a TCPStore rendezvous, a Gloo process group (NCCL in
// distributed_nccl.cpp, built where the CUDA headers are), and the three collectives DDP needs.
// Every function catches what c10d throws and returns its message, so a dead peer or a refused
// connection is an error in Rust, never an abort.
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef DEPTHFUSE_GLOO
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#endif

#include <chrono>
#include <cstring>
#include <string>
#include <vector>

namespace {

struct Group {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::Backend> backend;
};

void set_error(char* buf, int len, const std::string& message) {
  if (buf == nullptr || len <= 0) return;
  std::strncpy(buf, message.c_str(), static_cast<size_t>(len) - 1);
  buf[len - 1] = '\0';
}

template <typename F>
int guarded(char* err, int err_len, F&& f) {
  try {
    f();
    return 0;
  } catch (const std::exception& e) {
    set_error(err, err_len, e.what());
  } catch (...) {
    set_error(err, err_len, "unknown C++ exception");
  }
  return -1;
}

std::vector<at::Tensor> tensors_of(at::Tensor** ts, int n) {
  std::vector<at::Tensor> v;
  v.reserve(n);
  for (int i = 0; i < n; ++i) v.push_back(*ts[i]);
  return v;
}

}  // namespace

#ifdef DEPTHFUSE_NCCL
c10::intrusive_ptr<c10d::Backend> depthfuse_nccl_backend(
    const c10::intrusive_ptr<c10d::Store>& store, int rank, int world, std::chrono::milliseconds timeout);
#endif

extern "C" {

// Joins the group: rank 0 serves the store at host:port, the others connect to it (waiting up
// to timeout_ms for it and for every rank). backend: "gloo" or "nccl". Null on failure, with
// the reason in err.
void* depthfuse_dist_init(const char* backend, const char* host, int port, int rank, int world,
                          long timeout_ms, char* err, int err_len) {
  Group* group = nullptr;
  int rc = guarded(err, err_len, [&] {
    auto timeout = std::chrono::milliseconds(timeout_ms);
    c10d::TCPStoreOptions opts;
    opts.port = static_cast<std::uint16_t>(port);
    opts.isServer = rank == 0;
    opts.numWorkers = world;
    opts.waitWorkers = true;
    opts.timeout = timeout;
    auto tcp = c10::make_intrusive<c10d::TCPStore>(host, opts);
    auto store = c10::make_intrusive<c10d::PrefixStore>("depthfuse", tcp);
    c10::intrusive_ptr<c10d::Backend> b;
    std::string name(backend);
    if (name == "gloo") {
#ifdef DEPTHFUSE_GLOO
      auto o = c10d::ProcessGroupGloo::Options::create(timeout);
      o->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(host));
      b = c10::make_intrusive<c10d::ProcessGroupGloo>(store, rank, world, o);
#else
      throw std::runtime_error("this build of depthfuse has no Gloo (built without the gloo headers: run make setup)");
#endif
    } else if (name == "nccl") {
#ifdef DEPTHFUSE_NCCL
      b = depthfuse_nccl_backend(store, rank, world, timeout);
#else
      throw std::runtime_error("this build of depthfuse has no NCCL (built without the CUDA headers)");
#endif
    } else {
      throw std::runtime_error("unknown backend `" + name + "` (gloo or nccl)");
    }
    group = new Group{store, b};
  });
  return rc == 0 ? group : nullptr;
}

// Sums each tensor over the ranks, in place.
int depthfuse_dist_allreduce_sum(void* g, at::Tensor** ts, int n, char* err, int err_len) {
  return guarded(err, err_len, [&] {
    auto group = static_cast<Group*>(g);
    auto tensors = tensors_of(ts, n);
    for (auto& t : tensors) {
      std::vector<at::Tensor> one{t};
      group->backend->allreduce(one)->wait();
    }
  });
}

// Copies each tensor from rank `root` to every rank, in place.
int depthfuse_dist_broadcast(void* g, at::Tensor** ts, int n, int root, char* err, int err_len) {
  return guarded(err, err_len, [&] {
    auto group = static_cast<Group*>(g);
    auto tensors = tensors_of(ts, n);
    c10d::BroadcastOptions o;
    o.rootRank = root;
    for (auto& t : tensors) {
      std::vector<at::Tensor> one{t};
      group->backend->broadcast(one, o)->wait();
    }
  });
}

// Waits for every rank.
int depthfuse_dist_barrier(void* g, char* err, int err_len) {
  return guarded(err, err_len, [&] { static_cast<Group*>(g)->backend->barrier()->wait(); });
}

void depthfuse_dist_free(void* g) {
  try {
    delete static_cast<Group*>(g);
  } catch (...) {
  }
}

}  // extern "C"
