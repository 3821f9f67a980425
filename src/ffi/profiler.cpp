// libtorch's operator profiler (Kineto, CPU activity: what torch.profiler records), which tch
// 0.27 does not expose. `stop` hands every recorded operator back as text lines, one per
// event: name, thread, start ns, end ns and input shapes, tab-separated; and writes a Chrome
// trace (chrome://tracing, Perfetto) when given a path. Errors come back as text too.
#include <cstdlib>
#include <cstring>
#include <set>
#include <sstream>
#include <string>
#include <torch/csrc/autograd/profiler_kineto.h>

namespace prof = torch::autograd::profiler;
namespace impl = torch::profiler::impl;

static char* to_c(const std::string& s) {
  char* out = static_cast<char*>(std::malloc(s.size() + 1));
  if (out != nullptr) std::memcpy(out, s.c_str(), s.size() + 1);
  return out;
}

static std::set<impl::ActivityType> cpu_only() { return {impl::ActivityType::CPU}; }

extern "C" {
// Returns null on success, else an error message (free with depthfuse_profiler_free).
char* depthfuse_profiler_start() {
  // Kineto logs each start and stop, and that it found no GPU, to stderr; 6 is above its
  // highest level (USDT = 5). A level the user set is kept.
  setenv("KINETO_LOG_LEVEL", "6", /*overwrite=*/0);
  try {
    impl::ProfilerConfig config(impl::ProfilerState::KINETO, /*report_input_shapes=*/true);
    prof::prepareProfiler(config, cpu_only());
    prof::enableProfiler(config, cpu_only());
    return nullptr;
  } catch (const std::exception& e) {
    return to_c(std::string("cannot start the profiler: ") + e.what());
  }
}

// `trace` (may be null): where to write the Chrome trace. `*error` is set on failure (and null
// returned); on success the events, one per line.
char* depthfuse_profiler_stop(const char* trace, char** error) {
  *error = nullptr;
  try {
    auto result = prof::disableProfiler();
    if (trace != nullptr) result->save(trace);
    std::ostringstream out;
    for (const auto& e : result->events()) {
      out << e.name() << '\t' << e.startThreadId() << '\t' << e.startNs() << '\t' << e.endNs()
          << '\t';
      if (e.hasShapes()) {
        bool first = true;
        for (const auto& shape : e.shapes()) {
          if (shape.empty()) continue;
          out << (first ? "" : " ") << '[';
          for (size_t i = 0; i < shape.size(); ++i) out << (i ? "," : "") << shape[i];
          out << ']';
          first = false;
        }
      }
      out << '\n';
    }
    return to_c(out.str());
  } catch (const std::exception& e) {
    *error = to_c(std::string("profiler: ") + e.what());
    return nullptr;
  }
}

void depthfuse_profiler_free(char* text) { std::free(text); }
}
