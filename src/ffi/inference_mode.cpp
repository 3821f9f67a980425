// libtorch's inference mode (c10::InferenceMode, what torch.inference_mode() enters): no
// autograd graph, no version counters or view tracking on the tensors made inside, a little
// cheaper than no_grad. tch 0.27 does not expose it. The guard is heap-allocated so Rust can
// hold it across calls; it is thread-local state, entered and left on one thread.
#include <c10/core/InferenceMode.h>

extern "C" {
void* depthfuse_inference_mode_enter() { return new c10::InferenceMode(true); }

void depthfuse_inference_mode_exit(void* guard) { delete static_cast<c10::InferenceMode*>(guard); }
}
