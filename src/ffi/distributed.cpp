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

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>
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

// A socket bound to host:port and listening, for rank 0's store. c10d's own server binds every
// interface; binding here and handing the socket over (TCPStoreOptions::masterListenFd) keeps
// the store where the launch says: loopback for a local launch. host is an address or a name
// resolved to its first address that binds; a wildcard (0.0.0.0, ::) only when given as such.
int listen_on(const std::string& host, int port) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &found);
  if (rc != 0) {
    throw std::runtime_error("rendezvous bind address `" + host + "`: " + gai_strerror(rc));
  }
  std::string why = "no address";
  for (addrinfo* ai = found; ai != nullptr; ai = ai->ai_next) {
    int fd = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      why = std::strerror(errno);
      continue;
    }
    int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (bind(fd, ai->ai_addr, ai->ai_addrlen) == 0 && listen(fd, SOMAXCONN) == 0) {
      freeaddrinfo(found);
      return fd;
    }
    why = std::strerror(errno);
    close(fd);
  }
  freeaddrinfo(found);
  throw std::runtime_error("cannot listen on " + host + ":" + service + ": " + why);
}

}  // namespace

#ifdef DEPTHFUSE_NCCL
#include <dlfcn.h>
// The NCCL backend lives in libdepthfuse_nccl.so (distributed_nccl.cpp), which links libtorch's
// CUDA part: opened on the first NCCL group, so that nothing else loads CUDA.
using NcclBackendNew = c10d::Backend* (*)(c10d::Store*, int, int, long);
static NcclBackendNew nccl_backend_new() {
  static NcclBackendNew f = [] {
    void* lib = dlopen(DEPTHFUSE_NCCL_SO, RTLD_NOW | RTLD_GLOBAL);
    if (!lib) {
      throw std::runtime_error(std::string("cannot load the NCCL backend: ") + dlerror());
    }
    auto sym = reinterpret_cast<NcclBackendNew>(dlsym(lib, "depthfuse_nccl_backend_new"));
    if (!sym) {
      throw std::runtime_error(std::string(DEPTHFUSE_NCCL_SO) + ": no depthfuse_nccl_backend_new");
    }
    return sym;
  }();
  return f;
}
#endif

extern "C" {

// Joins the group: rank 0 serves the store on bind_host:port (listening there only), the others
// connect to host:port (waiting up to timeout_ms for it and for every rank). backend: "gloo" or
// "nccl". Null on failure, with the reason in err.
void* depthfuse_dist_init(const char* backend, const char* host, const char* bind_host, int port,
                          int rank, int world, long timeout_ms, char* err, int err_len) {
  Group* group = nullptr;
  int rc = guarded(err, err_len, [&] {
    auto timeout = std::chrono::milliseconds(timeout_ms);
    c10d::TCPStoreOptions opts;
    opts.port = static_cast<std::uint16_t>(port);
    opts.isServer = rank == 0;
    opts.numWorkers = world;
    opts.waitWorkers = true;
    opts.timeout = timeout;
    int listen_fd = -1;
    if (rank == 0) {
      listen_fd = listen_on(bind_host, port);
      // The server takes the socket over. The legacy backend is the one documented to honour
      // a given socket; the store serves a handful of ranks, where libuv's speed is moot.
      opts.masterListenFd = listen_fd;
      opts.useLibUV = false;
    }
    c10::intrusive_ptr<c10d::TCPStore> tcp;
    try {
      tcp = c10::make_intrusive<c10d::TCPStore>(host, opts);
    } catch (...) {
      if (listen_fd >= 0) close(listen_fd);
      throw;
    }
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
      b = c10::intrusive_ptr<c10d::Backend>::reclaim(
          nccl_backend_new()(store.get(), rank, world, static_cast<long>(timeout.count())));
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
