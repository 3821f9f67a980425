// libtorch's autocast switches for any device type, for depthfuse's `Precision` (src/precision.rs).
// tch 0.27 exposes only the CUDA switch; these five functions are what PyTorch's
// `torch.autocast(device_type=...)` calls. They are declared here rather than taken from
// <ATen/autocast_mode.h>, which pulls in all of ATen (a long compile for five declarations); a
// signature that drifted in a later libtorch fails at link time, never silently.
#include <c10/core/DeviceType.h>
#include <c10/core/ScalarType.h>

namespace at::autocast {
bool is_autocast_enabled(c10::DeviceType device_type);
void set_autocast_enabled(c10::DeviceType device_type, bool enabled);
c10::ScalarType get_autocast_dtype(c10::DeviceType device_type);
void set_autocast_dtype(c10::DeviceType device_type, c10::ScalarType dtype);
void clear_cache();
}  // namespace at::autocast

static c10::DeviceType device_type(int cuda) {
  return cuda ? c10::DeviceType::CUDA : c10::DeviceType::CPU;
}

extern "C" {
// The state before the call, to restore: enabled in bit 0, dtype (c10::ScalarType) above it.
int depthfuse_autocast_enter_bf16(int cuda) {
  auto d = device_type(cuda);
  int previous = (static_cast<int>(at::autocast::get_autocast_dtype(d)) << 1) |
                 (at::autocast::is_autocast_enabled(d) ? 1 : 0);
  at::autocast::set_autocast_dtype(d, c10::ScalarType::BFloat16);
  at::autocast::set_autocast_enabled(d, true);
  return previous;
}

void depthfuse_autocast_exit(int cuda, int previous) {
  auto d = device_type(cuda);
  at::autocast::set_autocast_enabled(d, (previous & 1) != 0);
  at::autocast::set_autocast_dtype(d, static_cast<c10::ScalarType>(previous >> 1));
  // Cast weights are cached for the region; they are stale once the optimizer steps.
  at::autocast::clear_cache();
}

int depthfuse_autocast_is_enabled(int cuda) {
  return at::autocast::is_autocast_enabled(device_type(cuda)) ? 1 : 0;
}
}
